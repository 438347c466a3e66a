from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import pytest

from opengraspgen.config import (
    KNOWN_SECTIONS,
    ParamsError,
    check_sections,
    from_dict,
    load_section,
    load_yaml,
    read_params,
    stable_hash,
)

ROOT = Path(__file__).resolve().parents[1]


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


GOOD = {
    "name": "x",
    "mode": "a",
    "inner": {"dt": 0.002, "steps": 3},
    "sizes": [1, 2.5],
    "flag": True,
}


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
    p.write_text("sim: {}\n")
    with pytest.raises(ParamsError, match="missing section 'kappa'"):
        load_section(p, "kappa", Outer)
    p.write_text("kappa: [1, 2\n")
    with pytest.raises(ParamsError, match="not valid YAML"):
        load_section(p, "kappa", Outer)


def test_stable_hash_is_order_independent_and_sensitive():
    a = from_dict(Outer, GOOD, "s")
    b = from_dict(Outer, dict(reversed(list(GOOD.items()))), "s")
    c = from_dict(Outer, {**GOOD, "flag": False}, "s")
    assert stable_hash(a) == stable_hash(b) != stable_hash(c)


def test_exponent_without_a_dot_is_a_number(tmp_path):
    # PyYAML alone reads `1e-7` as a string; DVC (YAML 1.2) reads it as a float: so must we
    p = tmp_path / "params.yaml"
    p.write_text(
        "kappa: {name: x, mode: a, inner: {dt: 2e-3, steps: 3}, sizes: [1e-7, -5E+2, 0.5], flag: true}\n"
    )
    o = load_section(p, "kappa", Outer)
    assert o.inner.dt == 0.002 and o.sizes == (1e-7, -500.0, 0.5)
    assert load_yaml("a: '1e-7'\nb: 12e\nc: 1_000\n") == {"a": "1e-7", "b": "12e", "c": 1000}


def test_booleans_are_yaml_1_2_so_an_unquoted_off_stays_a_string():
    # DVC (ruamel, YAML 1.2) writes `mode: "off"` back without quotes on `dvc exp run -S`;
    # YAML 1.1 (PyYAML's default) would then read it as False
    assert load_yaml("a: off\nb: on\nc: yes\nd: No\n") == {
        "a": "off",
        "b": "on",
        "c": "yes",
        "d": "No",
    }
    assert load_yaml("a: true\nb: False\nc: TRUE\nd: 'true'\n") == {
        "a": True,
        "b": False,
        "c": True,
        "d": "true",
    }
    assert load_yaml("a: ~\nb: null\nc: 0x1f\n") == {"a": None, "b": None, "c": 31}


def test_unknown_top_level_section_is_refused_by_every_loader(tmp_path):
    p = tmp_path / "params.yaml"
    p.write_text(
        "kappa: {name: x, mode: a, inner: {dt: 0.1, steps: 1}, sizes: [], flag: true}\ntrainn: {steps: 3}\n"
    )
    msg = f"{p}: unknown section 'trainn' (known: {', '.join(KNOWN_SECTIONS)})"
    for load in (lambda: read_params(p), lambda: load_section(p, "kappa", Outer)):
        with pytest.raises(ParamsError) as e:
            load()
        assert str(e.value) == msg and "\n" not in str(e.value)


def test_known_sections_are_the_registry():
    from opengraspgen.pipeline.params import SECTIONS

    assert set(SECTIONS) == set(KNOWN_SECTIONS) and len(KNOWN_SECTIONS) == len(set(KNOWN_SECTIONS))


@pytest.mark.parametrize(
    "name",
    [
        "params.yaml",
        "smoke-params.yaml",
        "smoke-suction.yaml",
        "examples/tutorial/params-overrides.yaml",
    ],
)
def test_shipped_params_files_use_known_sections(name):
    raw = load_yaml((ROOT / name).read_text())
    check_sections(raw, name)  # overrides files are merged over params.yaml: same sections
    if name == "params.yaml":
        from opengraspgen.pipeline.params import load_all

        assert set(load_all(ROOT / name)) == set(KNOWN_SECTIONS)
