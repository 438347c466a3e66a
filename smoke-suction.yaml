# `make smoke-test-suction`: merged over smoke-params.yaml. The gripper switch is the only change
# a user makes to train a suction model (`dvc exp run -S gripper.name=suction_30mm` for the
# default-size run): objects, labels (analytic seal test), kappa, models and evaluation follow.
gripper:
  name: suction_30mm
sampler:
  n_grasps: 200               # the seal test is analytic (~400 grasps/s): more grasps cost little
