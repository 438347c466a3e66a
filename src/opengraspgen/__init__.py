"""opengraspgen: a reproducible GraspGen-style pipeline on MuJoCo and DVC.

Conventions (fixed across the package; see docs/conventions.md):
metres, kilograms, seconds, radians; a grasp is the 4x4 pose of the gripper base frame in the
object mesh frame; +z approaches, fingers close along +-x.
"""

__version__ = "0.1.0"
