#!/usr/bin/env bash
# The tutorial end to end on a small case (docs/tutorial.md); CI runs it.
# Usage: bash examples/tutorial/run.sh   (from the repository root, with .venv created)
set -euo pipefail
PY=${PY:-.venv/bin/python}
WORK=$(mktemp -d -t opengraspgen-tutorial-XXXX)
trap 'rm -rf "$WORK"' EXIT

# 1. your objects: a folder of meshes (here in mm) and your gripper description
$PY examples/tutorial/make_meshes.py "$WORK/my_meshes"
cp examples/tutorial/my_gripper.yaml "$WORK/my_gripper.yaml"

# 2. the overrides of params.yaml: only your objects, your gripper, small sizes
sed -e "s#@MESHES@#$WORK/my_meshes#" -e "s#@GRIPPER@#$WORK/my_gripper.yaml#" \
    examples/tutorial/params-overrides.yaml > "$WORK/overrides.yaml"

# 3. the whole DAG (objects -> decompose -> label -> kappa -> generator -> on-generator loop ->
#    discriminators -> evaluate) with DVC, in a workspace kept for step 4
$PY -m opengraspgen.pipeline.smoke --repo . --overrides "$WORK/overrides.yaml" --keep | tee "$WORK/run.log"
WS=$(sed -n 's/^workspace: //p' "$WORK/run.log" | tail -1)
trap 'rm -rf "$WORK" "$WS"' EXIT

# 4. grasps for one of your meshes with the model you just trained (input in mm: --scale 0.001)
$PY -m opengraspgen.deploy.infer "$WORK/my_meshes/can.obj" --scale 0.001 --out "$WORK/infer" \
    --generator "$WS/data/train_generator" --discriminator "$WS/data/train_discriminator/on_generator" \
    --gripper "$WORK/my_gripper.yaml" --samples 64 --top-k 10
test -s "$WORK/infer/grasps.json" && test -s "$WORK/infer/grasps.png"
echo "tutorial: OK"
