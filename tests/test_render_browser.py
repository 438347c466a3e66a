"""The interactive grasps.html really draws in a browser: headless Chromium, offline (file://).

Skipped where /usr/bin/chromium is missing (Debian: `apt-get install -y chromium`), unless
OPENGRASPGEN_REQUIRE_CHROMIUM=1 (CI) turns the missing browser into a failure."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import numpy as np
import pytest
import trimesh

from opengraspgen.deploy import figures as render
from opengraspgen.grippers import GripperParams

CHROMIUM = Path("/usr/bin/chromium")
REQUIRE_ENV = "OPENGRASPGEN_REQUIRE_CHROMIUM"
WINDOW = (800, 600)
PLOTLY_PANE = np.array([0xE5, 0xEC, 0xF6]) / 255  # the default template's scene background


def _chromium() -> Path:
    if CHROMIUM.is_file() and os.access(CHROMIUM, os.X_OK):
        return CHROMIUM
    reason = f"{CHROMIUM} not found (install it: apt-get install -y chromium)"
    if os.environ.get(REQUIRE_ENV) == "1":
        pytest.fail(f"{reason}; {REQUIRE_ENV}=1 requires the browser test to run")
    pytest.skip(reason)


def _screenshot(html: Path, png: Path, profile: Path) -> np.ndarray:
    import matplotlib.image

    cmd = [
        str(_chromium()),
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--enable-unsafe-swiftshader",  # software WebGL for plotly's 3-D scene (a local file)
        "--hide-scrollbars",
        "--no-first-run",
        "--disable-extensions",
        "--mute-audio",
        f"--user-data-dir={profile}",
        f"--screenshot={png}",
        f"--window-size={WINDOW[0]},{WINDOW[1]}",
        "--virtual-time-budget=5000",
        html.resolve().as_uri(),
    ]
    env = {**os.environ, "HOME": str(profile)}  # no profile or crash dumps outside tmp
    r = subprocess.run(cmd, check=False, capture_output=True, text=True, timeout=180, env=env)
    why = f"no screenshot (rc {r.returncode}): {r.stderr[-2000:]}"
    assert png.is_file() and png.stat().st_size > 0, why
    return matplotlib.image.imread(png)[..., :3]


def test_grasps_html_draws_in_headless_chromium(tmp_path: Path) -> None:
    _chromium()
    gripper = GripperParams("franka_panda").load()
    box = trimesh.creation.box((0.06, 0.05, 0.12))
    rng = np.random.default_rng(0)
    poses = np.empty((6, 4, 4))
    for i in range(len(poses)):  # approach axis at the box centre, TCP at its surface
        t = trimesh.transformations.random_rotation_matrix(rng.random(3))
        t[:3, 3] = -t[:3, 2] * (gripper.depth + 0.03)
        poses[i] = t
    _, html = render.grasps_figure(
        tmp_path / "grasps",
        mesh=box,
        poses=poses,
        scores=np.linspace(0.3, 0.9, 6),
        gripper=gripper,
        title="browser test",
    )
    img = _screenshot(html, tmp_path / "shot.png", tmp_path / "profile")
    assert img.shape[:2] == (WINDOW[1], WINDOW[0])

    white = img.min(axis=2) > 0.97
    pane = np.abs(img - PLOTLY_PANE).max(axis=2) < 0.03
    content = ~white & ~pane
    assert content.mean() > 0.03, f"only {content.mean():.1%} of the page is drawn"

    # object: the mesh's light blue-grey, shaded (unsaturated, mid-bright); grasps: saturated
    # viridis colours and the best grasp's red
    sat = img.max(axis=2) - img.min(axis=2)
    grey = content & (sat < 0.1) & (img.mean(axis=2) > 0.35) & (img.mean(axis=2) < 0.9)
    coloured = content & (sat > 0.25)
    colorbar_rows = coloured.mean(axis=1) > 0.3  # the horizontal score colorbar spans 50 %
    coloured[colorbar_rows] = False
    red = (img[..., 0] > 0.4) & (img[..., 0] > 3 * img[..., 1]) & (img[..., 0] > 3 * img[..., 2])
    assert grey.sum() > 2000, f"object not visible: {grey.sum()} grey pixels"
    assert coloured.sum() > 2000, f"grasps not visible: {coloured.sum()} coloured pixels"
    assert red.sum() > 100, f"best grasp not visible: {red.sum()} red pixels"

    # and at least two distinct colour clusters among the drawn pixels (4 levels per channel)
    q = np.minimum((img[content] * 4).astype(np.int64), 3) @ np.array([16, 4, 1])
    share = np.bincount(q, minlength=64) / max(len(q), 1)
    assert (share > 0.02).sum() >= 2, f"one colour only: {np.sort(share)[-3:]}"
