"""Pictures of grasps: static PNGs (matplotlib) and self-contained interactive HTML (plotly).

Everything is drawn in the object mesh frame, in metres. A grasp is the 4x4 pose of the gripper
BASE frame. It is drawn as a gripper-shaped marker built from the gripper description
(`gripper_marker`): for a parallel jaw, two filled finger boxes whose inner faces sit where the
open fingers' inner faces are and whose tips reach the fingertips, a crossbar at the finger base
and a stem back to the base origin (the boxes are slimmer than the real fingers so that the
object stays visible); for a suction cup, the shaft and the cup's bell out to the lip ring.
`gripper_lines` is the matching 1-pixel wireframe (stem, crossbar, fingers along the inner faces),
used for grasps that are listed but not drawn by default.

Readable defaults:

- `grasps_figure` (inference, `grasps.png` / `grasps.html`): the best `DEFAULT_TOP` (10) grasps by
  score, coloured by score (viridis, colorbar), numbered by rank next to each marker and listed
  "#rank score" in the legend; the best grasp is red, drawn thicker and outlined on top. The object
  is a shaded mesh (Lambert shading of each face under a fixed light) or a point cloud coloured by
  height. `top=None` draws every grasp.
- `shard_figure` (a labelled shard): up to `DEFAULT_SHARD_TOP` (10) held grasps (green) and up to 10
  failed ones (each failure kind its own red/orange; the failures are shared out round-robin over
  the failure kinds), picked by evenly spaced strides in shard order, never at random; not-simulated
  grasps (grey) only with `top=None` (all grasps). The legend counts every outcome of the shard.
- `decomposition_figure`: the convex parts of an object, one colour per part.

The HTML views show the same selection as gripper markers (hover: rank and score, or outcome and
score) and keep every other grasp as a wireframe trace that starts hidden: click its legend entry
("...: +N hidden") to show it.

Outputs are deterministic: fixed figure sizes and DPI, no timestamps in the files, selections by
rank or by fixed strides (never at random), plotly's div id fixed and plotly.js embedded (the
HTML works offline). PNGs are drawn on a bare matplotlib Figure with an explicit Agg canvas (no
pyplot, so the caller's backend is untouched) without the "Software" PNG tag. Files are written
atomically (`opengraspgen.io.atomic_path`). Repeated runs give identical bytes.

CLI (`opengraspgen.deploy.render`):
`python -m opengraspgen.deploy.render shard SHARD --objects data/objects --out OUT_STEM [--top N | --all]`
and `python -m opengraspgen.deploy.render decomposition OBJECT_ID --objects ... --parts ... --out ...`.
"""

from __future__ import annotations

from opengraspgen.deploy.figures.colours import (
    height_colors,
    hex_colour,
    outcome_colors,
    outcome_name,
    part_colors,
    score_colors,
)
from opengraspgen.deploy.figures.compose import decomposition_figure, grasps_figure, shard_figure
from opengraspgen.deploy.figures.geometry import (
    gripper_lines,
    gripper_marker,
    gripper_quads,
    gripper_segments,
)
from opengraspgen.deploy.figures.html import render_html
from opengraspgen.deploy.figures.png import render_png
from opengraspgen.deploy.figures.style import (
    BEST_RGBA,
    BEST_THICKNESS,
    DEFAULT_GRASP_RGBA,
    DEFAULT_SHARD_TOP,
    DEFAULT_TOP,
    DPI,
    HTML_DECIMALS,
    HTML_DIV_ID,
    LIGHT,
    MARKER_WIDTH,
    MAX_LEGEND_GRASPS,
    MAX_MESH_FACES_HTML,
    MAX_MESH_FACES_PNG,
    MAX_POINTS_HTML,
    MAX_POINTS_PNG,
    MESH_ALPHA,
    MESH_GREY,
    MESH_RGB,
    NOT_SIMULATED_NAME,
    OUTCOME_RGBA,
    PANEL_INCHES,
    POINT_CMAP,
    POINT_RANGE,
    Rgba,
)
from opengraspgen.deploy.figures.subsets import decimate, select_labelled

__all__ = [
    "BEST_RGBA",
    "BEST_THICKNESS",
    "DEFAULT_GRASP_RGBA",
    "DEFAULT_SHARD_TOP",
    "DEFAULT_TOP",
    "DPI",
    "HTML_DECIMALS",
    "HTML_DIV_ID",
    "LIGHT",
    "MARKER_WIDTH",
    "MAX_LEGEND_GRASPS",
    "MAX_MESH_FACES_HTML",
    "MAX_MESH_FACES_PNG",
    "MAX_POINTS_HTML",
    "MAX_POINTS_PNG",
    "MESH_ALPHA",
    "MESH_GREY",
    "MESH_RGB",
    "NOT_SIMULATED_NAME",
    "OUTCOME_RGBA",
    "PANEL_INCHES",
    "POINT_CMAP",
    "POINT_RANGE",
    "Rgba",
    "decimate",
    "decomposition_figure",
    "grasps_figure",
    "gripper_lines",
    "gripper_marker",
    "gripper_quads",
    "gripper_segments",
    "height_colors",
    "hex_colour",
    "outcome_colors",
    "outcome_name",
    "part_colors",
    "render_html",
    "render_png",
    "score_colors",
    "select_labelled",
    "shard_figure",
]
