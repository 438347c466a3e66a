"""Simulator parameters: the `sim:` section of params.yaml (every protocol and calibration knob).

Strict (no defaults): the calibrated values live in params.yaml and nowhere else, so one hash
(`sim_params_hash`) identifies the labelling protocol that produced a shard.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal


@dataclass(frozen=True)
class SimParams:
    # --- integration and solver (docs/design.md §9.5) ---
    timestep: float  # s, physics step
    integrator: Literal["implicitfast", "implicit", "Euler", "RK4"]
    solver: Literal["Newton", "CG", "PGS"]
    iterations: int  # max constraint-solver iterations per step
    ls_iterations: int  # max line-search iterations per solver iteration
    tolerance: float  # solver tolerance (unitless)
    cone: Literal["elliptic", "pyramidal"]  # friction cone shape
    impratio: float  # frictional-to-normal impedance ratio (higher = less slip)
    multiccd: bool  # several contact points per convex-convex pair (pads as patches, not points)
    # --- contact (every geom, gripper and object alike) ---
    condim: int  # 3 = sliding only, 4 = + torsional, 6 = + rolling
    friction: float  # sliding friction coefficient of the object and the finger pads (ACRONYM: 1.0)
    finger_friction: float  # sliding friction of the finger outside its pad (body, tip band)
    contact_patch_radius: float  # m, radius of the rubber's contact patch on a curved surface:
    #   with condim >= 4 each contact resists twisting up to (3 pi / 16) mu a N (Hertz pressure)
    solref_timeconst: float  # s, contact stiffness time constant (>= 2 * timestep)
    solref_dampratio: float  # contact damping ratio (1 = critical)
    solimp: tuple[float, float, float]  # impedance d0, dwidth, width (m)
    contact_margin: float  # m, contact skin: surfaces push apart once closer than this
    # --- hand (free body welded to a mocap target) ---
    weld_timeconst: float  # s, stiffness time constant of the hand-to-mocap weld
    # --- fingers ---
    fingertip_radius: float  # m, rounding of each finger's inner tip edge (0 = sharp box)
    pad_edge: (
        float  # m, band at each end of the pad that is finger body, not rubber (0 = whole pad)
    )
    finger_recess: float  # m, how far the finger's inner face below the pad is set back
    finger_kp: float  # N/m, position-actuator gain per finger
    finger_force_limit: float  # N, actuator force limit per finger
    finger_damping: float  # N*s/m, finger slide-joint damping
    closing_speed: float  # m/s, speed of each finger's ramped target
    stall_speed: float  # m/s; closing ends early once both fingers touch, push at the force
    #   limit and move slower than this (two checks in a row); 0 = always run close_time
    # --- protocol timeline (docs/design.md §9.6-9.9) ---
    penetration_tolerance: (
        float  # m, open-gripper penetration at t=0 beyond this => initial collision
    )
    depenetration_steps: int  # steps at t=0, fingers open, object velocity zeroed after each: lets
    #   the solver push the object out of a shallow hull overlap without launching it
    close_time: float  # s, longest closing phase (ends early once gripping, see stall_speed)
    hold_time: float  # s, hold after closing
    # the arm's shake: out and back, x(t) = A (1 - cos 2 pi f t) / 2, peak speed A pi f, peak
    #   acceleration 2 A (pi f)^2; both must lie within the gripper description's `arm:` limits
    shake_translation_amplitude: float  # m, along the approach axis (z)
    shake_translation_frequency: float  # Hz
    shake_translation_cycles: int
    shake_rotation_amplitude: float  # rad, about the x line through the pad centre
    shake_rotation_frequency: float  # Hz
    shake_rotation_cycles: int
    # gravity-level tugs: a force of mass x tug_acceleration on the object's centre of mass, one
    #   direction (in the hand frame) at a time, ramped up, held, ramped down
    tug_acceleration: float  # m/s^2 (9.81 = the object's own weight)
    tug_directions: tuple[str, ...]  # e.g. ("+z", "+y", "-y", "+x", "-x")
    tug_ramp_time: float  # s, raised-cosine ramp up and down of each tug
    tug_hold_time: float  # s, full force of each tug
    settle_time: float  # s, still hand after the disturbances
    # --- labelling rule and early termination ---
    max_slip_rotation: float | None  # rad; held also needs the object's rotation in the hand over
    #   the disturbances (shakes and tugs) below it; null = off
    max_slip_translation: float | None  # m; likewise for its displacement; null = off
    lost_time: float  # s without any finger contact after closing => object lost, stop the trial
    check_every: int  # steps between outcome checks (contacts, NaN, fingers shut)
    max_speed: float  # m/s or rad/s; any velocity above it => unstable

    def validate(self) -> None:
        if self.timestep <= 0 or self.timestep > 0.01:
            raise ValueError(f"timestep {self.timestep} s must be in (0, 0.01]")
        if self.solref_timeconst < 2 * self.timestep:
            raise ValueError(
                f"solref_timeconst {self.solref_timeconst} s must be >= 2 * timestep "
                f"({2 * self.timestep} s): MuJoCo would silently soften it"
            )
        if self.condim not in (1, 3, 4, 6):
            raise ValueError(f"condim must be 1, 3, 4 or 6, got {self.condim}")
        if (
            self.friction <= 0
            or self.finger_friction <= 0
            or self.finger_kp <= 0
            or self.finger_force_limit <= 0
        ):
            raise ValueError(
                "friction, finger_friction, finger_kp and finger_force_limit must be > 0"
            )
        if (
            min(
                self.finger_damping,
                self.contact_margin,
                self.stall_speed,
                self.pad_edge,
                self.fingertip_radius,
                self.finger_recess,
            )
            < 0
        ):
            raise ValueError(
                "finger_damping, contact_margin, stall_speed, pad_edge, fingertip_radius, finger_recess must be >= 0"
            )
        if self.closing_speed <= 0 or self.close_time <= 0 or self.check_every < 1:
            raise ValueError("closing_speed, close_time must be > 0 and check_every >= 1")
        if min(self.shake_translation_cycles, self.shake_rotation_cycles) < 0:
            raise ValueError("shake cycle counts must be >= 0")
        bad = [d for d in self.tug_directions if d not in TUG_DIRECTIONS]
        if bad:
            raise ValueError(
                f"tug_directions: unknown direction(s) {bad}; use {sorted(TUG_DIRECTIONS)}"
            )
        if self.tug_acceleration < 0 or self.tug_ramp_time < 0 or self.tug_hold_time < 0:
            raise ValueError("tug_acceleration, tug_ramp_time and tug_hold_time must be >= 0")
        if self.contact_patch_radius < 0:
            raise ValueError("contact_patch_radius must be >= 0")

    def torsional_friction(self, mu: float) -> float:
        """MuJoCo's torsional coefficient (m) for sliding friction mu: a Hertz contact patch of
        radius a resists twisting up to (3 pi / 16) mu a N."""
        return 3 * math.pi / 16 * mu * self.contact_patch_radius


# unit vectors of the tug directions in the hand frame (+z: along the approach, out of the hand)
TUG_DIRECTIONS = {
    "+x": (1.0, 0.0, 0.0),
    "-x": (-1.0, 0.0, 0.0),
    "+y": (0.0, 1.0, 0.0),
    "-y": (0.0, -1.0, 0.0),
    "+z": (0.0, 0.0, 1.0),
    "-z": (0.0, 0.0, -1.0),
}
