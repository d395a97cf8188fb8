#!/usr/bin/env bash
# Belief scoring in the rollouts (2026-12-24 #12): the km3 recipe (--g-label known_matching
# --vc-memory 3) trained with --vc-score belief, so the exploring search and the critic
# targets' theta' (the greedy candidate at t+1) score f's probabilities; then 10K-episode
# evaluations with belief (its own) and map scoring. Compared with the archived grid5 cell
# simple_spread_maddpg_owc_vc_km3_s0 (same seed, trained with map). Usage: launch.sh COMM SEED,
# from the repository root after `. scripts/env.sh` (one core: OMP_NUM_THREADS=1
# NUMBA_NUM_THREADS=1). It ran as `launch.sh owc 0`, from a worktree of main at 28ffca7.
[ $# -eq 2 ] || { echo "usage: $0 COMM SEED (e.g. owc 0), from the repository root" >&2; exit 2; }
TA="--log-every 20000 --eval-every 100000 --eval-episodes 500 --save-every 100000"
comm=$1 seed=$2; n=kmb3_${comm}_vc_s$seed; d=runs/ablation
echo "=== $(date) start $n"
python -m owc_policy.learning.train --task simple_spread --algo maddpg --comm $comm --method vc \
  --g-label known_matching --vc-memory 3 --vc-score belief --steps 800000 --seed $seed --name $n \
  --runs-dir $d --progress false --final-eval-episodes 0 $TA &&
python -m owc_policy.learning.evaluate --checkpoint $d/$n/checkpoint --episodes 10000 \
  --progress false --out $d/$n/eval_belief.json &&
python -m owc_policy.learning.evaluate --checkpoint $d/$n/checkpoint --episodes 10000 \
  --vc-score map --progress false --out $d/$n/eval_map.json
echo "=== $(date) end $n rc $?"
