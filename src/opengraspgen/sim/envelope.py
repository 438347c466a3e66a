"""What a real arm and hand can do: the shake test's motions and grip, checked against the
gripper description's `arm:` limits and `rating:` (docs/calibration.md, round 4).

The hand's shake is an out-and-back motion x(t) = A (1 - cos 2 pi f t) / 2 along the approach
axis and the same about the grasp axis: it starts and ends at rest, its peak speed is A pi f and
its peak acceleration 2 A (pi f)^2. A protocol whose shake or grip a robot cannot produce is an
error naming the `sim.` key, not a label.
"""

from __future__ import annotations

import math

from opengraspgen.grippers.description import GripperDescription
from opengraspgen.sim.params import SimParams


class EnvelopeError(ValueError):
    """A `sim:` parameter asks for a motion or a grip the arm or the hand cannot produce."""


def shake_peaks(amplitude: float, frequency: float) -> tuple[float, float]:
    """(peak speed, peak acceleration) of x(t) = A (1 - cos 2 pi f t) / 2."""
    return amplitude * math.pi * frequency, 2.0 * amplitude * (math.pi * frequency) ** 2


def largest_shake(max_speed: float, max_acceleration: float, frequency: float) -> float:
    """The largest amplitude at `frequency` within both limits (what params.yaml's comments give)."""
    return min(
        max_speed / (math.pi * frequency), max_acceleration / (2.0 * (math.pi * frequency) ** 2)
    )


def check_envelope(gripper: GripperDescription, p: SimParams) -> None:
    """Raise EnvelopeError naming the first `sim.` key outside the arm's limits or the hand's
    rating. Tolerance 0.5 %: a limit written to three digits is not a violation."""
    arm, src = gripper.arm, gripper.source or gripper.name
    tol = 1.005
    shakes = (
        (
            "shake_translation",
            p.shake_translation_amplitude,
            p.shake_translation_frequency,
            p.shake_translation_cycles,
            "m",
            arm.max_linear_speed,
            arm.max_linear_acceleration,
            "max_linear",
        ),
        (
            "shake_rotation",
            p.shake_rotation_amplitude,
            p.shake_rotation_frequency,
            p.shake_rotation_cycles,
            "rad",
            arm.max_angular_speed,
            arm.max_angular_acceleration,
            "max_angular",
        ),
    )
    for key, amp, freq, cycles, unit, v_max, a_max, limit in shakes:
        if not cycles or amp == 0:
            continue
        if freq <= 0:
            raise EnvelopeError(f"sim.{key}_frequency must be > 0, got {freq}")
        v, a = shake_peaks(amp, freq)
        if v > v_max * tol or a > a_max * tol:
            best = largest_shake(v_max, a_max, freq)
            raise EnvelopeError(
                f"sim.{key}_amplitude: {amp} {unit} at {freq} Hz peaks at {v:.3g} {unit}/s and {a:.3g} {unit}/s^2, "
                f"beyond the arm's {limit}_speed {v_max} / {limit}_acceleration {a_max} ({src}: arm); "
                f"at {freq} Hz the largest amplitude is {best:.4g} {unit}"
            )
    if gripper.rating is not None:
        r = gripper.rating
        if p.finger_force_limit > r.max_grip_force * tol:
            raise EnvelopeError(
                f"sim.finger_force_limit: {p.finger_force_limit} N is above the hand's rated "
                f"max_grip_force {r.max_grip_force} N ({src}: rating)"
            )
        if p.closing_speed > r.max_closing_speed * tol:
            raise EnvelopeError(
                f"sim.closing_speed: {p.closing_speed} m/s is above the hand's rated "
                f"max_closing_speed {r.max_closing_speed} m/s per finger ({src}: rating)"
            )
