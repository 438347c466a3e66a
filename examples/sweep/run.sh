#!/usr/bin/env bash
# A real `dvc exp` sweep (docs/experiments.md) on the smoke-size pipeline; CI runs it.
# It builds a git-backed workspace, runs the baseline, queues a 2-value sweep of the generator's
# translation schedule, runs the queue, and prints `dvc exp show` with the key metrics.
# Usage: bash examples/sweep/run.sh   (from the repository root, with .venv created)
set -euo pipefail
PY=${PY:-$PWD/.venv/bin/python}
WS=$(mktemp -d -t opengraspgen-sweep-XXXX)
trap 'rm -rf "$WS"' EXIT
$PY -c "import sys; from pathlib import Path; from opengraspgen.pipeline.smoke import make_workspace; \
make_workspace(Path('.').resolve(), [Path('smoke-params.yaml').resolve()], Path(sys.argv[1]), scm=True)" "$WS"
cd "$WS"
export PATH="$(dirname "$PY"):$PATH" PYTHONPATH="$WS" DVC_NO_ANALYTICS=1
GIT=(git -c user.name=opengraspgen -c user.email=opengraspgen@localhost)

dvc repro -q                                   # the baseline (data half + learning half)
"${GIT[@]}" add -A && "${GIT[@]}" commit -q -m baseline
# the sweep: each experiment reruns only the stages the changed param reaches (the learning half)
dvc exp run --queue -S 'train_generator.model.translation_schedule.kind=cosine,scaled_linear'
dvc queue start -j 1
# wait for the queue (status to a file: `grep -q` on a pipe would cut dvc off under pipefail)
for _ in $(seq 720); do
    dvc queue status > queue.txt 2>&1 || true
    grep -qE 'Queued|Running' queue.txt || break
    sleep 5
done
cat queue.txt
dvc queue stop || true
if grep -q Failed queue.txt; then dvc queue logs "$(awk '/Failed/{print $2; exit}' queue.txt)" || true; exit 1; fi
# the documented comparison (docs/experiments.md)
dvc exp show --no-pager --only-changed --md --keep 'auc/on_generator' --keep 'auc/offline' \
    --keep 'auc/no_discriminator' --keep 'precision_top10/on_generator' > /dev/null
# the same, checked: both experiments and the baseline carry the evaluation's metrics
dvc exp show --no-pager --json > exps.json
"$PY" - <<'PY'
import json
rows = []
for commit in json.load(open("exps.json")):
    for exp in [commit, *[e for x in commit.get("experiments") or [] for e in x.get("revs", [])]]:
        data = exp.get("data") or {}
        params = data.get("params", {}).get("params.yaml", {}).get("data", {})
        metrics = data.get("metrics", {}).get("reports/evaluate/metrics.json", {}).get("data", {})
        if not metrics:
            continue
        kind = params["train_generator"]["model"]["translation_schedule"]["kind"]
        rev = exp["rev"]
        rows.append((exp.get("name") or (rev[:7] if len(rev) == 40 else rev), kind, metrics["auc/on_generator"], metrics["auc/offline"],
                     metrics["auc/no_discriminator"], metrics["precision_top10/on_generator"]))
print("| experiment | translation schedule | AUC on-gen | AUC offline | AUC none | top-10 on-gen |")
print("|---|---|---|---|---|---|")
for r in rows:
    print("| " + " | ".join(str(v) for v in r) + " |")
kinds = sorted(r[1] for r in rows)
assert {"cosine", "scaled_linear"} <= set(kinds) and len(rows) >= 3, f"sweep incomplete: {rows}"
PY
echo "sweep: OK (tiny models: the numbers are not meaningful)"
