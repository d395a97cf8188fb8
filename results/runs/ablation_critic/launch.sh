#!/usr/bin/env bash
# critic_input A/B (2026-12-24 #11): MADDPG OWC base and + vc, seed 0, the grid cells' exact
# arguments (900K / 800K schedules, results/README.md) plus --critic-input features (the
# paper's critic on every agent's visual features); compared with the archived grid5 cells
# simple_spread_maddpg_owc_{base,vc}_s0 (same seed, state critic). Run from the repository
# root after `. scripts/env.sh`, one core each (OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1).
R=runs/ablation_critic
TA="--log-every 20000 --eval-every 100000 --eval-episodes 500 --save-every 100000"
for cell in "base 900000" "vc 800000"; do
  set -- $cell
  N=fc_owc_$1_s0
  python -m owc_policy.learning.train --task simple_spread --algo maddpg --comm owc --method $1 \
    --steps $2 --seed 0 --name $N --runs-dir $R --progress false --final-eval-episodes 0 \
    --n-agents 3 --critic-input features $TA
  python -m owc_policy.learning.evaluate --checkpoint $R/$N/checkpoint --episodes 10000 --progress false --out $R/$N/eval.json
  [ "$1" = vc ] && python -m owc_policy.learning.evaluate --checkpoint $R/$N/checkpoint --episodes 10000 --vc-score belief --progress false --out $R/$N/eval_belief.json
done
