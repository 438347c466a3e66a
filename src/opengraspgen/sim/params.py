"""Simulator parameters: the `sim:` section of params.yaml (every protocol and calibration knob).

Strict (no defaults): the calibrated values live in params.yaml and nowhere else, so one hash
(`sim_params_hash`) identifies the labelling protocol that produced a shard.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal


@dataclass(frozen=True)
class SimParams:
    # --- integration and solver (DESIGN §9.5) ---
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
    torsional_friction: float  # m, torsional friction ~ contact patch diameter
    solref_timeconst: float  # s, contact stiffness time constant (>= 2 * timestep)
    solref_dampratio: float  # contact damping ratio (1 = critical)
    solimp: tuple[float, float, float]  # impedance d0, dwidth, width (m)
    contact_margin: float  # m, contact skin: surfaces push apart once closer than this
    # --- hand (free body welded to a mocap target) ---
    weld_timeconst: float  # s, stiffness time constant of the hand-to-mocap weld
    # --- fingers ---
    fingertip_radius: float  # m, rounding of each finger's inner tip edge (0 = sharp box)
    pad_edge: float  # m, band at each end of the pad that is finger body, not rubber (0 = whole pad)
    finger_recess: float  # m, how far the finger's inner face below the pad is set back
    finger_kp: float  # N/m, position-actuator gain per finger
    finger_force_limit: float  # N, actuator force limit per finger
    finger_damping: float  # N*s/m, finger slide-joint damping
    closing_speed: float  # m/s, speed of each finger's ramped target
    stall_speed: float  # m/s; closing ends early once both fingers touch, push at the force
    #   limit and move slower than this (two checks in a row); 0 = always run close_time
    # --- protocol timeline (DESIGN §9.6-9.9) ---
    penetration_tolerance: float  # m, open-gripper penetration at t=0 beyond this => initial collision
    depenetration_steps: int  # steps at t=0, fingers open, object velocity zeroed after each: lets
    #   the solver push the object out of a shallow hull overlap without launching it
    close_time: float  # s, longest closing phase (ends early once gripping, see stall_speed)
    hold_time: float  # s, hold after closing
    shake_translation_amplitude: float  # m, along the approach axis (z)
    shake_translation_frequency: float  # Hz
    shake_translation_cycles: int
    shake_rotation_amplitude: float  # rad, about the x line through the pad centre
    shake_rotation_frequency: float  # Hz
    shake_rotation_cycles: int
    settle_time: float  # s, still hand after the shake
    # --- labelling rule and early termination ---
    max_shake_rotation: float | None  # rad; held also needs object rotation (shake) below it; null = off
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
        if self.friction <= 0 or self.finger_friction <= 0 or self.finger_kp <= 0 or self.finger_force_limit <= 0:
            raise ValueError("friction, finger_friction, finger_kp and finger_force_limit must be > 0")
        if min(self.finger_damping, self.contact_margin, self.stall_speed, self.pad_edge, self.fingertip_radius, self.finger_recess) < 0:
            raise ValueError("finger_damping, contact_margin, stall_speed, pad_edge, fingertip_radius, finger_recess must be >= 0")
        if self.closing_speed <= 0 or self.close_time <= 0 or self.check_every < 1:
            raise ValueError("closing_speed, close_time must be > 0 and check_every >= 1")
        if min(self.shake_translation_cycles, self.shake_rotation_cycles) < 0:
            raise ValueError("shake cycle counts must be >= 0")
