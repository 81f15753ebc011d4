#!/usr/bin/env bash
# The plan-error cells a 2-core CPU can train in hours (each 50k-step PickCube run takes about
# 20 to 30 minutes with a core of its own): PickCube's transport target shifted 4 and 6 cm along x, y and z, and
# the unchanged plan, LLM-only and LGRL-TD3 at the reference's 30-step episode, 3 seeds. The whole
# grid is benchmarks/specs/plan_errors_gpu.sh. Resumable; a second shell running the same command
# trains another run at the same time. Rows: benchmarks/results/plan-errors.
#
#   bash benchmarks/specs/plan_errors_cpu.sh OUT_DIR
set -euo pipefail
out=${1:?usage: plan_errors_cpu.sh OUT_DIR}
here="$(cd "$(dirname "$0")/../.." && pwd)"
exec lgrl bench plan-errors \
  --tasks PickCube-v1 \
  --plan-set reference \
  --kinds shift \
  --in-steps 2 \
  --shifts 0.04 0.06 \
  --methods llm-only lgrl-td3 \
  --steps 50000 \
  --episode-steps PickCube-v1=30 \
  --seeds 0 1 2 \
  --out "$out" \
  --record "$here/benchmarks/results/plan-errors"
