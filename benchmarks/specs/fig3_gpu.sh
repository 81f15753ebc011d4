#!/usr/bin/env bash
# The Fig. 3 comparison at GPU budgets: NOT RUN (no GPU was available to the project when it was
# written). It is the CPU figure's spec (docs/benchmarks.md) with the paper's budgets: 1M env
# steps per baseline run on every task (the paper: the baselines need >= 1M on PegInsertionSide),
# RLPD at the update-to-data ratio of its paper (20), 3 seeds, both plan sets, 256 envs per run on
# ManiSkill's GPU backend. Episode lengths are the ones the CPU figure uses (Pick 100, Stack 120),
# long enough for the motion-planned demonstrations (Pick 47-84 steps measured, Stack 90-115, Peg
# 113-185); the bench keeps only demos that fit. Baselines use no plan: one run per task and seed.
# Resumable: run the same command again.
#
#   bash benchmarks/specs/fig3_gpu.sh OUT_DIR
set -euo pipefail
out=${1:?usage: fig3_gpu.sh OUT_DIR}
exec lgrl bench sample-efficiency \
  --tasks PickCube-v1 StackCube-v1 PegInsertionSide-v1 \
  --plan-sets reference gpt4o \
  --methods llm-only lgrl-td3 td3-sparse td3-dense sac-dense text2reward-td3 rlpd-10 rlpd-100 \
  --steps 1000000 \
  --episode-steps PickCube-v1=100 StackCube-v1=120 PegInsertionSide-v1=200 \
  --seeds 0 1 2 \
  --utd 20 \
  --num-envs 256 \
  --backend gpu \
  --out "$out" \
  --record "$out/rows"
