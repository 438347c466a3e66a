# A 30 mm single suction cup (docs/design.md §6; GraspGen's "single_suction_cup_30mm": radius 0.015,
# depth 0.069). Labelled analytically, not by shaking: `opengraspgen.labels.suction` (docs/grippers.md).
# Frame: origin at the tool flange, +z approach; the cup's lip is the ring of radius 0.015 in the
# plane z = depth; TCP = lip centre.
name: suction_30mm
kind: suction
max_opening: 0.03          # m, the lip diameter (2 * cup.radius)
depth: 0.069               # m, flange -> lip plane along +z
grasp_center: [0.0, 0.0, 0.069]   # the sampler puts the lip centre on the sampled surface point
object_width: 0.15         # m, the objects stage sizes procedural objects for this width and rejects wider ones
cup:
  radius: 0.015            # m, lip ring
  wall: 0.0015             # m, lip/wall thickness outside the ring
  height: 0.02             # m, bellows height: flexion springs run from the lip to an apex this far up
  shaft_radius: 0.008      # m, the tube from the cup back to the flange
  ring_vertices: 15        # Dex-Net 3.0's 15-sided ring
  spring_tolerance: 0.1    # every perimeter and flexion spring within +-10 % of its rest length
  contact_tolerance: 0.005 # m, the lip may touch the surface up to 5 mm before or after the pose
  collision_tolerance: 0.001  # m, surface within 1 mm in front of the lip counts as lip contact
