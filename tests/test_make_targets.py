"""Every `python -m MODULE ARGS` that a make target, `.ci/run` (and the scripts it runs) or a
dvc.yaml stage starts names a module that exists, and that module's CLI accepts those arguments.

Nothing ran these command lines short of the real work (minutes to hours), so `make bench-label`
shipped unable to start (`No such option: --params`: the typer command sat on a helper). Here
each module runs as `python -m` runs it (runpy, as `__main__`), stopped where its click command
is called, and the arguments are only parsed (`make_context`: unknown options, missing required
ones, values of the wrong type); no command's work is done. Make variables the caller gives
(INPUT, OUT, ...) get PLACEHOLDERS; shell variables and `$(...)` substitutions of the scripts get
a placeholder path; dvc.yaml's `${...}` is resolved from params.yaml and launch.yaml, as DVC does.
"""

from __future__ import annotations

import functools
import importlib.util
import re
import runpy
import shlex
import sys
import warnings
from dataclasses import dataclass
from pathlib import Path

import click
import pytest
import typer
import yaml

try:  # typer >= 0.2x runs on its own copy of click: its commands are not click.Command
    from typer import _click as typer_click
except ImportError:  # pragma: no cover - an older typer on the real click
    typer_click = click

ROOT = Path(__file__).resolve().parents[1]

# Values for the make variables a caller passes on the command line (`make infer INPUT=...`),
# plus make's own MAKEFILE_LIST. ARGS stays empty: its default.
PLACEHOLDERS = {
    "INPUT": "mesh.obj",
    "OUT": "out",
    "ARGS": "",
    "HOST": "127.0.0.1",
    "SEEDS": "0,1,2",
    "PORT": "5556",
    "STEPS": "600",
    "MAKEFILE_LIST": "Makefile",
}
SHELL_PLACEHOLDER = "/tmp/placeholder"  # a shell `$(...)` or an unset shell variable
# `python -m` tools of the recipes that are not our CLIs: they only have to be installed.
NOT_OURS = {"venv", "pytest"}
PYTHON = re.compile(r"python(3(\.\d+)?)?")
_SHELL_OPS = set("();<>|&")


@dataclass(frozen=True)
class Invocation:
    where: str  # "Makefile: bench-label", ".ci/run", "dvc.yaml: label"
    module: str
    args: tuple[str, ...]

    def __str__(self) -> str:
        return f"{self.where}: python -m {self.module} {shlex.join(self.args)}"


# ------------------------------------------------------------------------------ command lines


def python_module(words: list[str]) -> tuple[str, list[str]] | None:
    """(module, args) of a simple command that runs `python [opts] -m MODULE ARGS` (any path to
    python, python3, python3.11) or `torchrun [opts] -m MODULE ARGS`; None for anything else
    (`python script.py`, `python -c ...`, dvc, pip)."""
    for i, word in enumerate(words):
        name = Path(word).name
        if name == "torchrun" and "-m" in words[i + 1 :]:
            j = words.index("-m", i + 1)
            return (words[j + 1], words[j + 2 :]) if j + 1 < len(words) else None
        if PYTHON.fullmatch(name):
            for j in range(i + 1, len(words)):
                if words[j] == "-m":
                    return (words[j + 1], words[j + 2 :]) if j + 1 < len(words) else None
                if not words[j].startswith("-"):
                    return None
            return None
    return None


def simple_commands(line: str) -> list[list[str]]:
    """The simple commands of one shell line: split at ; && || | ( ), each cut at a redirection
    (`> file`, `2>&1`)."""
    lex = shlex.shlex(line, posix=True, punctuation_chars=True)
    lex.whitespace_split = True
    commands, words, redirected = [], [], False
    for tok in lex:
        if set(tok) <= _SHELL_OPS:
            if "<" in tok or ">" in tok:
                if words and words[-1].isdigit():  # the 2 of 2>&1
                    words.pop()
                redirected = True
                continue
            commands.append(words)
            words, redirected = [], False
        elif not redirected:
            words.append(tok)
    commands.append(words)
    return [c for c in commands if c]


def invocations_in(lines: list[str], where: str) -> list[Invocation]:
    found = []
    for line in lines:
        for words in simple_commands(line):
            hit = python_module(words)
            if hit:
                found.append(Invocation(where, hit[0], tuple(hit[1])))
    return found


# ---------------------------------------------------------------------------------- Makefile


def makefile_rules(text: str) -> tuple[dict[str, str], list[tuple[str, str]]]:
    """The variables and the (target, recipe line) pairs of a Makefile, continuations joined."""
    text = re.sub(r"\\\n", " ", text)
    variables: dict[str, str] = {}
    recipes: list[tuple[str, str]] = []
    target = None
    for line in text.splitlines():
        if line.startswith("\t"):
            if target is not None:
                recipes.append((target, line.strip().lstrip("@-+")))
            continue
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        m = re.match(r"(?:export\s+)?([A-Za-z_]\w*)\s*(?::=|\?=|=)\s*(.*)$", line)
        if m:
            variables[m[1]] = m[2].strip()
            continue
        m = re.match(r"([^:#=\s][^:#=]*?)\s*:(?!=)", line)
        if m:
            target = m[1].split()[0]
    return variables, recipes


def make_expand(text: str, variables: dict[str, str], target: str) -> str:
    """make's expansion of `$(VAR)`, `$(or a,b)`, `$@` and `$$`; an undefined variable is an
    error here (make would expand it to nothing): give it a placeholder."""
    out, i = [], 0
    while i < len(text):
        if text[i] != "$":
            out.append(text[i])
            i += 1
            continue
        nxt = text[i + 1 : i + 2]
        if nxt in ("$", "@"):
            out.append("$" if nxt == "$" else target)
            i += 2
        elif nxt == "(":
            end = _closing(text, i + 1)
            out.append(_make_reference(text[i + 2 : end], variables, target))
            i = end + 1
        else:
            raise ValueError(f"unsupported make reference ${nxt} in {text!r}")
    return "".join(out)


def _closing(text: str, start: int) -> int:
    depth = 0
    for j in range(start, len(text)):
        depth += {"(": 1, ")": -1}.get(text[j], 0)
        if depth == 0:
            return j
    raise ValueError(f"unbalanced $( in {text!r}")


def _make_reference(body: str, variables: dict[str, str], target: str) -> str:
    if body.startswith("or "):
        for arg in _top_level_split(body[3:]):
            value = make_expand(arg, variables, target).strip()
            if value:
                return value
        return ""
    if body not in variables:
        raise KeyError(f"make variable $({body}) is not defined: add it to PLACEHOLDERS")
    return make_expand(variables[body], variables, target)


def _top_level_split(text: str) -> list[str]:
    parts, depth, cur = [], 0, []
    for ch in text:
        depth += {"(": 1, ")": -1}.get(ch, 0)
        if ch == "," and depth == 0:
            parts.append("".join(cur))
            cur = []
        else:
            cur.append(ch)
    return [*parts, "".join(cur)]


def makefile_invocations(text: str) -> list[Invocation]:
    variables, recipes = makefile_rules(text)
    variables = {**variables, **PLACEHOLDERS}
    found = []
    for target, line in recipes:
        name = make_expand(target, variables, target)
        found += invocations_in([make_expand(line, variables, target)], f"Makefile: {name}")
    return found


# ------------------------------------------------------------------------- shell scripts, dvc


def shell_lines(text: str) -> list[str]:
    """A bash script's lines, continuations joined, `$(...)` and variables substituted: a
    variable the script assigns gets its value (`PY=${PY:-.venv/bin/python}`: the default),
    any other one the placeholder path."""
    assigned: dict[str, str] = {}
    out = []
    for line in re.sub(r"\\\n", " ", text).splitlines():
        prev = None
        while prev != line:  # innermost $(...) first
            prev, line = line, re.sub(r"\$\([^()]*\)", SHELL_PLACEHOLDER, line)
        line = re.sub(
            r"\$\{(\w+)(?::-([^}]*))?\}|\$(\w+)",
            lambda m: assigned.get(m[1] or m[3], m[2] if m[2] is not None else SHELL_PLACEHOLDER),
            line,
        )
        m = re.fullmatch(r"\s*(?:export\s+)?(\w+)=(\S*)\s*", line)
        if m:
            assigned[m[1]] = (shlex.split(m[2]) or [""])[0]
            continue
        out.append(line)
    return out


def ci_invocations() -> list[Invocation]:
    """.ci/run's own `python -m` lines and those of the scripts it runs with `bash <script>`."""
    found, scripts = [], [Path(".ci/run")]
    for rel in scripts:
        lines = shell_lines((ROOT / rel).read_text())
        found += invocations_in(lines, str(rel))
        for line in lines:
            for words in simple_commands(line):
                if words[0] == "bash" and len(words) > 1 and (ROOT / words[1]).is_file():
                    scripts.append(Path(words[1]))
    return found


def dvc_resolve(text: str, variables: dict) -> str:
    """DVC's `${a.b}` interpolation (dvc.yaml's `vars:` and params.yaml)."""

    def value(m: re.Match) -> str:
        v = variables
        for key in m[1].split("."):
            v = v[key]
        return str(v)

    return re.sub(r"\$\{([\w.]+)\}", value, text)


def dvc_invocations() -> list[Invocation]:
    dvc = yaml.safe_load((ROOT / "dvc.yaml").read_text())
    variables = yaml.safe_load((ROOT / "params.yaml").read_text())
    for extra in dvc.get("vars", []):
        variables = {**variables, **yaml.safe_load((ROOT / extra).read_text())}
    found = []
    for name, stage, item, key in _expanded(dvc["stages"]):
        cmds = stage["cmd"] if isinstance(stage["cmd"], list) else [stage["cmd"]]
        cmds = [c.replace("${item}", item).replace("${key}", key) for c in cmds]
        found += invocations_in([dvc_resolve(c, variables) for c in cmds], f"dvc.yaml: {name}")
    return found


def _expanded(stages: dict):
    """(name, stage, item, key) per stage, one per item of a `foreach` stage (its `do`)."""
    for name, stage in stages.items():
        if "foreach" not in stage:
            yield name, stage, "", ""
            continue
        items = stage["foreach"]
        pairs = items.items() if isinstance(items, dict) else [(i, i) for i in items]
        for key, item in pairs:
            yield f"{name}@{key}", stage["do"], str(item), str(key)


# ------------------------------------------------------------------------------- the check

# Both clicks: a typer app's command derives from typer's copy, a plain click command from click.
COMMANDS = tuple({click.Command, typer_click.Command})
CLICK_ERRORS = tuple({click.ClickException, typer_click.ClickException})


class _Reached(Exception):
    """Raised where the module calls its click command: the command, with no work done."""

    def __init__(self, command):
        super().__init__(command.name)
        self.command = command


@functools.cache
def cli_of(module: str):
    """The click command `python -m module` starts: the module run as `__main__` (runpy) until it
    calls a click command (typer's `app()`, `typer.run(main)`, `sys.exit(app())`, an app imported
    from another module), which is caught instead of run."""

    def stop(self, *args, **kwargs):
        raise _Reached(self)

    def stop_typer(self, *args, **kwargs):
        raise _Reached(typer.main.get_command(self))

    hook = sys.excepthook  # typer's app() installs its own
    with pytest.MonkeyPatch.context() as mp, warnings.catch_warnings():
        # runpy warns when the module is already imported (by another test): harmless here
        warnings.filterwarnings("ignore", r".*found in sys\.modules", RuntimeWarning)
        mp.setattr(typer.Typer, "__call__", stop_typer)
        for cls in COMMANDS:
            mp.setattr(cls, "__call__", stop)
        mp.setattr(sys, "argv", [module])
        try:
            runpy.run_module(module, run_name="__main__", alter_sys=True)
        except _Reached as reached:
            return reached.command
        finally:
            sys.excepthook = hook
    raise AssertionError(f"python -m {module} calls no click/typer command")


def parse(command, prog: str, args: list[str], parent=None) -> None:
    """Parse `args` as the command line does, down through sub-commands (a group: anything with
    `resolve_command`); raise click's UsageError / BadParameter on what the command refuses."""
    ctx = command.make_context(prog, list(args), parent=parent, resilient_parsing=False)
    if hasattr(command, "resolve_command"):
        rest = [*ctx._protected_args, *ctx.args]
        if not rest:
            raise AssertionError(f"{prog}: no sub-command given")
        name, sub, sub_args = command.resolve_command(ctx, rest)
        parse(sub, name, sub_args, ctx)


def check(inv: Invocation) -> None:
    """The invocation's module exists and its CLI parses the arguments (AssertionError if not)."""
    if inv.module in NOT_OURS:
        assert importlib.util.find_spec(inv.module) is not None, f"{inv}: module not installed"
        return
    try:
        command = cli_of(inv.module)
    except ImportError as e:
        raise AssertionError(f"{inv}: {e}") from None
    try:
        parse(command, f"python -m {inv.module}", list(inv.args))
    except CLICK_ERRORS as e:
        raise AssertionError(f"{inv}: {e.format_message()}") from None


MAKE = makefile_invocations((ROOT / "Makefile").read_text())
CI = ci_invocations()
DVC = dvc_invocations()


@pytest.mark.parametrize("inv", MAKE + CI + DVC, ids=str)
def test_command_line_parses(inv, monkeypatch):
    monkeypatch.chdir(ROOT)  # make, CI and dvc run from the repository root
    check(inv)


def test_every_target_that_runs_python_is_found():
    """The scan cannot silently miss a target: each one whose recipe says `-m` gives a line."""
    _, recipes = makefile_rules((ROOT / "Makefile").read_text())
    with_module = {t for t, line in recipes if re.search(r"python\S*\s.*-m\s", line)}
    found = {inv.where.removeprefix("Makefile: ") for inv in MAKE}
    assert with_module and with_module <= found, sorted(with_module - found)
    assert {"bench-label", "infer", "validate-labels", "serve"} <= found
    assert {"experiments.serve", "opengraspgen.pipeline.smoke", "opengraspgen.deploy.infer"} <= {
        i.module for i in CI
    }
    assert len(DVC) == len(
        list(_expanded(yaml.safe_load((ROOT / "dvc.yaml").read_text())["stages"]))
    )


def test_variables_are_expanded():
    (inv,) = [i for i in MAKE if i.where == "Makefile: validate-labels"]
    assert "$" not in " ".join(inv.args) and "--h5" in inv.args
    (inv,) = [i for i in MAKE if i.where == "Makefile: infer"]
    assert inv.args == ("mesh.obj", "--out", "out")
    assert python_module(shlex.split("torchrun --standalone --nproc_per_node 2 -m a.b --x 1")) == (
        "a.b",
        ["--x", "1"],
    )
    assert python_module(["python", "script.py", "-m", "x"]) is None


# ------------------------------------------------------------ the check fails when it must


def test_a_module_that_does_not_exist_fails():
    text = "BIN := .venv/bin\nx:\n\t$(BIN)/python -m opengraspgen.no_such_module --out y\n"
    (inv,) = makefile_invocations(text)
    with pytest.raises(AssertionError, match="no_such_module"):
        check(inv)


def test_a_command_on_the_wrong_function_fails(tmp_path, monkeypatch):
    """bench/label.py's fault: `@app.command()` on a helper, so `--params` is no option."""
    (tmp_path / "misdecorated_cli.py").write_text(
        "import typer\napp = typer.Typer()\n\n"
        "@app.command()\ndef _helper(a, b, c):\n    pass\n\n"
        "def main(params: str = 'params.yaml'):\n    pass\n\n"
        "if __name__ == '__main__':\n    app()\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    inv = Invocation("test", "misdecorated_cli", ("--params", "params.yaml"))
    with pytest.raises(AssertionError, match="No such option"):
        check(inv)


def test_a_module_without_a_cli_fails(tmp_path, monkeypatch):
    (tmp_path / "no_cli_here.py").write_text("x = 1\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(AssertionError, match="calls no click"):
        check(Invocation("test", "no_cli_here", ()))


def test_every_stage_a_recipe_reproduces_exists():
    """`dvc repro NAME` in a recipe names a stage of dvc.yaml (a renamed stage broke two
    benchmarks once: `dvc repro train_discriminator` after the stage was split in two)."""
    stages = set(yaml.safe_load((ROOT / "dvc.yaml").read_text())["stages"])
    recipes = "\n".join(
        line for line in (ROOT / "Makefile").read_text().splitlines() if line.startswith("\t")
    )
    named = [
        name
        for m in re.finditer(r"dvc repro((?: [A-Za-z_@.-]+)+)", recipes)
        for name in m.group(1).split()
        if not name.startswith("-")
    ]
    assert named, "no `dvc repro STAGE` found: the pattern is stale"
    missing = sorted({n.split("@")[0] for n in named} - stages)
    assert not missing, f"Makefile reproduces stages dvc.yaml does not have: {missing}"
