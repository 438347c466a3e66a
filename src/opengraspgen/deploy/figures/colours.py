"""Colours of grasps: by outcome, by score, the best one marked."""

from __future__ import annotations

import numpy as np

from opengraspgen.deploy.figures.style import (
    DEFAULT_GRASP_RGBA,
    LIGHT,
    NOT_SIMULATED_NAME,
    OUTCOME_RGBA,
    POINT_CMAP,
    POINT_RANGE,
)
from opengraspgen.outcomes import OUTCOME_NAMES


def score_colors(scores: np.ndarray) -> np.ndarray:
    """(G, 4) RGBA from viridis for scores in [0, 1] (clipped); NaN scores are grey."""
    from matplotlib import colormaps

    s = np.asarray(scores, dtype=np.float64).reshape(-1)
    out = colormaps["viridis"](np.clip(np.nan_to_num(s, nan=0.0), 0.0, 1.0))
    out[~np.isfinite(s)] = OUTCOME_RGBA[-1]
    return out


def outcome_colors(outcome: np.ndarray) -> np.ndarray:
    """(G, 4) RGBA: held green, each failure its own red/orange, not simulated (-1) grey."""
    o = np.asarray(outcome).reshape(-1).astype(np.int64)
    out = np.empty((len(o), 4))
    for code in np.unique(o):
        out[o == code] = OUTCOME_RGBA.get(int(code), OUTCOME_RGBA[-1])
    return out


def outcome_name(code: int) -> str:
    return NOT_SIMULATED_NAME if code < 0 else OUTCOME_NAMES.get(int(code), f"outcome_{code}")


def part_colors(n: int) -> np.ndarray:
    """(n, 4) RGBA, one distinct colour per convex part (tab10, then light tab20; no greys)."""
    from matplotlib import colormaps

    tab = np.concatenate([colormaps["tab10"].colors, colormaps["tab20"].colors[1::2]])
    tab = tab[np.ptp(tab, axis=1) > 0.05]  # no greys: those are the mesh's colour
    rgb = tab[np.arange(n) % len(tab)]
    return np.concatenate([rgb, np.ones((n, 1))], axis=1)


def height_colors(points: np.ndarray) -> np.ndarray:
    """(N, 4) RGBA of points by height z: `POINT_CMAP` from dark (lowest) to light (highest)."""
    from matplotlib import colormaps

    z = np.asarray(points, np.float64).reshape(-1, 3)[:, 2]
    t = (z - z.min()) / max(float(np.ptp(z)), 1e-9) if len(z) else z
    return colormaps[POINT_CMAP](POINT_RANGE[0] + (POINT_RANGE[1] - POINT_RANGE[0]) * t)


def _shade(faces: np.ndarray, rgb: np.ndarray) -> np.ndarray:
    """Lambert-like shading of planar faces (T,K,3) under the fixed `LIGHT`: (T,3) colours.

    `rgb` is one colour (3,) or one per face (T,3); shading only scales its brightness."""
    n = np.cross(faces[:, 1] - faces[:, 0], faces[:, 2] - faces[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    k = 0.5 + 0.5 * np.abs(n @ LIGHT)  # two-sided: mesh normals are not always consistent
    rgb = np.asarray(rgb, np.float64)[..., :3]
    return np.clip(np.broadcast_to(rgb, (len(faces), 3)) * k[:, None], 0, 1)


def _grasp_colors(colors: np.ndarray | None, n: int) -> np.ndarray:
    if colors is None:
        return np.tile(DEFAULT_GRASP_RGBA, (n, 1))
    colors = np.asarray(colors, np.float64)
    if colors.shape != (n, 4) and colors.shape != (n, 3):
        raise ValueError(f"colors must be (G,4) RGBA for {n} grasps, got {colors.shape}")
    if colors.shape[1] == 3:
        colors = np.concatenate([colors, np.ones((n, 1))], axis=1)
    return colors


def hex_colour(rgba: np.ndarray) -> str:
    r, g, b = (round(float(c) * 255) for c in rgba[:3])
    return f"#{r:02x}{g:02x}{b:02x}"
