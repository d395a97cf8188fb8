#!/usr/bin/env bash
# explore_clipped A/B: DDPG vc, seed 0, the grid cell's exact arguments (800K schedule) plus
# --explore-clipped; compared with the archived cell's evaluations at the same env steps.
# $1 = comm, $2 = the pid to wait for (a grid job holding the core)
comm=$1 wait_pid=$2
while kill -0 "$wait_pid" 2>/dev/null; do sleep 20; done
cd /work/wt_runs2 && . /work/main/scripts/env.sh
W=/work/wt_runs2/ros2_ws/src
export PYTHONPATH=$W/owc_policy:$W/owc_sim:$W/owc_hw:$W/owc_common:$PYTHONPATH OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1
exec python -m owc_policy.learning.train --task simple_spread --algo ddpg --comm "$comm" --method vc \
  --steps 800000 --seed 0 --name "simple_spread_ddpg_${comm}_vc_ec_s0" --runs-dir /work/main/runs/ab_ec \
  --progress false --final-eval-episodes 0 --n-agents 3 --log-every 20000 --eval-every 100000 \
  --eval-episodes 500 --save-every 100000 --explore-clipped
