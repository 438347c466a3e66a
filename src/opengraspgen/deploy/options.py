"""The options `infer`, the grasp server and its client share, declared once.

Each is an `Annotated` type for a typer command parameter; the command gives the default (they
differ where the commands do: `infer` draws pictures by default, the client does not). No torch
here: the client imports this module and stays torch-free.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from opengraspgen.cli import dag_option

# what to read and where to write
InputArg = Annotated[
    Path, typer.Argument(help="Point cloud (.ply .pcd .npy .xyz) or mesh (.obj .stl .ply ...).")
]
OutOpt = Annotated[Path, typer.Option(help="Output folder.")]
GeneratorOpt, GENERATOR = dag_option("generator")
DiscriminatorOpt = Annotated[Path, typer.Option(help="Discriminator checkpoint.")]
DISCRIMINATOR = dag_option("disc_on_generator")[1]
GripperOpt = Annotated[
    str | None, typer.Option(help="Gripper name or description YAML [the checkpoint's gripper].")
]

# the cloud
ScaleOpt = Annotated[
    float, typer.Option(help="Multiplies the file's coordinates to give metres (0.001 for mm).")
]
RemoveOutliersOpt = Annotated[
    bool, typer.Option(help="Drop points whose mean distance to 20 neighbours >= 1.4 cm.")
]
DropNanOpt = Annotated[
    bool,
    typer.Option(
        help="Drop points with NaN / infinite coordinates (invalid depth pixels), with a warning; "
        "by default such a cloud is refused."
    ),
]
SeedOpt = Annotated[int, typer.Option(help="Seed of the point sampling and the diffusion noise.")]

# the grasps
SamplesOpt = Annotated[int, typer.Option(help="Grasps sampled from the generator (official: 200).")]
CloudFilterOpt = Annotated[
    bool,
    typer.Option(
        help="Drop grasps the cloud shows colliding with the open gripper or with nothing between "
        "the pads (before the top-k cut; opengraspgen.deploy.cloud_filter)."
    ),
]
FilterMarginOpt = Annotated[
    float,
    typer.Option(
        help="m; a cloud point collides only if this deep inside a gripper box (about 2x your "
        "depth noise)."
    ),
]
PicturesOpt = Annotated[
    bool, typer.Option(help="Write grasps.png and grasps.html (matplotlib, plotly).")
]

# what infer does to the grasps before scoring them
RefineOpt = Annotated[
    bool,
    typer.Option(
        help="Correct each grasp against the input cloud before scoring: centre it between the pads, "
        "back it off until the open gripper clears the cloud (opengraspgen.deploy.refine; "
        "docs/learning.md measures it)."
    ),
]
AlignOpt = Annotated[
    bool,
    typer.Option(
        help="Before --refine, turn each grasp about its approach axis (at most 45 deg) until both "
        "jaws close along the input cloud's surface normals (opengraspgen.deploy.align; `make "
        "bench-align` measures it)."
    ),
]
NoiseScaleOpt = Annotated[
    float,
    typer.Option(
        help="Scale of the noise each diffusion step adds: 1 = the sampler as trained (wider "
        "spread), lower = 'colder' grasps nearer the learnt modes (0.5 held best on the training "
        "objects: make bench-sampling-noise)."
    ),
]
SampleStepsOpt = Annotated[
    int,
    typer.Option(
        help="At most this many diffusion steps, the trained ones evenly spaced (0 = all). Fewer "
        "is faster; the default generator is trained at 50 and held best from 25 (docs/learning.md "
        "Lever 8)."
    ),
]
GuideStepsOpt = Annotated[
    int | None,
    typer.Option(
        help="At the last N reverse steps, re-draw the grasps whose predicted end pose the scene "
        "or the cloud filter would drop from those they keep (a particle filter: fewer are "
        "dropped after). Default: 3 with --scene, 0 without (make bench-scene-guide).",
        min=0,
    ),
]
SceneOpt = Annotated[
    Path | None,
    typer.Option(
        help="The whole scene's cloud (or mesh) in INPUT's frame: the table, the neighbours, the "
        "object too if you like. Grasps whose open gripper or last 5 cm of approach hit it are "
        "dropped before ranking (opengraspgen.deploy.scene)."
    ),
]
