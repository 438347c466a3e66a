"""The README's code map is the tree: every module is listed, every listed module exists, and the
house keeps its shape (the foundations at the package's top, no stage module importing another,
no import circle)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from opengraspgen.provenance import import_closure

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "src" / "opengraspgen"
# The module behind each DAG stage (stages/X.py calls its run_X)
STAGE_MODULES = {
    "objects": "opengraspgen.objects.build",
    "decompose": "opengraspgen.parts.decompose",
    "label": "opengraspgen.labels.label",
    "kappa": "opengraspgen.labels.kappa",
    "train_generator": "opengraspgen.learning.train_generator",
    "sample_on_generator": "opengraspgen.learning.sample_on_generator",
    "resimulate": "opengraspgen.learning.resimulate",
    "train_discriminator": "opengraspgen.learning.train_discriminator",
    "evaluate": "opengraspgen.evaluation.evaluate",
}
# The evaluation's `evaluate_sample` stage runs the sample_on_generator stage's code on the test
# objects (as `evaluate_simulate` runs the resimulate stage itself): one library, two stages.
ALLOWED = {("evaluate", "sample_on_generator")}


def _code_map() -> set[str]:
    text = (ROOT / "README.md").read_text()
    section = text[text.index("## Code map") : text.index("## Where things land")]
    listed = set()
    for row in section.splitlines():
        cells = row.split("|")
        if len(cells) >= 4 and not set(cells[2].strip()) <= {"-"}:
            listed |= set(re.findall(r"`([a-z_0-9/]+)`", cells[2]))
    return listed


def _tree() -> set[str]:
    mods = {
        str(p.relative_to(PACKAGE).with_suffix(""))
        for p in PACKAGE.rglob("*.py")
        if p.name != "__init__.py"
    }
    mods |= {
        "experiments/" + p.stem for p in (ROOT / "experiments").glob("*.py") if p.stem != "__init__"
    }
    return mods


def test_every_module_is_in_the_readme_code_map():
    missing = sorted(_tree() - _code_map())
    assert not missing, f"README.md's code map misses {missing}: add a line for each"


def test_every_module_the_code_map_lists_exists():
    stale = sorted(_code_map() - _tree())
    assert not stale, f"README.md's code map lists {stale}, which are not modules (any more)"


def test_the_package_top_holds_only_the_foundations():
    top = sorted(p.stem for p in PACKAGE.glob("*.py"))
    assert len(top) <= 14, f"{len(top)} modules at the top of the package: {top}"
    assert not (PACKAGE / "bench").exists(), "benchmarks live in experiments/, not in the package"


@pytest.mark.parametrize("stage", sorted(STAGE_MODULES))
def test_no_stage_module_imports_another(stage):
    closure = set(import_closure(STAGE_MODULES[stage]))
    reached = {
        other
        for other, mod in STAGE_MODULES.items()
        if other != stage and mod in closure and (stage, other) not in ALLOWED
    }
    assert not reached, (
        f"{STAGE_MODULES[stage]} imports the stage module(s) of {sorted(reached)}: move what "
        "they share into a module both import"
    )


def test_the_product_never_imports_the_experiments():
    for p in PACKAGE.rglob("*.py"):
        assert not re.search(r"^\s*(from|import) experiments\b", p.read_text(), re.MULTILINE), p


def _edges() -> dict[str, set[str]]:
    """module -> the modules of the package it imports (any `import`, local ones too)."""
    import ast

    mods = {}
    for p in PACKAGE.rglob("*.py"):
        parts = ["opengraspgen", *p.relative_to(PACKAGE).with_suffix("").parts]
        mods[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = p
    edges: dict[str, set[str]] = {m: set() for m in mods}
    for m, p in mods.items():
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("opengraspgen"):
                for a in node.names:
                    sub = f"{node.module}.{a.name}"
                    edges[m].add(sub if sub in mods else node.module)
            elif isinstance(node, ast.Import):
                edges[m] |= {a.name for a in node.names if a.name in mods}
        edges[m] = {d for d in edges[m] if d in mods and d != m}
    return edges


def _circles(edges: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one node (Tarjan)."""
    index, low, stack, on, out, n = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = n[0]
        n[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(edges.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return out


def test_no_import_circle_between_modules_or_between_packages():
    edges = _edges()
    assert _circles(edges) == []

    def package(m):  # opengraspgen.labels.label -> opengraspgen.labels; top-level modules alone
        parts = m.split(".")
        return ".".join(parts[:2])

    between = {}
    for m, ds in edges.items():
        between.setdefault(package(m), set()).update(
            package(d) for d in ds if package(d) != package(m)
        )
    assert _circles(between) == []


def test_the_circle_finder_finds_circles():
    assert _circles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _circles({"a": {"b"}, "b": set()}) == []
