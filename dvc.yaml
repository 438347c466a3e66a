# The pipeline DAG. Every data path appears here once, in `cmd`, mirrored in deps/outs.
# Except the `--timings reports/*/timings.json` files: wall-clock measurements of a run, not
# artefacts. They are neither outputs nor metrics, so dvc.lock depends only on inputs and code
# and a fresh clone reproduces it exactly (git-ignored; the README says which command measures what).
# Hyperparameters live in params.yaml, one section per stage (+ shared: gripper, sampler, sim).
# The training stages start with ${launch.train} (launch.yaml: python, or torchrun for DDP).
vars:
  - launch.yaml
stages:
  objects:
    cmd: python -m stages.objects --params params.yaml --out data/objects
    deps:
      - src/opengraspgen/__init__.py
      - src/opengraspgen/bounds.py
      - src/opengraspgen/cli.py
      - src/opengraspgen/config.py
      - src/opengraspgen/grippers/__init__.py
      - src/opengraspgen/grippers/description.py
      - src/opengraspgen/grippers/user_hand.py
      - src/opengraspgen/grippers/user_mjcf.py
      - src/opengraspgen/grippers/user_model.py
      - src/opengraspgen/io.py
      - src/opengraspgen/objects
      - src/opengraspgen/provenance.py
      - src/opengraspgen/se3.py
      - stages/objects.py
    params:
      - objects
      - gripper
    outs:
      - data/objects

  decompose:
    cmd: >-
      python -m stages.decompose --params params.yaml --objects data/objects
      --out data/decompose --cache-dir .cache/decompose --timings reports/decompose/timings.json
    deps:
      - src/opengraspgen/__init__.py
      - src/opengraspgen/bounds.py
      - src/opengraspgen/cli.py
      - src/opengraspgen/config.py
      - src/opengraspgen/executors.py
      - src/opengraspgen/io.py
      - src/opengraspgen/objects/__init__.py
      - src/opengraspgen/objects/manifest.py
      - src/opengraspgen/parts
      - src/opengraspgen/provenance.py
      - stages/decompose.py
      - data/objects
    params:
      - decompose
    outs:
      - data/decompose

  label:
    cmd: >-
      python -m stages.label --params params.yaml --objects data/objects --parts data/decompose
      --out data/label/shards --report data/label/report.json --timings reports/label/timings.json
    deps:
      - src/opengraspgen/__init__.py
      - src/opengraspgen/bounds.py
      - src/opengraspgen/cli.py
      - src/opengraspgen/config.py
      - src/opengraspgen/executors.py
      - src/opengraspgen/grippers
      - src/opengraspgen/io.py
      - src/opengraspgen/labels/__init__.py
      - src/opengraspgen/labels/label.py
      - src/opengraspgen/labels/sampler.py
      - src/opengraspgen/labels/simulate.py
      - src/opengraspgen/labels/suction.py
      - src/opengraspgen/objects/__init__.py
      - src/opengraspgen/objects/manifest.py
      - src/opengraspgen/outcomes.py
      - src/opengraspgen/parts/__init__.py
      - src/opengraspgen/parts/format.py
      - src/opengraspgen/provenance.py
      - src/opengraspgen/se3.py
      - src/opengraspgen/shards.py
      - src/opengraspgen/sim
      - stages/label.py
      - data/objects
      - data/decompose
    params:
      - gripper
      - sampler
      - sim
      - label
    outs:
      # persist: an interrupted `dvc repro` resumes from the finished shards (the stage checks
      # each shard's resume key and relabels anything stale).
      - data/label/shards:
          persist: true
      - data/label/report.json

  kappa:
    cmd: >-
      python -m stages.kappa --params params.yaml --objects ${data.objects} --shards ${data.offline_shards}
      --out reports/kappa/kappa.json
    deps:
      - src/opengraspgen/__init__.py
      - src/opengraspgen/bounds.py
      - src/opengraspgen/cli.py
      - src/opengraspgen/config.py
      - src/opengraspgen/io.py
      - src/opengraspgen/labels/__init__.py
      - src/opengraspgen/labels/kappa.py
      - src/opengraspgen/objects/__init__.py
      - src/opengraspgen/objects/manifest.py
      - src/opengraspgen/outcomes.py
      - src/opengraspgen/provenance.py
      - src/opengraspgen/shards.py
      - stages/kappa.py
      - ${data.objects}
      - ${data.offline_shards}
    params:
      - kappa
      - data
    metrics:
      - reports/kappa/kappa.json:
          cache: false

  train_generator:
    cmd: >-
      ${launch.train} -m stages.train_generator --params params.yaml --objects ${data.objects} --shards ${data.offline_shards}
      --kappa reports/kappa/kappa.json --out data/train_generator --plots reports/train_generator/plots
      --metrics reports/train_generator/metrics.json --timings reports/train_generator/timings.json
    deps:
      - src/opengraspgen/__init__.py
      - src/opengraspgen/bounds.py
      - src/opengraspgen/cli.py
      - src/opengraspgen/config.py
      - src/opengraspgen/distributed.py
      - src/opengraspgen/grippers/__init__.py
      - src/opengraspgen/grippers/description.py
      - src/opengraspgen/grippers/user_hand.py
      - src/opengraspgen/grippers/user_mjcf.py
      - src/opengraspgen/grippers/user_model.py
      - src/opengraspgen/io.py
      - src/opengraspgen/learning/__init__.py
      - src/opengraspgen/learning/dataset.py
      - src/opengraspgen/learning/sampling.py
      - src/opengraspgen/learning/train_generator.py
      - src/opengraspgen/learning/training.py
      - src/opengraspgen/learning/views.py
      - src/opengraspgen/metrics
      - src/opengraspgen/model/__init__.py
      - src/opengraspgen/model/checkpoint.py
      - src/opengraspgen/model/encoders.py
      - src/opengraspgen/model/generator.py
      - src/opengraspgen/model/local_geometry.py
      - src/opengraspgen/model/pointnet2.py
      - src/opengraspgen/model/ptv3.py
      - src/opengraspgen/model/schedule.py
      - src/opengraspgen/model/state.py
      - src/opengraspgen/objects/__init__.py
      - src/opengraspgen/objects/manifest.py
      - src/opengraspgen/outcomes.py
      - src/opengraspgen/plots.py
      - src/opengraspgen/pointcloud.py
      - src/opengraspgen/provenance.py
      - src/opengraspgen/se3.py
      - src/opengraspgen/shards.py
      - stages/train_generator.py
      - ${data.objects}
      - ${data.offline_shards}
      - reports/kappa/kappa.json
    params:
      - train_generator
      - data
      - clouds
      - gripper
    outs:
      - data/train_generator
    metrics:
      - reports/train_generator/metrics.json:
          cache: false
    plots:
      - reports/train_generator/plots:
          cache: false

  sample_on_generator:
    cmd: >-
      python -m stages.sample_on_generator --params params.yaml --objects ${data.objects}
      --generator data/train_generator --out data/sample_on_generator/shards
      --report data/sample_on_generator/report.json
    deps:
      - src/opengraspgen/__init__.py
      - src/opengraspgen/bounds.py
      - src/opengraspgen/cli.py
      - src/opengraspgen/config.py
      - src/opengraspgen/distributed.py
      - src/opengraspgen/grippers/__init__.py
      - src/opengraspgen/grippers/description.py
      - src/opengraspgen/grippers/user_hand.py
      - src/opengraspgen/grippers/user_mjcf.py
      - src/opengraspgen/grippers/user_model.py
      - src/opengraspgen/io.py
      - src/opengraspgen/learning/__init__.py
      - src/opengraspgen/learning/dataset.py
      - src/opengraspgen/learning/sample_on_generator.py
      - src/opengraspgen/learning/sampling.py
      - src/opengraspgen/learning/views.py
      - src/opengraspgen/model/__init__.py
      - src/opengraspgen/model/checkpoint.py
      - src/opengraspgen/model/encoders.py
      - src/opengraspgen/model/generator.py
      - src/opengraspgen/model/local_geometry.py
      - src/opengraspgen/model/pointnet2.py
      - src/opengraspgen/model/ptv3.py
      - src/opengraspgen/model/schedule.py
      - src/opengraspgen/model/state.py
      - src/opengraspgen/objects/__init__.py
      - src/opengraspgen/objects/manifest.py
      - src/opengraspgen/outcomes.py
      - src/opengraspgen/pointcloud.py
      - src/opengraspgen/provenance.py
      - src/opengraspgen/se3.py
      - src/opengraspgen/shards.py
      - src/opengraspgen/sim
      - stages/sample_on_generator.py
      - ${data.objects}
      - data/train_generator
    params:
      - sample_on_generator
      - data
      - clouds
      - gripper
      - sim
    outs:
      - data/sample_on_generator/shards
      - data/sample_on_generator/report.json

  resimulate:
    cmd: >-
      python -m stages.resimulate --params params.yaml --objects ${data.objects} --parts ${data.parts}
      --grasps data/sample_on_generator/shards --offline ${data.offline_shards} --out data/resimulate/shards
      --report data/resimulate/report.json --timings reports/resimulate/timings.json
    deps:
      - src/opengraspgen/__init__.py
      - src/opengraspgen/bounds.py
      - src/opengraspgen/cli.py
      - src/opengraspgen/config.py
      - src/opengraspgen/executors.py
      - src/opengraspgen/grippers
      - src/opengraspgen/io.py
      - src/opengraspgen/labels/__init__.py
      - src/opengraspgen/labels/sampler.py
      - src/opengraspgen/labels/simulate.py
      - src/opengraspgen/labels/suction.py
      - src/opengraspgen/learning/__init__.py
      - src/opengraspgen/learning/resimulate.py
      - src/opengraspgen/objects/__init__.py
      - src/opengraspgen/objects/manifest.py
      - src/opengraspgen/outcomes.py
      - src/opengraspgen/parts/__init__.py
      - src/opengraspgen/parts/format.py
      - src/opengraspgen/provenance.py
      - src/opengraspgen/se3.py
      - src/opengraspgen/shards.py
      - src/opengraspgen/sim
      - stages/resimulate.py
      - ${data.objects}
      - ${data.parts}
      - data/sample_on_generator/shards
      - ${data.offline_shards}
    params:
      - resimulate
      - data
      - sim
      - gripper
      - sampler
    outs:
      - data/resimulate/shards:
          persist: true
      - data/resimulate/report.json

  train_discriminator_on_generator:
    cmd: >-
      ${launch.train} -m stages.train_discriminator --variant on_generator --params params.yaml --objects ${data.objects}
      --offline ${data.offline_shards} --on-generator data/resimulate/shards --generator data/train_generator
      --out data/train_discriminator/on_generator --plots reports/train_discriminator/on_generator/plots
      --metrics reports/train_discriminator/on_generator/metrics.json --timings reports/train_discriminator/on_generator/timings.json
    deps:
      - src/opengraspgen/__init__.py
      - src/opengraspgen/bounds.py
      - src/opengraspgen/cli.py
      - src/opengraspgen/config.py
      - src/opengraspgen/distributed.py
      - src/opengraspgen/grippers/__init__.py
      - src/opengraspgen/grippers/description.py
      - src/opengraspgen/grippers/user_hand.py
      - src/opengraspgen/grippers/user_mjcf.py
      - src/opengraspgen/grippers/user_model.py
      - src/opengraspgen/io.py
      - src/opengraspgen/learning/__init__.py
      - src/opengraspgen/learning/dataset.py
      - src/opengraspgen/learning/train_discriminator.py
      - src/opengraspgen/learning/training.py
      - src/opengraspgen/learning/views.py
      - src/opengraspgen/model
      - src/opengraspgen/objects/__init__.py
      - src/opengraspgen/objects/manifest.py
      - src/opengraspgen/outcomes.py
      - src/opengraspgen/plots.py
      - src/opengraspgen/pointcloud.py
      - src/opengraspgen/provenance.py
      - src/opengraspgen/se3.py
      - src/opengraspgen/shards.py
      - stages/train_discriminator.py
      - ${data.objects}
      - ${data.offline_shards}
      - data/resimulate/shards
      - data/train_generator
    params:
      - train_discriminator
      - data
      - clouds
      - gripper
    outs:
      - data/train_discriminator/on_generator
    metrics:
      - reports/train_discriminator/on_generator/metrics.json:
          cache: false
    plots:
      - reports/train_discriminator/on_generator/plots:
          cache: false

  train_discriminator_offline:
    cmd: >-
      ${launch.train} -m stages.train_discriminator --variant offline --params params.yaml --objects ${data.objects}
      --offline ${data.offline_shards} --generator data/train_generator
      --out data/train_discriminator/offline --plots reports/train_discriminator/offline/plots
      --metrics reports/train_discriminator/offline/metrics.json --timings reports/train_discriminator/offline/timings.json
    deps:
      - src/opengraspgen/__init__.py
      - src/opengraspgen/bounds.py
      - src/opengraspgen/cli.py
      - src/opengraspgen/config.py
      - src/opengraspgen/distributed.py
      - src/opengraspgen/grippers/__init__.py
      - src/opengraspgen/grippers/description.py
      - src/opengraspgen/grippers/user_hand.py
      - src/opengraspgen/grippers/user_mjcf.py
      - src/opengraspgen/grippers/user_model.py
      - src/opengraspgen/io.py
      - src/opengraspgen/learning/__init__.py
      - src/opengraspgen/learning/dataset.py
      - src/opengraspgen/learning/train_discriminator.py
      - src/opengraspgen/learning/training.py
      - src/opengraspgen/learning/views.py
      - src/opengraspgen/model
      - src/opengraspgen/objects/__init__.py
      - src/opengraspgen/objects/manifest.py
      - src/opengraspgen/outcomes.py
      - src/opengraspgen/plots.py
      - src/opengraspgen/pointcloud.py
      - src/opengraspgen/provenance.py
      - src/opengraspgen/se3.py
      - src/opengraspgen/shards.py
      - stages/train_discriminator.py
      - ${data.objects}
      - ${data.offline_shards}
      - data/train_generator
    params:
      - train_discriminator
      - data
      - clouds
      - gripper
    outs:
      - data/train_discriminator/offline
    metrics:
      - reports/train_discriminator/offline/metrics.json:
          cache: false
    plots:
      - reports/train_discriminator/offline/plots:
          cache: false

  # The evaluation, step by step (docs/design.md §14): sample the generator on the test objects
  # and on a sample of the training objects, refine every grasp against its cloud, shake-test
  # both with the resimulate stage itself, then rank and score. A variant of the evaluation is a
  # params change: DVC reruns from the step it touches (`dvc exp run -S evaluate.noise_scale=0.25`).
  evaluate_sample:
    foreach: [test, fit, table]
    do:
      cmd: >-
        python -m stages.evaluate_sample --params params.yaml --group ${item} --objects ${data.objects}
        --offline ${data.offline_shards} --generator data/train_generator
        --out data/evaluate/${item}/generated
      deps:
        - src/opengraspgen/__init__.py
        - src/opengraspgen/bounds.py
        - src/opengraspgen/cli.py
        - src/opengraspgen/config.py
        - src/opengraspgen/deploy/__init__.py
        - src/opengraspgen/deploy/align.py
        - src/opengraspgen/deploy/cloud_filter.py
        - src/opengraspgen/deploy/refine.py
        - src/opengraspgen/deploy/scene.py
        - src/opengraspgen/distributed.py
        - src/opengraspgen/evaluation
        - src/opengraspgen/grippers
        - src/opengraspgen/io.py
        - src/opengraspgen/labels/__init__.py
        - src/opengraspgen/labels/floors.py
        - src/opengraspgen/labels/sampler.py
        - src/opengraspgen/learning/__init__.py
        - src/opengraspgen/learning/dataset.py
        - src/opengraspgen/learning/sample_on_generator.py
        - src/opengraspgen/learning/sampling.py
        - src/opengraspgen/learning/views.py
        - src/opengraspgen/metrics
        - src/opengraspgen/model
        - src/opengraspgen/objects/__init__.py
        - src/opengraspgen/objects/manifest.py
        - src/opengraspgen/outcomes.py
        - src/opengraspgen/pointcloud.py
        - src/opengraspgen/provenance.py
        - src/opengraspgen/se3.py
        - src/opengraspgen/shards.py
        - src/opengraspgen/sim
        - stages/evaluate_sample.py
        - ${data.objects}
        - ${data.offline_shards}
        - data/train_generator
      params:
        - evaluate
        - data
        - clouds
        - gripper
        - sim
      outs:
        - data/evaluate/${item}/generated

  evaluate_refine:
    foreach: [test, fit]
    do:
      cmd: >-
        python -m stages.evaluate_refine --params params.yaml --group ${item} --objects ${data.objects}
        --offline ${data.offline_shards} --generator data/train_generator
        --grasps data/evaluate/${item}/generated --out data/evaluate/${item}/refined/generated
        --report data/evaluate/${item}/refined/report.json
      deps:
        - src/opengraspgen/__init__.py
        - src/opengraspgen/bounds.py
        - src/opengraspgen/cli.py
        - src/opengraspgen/config.py
        - src/opengraspgen/deploy/__init__.py
        - src/opengraspgen/deploy/align.py
        - src/opengraspgen/deploy/cloud_filter.py
        - src/opengraspgen/deploy/refine.py
        - src/opengraspgen/deploy/scene.py
        - src/opengraspgen/distributed.py
        - src/opengraspgen/evaluation
        - src/opengraspgen/grippers
        - src/opengraspgen/io.py
        - src/opengraspgen/labels/__init__.py
        - src/opengraspgen/labels/floors.py
        - src/opengraspgen/labels/sampler.py
        - src/opengraspgen/learning/__init__.py
        - src/opengraspgen/learning/dataset.py
        - src/opengraspgen/learning/sample_on_generator.py
        - src/opengraspgen/learning/sampling.py
        - src/opengraspgen/learning/views.py
        - src/opengraspgen/metrics
        - src/opengraspgen/model
        - src/opengraspgen/objects/__init__.py
        - src/opengraspgen/objects/manifest.py
        - src/opengraspgen/outcomes.py
        - src/opengraspgen/pointcloud.py
        - src/opengraspgen/provenance.py
        - src/opengraspgen/se3.py
        - src/opengraspgen/shards.py
        - src/opengraspgen/sim
        - stages/evaluate_refine.py
        - ${data.objects}
        - ${data.offline_shards}
        - data/train_generator
        - data/evaluate/${item}/generated
      params:
        - evaluate
        - data
        - clouds
        - gripper
      outs:
        - data/evaluate/${item}/refined/generated
        - data/evaluate/${item}/refined/report.json

  evaluate_baseline:
    cmd: >-
      python -m stages.evaluate_baseline --params params.yaml --objects ${data.objects}
      --offline ${data.offline_shards} --generator data/train_generator
      --out data/evaluate/test/baseline/generated --report data/evaluate/test/baseline/report.json
    deps:
      - src/opengraspgen/__init__.py
      - src/opengraspgen/bounds.py
      - src/opengraspgen/cli.py
      - src/opengraspgen/config.py
      - src/opengraspgen/deploy/__init__.py
      - src/opengraspgen/deploy/align.py
      - src/opengraspgen/deploy/cloud_filter.py
      - src/opengraspgen/deploy/refine.py
      - src/opengraspgen/deploy/scene.py
      - src/opengraspgen/distributed.py
      - src/opengraspgen/evaluation
      - src/opengraspgen/grippers
      - src/opengraspgen/io.py
      - src/opengraspgen/labels/__init__.py
      - src/opengraspgen/labels/floors.py
      - src/opengraspgen/labels/sampler.py
      - src/opengraspgen/learning/__init__.py
      - src/opengraspgen/learning/dataset.py
      - src/opengraspgen/learning/sample_on_generator.py
      - src/opengraspgen/learning/sampling.py
      - src/opengraspgen/learning/views.py
      - src/opengraspgen/metrics
      - src/opengraspgen/model
      - src/opengraspgen/objects/__init__.py
      - src/opengraspgen/objects/manifest.py
      - src/opengraspgen/outcomes.py
      - src/opengraspgen/pointcloud.py
      - src/opengraspgen/provenance.py
      - src/opengraspgen/se3.py
      - src/opengraspgen/shards.py
      - src/opengraspgen/sim
      - stages/evaluate_baseline.py
      - ${data.objects}
      - ${data.offline_shards}
      - data/train_generator
    params:
      - evaluate
      - data
      - clouds
      - gripper
      - sim
      - sampler
    outs:
      - data/evaluate/test/baseline/generated
      - data/evaluate/test/baseline/report.json

  evaluate_simulate:
    foreach:
      test: test
      test_refined: test/refined
      fit: fit
      fit_refined: fit/refined
      test_baseline: test/baseline
      table: table
    do:
      cmd: >-
        python -m stages.resimulate --params params.yaml --objects ${data.objects} --parts ${data.parts}
        --grasps data/evaluate/${item}/generated --offline ${data.offline_shards}
        --out data/evaluate/${item}/simulated --report data/evaluate/${item}/simulation.json
        --timings reports/evaluate/simulate/${key}/timings.json
      deps:
        - src/opengraspgen/__init__.py
        - src/opengraspgen/bounds.py
        - src/opengraspgen/cli.py
        - src/opengraspgen/config.py
        - src/opengraspgen/executors.py
        - src/opengraspgen/grippers
        - src/opengraspgen/io.py
        - src/opengraspgen/labels/__init__.py
        - src/opengraspgen/labels/sampler.py
        - src/opengraspgen/labels/simulate.py
        - src/opengraspgen/labels/suction.py
        - src/opengraspgen/learning/__init__.py
        - src/opengraspgen/learning/resimulate.py
        - src/opengraspgen/objects/__init__.py
        - src/opengraspgen/objects/manifest.py
        - src/opengraspgen/outcomes.py
        - src/opengraspgen/parts/__init__.py
        - src/opengraspgen/parts/format.py
        - src/opengraspgen/provenance.py
        - src/opengraspgen/se3.py
        - src/opengraspgen/shards.py
        - src/opengraspgen/sim
        - stages/resimulate.py
        - ${data.objects}
        - ${data.parts}
        - ${data.offline_shards}
        - data/evaluate/${item}/generated
      params:
        - resimulate
        - data
        - gripper
        - sim
        - sampler
      outs:
        - data/evaluate/${item}/simulated
        - data/evaluate/${item}/simulation.json

  evaluate:
    cmd: >-
      python -m stages.evaluate --params params.yaml --objects ${data.objects}
      --offline ${data.offline_shards} --generator data/train_generator
      --disc-on-generator data/train_discriminator/on_generator --disc-offline data/train_discriminator/offline
      --evaluation data/evaluate --report data/evaluate/report.json
      --metrics reports/evaluate/metrics.json --curves reports/evaluate/curves
    deps:
      - src/opengraspgen/__init__.py
      - src/opengraspgen/bounds.py
      - src/opengraspgen/cli.py
      - src/opengraspgen/config.py
      - src/opengraspgen/deploy/__init__.py
      - src/opengraspgen/deploy/align.py
      - src/opengraspgen/deploy/cloud_filter.py
      - src/opengraspgen/deploy/refine.py
      - src/opengraspgen/deploy/scene.py
      - src/opengraspgen/distributed.py
      - src/opengraspgen/evaluation
      - src/opengraspgen/grippers
      - src/opengraspgen/io.py
      - src/opengraspgen/labels/__init__.py
      - src/opengraspgen/labels/floors.py
      - src/opengraspgen/labels/sampler.py
      - src/opengraspgen/learning/__init__.py
      - src/opengraspgen/learning/dataset.py
      - src/opengraspgen/learning/sample_on_generator.py
      - src/opengraspgen/learning/sampling.py
      - src/opengraspgen/learning/views.py
      - src/opengraspgen/metrics
      - src/opengraspgen/model
      - src/opengraspgen/objects/__init__.py
      - src/opengraspgen/objects/manifest.py
      - src/opengraspgen/outcomes.py
      - src/opengraspgen/pointcloud.py
      - src/opengraspgen/provenance.py
      - src/opengraspgen/se3.py
      - src/opengraspgen/shards.py
      - src/opengraspgen/sim
      - stages/evaluate.py
      - ${data.objects}
      - ${data.offline_shards}
      - data/train_generator
      - data/train_discriminator/on_generator
      - data/train_discriminator/offline
      - data/evaluate/test/generated
      - data/evaluate/test/simulated
      - data/evaluate/test/simulation.json
      - data/evaluate/test/refined/report.json
      - data/evaluate/test/refined/simulated
      - data/evaluate/test/refined/simulation.json
      - data/evaluate/fit/generated
      - data/evaluate/fit/simulated
      - data/evaluate/fit/simulation.json
      - data/evaluate/fit/refined/report.json
      - data/evaluate/fit/refined/simulated
      - data/evaluate/fit/refined/simulation.json
      - data/evaluate/test/baseline/report.json
      - data/evaluate/test/baseline/simulated
      - data/evaluate/test/baseline/simulation.json
      - data/evaluate/table/generated
      - data/evaluate/table/simulated
      - data/evaluate/table/simulation.json
    params:
      - evaluate
      - data
      - clouds
      - gripper
    outs:
      - data/evaluate/report.json
      - reports/evaluate/curves:
          cache: false
    metrics:
      - reports/evaluate/metrics.json:
          cache: false

plots:
  - precision_coverage:
      template: linear
      x: coverage
      y:
        reports/evaluate/curves/on_generator.json: precision
        reports/evaluate/curves/offline.json: precision
        reports/evaluate/curves/no_discriminator.json: precision
        reports/evaluate/curves/random.json: precision
        reports/evaluate/curves/oracle.json: precision
      title: Precision-coverage on held-out objects (simulated)
  - generator_loss:
      x: step
      y:
        reports/train_generator/plots/loss.csv: loss
  - generator_validation:
      x: step
      y:
        reports/train_generator/plots/val.csv: [val_coverage, val_trans_err_m, val_rot_err_rad]
  - discriminator_loss:
      x: step
      y:
        reports/train_discriminator/on_generator/plots/loss.csv: loss
        reports/train_discriminator/offline/plots/loss.csv: loss
  - discriminator_validation:
      x: step
      y:
        reports/train_discriminator/on_generator/plots/val.csv: val_auc
        reports/train_discriminator/offline/plots/val.csv: val_auc
