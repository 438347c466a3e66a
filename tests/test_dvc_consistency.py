"""dvc.yaml <-> stages <-> params.yaml consistency: every stage module exists, its import closure is its code deps, its params sections parse (docs/design.md §3)."""

import ast
import importlib
import re
from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

from opengraspgen.pipeline.params import SECTIONS, load_all
from opengraspgen.provenance import closure_files, import_closure, module_file

ROOT = Path(__file__).resolve().parents[1]
PARAMS = yaml.safe_load((ROOT / "params.yaml").read_text())
VARS = {**PARAMS, **yaml.safe_load((ROOT / "launch.yaml").read_text())}  # dvc.yaml's `vars:`


def _resolve(text: str) -> str:
    """DVC's ${a.b} interpolation from params.yaml and launch.yaml (dvc.yaml's templating)."""

    def value(m):
        if m.group(1) in ("item", "key"):  # a foreach stage's own: expanded by _expand
            return m.group(0)
        v = VARS
        for k in m.group(1).split("."):
            v = v[k]
        return str(v)

    return re.sub(r"\$\{([\w.]+)\}", value, text)


def _expand(stages: dict) -> dict:
    """DVC's `foreach`/`do`: one stage `name@key` per item, ${item} and ${key} substituted."""
    out = {}
    for name, st in stages.items():
        if "foreach" not in st:
            out[name] = st
            continue
        items = st["foreach"]
        pairs = items.items() if isinstance(items, dict) else [(i, i) for i in items]
        for key, item in pairs:
            text = (
                yaml.safe_dump(st["do"]).replace("${item}", str(item)).replace("${key}", str(key))
            )
            out[f"{name}@{key}"] = yaml.safe_load(text)
    return out


DVC = yaml.safe_load(_resolve((ROOT / "dvc.yaml").read_text()))
STAGES = _expand(DVC["stages"])
# stages that run another stage's module on other folders (the evaluation re-simulates its grasps
# with the resimulate stage itself)
REUSES = {"evaluate_simulate": "stages.resimulate"}


def _paths(entries):
    return [next(iter(e)) if isinstance(e, dict) else e for e in entries]


@pytest.mark.parametrize("name", sorted(STAGES))
def test_stage_module_is_a_dep_and_its_paths_are_declared(name):
    st = STAGES[name]
    m = re.match(r"python -m (stages\.\w+)", st["cmd"])
    assert m, f"{name}: cmd must run a stage module"
    module = m.group(1)
    base = name.split("@")[0]
    # one stage per module, or <module>_<variant> for variants of one module
    assert (
        base == module[len("stages.") :]
        or base.startswith(module[len("stages.") :] + "_")
        or REUSES.get(base) == module
    ), f"{name}: stage runs {module}"
    src = module.replace(".", "/") + ".py"
    assert (ROOT / src).is_file()
    deps = _paths(st.get("deps", []))
    assert src in deps, f"{name}: {src} missing from deps"
    for d in deps:
        assert (ROOT / d).exists() or d.startswith("data/"), f"{name}: dep {d} does not exist"
    declared = set(deps) | set(_paths(st.get("outs", []))) | set(_paths(st.get("metrics", [])))
    declared |= set(_paths(st.get("plots", [])))
    for path in re.findall(r"(?:data|reports)/[\w./-]+", st["cmd"]):
        if path.endswith(
            "/timings.json"
        ):  # wall-clock measurements: never outputs (dvc.yaml header)
            assert path not in declared, (
                f"{name}: {path} is declared; dvc.lock would vary run to run"
            )
            continue
        # a folder the stage reads through what it declares inside it (evaluate's --work)
        inside = any(d.startswith(path + "/") for d in declared)
        assert path in declared or inside, f"{name}: {path} is in cmd but not in deps/outs/metrics"
    app = importlib.import_module(module).app
    res = CliRunner().invoke(app, ["--help"])
    assert res.exit_code == 0 and "--params" in res.output


def test_the_training_stages_start_with_the_launcher_and_the_others_with_python():
    """launch.yaml's `train` starts exactly the stages that train (under torchrun they run DDP);
    its default resolves to `python`, so dvc.lock's commands are the plain ones."""
    raw = yaml.safe_load((ROOT / "dvc.yaml").read_text())
    assert raw["vars"] == ["launch.yaml"] and VARS["launch"]["train"] == "python"
    cmds = {n: st.get("do", st)["cmd"] for n, st in raw["stages"].items()}  # foreach: its `do`
    launched = {n for n, cmd in cmds.items() if cmd.startswith("${launch.train} -m ")}
    assert launched == {
        "train_generator",
        "train_discriminator_on_generator",
        "train_discriminator_offline",
    }
    for name, cmd in cmds.items():
        assert name in launched or cmd.startswith("python -m stages."), name


def test_every_params_section_parses_and_is_used():
    sections = load_all(ROOT / "params.yaml")
    used = {p.split(".")[0] for st in STAGES.values() for p in st.get("params", [])}
    assert set(sections) == set(SECTIONS)
    assert used <= set(SECTIONS), f"dvc.yaml uses unknown sections {used - set(SECTIONS)}"
    raw = yaml.safe_load((ROOT / "params.yaml").read_text())
    unused = set(raw) - used - {"gripper"}
    assert not unused, f"params.yaml sections no stage declares: {unused}"


def test_outputs_have_one_owner():
    """No output of one stage is (inside) an output of another stage."""
    outs = [
        (name, Path(o))
        for name, st in STAGES.items()
        for o in _paths(st.get("outs", []))
        + _paths(st.get("metrics", []))
        + _paths(st.get("plots", []))
    ]
    for a, pa in outs:
        for b, pb in outs:
            if a != b:
                assert not (pa == pb or pb in pa.parents or pa in pb.parents), (
                    f"{pa} ({a}) overlaps {pb} ({b})"
                )


def _stage_module(st) -> str:
    return re.match(r"python -m (stages\.\w+)", st["cmd"]).group(1)


@pytest.mark.parametrize("name", sorted(STAGES))
def test_deps_cover_the_stage_import_closure(name):
    """Every source file a stage runs is a dep: editing it reruns the stage (an edit to
    GraspGenerator.sample must rerun evaluate). Fix: `python -m opengraspgen.provenance MODULE`."""
    deps = [Path(d) for d in _paths(STAGES[name].get("deps", []))]
    missing = [
        str(f)
        for f in closure_files(_stage_module(STAGES[name]))
        if not any(f == d or d in f.parents for d in deps)
    ]
    assert not missing, f"{name}: deps miss files the stage imports: {missing}"


def _sections_read(module: str) -> set[str]:
    """Params sections a stage loads: the string literals passed to load_section(path, NAME, ...)
    and the keywords of load_sections(path, NAME=Cls, ...), anywhere in the stage's import
    closure."""
    found = set()
    for m in import_closure(module):
        for node in ast.walk(ast.parse(module_file(m).read_text())):
            if not isinstance(node, ast.Call):
                continue
            called = getattr(node.func, "id", getattr(node.func, "attr", ""))
            if (
                called == "load_section"
                and len(node.args) >= 2
                and isinstance(node.args[1], ast.Constant)
            ):
                found.add(node.args[1].value)
            elif called == "load_sections":
                found |= {k.arg for k in node.keywords if k.arg}
    return found


@pytest.mark.parametrize("name", sorted(STAGES))
def test_params_cover_every_section_the_stage_reads(name):
    """A section the stage reads but dvc.yaml does not declare would not rerun it when edited
    (sample_on_generator read `sim`, evaluate `sampler`, undeclared)."""
    declared = {p.split(".")[0] for p in STAGES[name].get("params", [])}
    partial = sorted(
        p for p in STAGES[name].get("params", []) if "." in p and p.split(".")[0] != "data"
    )
    read = _sections_read(_stage_module(STAGES[name]))
    assert read, f"{name}: found no load_section call (the scan is broken)"
    assert read <= declared, (
        f"{name}: reads params sections {sorted(read - declared)} it does not declare"
    )
    assert not [p for p in partial if p.split(".")[0] in read], (
        f"{name}: declares only part of sections it loads whole: {partial}"
    )


def test_closure_scan_finds_known_imports():
    """The scan itself: label runs the simulator and the sampler; evaluate runs the generator."""
    label = closure_files("stages.label")
    assert (
        Path("src/opengraspgen/sim/shake.py") in label
        and Path("src/opengraspgen/labels/sampler.py") in label
    )
    assert Path("src/opengraspgen/model/generator.py") in closure_files("stages.evaluate")
    assert Path("src/opengraspgen/model/generator.py") not in label


@pytest.mark.parametrize("name", sorted(STAGES))
def test_the_stage_cli_defaults_are_the_paths_dvc_yaml_passes(name):
    """`cli.DAG_PATHS` declares each path once; a stage run by hand (`python -m stages.X`) reads
    and writes what `dvc repro` does. (A stage that reuses another's module on other folders, and
    the options a stage derives from another one, e.g. `--group`, have no fixed default.)"""
    import inspect

    if name.split("@")[0] in REUSES:
        return
    cmd = STAGES[name]["cmd"]
    module = importlib.import_module(_stage_module(STAGES[name]))
    defaults = {k: p.default for k, p in inspect.signature(module.main).parameters.items()}
    for option, value in re.findall(r"--([\w-]+) (\S+)", cmd):
        default = defaults.get(option.replace("-", "_"))
        if isinstance(default, Path):
            assert value == str(default), (
                f"{name}: --{option} {value} in dvc.yaml, default {default}"
            )


@pytest.mark.parametrize("name", ["train_generator", "sample_on_generator"])
def test_a_discriminator_edit_does_not_rerun_the_generator(name):
    """The generator's stages do not depend on the discriminator's file: an edit to it reruns the
    discriminators and the evaluation (~15 min), not the whole learning half (~60 min)."""
    f = Path("src/opengraspgen/model/discriminator.py")
    assert f not in closure_files(_stage_module(STAGES[name]))
    deps = [Path(d) for d in _paths(STAGES[name]["deps"])]
    assert not any(f == d or d in f.parents for d in deps), f"{name} lists {f} among its deps"
