"""Behaviour of the shake-test simulator (docs/design.md §9): held, air, initial collision, unstable."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from opengraspgen.config import ParamsError, from_dict
from opengraspgen.grippers import GripperParams
from opengraspgen.outcomes import Outcome
from opengraspgen.sim import ShakeSimulator, SimParams, sim_params_hash
from tests.helpers import SIM, box_object, centred_at_pads, params

# The shipped protocol: params.yaml's `sim:` section (docs/calibration.md, round 4).


@pytest.fixture(scope="module")
def gripper():
    return GripperParams("franka_panda").load()


@pytest.fixture(scope="module")
def box_sim(gripper):
    return ShakeSimulator(gripper, params(), box_object())


def test_box_grasped_centrally_is_held(box_sim, gripper):
    r = box_sim.run(centred_at_pads(gripper)[None])
    assert r.outcome[0] == Outcome.HELD and r.label[0]
    assert r.shaking_angular[0] < 0.05 and r.shaking_linear[0] < 0.005  # firmly held, not sliding
    assert r.initial_penetration[0] == 0.0
    after_closing = (
        box_sim.sched.n_hold + box_sim.sched.n_trans + box_sim.sched.n_rot + box_sim.sched.n_settle
    )
    assert r.steps[0] > after_closing  # the whole protocol ran


def test_closing_ends_once_the_fingers_grip(gripper):
    # the 4 cm box is gripped after ~0.2 s of the 0.55 s closing phase: stopping there saves
    # steps and changes nothing (same outcome, same in-hand motion within numerical noise)
    full = ShakeSimulator(gripper, params(stall_speed=0.0), box_object()).run(
        centred_at_pads(gripper)[None]
    )
    early = ShakeSimulator(gripper, params(), box_object()).run(centred_at_pads(gripper)[None])
    assert full.outcome[0] == early.outcome[0] == Outcome.HELD
    assert early.steps[0] < full.steps[0] - 50
    assert abs(early.shaking_angular[0] - full.shaking_angular[0]) < 0.01


def test_skipping_the_free_closing_changes_nothing_but_the_steps(gripper):
    # a 2 cm box leaves each finger 3 cm of free travel: the skip starts the trial from the
    # recorded free closing instead of simulating it, and every result but the step count is
    # bit-identical (gravity is off, so the object waits untouched either way)
    obj = box_object(0.02)
    rng = np.random.default_rng(4)
    poses = np.stack(
        [centred_at_pads(gripper, o) for o in ([0, 0, 0], *rng.uniform(-0.012, 0.012, (5, 3)))]
    )
    full = ShakeSimulator(gripper, params(), obj, skip_free_closing=False).run(poses)
    fast = ShakeSimulator(gripper, params(), obj).run(poses)
    for f in dataclasses.fields(full):
        if f.name != "steps":
            np.testing.assert_array_equal(
                getattr(fast, f.name), getattr(full, f.name), err_msg=f.name
            )
    assert full.outcome[0] == Outcome.HELD
    assert np.all(fast.steps <= full.steps) and fast.steps[0] < full.steps[0] - 100


def test_finger_contacts_carry_pad_and_body_friction(box_sim):
    # MuJoCo would take the max of the two geoms' friction (the object's 1.0): the fingers
    # touch the object only through explicit pairs, rubber pad 1.0, the rest of the finger 0.3
    m = box_sim.model
    names = [m.geom(int(g)).name for g in m.pair_geom1]
    assert len(names) == 2 * 3 * len(box_sim.ix.object_geoms)  # base, pad, tip per finger
    for name, mu in zip(names, m.pair_friction[:, 0]):
        assert mu == (1.0 if name.endswith("_pad") else 0.3), name
    fingers = np.concatenate(box_sim.ix.finger_geoms)
    assert not np.any(m.geom_contype[fingers]) and not np.any(m.geom_conaffinity[fingers])


def test_closing_on_air_is_no_contact_and_stops_early(box_sim, gripper):
    r = box_sim.run(
        centred_at_pads(gripper, (0.0, 0.0, -0.3))[None]
    )  # box 30 cm beyond the fingers
    assert r.outcome[0] == Outcome.NO_CONTACT and not r.label[0]
    assert np.isnan(r.shaking_angular[0])
    assert r.steps[0] < box_sim.sched.n_close  # stopped once the fingers shut


def test_grasp_starting_inside_the_object_is_initial_collision(box_sim, gripper):
    # pads centred on the box but pushed 3 cm in: the palm is deep inside the box
    r = box_sim.run(centred_at_pads(gripper, (0.0, 0.0, -0.045))[None])
    assert r.outcome[0] == Outcome.INITIAL_COLLISION
    assert r.initial_penetration[0] > 0.005 and r.steps[0] == 0


def test_a_heavy_box_on_the_fingertips_slips_out_but_not_on_the_pads(gripper):
    # 3 kg: its weight (29 N) is more than the low-friction tip band holds (2 x 0.3 x 20 N = 12 N)
    # but less than the rubber pads do (2 x 1.0 x 20 N = 40 N): the +z tug pulls it off the tips
    heavy = ShakeSimulator(gripper, params(), box_object(mass=3.0))
    tips = heavy.run(centred_at_pads(gripper, (0.0, 0.0, 0.0088 + 0.018))[None])
    pads = heavy.run(centred_at_pads(gripper)[None])
    assert tips.outcome[0] == Outcome.DROPPED_DURING_SHAKE and pads.outcome[0] == Outcome.HELD


def test_exploding_simulation_is_unstable_not_a_crash(gripper):
    # explicit Euler with an unlimited 1e9 N/m finger servo diverges within a few steps
    unrated = dataclasses.replace(gripper, rating=None)  # 1e9 N is beyond any hand's rating
    # 1e9 lies outside params.yaml's ranges (opengraspgen.bounds): built past the load check
    wild = dataclasses.replace(params(integrator="Euler"), finger_kp=1e9, finger_force_limit=1e9)
    sim = ShakeSimulator(unrated, wild, box_object())
    r = sim.run(np.stack([centred_at_pads(gripper), np.full((4, 4), np.nan)]))
    assert list(r.outcome) == [Outcome.UNSTABLE, Outcome.UNSTABLE]


def test_run_is_deterministic(box_sim, gripper):
    rng = np.random.default_rng(1)
    poses = np.stack([centred_at_pads(gripper, rng.uniform(-0.01, 0.01, 3)) for _ in range(3)])
    a, b = box_sim.run(poses), box_sim.run(poses)
    for f in dataclasses.fields(a):
        np.testing.assert_array_equal(getattr(a, f.name), getattr(b, f.name))


def test_params_are_strict_and_hashed(gripper):
    with pytest.raises(ParamsError, match="finger_kp: missing key"):
        from_dict(SimParams, {k: v for k, v in SIM.items() if k != "finger_kp"}, "p.sim")
    with pytest.raises(ParamsError, match="solref_timeconst"):
        params(solref_timeconst=0.002)  # < 2 * timestep
    assert sim_params_hash(gripper, params()) == sim_params_hash(gripper, params())
    assert sim_params_hash(gripper, params()) != sim_params_hash(gripper, params(friction=0.9))


def test_bad_pose_shape_is_a_clear_error(box_sim):
    with pytest.raises(ValueError, match=r"\(N, 4, 4\)"):
        box_sim.run(np.eye(4))
