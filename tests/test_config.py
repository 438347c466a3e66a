from dataclasses import dataclass
from typing import Literal

import pytest

from opengraspgen.config import ParamsError, from_dict, load_section, stable_hash


@dataclass(frozen=True)
class Inner:
    dt: float
    steps: int


@dataclass(frozen=True)
class Outer:
    name: str
    mode: Literal["a", "b"]
    inner: Inner
    sizes: tuple[float, ...]
    flag: bool


GOOD = {"name": "x", "mode": "a", "inner": {"dt": 0.002, "steps": 3}, "sizes": [1, 2.5], "flag": True}


def test_parses_nested_and_coerces_ints_to_float():
    o = from_dict(Outer, GOOD, "params.yaml: s")
    assert o.inner.dt == 0.002 and o.sizes == (1.0, 2.5) and isinstance(o.sizes[0], float)


@pytest.mark.parametrize(
    "patch, needle",
    [
        ({"extra": 1}, "params.yaml: s.extra: unknown key"),
        ({"inner": {"dt": 0.1}}, "params.yaml: s.inner.steps: missing key"),
        ({"inner": {"dt": "fast", "steps": 1}}, "s.inner.dt: expected a number"),
        ({"mode": "c"}, "s.mode: must be one of"),
        ({"flag": 1}, "s.flag: expected true/false"),
        ({"inner": {"dt": 0.1, "steps": 1.5}}, "s.inner.steps: expected an integer"),
    ],
)
def test_errors_name_the_key(patch, needle):
    with pytest.raises(ParamsError, match=needle.replace(".", r"\.").replace("(", r"\(")):
        from_dict(Outer, {**GOOD, **patch}, "params.yaml: s")


def test_load_section_names_file_and_section(tmp_path):
    p = tmp_path / "params.yaml"
    p.write_text("other: {}\n")
    with pytest.raises(ParamsError, match="missing section 's'"):
        load_section(p, "s", Outer)
    p.write_text("s: [1, 2\n")
    with pytest.raises(ParamsError, match="not valid YAML"):
        load_section(p, "s", Outer)


def test_stable_hash_is_order_independent_and_sensitive():
    a = from_dict(Outer, GOOD, "s")
    b = from_dict(Outer, dict(reversed(list(GOOD.items()))), "s")
    c = from_dict(Outer, {**GOOD, "flag": False}, "s")
    assert stable_hash(a) == stable_hash(b) != stable_hash(c)
