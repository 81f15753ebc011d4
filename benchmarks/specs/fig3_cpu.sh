#!/usr/bin/env bash
# The Fig. 3 comparison at the CPU budgets of issue 19 (Pick 30k, Stack 50k, Peg 200k env steps),
# in five parts, each its own resumable benchmark folder under OUT_DIR: run two parts at a time on
# a 2-core machine (one per shell, OMP_NUM_THREADS=1), and the same command again to resume. A part
# running alone can give its learner both cores: LEARNER_THREADS=2 (114 vs 213 ms per RLPD env
# step on this machine, benchmarks/rlpd_update_time.py; a resume may change it).
#
#   bash benchmarks/specs/fig3_cpu.sh OUT_DIR lgrl|baselines|rlpd|peg|pick-long|baselines-long
#
# - lgrl:      LLM-only and LGRL-TD3, both plan sets, 3 seeds, on PickCube and StackCube.
# - baselines: the from-scratch baselines, 1 seed, on PickCube and StackCube (they use no plan:
#              one run per task, shown beside each plan set).
# - rlpd:      RLPD on 10 and on 100 demonstrations, 1 seed, on PickCube and StackCube (its critic
#              ensemble makes it the slowest part: 2-10 env steps/s on one core).
# - peg:       LLM-only and LGRL-TD3 with the GPT-4o PegInsertionSide plan, 3 seeds (the paper's
#              baselines need >= 1M steps there: benchmarks/specs/fig3_gpu.sh).
# - pick-long: RLPD-100 on PickCube to 200k env steps, its rows under benchmarks/results/fig3-long
#              (a longer budget than the figure's). (SAC with the dense reward to 500k, the
#              budget of ManiSkill's own SAC baseline, is benchmarks/sac_dense_pickcube.py.)
# - baselines-long: the TD3 baselines (dense, Text2Reward, sparse) on PickCube to the same 200k,
#              rows under benchmarks/results/fig3-long (2-2.5 h each on one core).
#
# One episode length per task for every method of a figure, long enough for the motion-planned
# demonstrations RLPD learns from (PickCube's take 47-84 steps, StackCube's 90-115; the bench keeps
# only demos that fit). Every finished run is recorded as a row under benchmarks/results/fig3.
set -euo pipefail
usage="usage: fig3_cpu.sh OUT_DIR lgrl|baselines|rlpd|peg|pick-long|baselines-long"
out=${1:?$usage}
part=${2:?$usage}
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
export OMP_NUM_THREADS=${OMP_NUM_THREADS:-1}
lgrl="$repo/.venv/bin/lgrl"
rows="$repo/benchmarks/results"
threads=(--learner-threads "${LEARNER_THREADS:-1}")
common=(--num-envs 1 --record "$rows/fig3" "${threads[@]}")
figure=(--tasks PickCube-v1 StackCube-v1 --plan-sets gpt4o reference
  --steps-per-task PickCube-v1=30000 StackCube-v1=50000
  --episode-steps PickCube-v1=100 StackCube-v1=120)
long=(--tasks PickCube-v1 --plan-sets gpt4o reference --steps 200000
  --episode-steps PickCube-v1=100 --eval-every 20000 --seeds 0 --num-envs 1
  --record "$rows/fig3-long" "${threads[@]}")
case "$part" in
  lgrl)
    exec "$lgrl" bench sample-efficiency "${figure[@]}" --methods llm-only lgrl-td3 \
      --seeds 0 1 2 --out "$out/fig3-lgrl" "${common[@]}" ;;
  baselines)
    exec "$lgrl" bench sample-efficiency "${figure[@]}" \
      --methods td3-sparse td3-dense sac-dense text2reward-td3 \
      --seeds 0 --out "$out/fig3-baselines" "${common[@]}" ;;
  rlpd)
    exec "$lgrl" bench sample-efficiency "${figure[@]}" --methods rlpd-10 rlpd-100 \
      --seeds 0 --out "$out/fig3-rlpd" "${common[@]}" ;;
  peg)
    exec "$lgrl" bench sample-efficiency --tasks PegInsertionSide-v1 --plan-sets gpt4o \
      --methods llm-only lgrl-td3 --steps 200000 --seeds 0 1 2 \
      --out "$out/fig3-peg" "${common[@]}" ;;
  pick-long)
    exec "$lgrl" bench sample-efficiency "${long[@]}" --methods rlpd-100 \
      --out "$out/fig3-pick-long" ;;
  baselines-long)
    exec "$lgrl" bench sample-efficiency "${long[@]}" \
      --methods td3-dense text2reward-td3 td3-sparse --out "$out/fig3-baselines-long" ;;
  *)
    echo "fig3_cpu.sh: unknown part '$part'; choose lgrl, baselines, rlpd, peg, pick-long or baselines-long" >&2
    exit 2 ;;
esac
