#!/usr/bin/env bash
# fg_lstm_state A/B: R-MADDPG OWC + vc, seed 0, the grid cell's exact arguments (800K
# schedule, results/README.md) plus --fg-lstm-state true; compared with the archived
# grid5 cell simple_spread_rmaddpg_owc_vc_s0 (same seed, without the flag).
# $1 = the pid to wait for (a grid job holding the core)
wait_pid=$1
while kill -0 "$wait_pid" 2>/dev/null; do sleep 20; done
cd /work/wt_runs10 && . /work/main/scripts/env.sh
W=/work/wt_runs10/ros2_ws/src
export PYTHONPATH=$W/owc_policy:$W/owc_sim:$W/owc_hw:$W/owc_common:$PYTHONPATH OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1
N=simple_spread_rmaddpg_owc_vc_fgh_s0 R=/work/main/runs/ablation_fgh
python -m owc_policy.learning.train --task simple_spread --algo rmaddpg --comm owc --method vc \
  --steps 800000 --seed 0 --name $N --runs-dir $R --progress false --final-eval-episodes 0 \
  --n-agents 3 --log-every 20000 --eval-every 100000 --eval-episodes 500 --save-every 100000 \
  --fg-lstm-state true
python -m owc_policy.learning.evaluate --checkpoint $R/$N/checkpoint --episodes 10000 --progress false --out $R/$N/eval.json
python -m owc_policy.learning.evaluate --checkpoint $R/$N/checkpoint --episodes 10000 --vc-score belief --progress false --out $R/$N/eval_belief.json
