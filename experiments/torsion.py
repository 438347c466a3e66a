"""`make bench-torsion`: how much twist about the grasp axis the simulated pads resist, against
what rubber pads resist and what gravity asks of them -> reports/bench/torsion.json.

The Panda closes on an object centred between its pads (params.yaml's `sim:`), then a torque
about the grasp axis (x) grows linearly until the object has turned 0.05 rad in the hand; the
torque at that moment is the grasp's torsional capacity. Objects: a cylinder whose side faces
the pads (line contacts: the curved case), a sphere (point contacts) and a box (flat patches).

Why it matters: an object grasped off its centre of mass hangs from the grasp axis with torque
m g d. With `condim: 3` a line or point contact resists none of it (MuJoCo's sliding friction
acts only through the spread of the contact points), so every off-centre grasp of a bottle would
turn in the hand under its own weight; real rubber pads resist up to (3 pi / 16) mu a N per pad
for a Hertz contact patch of radius a (Johnson, Contact Mechanics, 1985, §5.7).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Annotated

import mujoco
import numpy as np
import trimesh
import typer

from opengraspgen import se3
from opengraspgen.config import load_sections
from opengraspgen.grippers import GripperParams
from opengraspgen.io import write_json
from opengraspgen.sim import ShakeSimulator, SimObject, SimParams

TURN = 0.05  # rad: the object has slipped once it turned this much
RATE = 0.5  # N m / s: torque ramp


def _object(kind: str, density: float = 150.0) -> SimObject:
    if kind == "cylinder":  # radius 3 cm, axis along z (the approach): its side faces the pads
        m = trimesh.creation.cylinder(radius=0.03, height=0.1, sections=64)
    elif kind == "sphere":
        m = trimesh.creation.icosphere(subdivisions=3, radius=0.03)
    else:
        m = trimesh.creation.box([0.05, 0.05, 0.05])
    m.density = density
    return SimObject(
        kind,
        [(m.vertices, m.faces.astype(np.int32))],
        float(m.mass),
        m.center_mass,
        np.asarray(m.moment_inertia),
    )


def capacity(sim: ShakeSimulator) -> float:
    """N m of torque about the grasp axis at which the centred, gripped object turns TURN rad."""
    pose = np.eye(4)
    pose[:3, 3] = [0.0, 0.0, -sim.gripper.depth]  # object origin at the pad centre
    sim._reset(pose)
    sim._depenetrate()
    out, _, _ = sim._close(0)
    if out is not None:
        return 0.0
    d, m, ix = sim.data, sim.model, sim.ix
    rel0 = sim._relative_pose(d)
    dt, torque = m.opt.timestep, 0.0
    while torque < 50.0:
        torque += RATE * dt
        d.xfrc_applied[ix.object_body, 3:] = [torque, 0.0, 0.0]
        mujoco.mj_step(m, d)
        if se3.rotation_angle(rel0[:3, :3].T @ sim._relative_pose(d)[:3, :3]) > TURN:
            return torque
    return torque


def main(
    params: Annotated[Path, typer.Option(help="params.yaml (gripper and sim sections)")] = Path(
        "params.yaml"
    ),
    out: Annotated[Path, typer.Option(help="report JSON")] = Path("reports/bench/torsion.json"),
) -> None:
    """Torsional capacity of the simulated grasp with and without torsional friction."""
    P = load_sections(params, gripper=GripperParams, sim=SimParams)
    gripper, sim = P.gripper.load(), P.sim
    rows = []
    for kind in ("cylinder", "sphere", "box"):
        for condim in (3, 4):
            p = dataclasses.replace(sim, condim=condim)
            cap = capacity(ShakeSimulator(gripper, p, _object(kind)))
            rows.append({"object": kind, "condim": condim, "capacity_Nm": round(cap, 4)})
            typer.echo(f"{kind:8s} condim {condim}: turns at {cap:.4f} N m")
    hertz = 2 * sim.torsional_friction(sim.friction) * sim.finger_force_limit  # two pads
    report = {
        "contact_patch_radius_m": sim.contact_patch_radius,
        "grip_force_N": sim.finger_force_limit,
        "two_pads_hertz_capacity_Nm": round(hertz, 4),
        "gravity_torque_of_a_0.1kg_object_5cm_off_axis_Nm": round(0.1 * 9.81 * 0.05, 4),
        "rows": rows,
    }
    write_json(out, report)
    typer.echo(
        f"two rubber pads (a = {sim.contact_patch_radius * 1000:.1f} mm, {sim.finger_force_limit:.0f} N each): "
        f"{hertz:.4f} N m; a 100 g object 5 cm off the grasp axis asks {0.1 * 9.81 * 0.05:.4f} N m -> {out}"
    )


if __name__ == "__main__":
    typer.run(main)
