"""Kind-specific params are needed only where the kind uses them; the loader stays strict."""

from __future__ import annotations

import pytest

from opengraspgen.config import ParamsError, from_dict, read_params
from opengraspgen.model.encoders import EncoderConfig
from opengraspgen.model.schedule import ScheduleConfig
from tests.helpers import ROOT

MODEL = read_params(ROOT / "params.yaml")["train_generator"]["model"]


def test_a_log_snr_schedule_needs_no_beta_or_cosine_keys():
    raw = {"kind": "log_snr_linear", "num_steps": 10, "logsnr_max": 9.0, "logsnr_min": -9.0}
    c = from_dict(ScheduleConfig, raw, "sched")
    assert c.beta_start is None and c.cosine_s is None and c.max_beta == 0.999


def test_a_linear_schedule_still_needs_its_betas_and_unknown_keys_are_refused():
    with pytest.raises(ParamsError, match="needs beta_start and beta_end"):
        from_dict(ScheduleConfig, {"kind": "linear", "num_steps": 10}, "sched")
    with pytest.raises(ParamsError, match="needs cosine_s"):
        from_dict(ScheduleConfig, {"kind": "cosine", "num_steps": 10}, "sched")
    with pytest.raises(ParamsError, match="sched.beta: unknown key"):
        from_dict(ScheduleConfig, {"kind": "log_snr_linear", "num_steps": 10, "beta": 0.1}, "sched")


def test_a_pointnet2_encoder_needs_no_ptv3_block_but_its_own():
    enc = {"kind": "pointnet2", "pointnet2": MODEL["encoder"]["pointnet2"]}
    c = from_dict(EncoderConfig, enc, "encoder")
    assert c.ptv3 is None and c.out_dim == MODEL["encoder"]["pointnet2"]["out_dim"]
    with pytest.raises(ParamsError, match="needs its `ptv3:` block"):
        from_dict(
            EncoderConfig, {"kind": "ptv3", "pointnet2": MODEL["encoder"]["pointnet2"]}, "encoder"
        )
