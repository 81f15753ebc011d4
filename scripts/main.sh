#!/usr/bin/env bash
# The main job: set up (idempotent), check the machine, then a short run on PickCube-v1.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export PATH="$PWD/.venv/bin:$PATH"
lgrl doctor
lgrl rollout PickCube-v1 --policy random --episodes 4 "$@"
