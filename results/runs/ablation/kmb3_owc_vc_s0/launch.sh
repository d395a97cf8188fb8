#!/usr/bin/env bash
# km3 recipe trained with vc_score belief in the rollouts (and theta' of the critic targets)
cd /work/wt_runs12 && . /work/main/scripts/env.sh
W=/work/wt_runs12/ros2_ws/src
export PYTHONPATH=$W/owc_policy:$W/owc_sim:$W/owc_hw:$W/owc_common:$PYTHONPATH OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1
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
