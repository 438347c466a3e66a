"""A user's own MJCF gripper runs through the same shake test as the built-in ones."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml

from opengraspgen.grippers import GripperParams
from opengraspgen.outcomes import Outcome
from opengraspgen.sim import ShakeSimulator
from tests.test_sim import box_object, centred_at_pads, params

ROOT = Path(__file__).resolve().parents[1]

# Panda-like hand in an asset frame rotated 90 degrees about z (fingers slide along the asset's
# y), joints as in common robot assets: q = 0 closed, q = 0.04 fully open.
MJCF = """
<mujoco>
  <compiler inertiafromgeom="true"/>
  <worldbody>
    <body name="hand_base">
      <geom type="box" size="0.0316 0.102 0.046" pos="0 0 0.020" mass="0.73"/>
      <body name="left" pos="0 0.0 0.0584">
        <joint name="left_j" type="slide" axis="0 1 0" range="0 0.04"/>
        <geom type="box" size="0.0105 0.01325 0.0269" pos="0 0.01325 0.0269" mass="0.015"/>
      </body>
      <body name="right" pos="0 0.0 0.0584">
        <joint name="right_j" type="slide" axis="0 -1 0" range="0 0.04"/>
        <geom type="box" size="0.0105 0.01325 0.0269" pos="0 -0.01325 0.0269" mass="0.015"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position name="left_a" joint="left_j" kp="100"/>
    <position name="right_a" joint="right_j" kp="100"/>
  </actuator>
</mujoco>
"""


def test_user_mjcf_gripper_holds_a_box_and_misses_air(tmp_path):
    (tmp_path / "hand.xml").write_text(MJCF)
    desc = yaml.safe_load((ROOT / "src/opengraspgen/grippers/data/franka_panda.yaml").read_text())
    s = float(np.sqrt(0.5))
    desc.update(
        name="my_panda",
        mjcf={
            "file": "hand.xml",
            "base_body": "hand_base",
            # asset y -> our x: rotate -90 degrees about z
            "offset": {"pos": [0, 0, 0], "quat": [s, 0, 0, -s]},
            "finger_joints": ["left_j", "right_j"],
            "actuators": ["left_a", "right_a"],
        },
    )
    path = tmp_path / "my_panda.yaml"
    path.write_text(yaml.safe_dump(desc))
    gripper = GripperParams(str(path)).load()
    # Without the rotation shake: the user's one-box fingers have mu = 1 over their whole face,
    # and under the calibrated 0.5 rad shake such fingers let objects turn (the built-in Panda
    # does too with mu = 1 everywhere: docs/calibration.md, "friction is not monotonic").
    sim = ShakeSimulator(gripper, params(shake_rotation_amplitude=0.0), box_object())
    held = sim.run(centred_at_pads(gripper)[None])
    assert held.outcome[0] == Outcome.HELD
    assert held.shaking_linear[0] < 0.001 and held.shaking_angular[0] < 0.01
    # the fingers really closed onto the 4 cm box from the open (q = 0) state
    q = sim.data.qpos[list(sim.ix.finger_qpos)]
    assert np.allclose(q, 0.02, atol=0.001)
    air = np.eye(4)
    air[:3, 3] = [0.0, 0.0, 0.5]  # object far beyond the fingertips
    assert sim.run(air[None]).outcome[0] == Outcome.NO_CONTACT
