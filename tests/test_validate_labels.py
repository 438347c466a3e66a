"""The ACRONYM mug check: our labels against FleX's on a fixed subset of the reference grasps."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from opengraspgen.interop.acronym import AcronymError, read_acronym, resolve_mesh
from opengraspgen.labels.validate import app
from opengraspgen.labels.validation import cohen_kappa
from tests.helpers import SIM, cli_args

REF = Path(__file__).resolve().parents[2] / "shared/reference/acronym"
H5 = REF / "grasps/Mug_10f6e09036350e92b3f21f1137c3c347_0.0002682457830986903.h5"

# docs/design.md §5's fast CoACD setting (12 parts on the mug, ~25 s).
DECOMPOSE = {
    "coacd": {
        "threshold": 0.08,
        "max_convex_hull": 12,
        "preprocess_mode": "auto",
        "preprocess_resolution": 40,
        "resolution": 2000,
        "mcts_iterations": 60,
        "mcts_nodes": 15,
        "mcts_max_depth": 2,
        "merge": True,
        "decimate": False,
        "max_ch_vertex": 256,
        "seed": 0,
    },
    "coarse": {
        "threshold": 0.2,
        "max_convex_hull": 6,
        "preprocess_mode": "auto",
        "preprocess_resolution": 30,
        "resolution": 1000,
        "mcts_iterations": 30,
        "mcts_nodes": 10,
        "mcts_max_depth": 2,
        "merge": True,
        "decimate": False,
        "max_ch_vertex": 128,
        "seed": 0,
    },
    "time_limit_s": 120.0,
    "coarse_time_limit_s": 60.0,
    "min_part_volume": 1.0e-9,
    "quality_samples": 2000,
    "workers": 1,
}
# Round 4 (a motion the arm can make, gravity-level tugs): measured 0.742 on this subset; the
# round-3 shake (6x the arm's speed limit) gave 0.800. docs/calibration.md explains the gap.
ACCURACY_BAR = 0.71
KAPPA_BAR = 0.20
MAX_SUCCESS_GAP = 0.30  # measured +0.22 on this subset (all 2000: +0.23)
REPORT_KEYS = {
    "n",
    "accuracy",
    "cohen_kappa",
    "success_rate",
    "reference_success_rate",
    "by_clearance_mm",
    "outcomes",
    "sim_params_hash",
    "confusion",
}


def test_reference_data_is_present():
    # fail loudly, never skip: the calibration check is part of the product's guarantees
    assert H5.is_file(), (
        f"ACRONYM reference missing: {H5} (expected ../shared/reference/acronym next to the repo)"
    )


@pytest.fixture(scope="module")
def report(tmp_path_factory) -> dict:
    tmp = tmp_path_factory.mktemp("validate")
    params = tmp / "params.yaml"
    params.write_text(
        yaml.safe_dump({"gripper": {"name": "franka_panda"}, "sim": SIM, "decompose": DECOMPOSE})
    )
    out = tmp / "report.json"
    args = cli_args(
        params=params,
        h5=H5,
        meshes=REF,
        out=out,
        limit="120",
        subset_seed="3",
        parts_cache=tmp / "parts",
    )
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    first = out.read_bytes()
    assert CliRunner().invoke(app, args).exit_code == 0  # second run: cached parts, same bytes
    assert out.read_bytes() == first
    return json.loads(first)


def test_mug_subset_agrees_with_flex(report):
    # measured on this subset with the calibrated protocol: see docs/calibration.md
    assert report["n"] == 120
    assert report["accuracy"] >= ACCURACY_BAR
    assert report["cohen_kappa"] >= KAPPA_BAR
    assert abs(report["success_rate"] - report["reference_success_rate"]) <= MAX_SUCCESS_GAP


def test_report_keys_and_consistency(report):
    assert REPORT_KEYS <= set(report)
    assert set(report["by_clearance_mm"]) == {"<2", "2-5", "5-10", ">=10"}
    assert sum(b["n"] for b in report["by_clearance_mm"].values()) == report["n"]
    assert sum(report["outcomes"].values()) == report["n"]
    c = report["confusion"]
    agree = c["reference_held"]["sim_held"] + c["reference_not_held"]["sim_not_held"]
    assert agree / report["n"] == pytest.approx(report["accuracy"], abs=1e-6)
    assert report["object"]["mass_relative_error"] < 1e-3  # our mass matches ACRONYM's stored mass
    cr = report["closing_rotation_rad"]
    assert len(cr["sim"]) == len(cr["reference"]) == len(cr["quantiles"])
    assert cr["sim"] == sorted(cr["sim"]) and cr["reference"] == sorted(cr["reference"])


def test_acronym_reader_matches_the_readme():
    g = read_acronym(H5)
    assert g.transforms.shape == (2000, 4, 4) and g.opening == pytest.approx(0.08)
    assert g.labels.mean() == pytest.approx(0.645, abs=0.001)
    # the documented regularity: label == shaking rotation < 0.149 for 99.6 % of grasps
    assert np.mean(g.labels == (g.shaking_angular < 0.149)) > 0.99


def test_mesh_resolution_errors_name_the_paths(tmp_path):
    assert resolve_mesh("meshes/Mug/10f6e09036350e92b3f21f1137c3c347.obj", REF).is_file()
    assert resolve_mesh("meshes/Mug/10f6e09036350e92b3f21f1137c3c347.obj", REF / "meshes").is_file()
    with pytest.raises(AcronymError, match="tried:.*nothing.obj"):
        resolve_mesh("meshes/Mug/nothing.obj", tmp_path)


def test_cohen_kappa_golden():
    y = np.array([1, 1, 1, 0, 0, 0, 1, 0], bool)
    p = np.array([1, 1, 0, 0, 0, 1, 1, 0], bool)
    assert cohen_kappa(y, p) == pytest.approx(0.5)  # po 0.75, pe 0.5
    assert cohen_kappa(y, y) == pytest.approx(1.0)


def test_sim_overrides_are_strict(tmp_path):
    from opengraspgen.config import ParamsError
    from opengraspgen.labels.validation import sim_with_overrides

    root = Path(__file__).resolve().parents[1]
    p = sim_with_overrides(
        root / "params.yaml", ["finger_force_limit=35", "max_slip_rotation=null"]
    )
    assert p.finger_force_limit == 35.0 and p.max_slip_rotation is None
    with pytest.raises(ParamsError, match="unknown sim key"):
        sim_with_overrides(root / "params.yaml", ["finger_forse=1"])
    with pytest.raises(ParamsError, match="expected key=value"):
        sim_with_overrides(root / "params.yaml", ["finger_force_limit"])


def test_jitter_moves_each_grasp_by_exactly_the_asked_amount():
    from opengraspgen import se3
    from opengraspgen.labels.validation import jitter_poses

    rng = np.random.default_rng(0)
    poses = np.tile(np.eye(4), (50, 1, 1))
    poses[:, :3, :3] = se3.so3_exp(rng.normal(size=(50, 3)))
    poses[:, :3, 3] = rng.normal(size=(50, 3))
    moved = jitter_poses(poses, 0.5, 2.0, seed=1)
    # the offset is taken in each grasp's own frame: same length, random directions
    local = np.einsum("nji,nj->ni", poses[:, :3, :3], moved[:, :3, 3] - poses[:, :3, 3])
    np.testing.assert_allclose(np.linalg.norm(local, axis=1), 0.0005, rtol=1e-9)
    turn = [se3.rotation_angle(a[:3, :3].T @ b[:3, :3]) for a, b in zip(poses, moved)]
    np.testing.assert_allclose(turn, np.deg2rad(2.0), rtol=1e-9)
    assert np.abs(local.mean(axis=0)).max() < 0.0002  # no preferred direction
    np.testing.assert_array_equal(jitter_poses(poses, 0.5, 2.0, seed=1), moved)  # deterministic
