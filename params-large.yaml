# A bigger run than the default 2-core one, for a GPU machine and a labelling cluster
# (docs/learning.md, "The scale recipe"). Merged over params.yaml: every key must exist there.
#   python -m opengraspgen.pipeline.overrides check params-large.yaml    # validate the merged params
#   python -m opengraspgen.pipeline.overrides exp-run params-large.yaml  # dvc exp run -n params-large -S ...
# Sizes follow GraspGen's data and network; the training lengths are a starting point, not a
# measured optimum (the default run's learning curve is in docs/learning.md).
objects:
  procedural:
    count: 10                 # 14 families x 10 objects
  ycb:
    max_objects: 0            # every accepted YCB object (68 for the Franka)
sampler:
  n_grasps: 2000              # ACRONYM / GraspGen: 2000 candidates per object
label:
  executor: ray               # Ray tasks instead of local processes (same code path, same shards)
  ray_address: ""             # "" = a private Ray on this machine; "auto" = the cluster `ray start` joined
train_generator:
  steps: 60000
  batch_objects: 32           # the global batch: 8 objects per GPU on 4 GPUs
  grasps_per_object: 500      # official
  val_every: 2000
  log_every: 100
  device: auto                # a GPU when there is one
  model:
    hidden: 1536              # official
    encoder:
      pointnet2:              # GraspGen-sized (params.yaml's comment: 1.0 s per 8 x 2048 points fwd+bwd on 2 CPU cores)
        nsamples: [32, 64]
        mlps: [[64, 64, 128], [128, 128, 256]]
        global_mlp: [256, 512, 1024]
sample_on_generator:
  grasps_per_cloud: 2000      # official: ~2000 per object
  device: auto
train_discriminator:
  steps: 20000
  batch_grasps: 4096
  hidden: 512
  val_every: 2000
  log_every: 100
  device: auto
evaluate:
  device: auto
