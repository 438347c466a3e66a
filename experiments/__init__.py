"""Experiments: the benchmarks and studies behind the numbers in the README and docs.

They live apart from the product (`opengraspgen` does not import them, and they are not installed
with it) and call only its public functions. Run one from the repository root, e.g.
`python -m experiments.label --help`; `make bench-*` runs each with the default DAG's folders and
writes its JSON under reports/bench/.

Below: the options several experiments read the default DAG's folders with (help texts as the
stages')."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

PartsOpt = Annotated[Path, typer.Option(help="Output folder of the `decompose` stage.")]
OfflineOpt = Annotated[Path, typer.Option(help="Offline label shards (ground truth).")]
GeneratorOpt = Annotated[Path, typer.Option(help="Generator checkpoint.")]
DiscOnGeneratorOpt = Annotated[Path, typer.Option(help="On-generator discriminator checkpoint.")]
