"""Strict, typed parameter loading: one frozen dataclass per `params.yaml` section.

`from_dict(cls, raw, where)` builds a dataclass from a mapping and rejects unknown keys, missing
keys and values of the wrong type with a message naming the full key path (e.g.
`params.yaml: label.sim.dt: expected float, got 'fast'`). Nested dataclasses, tuples, lists,
`X | None` and `Literal[...]` are supported. Every number must be finite and lie inside its range
in `opengraspgen.bounds.BOUNDS` (`params.yaml: sim.close_time: must be in [0.01, 10], got 1e9`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import re
import types
import typing
from pathlib import Path
from types import SimpleNamespace
from typing import Any, Literal, TypeVar, get_args, get_origin, get_type_hints

import yaml

from opengraspgen.bounds import BOUNDS

T = TypeVar("T")


class ParamsError(ValueError):
    """A params file or section is malformed; the message names the file and the key."""


class _Loader(yaml.SafeLoader):
    """PyYAML's safe loader, reading scalars as YAML 1.2 (and so DVC, which writes params.yaml
    back on `dvc exp run -S`) does where YAML 1.1 differs:

    - booleans are only true / false (any case as in the 1.2 core schema); `off`, `no`, `on`,
      `yes` stay strings, so DVC dropping the quotes of `preprocess_mode: "off"` changes nothing;
    - `1e-7` is a float (PyYAML's 1.1 resolver wants a dot, `1.0e-7`, and would hand the number
      over as a string)."""


_BOOL = "tag:yaml.org,2002:bool"
_Loader.yaml_implicit_resolvers = {
    first: [(tag, regexp) for tag, regexp in resolvers if tag != _BOOL]
    for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()
}
_Loader.add_implicit_resolver(
    _BOOL, re.compile(r"^(?:true|True|TRUE|false|False|FALSE)$"), list("tTfF")
)
_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."),
)


def load_yaml(text: str) -> Any:
    """Parse YAML text (safe; YAML 1.2 booleans and floats, `_Loader`). Raises yaml.YAMLError."""
    return yaml.load(text, Loader=_Loader)


def _convert(tp: Any, value: Any, where: str) -> Any:
    origin = get_origin(tp)
    if dataclasses.is_dataclass(tp):
        return from_dict(tp, value, where)
    if origin is Literal:
        if value not in get_args(tp):
            raise ParamsError(f"{where}: must be one of {list(get_args(tp))}, got {value!r}")
        return value
    if origin in (typing.Union, types.UnionType):
        args = get_args(tp)
        if value is None and type(None) in args:
            return None
        errors = []
        for a in args:
            if a is type(None):
                continue
            try:
                return _convert(a, value, where)
            except ParamsError as e:
                errors.append(str(e))
        raise ParamsError(errors[0] if errors else f"{where}: bad value {value!r}")
    if origin in (tuple, list):
        if not isinstance(value, (list, tuple)):
            raise ParamsError(f"{where}: expected a list, got {value!r}")
        args = get_args(tp)
        if origin is tuple and len(args) == 2 and args[1] is Ellipsis:
            items = [_convert(args[0], v, f"{where}[{i}]") for i, v in enumerate(value)]
        elif origin is tuple and args:
            if len(args) != len(value):
                raise ParamsError(f"{where}: expected {len(args)} items, got {len(value)}")
            items = [_convert(a, v, f"{where}[{i}]") for i, (a, v) in enumerate(zip(args, value))]
        else:
            sub = args[0] if args else Any
            items = [_convert(sub, v, f"{where}[{i}]") for i, v in enumerate(value)]
        return tuple(items) if origin is tuple else items
    if origin is dict:
        if not isinstance(value, dict):
            raise ParamsError(f"{where}: expected a mapping, got {value!r}")
        _, vt = get_args(tp) or (str, Any)
        return {str(k): _convert(vt, v, f"{where}.{k}") for k, v in value.items()}
    if tp is Any:
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ParamsError(f"{where}: expected true/false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ParamsError(f"{where}: expected an integer, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParamsError(f"{where}: expected a number, got {value!r}")
        if not math.isfinite(value):
            raise ParamsError(f"{where}: must be a finite number, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ParamsError(f"{where}: expected a string, got {value!r}")
        return value
    raise ParamsError(f"{where}: unsupported parameter type {tp!r}")


def _check_bounds(cls: type, name: str, value: Any, where: str) -> None:
    """A numeric field (or each number of a tuple/list field) lies inside its range in
    `opengraspgen.bounds.BOUNDS` (None, for an optional field, is not checked)."""
    rng = BOUNDS.get(f"{cls.__name__}.{name}")
    if rng is None:
        return
    lo, hi = rng
    values = value if isinstance(value, (tuple, list)) else [value]
    for v in values:
        if isinstance(v, (int, float)) and not isinstance(v, bool) and not lo <= v <= hi:
            raise ParamsError(f"{where}: must be in [{lo:g}, {hi:g}], got {v!r}")


def from_dict(cls: type[T], raw: Any, where: str) -> T:
    """Build dataclass `cls` from mapping `raw`, strictly. `where` prefixes error messages."""
    if not isinstance(raw, dict):
        raise ParamsError(f"{where}: expected a mapping of keys, got {raw!r}")
    hints = get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(raw) - set(fields))
    if unknown:
        raise ParamsError(f"{where}.{unknown[0]}: unknown key (known keys: {sorted(fields)})")
    kwargs = {}
    for name, f in fields.items():
        if name not in raw:
            has_default = (
                f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING
            )
            if has_default:
                continue
            raise ParamsError(f"{where}.{name}: missing key")
        kwargs[name] = _convert(hints[name], raw[name], f"{where}.{name}")
        _check_bounds(cls, name, kwargs[name], f"{where}.{name}")
    obj = cls(**kwargs)
    check = getattr(obj, "validate", None)
    if callable(check):
        try:
            check()
        except ValueError as e:
            raise ParamsError(f"{where}: {e}") from None
    return obj


# Every top-level section a params file may have, in params.yaml order: one per stage's typed
# dataclass (`opengraspgen.pipeline.params.SECTIONS` maps these names to the classes) plus `data`, the paths
# dvc.yaml interpolates. A params file with any other top-level key is refused.
KNOWN_SECTIONS: tuple[str, ...] = (
    "gripper",
    "objects",
    "decompose",
    "sampler",
    "sim",
    "label",
    "kappa",
    "data",
    "clouds",
    "train_generator",
    "sample_on_generator",
    "resimulate",
    "train_discriminator",
    "evaluate",
)


def check_sections(raw: dict, where: str | Path) -> None:
    """Refuse a top-level key that is not one of KNOWN_SECTIONS (a typo such as `trainn:`)."""
    unknown = sorted(str(k) for k in raw if k not in KNOWN_SECTIONS)
    if unknown:
        raise ParamsError(
            f"{where}: unknown section {unknown[0]!r} (known: {', '.join(KNOWN_SECTIONS)})"
        )


def read_params(path: str | Path) -> dict:
    """Parse a params YAML file into a dict, with the file named in errors. Every top-level key
    must be a known section (KNOWN_SECTIONS)."""
    p = Path(path)
    if not p.is_file():
        raise ParamsError(f"{p}: params file not found")
    try:
        raw = load_yaml(p.read_text())
    except yaml.YAMLError as e:
        raise ParamsError(f"{p}: not valid YAML: {e}") from None
    if not isinstance(raw, dict):
        raise ParamsError(f"{p}: expected a mapping of sections at top level")
    check_sections(raw, p)
    return raw


def load_section(path: str | Path, section: str, cls: type[T]) -> T:
    """Load one section of a params file as a typed, frozen dataclass."""
    raw = read_params(path)
    if section not in raw:
        raise ParamsError(f"{path}: missing section {section!r}")
    return from_dict(cls, raw[section], f"{Path(path).name}: {section}")


def load_sections(path: str | Path, **sections: type) -> SimpleNamespace:
    """The sections a command reads, each a typed, frozen dataclass, from one read of the file:
    `P = load_sections(params, sim=SimParams, label=LabelParams)`, then `P.sim`, `P.label`. Every
    section is checked before any is used, so a bad key anywhere stops the command at once."""
    raw = read_params(path)
    loaded = {}
    for section, cls in sections.items():
        if section not in raw:
            raise ParamsError(f"{path}: missing section {section!r}")
        loaded[section] = from_dict(cls, raw[section], f"{Path(path).name}: {section}")
    return SimpleNamespace(**loaded)


def to_dict(obj: Any) -> Any:
    """Dataclass -> plain JSON-able structure (tuples become lists)."""
    if dataclasses.is_dataclass(obj):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, (list, tuple)):
        return [to_dict(v) for v in obj]
    if isinstance(obj, dict):
        return {k: to_dict(v) for k, v in obj.items()}
    return obj


def stable_hash(obj: Any, n: int = 16) -> str:
    """Deterministic short hash of a dataclass / JSON-able object (sorted keys)."""
    blob = json.dumps(to_dict(obj), sort_keys=True, separators=(",", ":")).encode()
    return hashlib.sha256(blob).hexdigest()[:n]
