"""Checkpoints: a folder with `weights.pt` (a plain state_dict) and `config.json` (everything that
builds the network plus the data conventions it was trained with: kappa, point count, gripper,
and `weights_sha256`, the sha256 of the exact weights.pt bytes).

Loading checks the hash before unpickling anything, then uses `torch.load(..., weights_only=True)`:
no pickled code runs, and the network is rebuilt from the JSON config alone (docs/design.md §3). Every
failure is one `CheckpointError` line naming the file and what to do.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import torch

from opengraspgen.config import ParamsError, from_dict, to_dict
from opengraspgen.io import write_bytes, write_json
from opengraspgen.model.generator import GeneratorConfig, GraspGenerator

WEIGHTS, CONFIG = "weights.pt", "config.json"
CHECKPOINT_FILES = (WEIGHTS, CONFIG)  # what a checkpoint folder holds (opengraspgen.io.claim_dir)
FORMAT_VERSION = 1
HASH_KEY = "weights_sha256"
_RESTORE = "retrain or restore it"


def checkpoint_owner(kind: str, variant: str | None = None) -> str:
    """The stage that owns a checkpoint folder of `kind` (its OWNER_FILE mark): train_generator,
    train_discriminator_offline or train_discriminator_on_generator."""
    return "train_generator" if kind == "generator" else f"train_discriminator_{variant}"


class CheckpointError(ValueError):
    """A checkpoint folder is missing, incomplete, corrupt or of the wrong kind; one line naming
    the file."""


@dataclass(frozen=True)
class CheckpointInfo:
    """The data conventions a network was trained under, stored in config.json beside its
    `model` config. Written by `save_checkpoint` and read by `load_generator` /
    `load_discriminator` only: every other module gets this object, never the raw keys."""

    kappa: float  # the translation scale of its training data (opengraspgen.labels.kappa)
    num_points: int  # points per input cloud
    gripper: str  # the gripper description's name
    clouds: dict = field(default_factory=dict)  # the `clouds:` section it was trained with
    train: dict = field(default_factory=dict)  # its training section
    libraries: dict = field(default_factory=dict)  # the library versions that trained it
    variant: Literal["offline", "on_generator"] | None = None  # discriminators only
    val_objects: tuple[str, ...] | None = None  # generators only: the held-out validation objects

    def to_json(self) -> dict:
        """The config.json entries (fields that are None are left out)."""
        return {k: v for k, v in to_dict(self).items() if v is not None}

    @classmethod
    def from_config(cls, cfg: dict, path: Path) -> CheckpointInfo:
        """From a config.json mapping; a missing or mistyped entry is a CheckpointError naming `path`."""
        missing = [k for k in ("kappa", "num_points", "gripper") if k not in cfg]
        if missing:
            raise CheckpointError(f"{path}: missing key(s) {missing}; {_RESTORE}")
        kappa, n, gripper = cfg["kappa"], cfg["num_points"], cfg["gripper"]
        if (
            isinstance(kappa, bool)
            or not isinstance(kappa, (int, float))
            or not math.isfinite(kappa)
            or kappa <= 0
        ):
            raise CheckpointError(
                f"{path}: kappa must be a positive number, got {kappa!r}; {_RESTORE}"
            )
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise CheckpointError(
                f"{path}: num_points must be a positive integer, got {n!r}; {_RESTORE}"
            )
        if not isinstance(gripper, str):
            raise CheckpointError(f"{path}: gripper must be a name, got {gripper!r}; {_RESTORE}")
        variant = cfg.get("variant")
        if variant not in (None, "offline", "on_generator"):
            raise CheckpointError(
                f"{path}: variant must be 'offline' or 'on_generator', got {variant!r}"
            )
        val = cfg.get("val_objects")
        return cls(
            float(kappa),
            n,
            gripper,
            dict(cfg.get("clouds") or {}),
            dict(cfg.get("train") or {}),
            dict(cfg.get("libraries") or {}),
            variant,
            None if val is None else tuple(val),
        )


def model_json(model_config) -> dict:
    """The network's config as config.json keeps it. Without local geometry the `local` key is
    left out, so such a network's checkpoint is written byte for byte as before the option
    existed (and loads with its default, None)."""
    out = to_dict(model_config)
    if out.get("local", ...) is None:
        del out["local"]
    return out


def save_checkpoint(
    folder: str | Path, kind: str, model: torch.nn.Module, model_config, info: CheckpointInfo
) -> Path:
    """Write weights + config JSON (the network's config, then `info`'s conventions). config.json
    records the sha256 of the weights bytes; both files are deterministic."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    state = {k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()}
    # Serialise in memory: torch.save names the zip's inner folder after the file it writes, so
    # saving to atomic_path's random temp name made the bytes differ run to run.
    buf = io.BytesIO()
    torch.save(state, buf)
    data = buf.getvalue()
    write_bytes(folder / WEIGHTS, data)
    write_json(
        folder / CONFIG,
        {
            "format_version": FORMAT_VERSION,
            "kind": kind,
            "model": model_json(model_config),
            **info.to_json(),
            HASH_KEY: hashlib.sha256(data).hexdigest(),
        },
    )
    return folder


def read_config(folder: str | Path, kind: str) -> dict:
    """config.json of a checkpoint of `kind`, checked (files present, JSON, kind, format, model)."""
    folder = Path(folder)
    path = folder / CONFIG
    if not path.is_file() or not (folder / WEIGHTS).is_file():
        raise CheckpointError(
            f"{folder}: not a checkpoint (needs {CONFIG} and {WEIGHTS}; run the training stage)"
        )
    try:
        cfg = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as e:
        raise CheckpointError(
            f"{path}: not a readable JSON checkpoint config ({type(e).__name__}: "
            f"{str(e).splitlines()[0] if str(e) else ''}); {_RESTORE}"
        ) from None
    if not isinstance(cfg, dict):
        raise CheckpointError(
            f"{path}: expected a JSON object, got {type(cfg).__name__}; {_RESTORE}"
        )
    if cfg.get("kind") != kind:
        raise CheckpointError(f"{path}: checkpoint of kind {cfg.get('kind')!r}, expected {kind!r}")
    if cfg.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(
            f"{path}: checkpoint format {cfg.get('format_version')!r}, expected {FORMAT_VERSION}"
        )
    if not isinstance(cfg.get("model"), dict):
        raise CheckpointError(f"{path}: no `model` mapping (the network's config); {_RESTORE}")
    sha = cfg.get(HASH_KEY)
    if sha is None:
        raise CheckpointError(
            f"{path}: no {HASH_KEY} (the weights cannot be checked; written by hand or by a version "
            f"before the hash was recorded); {_RESTORE}"
        )
    if not (isinstance(sha, str) and re.fullmatch(r"[0-9a-f]{64}", sha)):
        raise CheckpointError(
            f"{path}: {HASH_KEY} must be 64 lowercase hex digits, got {sha!r}; {_RESTORE}"
        )
    return cfg


def read_info(folder: str | Path, kind: str) -> CheckpointInfo:
    """The CheckpointInfo of a checkpoint of `kind`, without loading its weights."""
    return CheckpointInfo.from_config(read_config(folder, kind), Path(folder) / CONFIG)


def _weight_bytes(folder: Path, cfg: dict) -> bytes:
    """weights.pt's bytes, checked against `cfg[weights_sha256]` (read_config refuses a config
    without it)."""
    path = folder / WEIGHTS
    try:
        data = path.read_bytes()
    except OSError as e:
        raise CheckpointError(
            f"{path}: cannot be read ({e.strerror or type(e).__name__})"
        ) from None
    if not data:
        raise CheckpointError(
            f"{path}: the file is empty (an interrupted write or copy?); {_RESTORE}"
        )
    if hashlib.sha256(data).hexdigest() != cfg[HASH_KEY]:
        raise CheckpointError(
            f"{folder}: {WEIGHTS} does not match the sha256 in {CONFIG} (corrupt or edited); {_RESTORE}"
        )
    return data


def verify_checkpoint(folder: str | Path, kind: str) -> dict:
    """Cheap up-front check (no network built, nothing unpickled): the config reads as `kind` and
    weights.pt matches its recorded sha256. Returns the config. For stages that load a checkpoint
    only late in a long run."""
    folder = Path(folder)
    cfg = read_config(folder, kind)
    _weight_bytes(folder, cfg)
    return cfg


def read_weights(
    folder: str | Path, cfg: dict, device: str | torch.device = "cpu"
) -> dict[str, torch.Tensor]:
    """The state dict of weights.pt: hash checked first, then `torch.load(weights_only=True)` of
    those same bytes."""
    folder = Path(folder)
    data = _weight_bytes(folder, cfg)
    path = folder / WEIGHTS
    try:
        with warnings.catch_warnings():  # torch's own advice would print before our one line
            warnings.simplefilter("ignore")
            state = torch.load(io.BytesIO(data), map_location=device, weights_only=True)
    except Exception as e:  # noqa: BLE001 - any unpickling failure is a bad file (torch's text advises weights_only=False)
        raise CheckpointError(
            f"{path}: not a readable PyTorch state dict ({type(e).__name__}); {_RESTORE}"
        ) from None
    if not isinstance(state, dict) or not all(
        isinstance(k, str) and isinstance(v, torch.Tensor) for k, v in state.items()
    ):
        raise CheckpointError(
            f"{path}: expected a state dict (parameter name -> tensor), got {type(state).__name__}; "
            f"{_RESTORE}"
        )
    bad = [
        k for k, v in state.items() if v.is_floating_point() and not bool(torch.isfinite(v).all())
    ]
    if bad:
        more = f" and {len(bad) - 1} more" if len(bad) > 1 else ""
        raise CheckpointError(
            f"{path}: non-finite weights (NaN or inf) in {bad[0]}{more} (a diverged training?); {_RESTORE}"
        )
    return state


def _mismatch(model: torch.nn.Module, state: dict[str, torch.Tensor]) -> str:
    """One line describing how `state` differs from the model's own state dict ('' if it fits)."""
    own = model.state_dict()
    missing = [k for k in own if k not in state]
    unexpected = [k for k in state if k not in own]
    shapes = [
        f"{k} {tuple(state[k].shape)} vs {tuple(v.shape)}"
        for k, v in own.items()
        if k in state and state[k].shape != v.shape
    ]
    parts = []
    for label, items in (("missing", missing), ("unexpected", unexpected), ("wrong shape", shapes)):
        if items:
            more = f" and {len(items) - 2} more" if len(items) > 2 else ""
            parts.append(f"{len(items)} {label} ({', '.join(items[:2])}{more})")
    return "; ".join(parts)


def _weights(folder: Path, model: torch.nn.Module, device: str | torch.device, cfg: dict) -> None:
    state = read_weights(folder, cfg, device)
    diff = _mismatch(model, state)
    if diff:
        raise CheckpointError(
            f"{folder / WEIGHTS}: weights do not match the network of {CONFIG}: {diff}"
        )
    try:
        model.load_state_dict(state)
    except RuntimeError as e:
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise CheckpointError(
            f"{folder / WEIGHTS}: weights do not match the network of {CONFIG}: {first}"
        ) from None


def load_network(folder: str | Path, kind: str, config_cls, model_cls, device: str | torch.device):
    """The network of a checkpoint of `kind`: `model_cls(config_cls(...))` from its config.json,
    with its verified weights, in eval mode; and its CheckpointInfo."""
    folder = Path(folder)
    cfg = read_config(folder, kind)
    try:
        mc = from_dict(config_cls, cfg["model"], f"{folder / CONFIG}: model")
    except ParamsError as e:
        raise CheckpointError(str(e)) from None
    info = CheckpointInfo.from_config(cfg, folder / CONFIG)
    model = model_cls(mc).to(device)
    _weights(folder, model, device, cfg)
    return model.eval(), info


def load_generator(
    folder: str | Path, device: str | torch.device = "cpu"
) -> tuple[GraspGenerator, CheckpointInfo]:
    return load_network(folder, "generator", GeneratorConfig, GraspGenerator, device)
