#!/usr/bin/env bash
# The plan-error grid of the residual's checks at GPU budgets: NOT RUN (no GPU was available to
# the project when it was written). From the reference plans of PickCube, StackCube and
# PegInsertionSide, each cut to one alternative per step: every step's target or grasp point
# shifted by 1, 2, 4 and 6 cm along world x, y and z, turns of 10, 20 and 30 degrees about the
# approach axis where a transport aligns axes, releases 2 and 4 cm off; LLM-only and LGRL-TD3,
# 3 seeds, at the LGRL reference's episode lengths (30 / 40 / 75 control steps); 50k env steps
# on Pick and Stack, 100k on Peg; 256 envs per run on ManiSkill's GPU backend. Resumable: run the
# same command again. `lgrl bench report OUT_DIR/rows` prints the table, OUT_DIR/plan_errors.png
# is the figure.
#
#   bash benchmarks/specs/plan_errors_gpu.sh OUT_DIR
set -euo pipefail
out=${1:?usage: plan_errors_gpu.sh OUT_DIR}
exec lgrl bench plan-errors \
  --tasks PickCube-v1 StackCube-v1 PegInsertionSide-v1 \
  --plan-set reference \
  --methods llm-only lgrl-td3 \
  --steps-per-task PickCube-v1=50000 StackCube-v1=50000 PegInsertionSide-v1=100000 \
  --episode-steps PickCube-v1=30 StackCube-v1=40 PegInsertionSide-v1=75 \
  --seeds 0 1 2 \
  --num-envs 256 \
  --backend gpu \
  --out "$out" \
  --record "$out/rows"
