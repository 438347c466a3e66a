# How dvc.yaml starts the three training stages (its `vars:`; `${launch.train} -m stages.<stage>`).
# Not a params file: how many processes train does not change what is trained. Under torchrun
# every process draws its slice of the same seeded global batch and DDP averages the gradients,
# so N processes end at the weights of one (tests/test_learning_stages.py: to 1e-4, 2 processes
# against 1). dvc.lock records the command this resolves to, so changing it reruns the training.
#   one process (the default):        train: python
#   DDP on 4 GPUs of one machine:      train: torchrun --standalone --nproc_per_node=4
#   DDP on 2 machines x 8 GPUs:        train: torchrun --nnodes=2 --nproc_per_node=8 --rdzv_backend=c10d --rdzv_endpoint=HOST:29500
# Set it for one run without editing: dvc exp run -S 'launch.yaml:launch.train=torchrun --standalone --nproc_per_node=4'
launch:
  train: python
