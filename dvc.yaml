# The pipeline DAG. Every data path appears here once, in `cmd`, mirrored in deps/outs.
# Hyperparameters live in params.yaml, one section per stage (+ shared: gripper, sampler, sim).
stages:
  objects:
    cmd: python -m stages.objects --params params.yaml --out data/objects
    deps:
      - stages/objects.py
      - src/opengraspgen/objects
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
      - stages/decompose.py
      - src/opengraspgen/decompose.py
      - src/opengraspgen/parts.py
      - src/opengraspgen/executors.py
      - data/objects
    params:
      - decompose
    outs:
      - data/decompose
    metrics:
      - reports/decompose/timings.json:
          cache: false

  label:
    cmd: >-
      python -m stages.label --params params.yaml --objects data/objects --parts data/decompose
      --out data/label/shards --report data/label/report.json --timings reports/label/timings.json
    deps:
      - stages/label.py
      - src/opengraspgen/label.py
      - src/opengraspgen/sampler.py
      - src/opengraspgen/gripper_geometry.py
      - src/opengraspgen/sim
      - src/opengraspgen/grippers
      - src/opengraspgen/shards.py
      - src/opengraspgen/executors.py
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
    metrics:
      - reports/label/timings.json:
          cache: false

  kappa:
    cmd: >-
      python -m stages.kappa --params params.yaml --objects data/objects --shards data/label/shards
      --out reports/kappa/kappa.json
    deps:
      - stages/kappa.py
      - src/opengraspgen/kappa.py
      - data/objects
      - data/label/shards
    params:
      - kappa
    metrics:
      - reports/kappa/kappa.json:
          cache: false
