# `make smoke-test-distributed`: the smoke DAG on the scale recipe's two distributed paths (merged
# over smoke-params.yaml; the Makefile also starts the training stages with torchrun, 2 processes):
# labelling as Ray tasks on a private local Ray instance, training data-parallel (DDP, gloo on CPU).
label:
  executor: ray
  workers: 2
