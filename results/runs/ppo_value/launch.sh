#!/usr/bin/env bash
# MARL-TRANS with MAPPO's state value (2026-12-24 #13, TrainConfig.ppo_value state with
# ppo_value_norm): simple_spread, 0.9M env steps for base and 0.8M for vc as in grid5, then a
# 10K-episode evaluation of the final checkpoint (eval.json; vc also eval_belief.json with
# --vc-score belief). Compared with the archived grid5 cells of the same seed, trained with the
# default value head (--ppo-value shared). Usage: launch.sh COMM METHOD SEED, from the
# repository root after `. scripts/env.sh` (one core: OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1).
# Its commands made `full base 0` and `full vc 0` (through an untracked copy of them), two at
# once, from a worktree of main at a681075, where state always normalised (these flags give
# the same numbers today); their small files are archived in results/runs/ppo_value/<name>.
[ $# -eq 3 ] || { echo "usage: $0 COMM METHOD SEED (e.g. full base 0), from the repo root" >&2
                  exit 2; }
TA="--log-every 20000 --eval-every 100000 --eval-episodes 500 --save-every 100000"
comm=$1 method=$2 seed=$3; d=runs/ppo_value
n=simple_spread_marl_trans_${comm}_${method}_s$seed
steps=$([ "$method" = vc ] && echo 800000 || echo 900000)
echo "=== $(date) start $n"
python -m owc_policy.learning.train --task simple_spread --algo marl_trans --comm $comm \
  --method $method --ppo-value state --ppo-value-norm true --steps $steps --seed $seed \
  --name $n --runs-dir $d --progress false --final-eval-episodes 0 $TA &&
python -m owc_policy.learning.evaluate --checkpoint $d/$n/checkpoint --episodes 10000 \
  --progress false --out $d/$n/eval.json &&
if [ "$method" = vc ]; then
  python -m owc_policy.learning.evaluate --checkpoint $d/$n/checkpoint --episodes 10000 \
    --vc-score belief --progress false --out $d/$n/eval_belief.json
fi
echo "=== $(date) end $n rc $?"
