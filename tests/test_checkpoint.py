"""Checkpoint integrity: config.json records the sha256 of weights.pt, and every way a checkpoint
can be broken (empty, random bytes, two flipped bytes, bad config.json, wrong network) is one
CheckpointError line naming the file, which the CLIs print as `error: ...` with exit code 2."""

from __future__ import annotations

import hashlib
import io
import json
import os
import shutil

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from opengraspgen.config import from_dict
from opengraspgen.deploy.infer import app as infer_app
from opengraspgen.model.checkpoint import (
    CONFIG,
    HASH_KEY,
    WEIGHTS,
    CheckpointError,
    CheckpointInfo,
    load_generator,
    save_checkpoint,
    verify_checkpoint,
)
from opengraspgen.model.discriminator import (
    DiscriminatorConfig,
    GraspDiscriminator,
    load_discriminator,
)
from opengraspgen.model.generator import GeneratorConfig, GraspGenerator
from tests.helpers import SCHED, SMALL_ENCODER, cli_args, infer_args

INFO = CheckpointInfo(kappa=4.0, num_points=256, gripper="franka_panda")


def _gen_config(hidden: int = 32) -> GeneratorConfig:
    return from_dict(
        GeneratorConfig,
        {
            "encoder": SMALL_ENCODER,
            "hidden": hidden,
            "n_res_blocks": 1,
            "time_embed_dim": 16,
            "fourier_bands": 2,
            "translation_schedule": SCHED,
            "rotation_schedule": SCHED,
        },
        "t",
    )


def _save_pair(d):
    torch.manual_seed(0)
    cfg = _gen_config()
    g = GraspGenerator(cfg)
    disc = GraspDiscriminator(DiscriminatorConfig(cfg.encoder, 32, 1, 2), encoder=g.encoder)
    save_checkpoint(d / "gen", "generator", g, cfg, INFO)
    save_checkpoint(d / "disc", "discriminator", disc, disc.cfg, INFO)
    return g


@pytest.fixture(scope="module")
def good(tmp_path_factory):
    d = tmp_path_factory.mktemp("ckpt")
    _save_pair(d)
    return d


@pytest.fixture
def broken(good, tmp_path):
    """A fresh copy of the good pair to break."""
    for name in ("gen", "disc"):
        shutil.copytree(good / name, tmp_path / name)
    return tmp_path


def _one_line(msg: str, *needles: str) -> None:
    assert "\n" not in msg.strip(), msg
    assert "weights_only" not in msg and "Traceback" not in msg, msg
    for n in needles:
        assert n in msg, (n, msg)


def test_config_records_the_weights_sha256_and_saving_is_deterministic(good, tmp_path):
    cfg = json.loads((good / "gen" / CONFIG).read_text())
    assert cfg[HASH_KEY] == hashlib.sha256((good / "gen" / WEIGHTS).read_bytes()).hexdigest()
    _save_pair(tmp_path)  # same seed, same training: same bytes
    for name in ("gen", "disc"):
        for f in (WEIGHTS, CONFIG):
            assert (tmp_path / name / f).read_bytes() == (good / name / f).read_bytes(), (name, f)
    model, _ = load_generator(good / "gen")
    assert verify_checkpoint(good / "disc", "discriminator")["kind"] == "discriminator"
    load_discriminator(good / "disc")
    assert not model.training


def _empty(d):
    (d / WEIGHTS).write_bytes(b"")


def _random(d):
    (d / WEIGHTS).write_bytes(np.random.default_rng(0).bytes(4096))


def _flip_two(d):
    data = bytearray((d / WEIGHTS).read_bytes())
    mid = len(data) // 2
    data[mid] ^= 0xFF
    data[mid + 1] ^= 0x01
    (d / WEIGHTS).write_bytes(bytes(data))


def _bad_json(d):
    (d / CONFIG).write_text('{"kind": "generator", ')


def _json_list(d):
    (d / CONFIG).write_text("[1, 2]\n")


def _binary_config(d):
    (d / CONFIG).write_bytes(b"\xff\xfe\x00garbage")


def _no_model(d):
    cfg = json.loads((d / CONFIG).read_text())
    del cfg["model"]
    (d / CONFIG).write_text(json.dumps(cfg))


def _bad_hash_value(d):
    cfg = json.loads((d / CONFIG).read_text())
    cfg[HASH_KEY] = "abc"
    (d / CONFIG).write_text(json.dumps(cfg))


def _wrong_network(d):
    # a config edited to another width: the hash still matches, the tensors do not fit
    cfg = json.loads((d / CONFIG).read_text())
    cfg["model"]["hidden"] = 48
    (d / CONFIG).write_text(json.dumps(cfg))


def _no_weights(d):
    os.remove(d / WEIGHTS)


@pytest.mark.parametrize(
    "breakit, needles",
    [
        (_empty, [WEIGHTS, "empty"]),
        (
            _random,
            [
                WEIGHTS,
                "does not match the sha256 in config.json (corrupt or edited); retrain or restore it",
            ],
        ),
        (
            _flip_two,
            [
                WEIGHTS,
                "does not match the sha256 in config.json (corrupt or edited); retrain or restore it",
            ],
        ),
        (_bad_json, [CONFIG, "JSON"]),
        (_json_list, [CONFIG, "expected a JSON object"]),
        (_binary_config, [CONFIG, "JSON"]),
        (_no_model, [CONFIG, "model"]),
        (_bad_hash_value, [CONFIG, HASH_KEY]),
        (_wrong_network, [WEIGHTS, "do not match the network", "wrong shape"]),
        (_no_weights, ["not a checkpoint"]),
    ],
    ids=lambda v: v.__name__.strip("_") if callable(v) else "",
)
def test_every_broken_checkpoint_is_one_line_naming_the_file(broken, breakit, needles):
    breakit(broken / "gen")
    with pytest.raises(CheckpointError) as e:
        load_generator(broken / "gen")
    _one_line(str(e.value), str(broken / "gen"), *needles)
    if breakit is not _wrong_network:  # the cheap pre-check catches all but a network mismatch
        with pytest.raises(CheckpointError) as e2:
            verify_checkpoint(broken / "gen", "generator")
        _one_line(str(e2.value), str(broken / "gen"))


def test_unhashed_checkpoint_is_refused_in_one_line(broken):
    """A config.json without weights_sha256 would load weights nobody can check: refused, naming
    the file (it used to load unchecked)."""
    d = broken / "gen"
    cfg = json.loads((d / CONFIG).read_text())
    del cfg[HASH_KEY]
    (d / CONFIG).write_text(json.dumps(cfg))
    for load in (load_generator, lambda f: verify_checkpoint(f, "generator")):
        with pytest.raises(CheckpointError) as e:
            load(d)
        _one_line(str(e.value), str(d / CONFIG), f"no {HASH_KEY}")


def _rehash(d):
    """Record the sha256 of whatever weights.pt now holds (a checkpoint whose hash matches)."""
    cfg = json.loads((d / CONFIG).read_text())
    cfg[HASH_KEY] = hashlib.sha256((d / WEIGHTS).read_bytes()).hexdigest()
    (d / CONFIG).write_text(json.dumps(cfg))


def test_unreadable_weights_are_one_line_without_torch_advice(broken, capfd):
    """torch.load failures are one line (torch's own text advises weights_only=False), and no
    torch warning is printed before it."""
    d = broken / "gen"
    _random(d)
    _rehash(d)
    with pytest.raises(CheckpointError) as e:
        load_generator(d)
    _one_line(
        str(e.value), str(d / WEIGHTS), "not a readable PyTorch state dict", "UnpicklingError"
    )
    (d / WEIGHTS).write_bytes((d / WEIGHTS).read_bytes()[:100])
    _rehash(d)
    with pytest.raises(CheckpointError) as e:
        load_generator(d)
    _one_line(str(e.value), str(d / WEIGHTS))
    assert "Warning" not in capfd.readouterr().err


def test_non_finite_weights_are_refused_naming_the_file(good, tmp_path):
    """All-NaN weights (a diverged run) are refused at load, not turned into NaN grasps."""
    import shutil

    d = tmp_path / "nan"
    shutil.copytree(good / "gen", d)
    state = torch.load(d / WEIGHTS, weights_only=True)
    state = {
        k: torch.full_like(v, float("nan")) if v.is_floating_point() else v
        for k, v in state.items()
    }
    buf = io.BytesIO()
    torch.save(state, buf)
    (d / WEIGHTS).write_bytes(buf.getvalue())
    _rehash(d)
    with pytest.raises(CheckpointError) as e:
        load_generator(d)
    _one_line(str(e.value), str(d / WEIGHTS), "non-finite weights")


def test_wrong_kind_names_the_file(good):
    with pytest.raises(CheckpointError) as e:
        load_discriminator(good / "gen")
    _one_line(str(e.value), str(good / "gen"), "kind 'generator', expected 'discriminator'")


@pytest.mark.parametrize(
    "breakit", [_empty, _random, _flip_two, _bad_json], ids=lambda f: f.__name__.strip("_")
)
def test_infer_prints_the_line_and_exits_2(broken, tmp_path, breakit):
    breakit(broken / "gen")
    np.save(tmp_path / "obj.npy", np.random.default_rng(2).uniform(-0.04, 0.04, (500, 3)))
    args = infer_args(tmp_path / "obj.npy", tmp_path / "o", broken, "--no-pictures")
    res = CliRunner().invoke(infer_app, args)
    assert res.exit_code == 2, res.output
    assert res.output.startswith("error: ") and res.output.count("\n") == 1, res.output
    _one_line(res.output, str(broken / "gen"))
    assert not (tmp_path / "o").exists()


def test_evaluate_stage_checks_its_checkpoints_before_any_work(broken, tmp_path):
    from stages.evaluate import app

    _flip_two(broken / "disc")
    res = CliRunner().invoke(
        app,
        cli_args(
            generator=broken / "gen",
            disc_on_generator=broken / "disc",
            disc_offline=broken / "disc",
            evaluation=tmp_path / "w",
            metrics=tmp_path / "m.json",
            curves=tmp_path / "c",
        ),
    )
    assert res.exit_code == 2, res.output
    assert res.output.count("\n") == 1
    _one_line(
        res.output, f"error: {broken / 'disc'}: weights.pt does not match the sha256 in config.json"
    )
    assert not (tmp_path / "w").exists()
