# Franka Emika Panda hand, collision geometry as in ACRONYM / GraspGen (docs/design.md §6).
# Frame: origin at the hand base, +z approach (palm -> fingertips), fingers close along +-x.
# Boxes are axis-aligned in the base frame: [xmin, xmax], [ymin, ymax], [zmin, zmax] in metres.
name: franka_panda
kind: parallel_jaw
max_opening: 0.08          # m, both fingers together (0.04 per finger)
depth: 0.1034              # m, TCP = pad centre along +z
grasp_center: [0.0, 0.0, 0.100]   # where the antipodal sampler puts the contact midpoint
finger_joint_z: 0.0584     # m, height of the finger slide joints
hand_mass: 0.73            # kg
finger_mass: 0.015         # kg, each
palm:
  - name: hand
    x: [-0.1004, 0.1040]
    y: [-0.0316, 0.0316]
    z: [-0.0259, 0.0660]
finger:                    # the +x finger at full opening; the -x finger is its mirror image
  x: [0.0399, 0.0664]
  y: [-0.0105, 0.0105]
  z: [0.0585, 0.1122]
pad_z: [0.0946, 0.1122]    # the part of the inner finger face that is a contact pad
graspgen_control_points: {width: 0.10537, depth: 0.10527}
arm:                       # the Panda arm's Cartesian limits (libfranka, franka/rate_limiting.h)
  max_linear_speed: 1.7          # m/s
  max_linear_acceleration: 13.0  # m/s^2
  max_angular_speed: 2.5         # rad/s
  max_angular_acceleration: 25.0 # rad/s^2
rating:                    # the Franka Hand (franka_gripper Grasp action: force in [0, 70] N; width speed 0.1 m/s)
  max_grip_force: 70.0     # N, continuous grasp force
  max_closing_speed: 0.05  # m/s per finger (the width closes at 0.1 m/s)
