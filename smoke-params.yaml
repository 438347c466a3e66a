# `make smoke-test`: the real DAG on tiny inputs (merged over params.yaml; keys must exist there).
# The simulator protocol (`sim`) is NOT overridden: the smoke run labels with the calibrated one.
objects:
  procedural:
    families: [box, cylinder, mug, torus, bottle, l_shape]
    count: 1
  ycb:
    include: [011_banana, 006_mustard_bottle, 040_large_marker]
  workers: 2
decompose:
  time_limit_s: 40.0
  workers: 2
sampler:
  n_grasps: 48
label:
  workers: 2
