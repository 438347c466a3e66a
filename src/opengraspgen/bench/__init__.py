"""Benchmarks run by `make bench` (each writes JSON under reports/bench/).

The options several benches read the default DAG's folders with (help texts as the stages')."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

PartsOpt = Annotated[Path, typer.Option(help="Output folder of the `decompose` stage.")]
OfflineOpt = Annotated[Path, typer.Option(help="Offline label shards (ground truth).")]
GeneratorOpt = Annotated[Path, typer.Option(help="Generator checkpoint.")]
DiscOnGeneratorOpt = Annotated[Path, typer.Option(help="On-generator discriminator checkpoint.")]
