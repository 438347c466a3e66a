"""Fixtures shared by several test modules (plain helpers are in tests/helpers.py)."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from opengraspgen.pipeline.overrides import deep_merge
from tests.helpers import TINY_LABEL_OVERRIDES, prepare_workspace, save_small_networks

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def tiny_label_workspace(tmp_path_factory) -> Path:
    """params.yaml (TINY_LABEL_OVERRIDES) + objects/ + parts/ of four procedural objects, ready
    to label; shared by the tests of a session, so treat it as read-only."""
    params = deep_merge(yaml.safe_load((ROOT / "params.yaml").read_text()), TINY_LABEL_OVERRIDES)
    return prepare_workspace(tmp_path_factory.mktemp("label"), params)


@pytest.fixture(scope="module")
def ckpt(tmp_path_factory):
    """Small untrained networks saved as real checkpoints (I/O and frames do not need training)."""
    d = tmp_path_factory.mktemp("ckpt")
    save_small_networks(d)
    return d


@pytest.fixture(scope="module")
def workspace(tiny_label_workspace):
    """A params file + objects + parts (`tiny_label_workspace`), read-only."""
    return tiny_label_workspace
