"""What made an artefact: the library versions and the source code behind it.

Two questions decide whether an artefact can be reused:
- **Which libraries shaped it?** `library_versions()` names the installed versions of the packages
  whose behaviour changes our bytes (measured: trimesh 5.2.4 -> 5.2.5 and manifold3d 3.5.5 ->
  4.0.0 change the object meshes; mujoco 4.0.1 -> 4.1.0 changes the labels). Every stage writes
  them next to its outputs, so two artefacts that differ can be told apart.
- **Which code made it?** `code_digest(entry, ...)` hashes the code that an entry point runs: the
  entry (a function, a class, or a module's public names) and every function, class and constant
  of this package that it names, followed name by name through the imports. Resume keys and
  caches include it, so a change to the simulator relabels instead of keeping stale shards. The
  hash is taken over each definition's syntax tree without docstrings and without the name of
  the file it lives in, so editing a comment, a docstring or the layout of a file, or moving a
  function to another module, keeps the results (none of these can change them); any change to
  the code a label runs does not. (Until 2026-12 the digest covered whole files of the import
  closure, so moving a function, or editing an unrelated one beside it, relabelled everything.)

`import_closure` is also what `tests/test_dvc_consistency.py` compares `dvc.yaml`'s deps with.
Run `python -m opengraspgen.provenance stages.label` to print a stage's closure as `dvc.yaml` deps.
"""

from __future__ import annotations

import ast
import copy
import functools
import hashlib
import importlib.metadata
import sys
from dataclasses import dataclass
from pathlib import Path

PACKAGE = "opengraspgen"
PACKAGE_DIR = Path(__file__).resolve().parent
REPO_DIR = PACKAGE_DIR.parent.parent  # src/opengraspgen -> repo root (stages/ lives there)

# The distributions whose versions change what the stages write (see the module docstring).
SHAPING_LIBRARIES = (
    "coacd",
    "embreex",
    "manifold3d",
    "mujoco",
    "numpy",
    "scipy",
    "torch",
    "trimesh",
)
# ... and the ones each kind of artefact records (torch only where a network made it, so the data
# half's artefacts are the same with a CPU or a CUDA build of torch)
OBJECT_LIBRARIES = ("embreex", "manifold3d", "numpy", "scipy", "trimesh")
DECOMPOSE_LIBRARIES = ("coacd", "numpy", "trimesh")
LABEL_LIBRARIES = ("embreex", "mujoco", "numpy", "scipy", "trimesh")
MODEL_LIBRARIES = ("numpy", "torch")


def library_versions(names: tuple[str, ...] = SHAPING_LIBRARIES) -> dict[str, str]:
    """{distribution: installed version}; "absent" for one that is not installed (embreex is
    optional off x86_64)."""
    out = {}
    for name in names:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = "absent"
    return out


def module_file(module: str) -> Path:
    """The source file of a module of this package or of `stages` (never imported)."""
    top, *rest = module.split(".")
    base = PACKAGE_DIR if top == PACKAGE else REPO_DIR / top
    path = base.joinpath(*rest)
    if (path / "__init__.py").is_file():
        return path / "__init__.py"
    if path.with_suffix(".py").is_file():
        return path.with_suffix(".py")
    raise ModuleNotFoundError(f"{module}: no source file under {base}")


def _is_local(module: str) -> bool:
    return module.split(".")[0] in (PACKAGE, "stages")


def _import_source(node: ast.ImportFrom, package: str) -> str:
    """The absolute module a `from ... import` statement in `package` reads from (relative
    levels resolved: `from ..x import y` in `a.b` -> `a.x`)."""
    if not node.level:
        return node.module or ""
    base = package.split(".")[: len(package.split(".")) - node.level + 1]
    return ".".join(base + ([node.module] if node.module else []))


def _imports(module: str, path: Path) -> set[str]:
    """Modules of this package imported by one file (absolute and relative imports)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names if _is_local(a.name))
        elif isinstance(node, ast.ImportFrom):
            src = _import_source(node, package)
            if not _is_local(src):
                continue
            found.add(src)
            for a in node.names:  # `from pkg import submodule`
                try:
                    module_file(f"{src}.{a.name}")
                    found.add(f"{src}.{a.name}")
                except ModuleNotFoundError:
                    pass
    # a module's parent packages run their __init__ first
    for m in list(found):
        parts = m.split(".")
        found.update(".".join(parts[:i]) for i in range(1, len(parts)))
    return found


@functools.cache
def import_closure(module: str) -> tuple[str, ...]:
    """Every module of this package (and `stages`) that importing `module` runs, sorted."""
    seen: set[str] = set()
    todo = [module]
    while todo:
        m = todo.pop()
        if m in seen:
            continue
        seen.add(m)
        todo.extend(_imports(m, module_file(m)) - seen)
    return tuple(sorted(seen))


def closure_files(module: str) -> list[Path]:
    """The source files of `import_closure(module)`, relative to the repository root."""
    return sorted(module_file(m).relative_to(REPO_DIR) for m in import_closure(module))


def dvc_deps(module: str) -> list[str]:
    """`closure_files(module)` as `dvc.yaml` lists them: a sub-package whose every file is in the
    closure is named by its folder (which then also covers its data files, e.g. gripper YAMLs)."""
    files = {str(f) for f in closure_files(module)}
    for d in sorted({str(Path(f).parent) for f in files}, key=len):
        if d in (f"src/{PACKAGE}", "stages"):
            continue
        pys = {str(p.relative_to(REPO_DIR)) for p in (REPO_DIR / d).rglob("*.py")}
        if pys and all(p in files or any(p.startswith(x + "/") for x in files) for p in pys):
            files = {f for f in files if not f.startswith(d + "/")} | {d}
    return sorted(files)


def _strip_docstrings(tree: ast.AST) -> ast.AST:
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):  # noqa: SIM102
                if isinstance(body[0].value.value, str):
                    node.body = body[1:] or [ast.Pass()]
    return tree


# --- the code digest: definitions reached from an entry point, file names left out -------------


@dataclass
class _Module:
    """One source file's top-level definitions and the names its imports bind."""

    name: str
    defs: dict[str, list[ast.AST]]  # top-level name -> the statements that define it
    imports: dict[str, tuple[str, str | None]]  # bound name -> (module, attribute or None)


def _import_bindings(stmts: list[ast.stmt], module: str, is_package: bool) -> dict:
    """Names bound by the `import` statements in `stmts` (nested blocks included, local
    imports inside a function too when `stmts` is its body)."""
    package = module if is_package else module.rpartition(".")[0]
    out: dict[str, tuple[str, str | None]] = {}
    for stmt in stmts:
        for node in ast.walk(stmt):
            if isinstance(node, ast.Import):
                for a in node.names:
                    if a.asname:
                        out[a.asname] = (a.name, None)
                    else:
                        out[a.name.split(".")[0]] = (a.name.split(".")[0], None)
            elif isinstance(node, ast.ImportFrom):
                src = _import_source(node, package)
                for a in node.names:
                    out[a.asname or a.name] = (src, a.name)
    return out


@functools.cache
def _module(name: str) -> _Module | None:
    """The parsed module `name` of this package, or None for any other (numpy, torch, ...)."""
    if not _is_local(name):
        return None
    try:
        path = module_file(name)
    except ModuleNotFoundError:
        return None
    tree = ast.parse(path.read_text(), filename=str(path))
    defs: dict[str, list[ast.AST]] = {}
    for stmt in tree.body:
        if isinstance(stmt, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            defs.setdefault(stmt.name, []).append(stmt)
        elif isinstance(stmt, (ast.Assign, ast.AnnAssign)):
            targets = stmt.targets if isinstance(stmt, ast.Assign) else [stmt.target]
            for t in targets:
                for n in ast.walk(t):
                    if isinstance(n, ast.Name):
                        defs.setdefault(n.id, []).append(stmt)
    return _Module(name, defs, _import_bindings(tree.body, name, path.name == "__init__.py"))


def _resolve(module: str, name: str, seen: frozenset = frozenset()) -> tuple[str, object]:
    """What `name` means at the top of `module`: ("defs", [statements]), ("module", dotted name)
    or ("other", None) (a local variable, a builtin, another library)."""
    mod = _module(module)
    if mod is None or (module, name) in seen:
        return ("other", None)
    if name in mod.defs:
        return ("defs", mod.defs[name])
    if name in mod.imports:
        return _follow(mod.imports[name], seen | {(module, name)})
    if _module(f"{module}.{name}") is not None:
        return ("module", f"{module}.{name}")
    return ("other", None)


def _follow(binding: tuple[str, str | None], seen: frozenset = frozenset()) -> tuple[str, object]:
    src, attr = binding
    if attr is None:
        return ("module", src) if _module(src) is not None else ("other", None)
    if _module(f"{src}.{attr}") is not None:  # `from pkg import submodule`
        return ("module", f"{src}.{attr}")
    return _resolve(src, attr, seen)  # `from mod import name`, through re-exports


def _named(node: ast.AST, module: str, local: dict) -> list[ast.AST]:
    """The definitions of this package that the code of `node` names (`f`, `mod.f`, `pkg.mod.f`)."""
    found: list[ast.AST] = []
    for n in ast.walk(node):
        chain: list[str] = []
        base = n
        if isinstance(n, ast.Attribute):
            while isinstance(base, ast.Attribute):
                chain.insert(0, base.attr)
                base = base.value
            if not isinstance(base, ast.Name):
                continue
        elif not isinstance(n, ast.Name):
            continue
        name = base.id
        kind, what = _follow(local[name]) if name in local else _resolve(module, name)
        for attr in chain:  # walk `mod.sub.f` while it names modules
            if kind != "module":
                break
            kind, what = _resolve(what, attr)
        if kind == "defs":
            found.extend(what)
    return found


def _owner(node: ast.AST) -> str:
    """The module that defines `node` (one of `_module`'s cached statements)."""
    return _owners()[id(node)]


@functools.cache
def _owners() -> dict[int, str]:
    return {
        id(d): name for name in _all_modules() for ds in _module(name).defs.values() for d in ds
    }


@functools.cache
def _all_modules() -> tuple[str, ...]:
    """Every module of this package and of `stages`."""
    out = []
    for base, top in ((PACKAGE_DIR, PACKAGE), (REPO_DIR / "stages", "stages")):
        for path in sorted(base.rglob("*.py")):
            parts = [top, *path.relative_to(base).with_suffix("").parts]
            if parts[-1] == "__init__":
                parts.pop()
            out.append(".".join(parts))
    return tuple(out)


def _entry_defs(entry: object) -> list[tuple[str, ast.AST]]:
    if isinstance(entry, str):  # a module: its public names (a package's re-exports too)
        mod = _module(entry)
        if mod is None:
            raise ModuleNotFoundError(f"{entry}: not a module of this package")
        names = sorted(n for n in (*mod.defs, *mod.imports) if not n.startswith("_"))
        out = []
        for n in names:
            kind, what = _resolve(entry, n)
            if kind == "defs":
                out.extend((_owner(d), d) for d in what)
        return out
    module = getattr(entry, "__module__", "")
    name = getattr(entry, "__qualname__", "").split(".")[0]
    mod = _module(module)
    if mod is None or name not in mod.defs:
        raise LookupError(f"{entry!r}: not a top-level definition of this package")
    return [(module, d) for d in mod.defs[name]]


def reached_definitions(*entries: object) -> list[ast.AST]:
    """Every top-level definition of this package that the entries name, directly or through
    what they name; each once."""
    todo = [d for e in entries for d in _entry_defs(e)]
    seen: dict[int, ast.AST] = {}
    while todo:
        module, node = todo.pop()
        if id(node) in seen:
            continue
        seen[id(node)] = node
        local = {}
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            local = _import_bindings(node.body, module, module_file(module).name == "__init__.py")
        todo.extend((_owner(d), d) for d in _named(node, module, local) if id(d) not in seen)
    return list(seen.values())


def _without_imports(tree: ast.AST) -> ast.AST:
    """Drop `import` statements inside definitions: they only say where a name comes from, and
    the definitions they lead to are hashed themselves."""
    for node in ast.walk(tree):
        for field in ("body", "orelse", "finalbody"):
            stmts = getattr(node, field, None)
            if isinstance(stmts, list) and any(
                isinstance(s, (ast.Import, ast.ImportFrom)) for s in stmts
            ):
                kept = [s for s in stmts if not isinstance(s, (ast.Import, ast.ImportFrom))]
                setattr(node, field, kept or [ast.Pass()])
    return tree


def code_digest(*entries: object, n: int = 16) -> str:
    """Hash of the code an entry point runs (see the module docstring): `entries` are functions,
    classes or module names ("opengraspgen.sim": the names the package exports)."""
    return _digest_of(tuple(entries), n)


@functools.cache
def _digest_of(entries: tuple, n: int) -> str:
    dumps = sorted(
        {
            ast.dump(_without_imports(_strip_docstrings(copy.deepcopy(d))))
            for d in reached_definitions(*entries)
        }
    )
    h = hashlib.sha256()
    for d in dumps:
        h.update(d.encode() + b"\0")
    return h.hexdigest()[:n]


def provenance(entry: object, libraries: tuple[str, ...] = SHAPING_LIBRARIES) -> dict:
    """What an artefact records about its making: the code digest and the library versions."""
    return {"code": code_digest(entry), "libraries": library_versions(libraries)}


def main(argv: list[str]) -> int:
    if not argv:
        print("usage: python -m opengraspgen.provenance MODULE...  (e.g. stages.label)")
        return 2
    for module in argv:
        print(f"# {module}: code {code_digest(module)}")
        for f in dvc_deps(module):
            print(f"- {f}")
    print("# libraries: " + ", ".join(f"{k} {v}" for k, v in library_versions().items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
