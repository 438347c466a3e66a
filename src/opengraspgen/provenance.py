"""What made an artefact: the library versions and the source code behind it.

Two questions decide whether an artefact can be reused:
- **Which libraries shaped it?** `library_versions()` names the installed versions of the packages
  whose behaviour changes our bytes (measured: trimesh 5.2.4 -> 5.2.5 and manifold3d 3.5.5 ->
  4.0.0 change the object meshes; mujoco 4.0.1 -> 4.1.0 changes the labels). Every stage writes
  them next to its outputs, so two artefacts that differ can be told apart.
- **Which code made it?** `code_digest(module)` hashes the source of a module and of every module
  of this package it imports, directly or not (its *import closure*). Resume keys and caches
  include it, so a change to the simulator relabels instead of keeping stale shards. The hash is
  taken over the parsed syntax tree without docstrings, so editing a comment, a docstring or the
  layout of a file keeps the results (it cannot change them); any change to code does not.

`import_closure` is also what `tests/test_dvc_consistency.py` compares `dvc.yaml`'s deps with.
Run `python -m opengraspgen.provenance stages.label` to print a stage's closure as `dvc.yaml` deps.
"""

from __future__ import annotations

import ast
import functools
import hashlib
import importlib.metadata
import sys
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


def _imports(module: str, path: Path) -> set[str]:
    """Modules of this package imported by one file (absolute and relative imports)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names if _is_local(a.name))
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                src = ".".join(base + ([node.module] if node.module else []))
            else:
                src = node.module or ""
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


@functools.cache
def code_digest(module: str, n: int = 16) -> str:
    """Hash of the code (syntax trees without docstrings) of `module`'s import closure."""
    h = hashlib.sha256()
    for m in import_closure(module):
        tree = _strip_docstrings(ast.parse(module_file(m).read_text()))
        h.update(m.encode() + b"\0" + ast.dump(tree).encode() + b"\0")
    return h.hexdigest()[:n]


def provenance(module: str, libraries: tuple[str, ...] = SHAPING_LIBRARIES) -> dict:
    """What an artefact records about its making: the code digest and the library versions."""
    return {"code": code_digest(module), "libraries": library_versions(libraries)}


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
