"""How the pictures look: sizes, caps on what is drawn, and the colours of outcomes, meshes and points."""

from __future__ import annotations

import numpy as np

PANEL_INCHES = 5.0  # each 3-D view is a 5 x 5 in panel: views=2 gives a 10 x 5 in figure
DPI = 100
MAX_MESH_FACES_PNG = 4000  # larger meshes are drawn with a fixed stride over their faces
MAX_MESH_FACES_HTML = 50000
MAX_POINTS_PNG = 5000
MAX_POINTS_HTML = 20000
HTML_DIV_ID = "opengraspgen-view"
HTML_DECIMALS = 6  # coordinates rounded to 1 um in the HTML payload

DEFAULT_TOP = 10  # grasps_figure: the best 10 grasps by score
DEFAULT_SHARD_TOP = 10  # shard_figure: up to 10 held + up to 10 failed grasps
MAX_LEGEND_GRASPS = 20  # above this many drawn grasps the legend names only the best one
MARKER_WIDTH = 0.12  # marker finger width, fraction of the opening (capped by the real finger)
BEST_THICKNESS = 1.7  # the best grasp's marker is this much thicker

NOT_SIMULATED_NAME = "not_simulated"
OUTCOME_RGBA: dict[int, tuple[float, float, float, float]] = {
    -1: (0.55, 0.55, 0.55, 1.0),  # not simulated: grey
    0: (0.10, 0.65, 0.20, 1.0),  # held: green
    1: (1.00, 0.60, 0.00, 1.0),  # dropped during shake: orange
    2: (0.95, 0.35, 0.05, 1.0),  # lost during closing: red-orange
    3: (0.85, 0.05, 0.10, 1.0),  # initial collision: red
    4: (0.80, 0.10, 0.55, 1.0),  # no contact: magenta-red
    5: (0.50, 0.05, 0.05, 1.0),  # unstable: dark red
    6: (0.95, 0.75, 0.10, 1.0),  # no seal (suction): amber
}
BEST_RGBA = (0.85, 0.10, 0.10, 1.0)  # the best grasp of an inference picture (not in viridis)
MESH_RGB = (0.74, 0.76, 0.80)  # light blue-grey, shaded per face
MESH_ALPHA = 0.9  # almost opaque: grasps behind the object show faintly through it
MESH_GREY = 0.78  # the translucent surface under convex parts
POINT_CMAP, POINT_RANGE = "bone", (0.3, 0.85)  # point clouds coloured by height (low = dark)
DEFAULT_GRASP_RGBA = (0.10, 0.20, 0.70, 1.0)  # grasps drawn without `colors`
LIGHT = np.array([0.4, -0.5, 0.77]) / np.linalg.norm([0.4, -0.5, 0.77])

Rgba = tuple[float, float, float, float]
