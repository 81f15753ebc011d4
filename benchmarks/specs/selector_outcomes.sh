#!/usr/bin/env bash
# The affordance selector's outcomes rule against the paper's eq. 6-8 on plans whose working
# alternative is listed last: PutBoxInCupboard with 3 grasps x 2 placements and with 2 x 2 in
# reverse order (benchmarks/plans/), and PegInsertionSide with the GPT-4o plan (its second grasp,
# at Peg.near_head, never succeeds). Each run is an ordinary `lgrl train` into OUT/NAME-RULE-sSEED;
# the selector's per-alternative share of the training episodes and their success are the
# selector/chosen* and selector/success* columns of its metrics.csv and plots/affordances.png.
# Resumable: run the same command again (a finished run is skipped, a checkpointed one resumed).
#
#   bash benchmarks/specs/selector_outcomes.sh OUT_DIR [SEED ...]   (default seeds: 0 1 2)
#
# RUNS=peg-gpt4o (any of putbox-3x2, putbox-2x2-reversed, peg-gpt4o) runs only those, e.g. to
# train two of them at once on two cores from two shells.
set -euo pipefail
out=${1:?usage: selector_outcomes.sh OUT_DIR [SEED ...]}
shift
seeds=${*:-0 1 2}
runs=${RUNS:-putbox-3x2 putbox-2x2-reversed peg-gpt4o}
here="$(cd "$(dirname "$0")/../.." && pwd)"

train() {  # NAME RULE SEED lgrl-train-arguments...
  local dir="$out/$1-$2-s$3" rule=$2 seed=$3
  shift 3
  if [ -f "$dir/result.json" ]; then return; fi
  local resume=()
  if [ -f "$dir/checkpoints/last.pt" ]; then resume=(--resume); fi
  lgrl train "$@" --selector-rule "$rule" --seed "$seed" --eval-every 2500 \
    --checkpoint-every 2500 --video-episodes 0 --out "$dir" "${resume[@]}"
}

plan_of() {  # NAME -> the lgrl train arguments of its task and plan
  case $1 in
    putbox-3x2) echo "PutBoxInCupboard-v1 --steps 30000 --plan $here/benchmarks/plans/PutBoxInCupboard-3x2-side-last.json" ;;
    putbox-2x2-reversed) echo "PutBoxInCupboard-v1 --steps 30000 --plan $here/benchmarks/plans/PutBoxInCupboard-2x2-reversed.json" ;;
    peg-gpt4o) echo "PegInsertionSide-v1 --steps 50000 --plan-set gpt4o" ;;
    *) echo "selector_outcomes.sh: unknown run $1 in RUNS" >&2; exit 2 ;;
  esac
}

for seed in $seeds; do
  for name in $runs; do
    for rule in outcomes paper; do
      # shellcheck disable=SC2046  # the task and plan arguments split on purpose
      train "$name" "$rule" "$seed" $(plan_of "$name")
    done
  done
done
