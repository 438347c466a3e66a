"""Objects that weigh what they weigh: published masses for the YCB set, a side file for a user's
folder of meshes, the density (`objects.density`) for everything else.

A mass given here replaces the density's: the mesh's mass properties at uniform density are
scaled to it (the COM stays the solid's; the inertia scales with the mass, as for a uniform solid
of that mass), and the record's `density` becomes the effective one (mass / volume); its `reason`
says where the mass came from. Hollow objects (a cracker box, a bottle) keep a solid's inertia
shape: the published numbers are masses only.

YCB: `YCB_MASSES_KG`, from B. Calli, A. Walsman, A. Singh, S. Srinivasa, P. Abbeel and
A. M. Dollar, "Benchmarking in Manipulation Research: The YCB Object and Model Set and
Benchmarking Protocols", IEEE Robotics & Automation Magazine 22(3), 2015, Table 1 (grams there),
for the objects whose value the public copies of that table agree on.

A folder source: a file `masses.csv` in the folder, a header `file,mass_kg` and one row per mesh
that has a known mass (the file name as in the folder); the other meshes keep the density.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

from opengraspgen.config import ParamsError

SOURCE_YCB = "published mass (YCB, Calli et al. 2015)"
SIDE_FILE = "masses.csv"
MASS_RANGE = (1e-4, 1000.0)  # kg: a 0.1 g part .. a tonne; outside is a unit error (g for kg)

YCB_MASSES_KG: dict[str, float] = {
    "001_chips_can": 0.205,
    "002_master_chef_can": 0.414,
    "003_cracker_box": 0.411,
    "004_sugar_box": 0.514,
    "005_tomato_soup_can": 0.349,
    "006_mustard_bottle": 0.603,
    "007_tuna_fish_can": 0.171,
    "008_pudding_box": 0.187,
    "009_gelatin_box": 0.097,
    "010_potted_meat_can": 0.370,
    "011_banana": 0.066,
    "012_strawberry": 0.018,
    "013_apple": 0.068,
    "014_lemon": 0.029,
    "015_peach": 0.033,
    "016_pear": 0.049,
    "017_orange": 0.047,
    "018_plum": 0.025,
    "019_pitcher_base": 0.178,
    "021_bleach_cleanser": 1.131,
    "022_windex_bottle": 1.022,
    "024_bowl": 0.147,
    "025_mug": 0.118,
    "026_sponge": 0.0062,
    "028_skillet_lid": 0.652,
    "029_plate": 0.279,
    "030_fork": 0.034,
    "031_spoon": 0.030,
    "032_knife": 0.031,
    "033_spatula": 0.0515,
    "035_power_drill": 0.895,
    "036_wood_block": 0.729,
    "037_scissors": 0.082,
    "038_padlock": 0.208,
    "040_large_marker": 0.0158,
    "042_adjustable_wrench": 0.252,
    "043_phillips_screwdriver": 0.097,
    "044_flat_screwdriver": 0.0984,
    "048_hammer": 0.665,
    "050_medium_clamp": 0.059,
    "051_large_clamp": 0.125,
    "052_extra_large_clamp": 0.202,
    "053_mini_soccer_ball": 0.123,
    "054_softball": 0.191,
    "057_racquetball": 0.041,
    "058_golf_ball": 0.046,
    "061_foam_brick": 0.028,
}


def check_mass(mass: float, where: str) -> float:
    lo, hi = MASS_RANGE
    if not (math.isfinite(mass) and lo <= mass <= hi):
        raise ParamsError(f"{where}: mass {mass!r} kg is outside [{lo}, {hi}] kg (grams for kg?)")
    return float(mass)


def folder_masses(folder: str | Path) -> dict[str, float]:
    """{file name: kg} from the folder's `masses.csv` ({} without one); a bad row is an error
    naming the file and the row."""
    path = Path(folder) / SIDE_FILE
    if not path.is_file():
        return {}
    out: dict[str, float] = {}
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    if not rows or [c.strip() for c in rows[0]] != ["file", "mass_kg"]:
        raise ParamsError(f"{path}: the first row must be the header 'file,mass_kg'")
    for n, row in enumerate(rows[1:], start=2):
        if not any(c.strip() for c in row):
            continue
        if len(row) != 2:
            raise ParamsError(f"{path}: row {n}: expected 'file,mass_kg', got {row}")
        name, value = row[0].strip(), row[1].strip()
        if not (Path(folder) / name).is_file():
            raise ParamsError(f"{path}: row {n}: no file {name!r} in the folder")
        if name in out:
            raise ParamsError(f"{path}: row {n}: {name!r} is given twice")
        try:
            mass = float(value)
        except ValueError:
            raise ParamsError(f"{path}: row {n}: mass_kg {value!r} is not a number") from None
        out[name] = check_mass(mass, f"{path}: row {n}")
    return out
