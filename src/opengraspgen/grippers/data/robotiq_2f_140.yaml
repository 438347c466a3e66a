# Robotiq 2F-140, APPROXIMATED as a prismatic parallel-jaw gripper (see docs/grippers.md).
# GraspGen's values: width 0.136 m, depth 0.195 m. The real gripper is an under-actuated
# four-bar linkage: its pads move on an arc (the TCP depth changes by ~2 cm over the stroke) and
# wrap around small objects. Here the pads slide along x at a fixed depth and stay parallel; the
# housing and the linkage envelope are boxes. Dimensions from the public datasheet, rounded to mm.
name: robotiq_2f_140
kind: parallel_jaw
max_opening: 0.136
depth: 0.195
grasp_center: [0.0, 0.0, 0.192]
finger_joint_z: 0.120
hand_mass: 0.92
finger_mass: 0.04
palm:
  - name: coupling
    x: [-0.0375, 0.0375]
    y: [-0.0375, 0.0375]
    z: [0.0, 0.015]
  - name: housing
    x: [-0.0745, 0.0745]
    y: [-0.0300, 0.0300]
    z: [0.015, 0.125]
finger:                    # linkage envelope + pad of the +x finger at full opening
  x: [0.0680, 0.0900]
  y: [-0.0135, 0.0135]
  z: [0.125, 0.2100]
pad_z: [0.1800, 0.2100]
graspgen_control_points: {width: 0.136, depth: 0.195}
rating:                    # Robotiq 2F-140 datasheet: grip force 10-125 N, closing speed 30-250 mm/s
  max_grip_force: 125.0    # N
  max_closing_speed: 0.125 # m/s per finger (the stroke closes at 250 mm/s)
