#!/usr/bin/env bash
# `make demo`: the sim-twin ROS 2 graph (3 robots, lockstep) runs simple_spread episodes with the
# shipped MADDPG vc checkpoints for comm owc, full and none and prints a Table II-style table
# (arrival rate at steps 20 and 10). Results: results/demo_<comm>.{jsonl,mcap,png}, results/demo_table.md.
#
#   scripts/demo.sh [EPISODES=10] [SEED=12345]      (OWC_DEMO_CHECKPOINT=DIR: one checkpoint for all)
set -euo pipefail
ROOT="$(cd "$(dirname "$0")/.." && pwd)"
EPISODES=${1:-10} SEED=${2:-12345}
set +u; . "$ROOT/scripts/env.sh"; set -u
find_ckpt() {  # the installed simple_spread maddpg vc checkpoint trained with comm $1
  python - "$1" <<'PY'
import json, os, sys
from pathlib import Path
want = sys.argv[1]
hits = []
for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(":"):
    root = Path(prefix) / "share" / "owc_policy" / "checkpoints"
    for cfg in sorted(root.glob("*/config.json")) if root.is_dir() else []:
        c = json.loads(cfg.read_text())["config"]
        if (c["task"], c["algo"], c["method"]) == ("simple_spread", "maddpg", "vc"):
            hits.append((c["comm"] != want, str(cfg.parent)))
print(sorted(hits)[0][1] if hits else "")
PY
}
TABLE="$ROOT/results/demo_table.md"
mkdir -p "$ROOT/results"
rows=()
for comm in owc full none; do
  ckpt=${OWC_DEMO_CHECKPOINT:-$(find_ckpt "$comm")}
  if [ -z "$ckpt" ]; then
    echo "demo: no shipped simple_spread MADDPG vc checkpoint under share/owc_policy/checkpoints" \
         "(run scripts/setup.sh after they are committed, or set OWC_DEMO_CHECKPOINT=DIR)" >&2
    exit 1
  fi
  echo "== comm $comm: $EPISODES episodes, checkpoint $ckpt"
  out=$("$ROOT/scripts/run_graph.sh" --checkpoint "$ckpt" --comm "$comm" --episodes "$EPISODES" \
        --seed "$SEED" --out "$ROOT/results/demo_$comm" --label "$comm" | tee /dev/stderr)
  rows+=("$(echo "$out" | grep "^| $comm |")")
done
{
  echo "# Demo: Table II columns from the sim-twin ROS 2 graph"
  echo
  echo "Command: \`make demo\` (= \`scripts/demo.sh $EPISODES $SEED\`): 3 robots, simple_spread, lockstep,"
  echo "episodes = env k of \`evaluate(..., episodes=$EPISODES, batch_size=$EPISODES, seed=$SEED)\`. +- = 95% interval."
  echo "Trajectories: results/demo_<comm>.png; recordings (Foxglove): results/demo_<comm>.mcap."
  echo
  echo "| comm | arrival rate (20 steps) % | arrival rate (10 steps) % | episodes |"
  echo "|---|---|---|---|"
  printf '%s\n' "${rows[@]}"
  echo
  echo "Paper, Table II (physical robots, 10 episodes): OWC 85 / 73, Full 87 / 83, w/o comm 66 / 53."
} > "$TABLE"
echo; cat "$TABLE"
