#!/usr/bin/env bash
# The main job: set up (idempotent), check the machine, then a short LGRL-TD3 training on
# PickCube-v1 that ends by printing the evaluation success and the path of the learning-curve plot.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export PATH="$PWD/.venv/bin:$PATH"
lgrl doctor
lgrl train PickCube-v1 --algo td3 --steps 15000 --out "runs/main-$(date +%Y%m%d-%H%M%S)" "$@"
