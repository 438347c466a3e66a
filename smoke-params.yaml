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
clouds:
  num_points: 512
  image_size: 128
train_generator:
  steps: 40
  batch_objects: 4
  grasps_per_object: 16
  val_every: 20
  val_grasps: 32
  log_every: 10
  warmup_steps: 5
  partial_views: 1
  model:
    hidden: 64
    n_res_blocks: 1
    encoder:
      pointnet2:
        npoints: [128, 32]
        nsamples: [16, 32]
        mlps: [[32, 32, 64], [64, 64, 128]]
        global_mlp: [128, 256]
        out_dim: 128
sample_on_generator:
  grasps_per_cloud: 16
resimulate:
  workers: 2
train_discriminator:
  steps: 60
  batch_grasps: 256
  embed_views: 4
  hidden: 64
  val_every: 30
  log_every: 10
  warmup_steps: 5
evaluate:
  grasps_per_cloud: 24
  fit_objects: 2
  bootstrap: 200
  workers: 2
