"""Input checks: bad params values, options, gripper YAML types, --out naming a file, clouds in the
wrong units and clouds with NaN points are each refused with one line that names the key, option
or file and says what to do (no tracebacks)."""

from __future__ import annotations

import importlib
from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from opengraspgen.config import ParamsError, load_section
from opengraspgen.deploy.cloud_io import InputError, load_points
from opengraspgen.deploy.infer import app as infer_app
from opengraspgen.evaluation.evaluate import EvaluateParams
from opengraspgen.grippers import GripperError, GripperParams, load_description
from opengraspgen.labels.label import LabelParams
from opengraspgen.learning.resimulate import ResimulateParams

ROOT = Path(__file__).resolve().parents[1]
PARAMS = yaml.safe_load((ROOT / "params.yaml").read_text())
FRANKA = yaml.safe_load((ROOT / "src/opengraspgen/grippers/data/franka_panda.yaml").read_text())
from tests.helpers import cli_args


def _one_error_line(res, needle: str) -> None:
    assert res.exit_code == 2, res.output
    assert "Traceback" not in res.output and res.output.count("\n") == 1, res.output
    assert res.output.startswith("error: ") and needle in res.output, res.output


# 1. workers < 0 in every params section that has it


@pytest.mark.parametrize(
    "section, cls",
    [("label", LabelParams), ("resimulate", ResimulateParams), ("evaluate", EvaluateParams)],
)
def test_negative_workers_is_refused_naming_the_key(tmp_path, section, cls):
    raw = {section: {**PARAMS[section], "workers": -3}}
    p = tmp_path / "params.yaml"
    p.write_text(yaml.safe_dump(raw))
    with pytest.raises(ParamsError) as e:
        load_section(p, section, cls)
    assert str(e.value) == f"params.yaml: {section}.workers: must be in [0, 1024], got -3"
    raw[section]["workers"] = 0  # 0 = all cores stays valid
    p.write_text(yaml.safe_dump(raw))
    assert load_section(p, section, cls).workers == 0


def test_label_stage_refuses_negative_workers_override(tmp_path):
    from stages.label import app

    res = CliRunner().invoke(
        app,
        cli_args(workers="-3", out=tmp_path / "shards", objects=tmp_path / "none"),
    )
    _one_error_line(res, "--workers must be >= 0 (0 = all cores), got -3")


# 2. infer option values


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--scale", "-1"], "--scale must be a positive number (0.001 for mm), got -1.0"),
        (["--scale", "0"], "--scale must be a positive number"),
        (["--scale", "nan"], "--scale must be a positive number"),
        (["--samples", "-5"], "--samples must be >= 1, got -5"),
        (["--samples", "0"], "--samples must be >= 1, got 0"),
        (["--top-k", "-1"], "--top-k must be >= 1, got -1"),
        (["--threshold", "1.5"], "--threshold must be a score in [0, 1], got 1.5"),
        (["--seed", "-1"], "--seed must be >= 0, got -1"),
        (["--filter-margin", "-0.01"], "--filter-margin must be >= 0 m, got -0.01"),
        (["--noise-scale", "1.5"], "--noise-scale must be in [0, 1] (1 = the DDPM sampler"),
        (["--noise-scale", "-0.1"], "--noise-scale must be in [0, 1]"),
    ],
)
def test_infer_refuses_bad_option_values(tmp_path, args, needle):
    res = CliRunner().invoke(
        infer_app, [str(tmp_path / "missing.npy"), "--out", str(tmp_path / "o"), *args]
    )
    _one_error_line(res, needle)


# 3. unknown top-level params section, through a stage CLI


def test_stage_refuses_unknown_params_section(tmp_path):
    from stages.kappa import app

    p = tmp_path / "params.yaml"
    p.write_text(yaml.safe_dump({**PARAMS, "trainn": {"steps": 3}}))
    res = CliRunner().invoke(app, ["-p", str(p), "--out", str(tmp_path / "k.json")])
    _one_error_line(res, f"{p}: unknown section 'trainn' (known: gripper, objects, ")


# 4. wrong types in a gripper description YAML


@pytest.mark.parametrize(
    "patch, needle",
    [
        ({"max_opening": "7cm"}, "max_opening: expected a number in m (no unit suffix), got '7cm'"),
        ({"depth": None}, "depth: expected a number in m"),
        ({"hand_mass": True}, "hand_mass: expected a number in kg"),
        ({"object_width": "wide"}, "object_width: expected a number in m"),
        ({"grasp_center": [0, 0, "a"]}, "grasp_center: expected a list of 3 numbers in m"),
        ({"grasp_center": 0.1}, "grasp_center: expected a list of 3 numbers in m"),
        ({"pad_z": [0.1]}, "pad_z: expected a list of 2 numbers in m"),
        ({"palm": 5}, "palm: expected a list of boxes"),
        ({"finger": "big"}, "finger: expected a box mapping"),
    ],
)
def test_gripper_yaml_wrong_types_name_file_and_key(tmp_path, patch, needle):
    p = tmp_path / "mine.yaml"
    p.write_text(yaml.safe_dump({**FRANKA, **patch}))
    with pytest.raises(GripperError) as e:
        load_description(p)
    assert str(e.value).startswith(f"{p}: ") and needle in str(e.value) and "\n" not in str(e.value)
    with pytest.raises(GripperError, match="mine.yaml"):
        GripperParams(str(p)).load()


def test_gripper_type_error_through_a_stage(tmp_path):
    from stages.objects import app

    g = tmp_path / "mine.yaml"
    g.write_text(yaml.safe_dump({**FRANKA, "max_opening": "7cm"}))
    p = tmp_path / "params.yaml"
    p.write_text(yaml.safe_dump({**PARAMS, "gripper": {"name": str(g)}}))
    res = CliRunner().invoke(app, ["--params", str(p), "--out", str(tmp_path / "objects")])
    _one_error_line(res, f"{g}: max_opening: expected a number")


# 5. --out naming a file


OUT_CLIS = [
    ("stages.decompose", "--out"),
    ("stages.label", "--out"),
    ("stages.objects", "--out"),
    ("stages.resimulate", "--out"),
    ("stages.sample_on_generator", "--out"),
    ("stages.train_generator", "--out"),
    ("stages.train_discriminator", "--out"),
    ("stages.train_generator", "--plots"),
    ("stages.evaluate_sample", "--out"),
    ("stages.evaluate_refine", "--out"),
    ("stages.evaluate", "--curves"),
    ("opengraspgen.deploy.infer", "--out"),
]


@pytest.mark.parametrize("module, option", OUT_CLIS)
def test_output_folder_option_naming_a_file_is_refused(tmp_path, module, option):
    app = importlib.import_module(module).app
    f = tmp_path / "taken.txt"
    f.write_text("mine")
    extra = [str(tmp_path / "in.npy")] if module == "opengraspgen.deploy.infer" else []
    res = CliRunner().invoke(app, [*extra, option, str(f)])
    _one_error_line(res, f"error: {option} {f} is a file, expected a folder")
    res = CliRunner().invoke(app, [*extra, option, str(f / "sub")])
    _one_error_line(res, f"error: {option} {f / 'sub'}: {f} is a file, expected a folder")
    assert f.read_text() == "mine"


# 6. units


@pytest.mark.parametrize(
    "size, needle",
    [
        (
            12.0,
            "looks like centimetres (x0.01: 0.12 m): pass --scale 0.01; if it is a scene in metres, segment",
        ),
        (
            40.0,
            "looks like centimetres or millimetres (x0.01: 0.4 m, x0.001: 0.04 m): pass --scale 0.01 or 0.001",
        ),
        (150.0, "looks like millimetres (x0.001: 0.15 m): pass --scale 0.001"),
        (50_000.0, "segment the object from the scene first, and check its units"),
    ],
)
def test_units_hint_tells_centimetres_millimetres_and_scenes_apart(tmp_path, size, needle):
    pts = np.random.default_rng(0).uniform(0, 1, (400, 3)) * [size, size / 2, size / 3]
    pts[0], pts[1] = 0, [size, 0, 0]  # the exact extent
    np.save(tmp_path / "c.npy", pts)
    with pytest.raises(InputError) as e:
        load_points(tmp_path / "c.npy")
    assert needle in str(e.value) and "\n" not in str(e.value), str(e.value)
    if size == 12.0:  # following the hint works
        assert load_points(tmp_path / "c.npy", scale=0.01)[0].shape == (400, 3)


def test_units_hint_of_a_mesh_in_centimetres(tmp_path):
    import trimesh

    trimesh.creation.box((8.0, 5.0, 12.0)).export(tmp_path / "box.obj")
    with pytest.raises(InputError, match=r"pass --scale 0\.01"):
        load_points(tmp_path / "box.obj")


# 7. NaN points: refused by default, --drop-nan drops them with a warning


def test_nan_points_refused_by_default_and_dropped_with_drop_nan(ckpt, tmp_path):
    pts = np.random.default_rng(2).uniform(-0.04, 0.04, (520, 3))
    pts[::26, 1] = np.nan  # 20 invalid depth pixels
    pts[5, 2] = np.inf
    np.save(tmp_path / "obj.npy", pts)
    base = [
        str(tmp_path / "obj.npy"),
        "--generator",
        str(ckpt / "gen"),
        "--discriminator",
        str(ckpt / "disc"),
        "--samples",
        "8",
        "--top-k",
        "3",
        "--no-pictures",
        "--no-remove-outliers",
        "--no-cloud-filter",
    ]
    res = CliRunner().invoke(infer_app, [*base, "--out", str(tmp_path / "a")])
    _one_error_line(
        res,
        "21 of 520 points are NaN or infinite (invalid depth pixels?): drop them first "
        "(infer: pass --drop-nan)",
    )
    res = CliRunner().invoke(infer_app, [*base, "--out", str(tmp_path / "b"), "--drop-nan"])
    assert res.exit_code == 0, res.output
    warn = [line for line in res.output.splitlines() if line.startswith("warning:")]
    want = f"warning: {tmp_path / 'obj.npy'}: dropped 21 of 520 points with NaN or infinite coordinates (--drop-nan)"
    assert warn == [want]
    assert (tmp_path / "b" / "grasps.json").is_file()
    seen = []
    got, _ = load_points(tmp_path / "obj.npy", drop_nan=True, warn=seen.append)
    assert got.shape == (499, 3) and np.isfinite(got).all() and len(seen) == 1
