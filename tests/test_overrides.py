"""Named configurations (override files): they merge over params.yaml, every section of the
result passes the strict loaders, and `exp-run` writes exactly the merged params into params.yaml
(comments and quotes kept)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
import yaml
from dvc.utils.hydra import apply_overrides

from opengraspgen.config import ParamsError, load_section, load_yaml
from opengraspgen.parts.decompose import DecomposeParams
from opengraspgen.pipeline.overrides import apply_text, check_file, merged

ROOT = Path(__file__).resolve().parents[1]
NAMED = [["params-large.yaml"], ["smoke-params.yaml"], ["smoke-params.yaml", "smoke-suction.yaml"]]


@pytest.mark.parametrize("files", NAMED, ids="+".join)
def test_named_configurations_are_valid(files):
    raw = check_file(ROOT / "params.yaml", [ROOT / f for f in files])
    assert raw.keys() == yaml.safe_load((ROOT / "params.yaml").read_text()).keys()


def test_large_is_bigger_where_it_says():
    base = yaml.safe_load((ROOT / "params.yaml").read_text())
    big = merged(ROOT / "params.yaml", [ROOT / "params-large.yaml"])
    assert big["sampler"]["n_grasps"] == 2000 > base["sampler"]["n_grasps"]
    assert big["label"]["executor"] == "ray" and big["objects"]["ycb"]["max_objects"] == 0
    assert big["train_generator"]["model"]["hidden"] == 1536
    assert all(big[s]["device"] == "auto" for s in ("train_generator", "train_discriminator"))


@pytest.mark.parametrize("files", NAMED, ids="+".join)
def test_exp_run_writes_exactly_the_merge_and_keeps_comments_and_quotes(files):
    text = (ROOT / "params.yaml").read_text()
    out = apply_text(text, [yaml.safe_load((ROOT / f).read_text()) for f in files])
    assert load_yaml(out) == merged(ROOT / "params.yaml", [ROOT / f for f in files])
    assert 'preprocess_mode: "off"' in out  # the quotes DVC's own -S rewrite drops (below)
    kept = [ln for ln in text.splitlines() if "#" in ln and ln.split("#")[0].strip().endswith(":")]
    assert all(ln in out.splitlines() for ln in kept)  # section comments untouched


def test_exp_run_refuses_a_missing_key():
    with pytest.raises(KeyError, match="train_generator.stpes"):
        apply_text((ROOT / "params.yaml").read_text(), [{"train_generator": {"stpes": 1}}])


def test_a_dvc_set_param_keeps_decompose_params_loadable(tmp_path):
    params = tmp_path / "params.yaml"
    shutil.copy(ROOT / "params.yaml", params)
    apply_overrides(params, ["sampler.n_grasps=2000"])  # what `dvc exp run -S ...` does
    load_section(params, "decompose", DecomposeParams)


def test_an_override_of_a_missing_key_names_the_file_and_key(tmp_path):
    bad = tmp_path / "typo.yaml"
    bad.write_text("train_generator:\n  stpes: 10\n")
    with pytest.raises(ParamsError, match=r"typo.yaml: override 'train_generator.stpes'"):
        check_file(ROOT / "params.yaml", [bad])


def test_an_invalid_value_is_refused(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("train_generator:\n  model:\n    rotation: quaternion\n")
    with pytest.raises(ParamsError, match="rotation"):
        check_file(ROOT / "params.yaml", [bad])
