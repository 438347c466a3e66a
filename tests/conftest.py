"""Fixtures shared by several test modules."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from opengraspgen.config import load_section
from opengraspgen.decompose import DecomposeParams, run_decompose
from opengraspgen.grippers import GripperParams
from opengraspgen.objects.build import ObjectsParams, build_objects
from opengraspgen.overrides import deep_merge

ROOT = Path(__file__).resolve().parents[1]
# Four small procedural objects, 12 candidates each, one process: labelled in seconds.
TINY_LABEL_OVERRIDES = {
    "objects": {
        "procedural": {"families": ["box", "cylinder", "mug", "torus"], "count": 1},
        "ycb": {"enabled": False},
        "workers": 1,
    },
    "decompose": {"workers": 1},
    "sampler": {"n_grasps": 12},
    "label": {"workers": 1, "executor": "local"},
}


def prepare_workspace(ws: Path, params: dict) -> Path:
    """Write `params` to ws/params.yaml, build ws/objects and decompose them into ws/parts."""
    ws.mkdir(parents=True, exist_ok=True)
    p = ws / "params.yaml"
    p.write_text(yaml.safe_dump(params))
    gripper = load_section(p, "gripper", GripperParams).load()
    build_objects(load_section(p, "objects", ObjectsParams), gripper, ws / "objects")
    run_decompose(
        objects_dir=ws / "objects",
        out_dir=ws / "parts",
        cache_dir=ws / "cache",
        params=load_section(p, "decompose", DecomposeParams),
        progress=False,
    )
    return ws


@pytest.fixture(scope="session")
def tiny_label_workspace(tmp_path_factory) -> Path:
    """params.yaml (TINY_LABEL_OVERRIDES) + objects/ + parts/ of four procedural objects, ready
    to label; shared by the tests of a session, so treat it as read-only."""
    params = deep_merge(yaml.safe_load((ROOT / "params.yaml").read_text()), TINY_LABEL_OVERRIDES)
    return prepare_workspace(tmp_path_factory.mktemp("label"), params)
