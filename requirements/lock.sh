#!/usr/bin/env bash
# Regenerate requirements/lock.txt (what `make install` and CI install, with hashes) from
# pyproject.toml's ranges and the pins in requirements/lock.in. Run through `make lock`.
# torch and its CUDA-only dependencies are left out: `make install` installs torch on its own
# (TORCH_SPEC), so one lock serves the CPU build here and a CUDA build elsewhere.
set -euo pipefail
cd "$(dirname "$0")/.."
UV=${UV:-.venv/bin/uv}
common=(pyproject.toml --extra ray --extra dev -c requirements/lock.in
        --python-version 3.11 --python-platform x86_64-manylinux_2_28 -q)
plain=$(mktemp)
trap 'rm -f "$plain"' EXIT
"$UV" pip compile "${common[@]}" --no-header -o "$plain"
no_emit=()
for name in $(grep -oE '^(torch|triton|nvidia-[a-z0-9-]+|cuda-[a-z0-9-]+)==' "$plain" | tr -d '='); do
  no_emit+=(--no-emit-package "$name")
done
"$UV" pip compile "${common[@]}" --generate-hashes "${no_emit[@]}" \
  --custom-compile-command "make lock" -o requirements/lock.txt
echo "requirements/lock.txt: $(grep -cE '^[a-z0-9]' requirements/lock.txt) packages"
