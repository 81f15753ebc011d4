#!/usr/bin/env bash
# The main job: set up (idempotent), check the machine, then a short LGRL-TD3 training on
# PutBoxInCupboard-v1 that ends by printing the evaluation success and the path of the
# learning-curve plot. Of the plan's 2 grasps x 2 placements only one combination works, so the
# LLM-only policy (uniform over them) mostly fails; LGRL rises above it as the selector learns
# from the training episodes which grasp and which placement succeed (from about 5,000 env steps).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export PATH="$PWD/.venv/bin:$PATH"
lgrl doctor
lgrl train PutBoxInCupboard-v1 --algo td3 --steps 20000 --eval-every 5000 --out "runs/main-$(date +%Y%m%d-%H%M%S)" "$@"
