#!/usr/bin/env bash
# Reruns the agent tables of BENCHMARKS.md (bundled benchmark, oracle perception, image-grounded oracle VLM) and
# prints them with 95 % intervals and failure modes. Usage: bench/scripts/agent_tables.sh [OUT] [JOBS] [SPLIT]
# (SPLIT: val_mini, the 20 episodes per task the earlier tables used, or val, the 300-episode split of issue 15).
# Resumable: rerunning skips finished episodes. Needs a release build (cargo build --release).
set -euo pipefail
cd "$(dirname "$0")/../.."
OUT="${1:-results/tables}"
J="${2:-2}"
SPLIT="${3:-val_mini}"
BIN="${MCNAV_BIN:-./target/release/mcnav}"
for task in on iin tn; do
  "$BIN" eval --profile "mcnav-$task" --episodes "episodes/$task/$SPLIT" --agent mcnav-base --set oracle.perception=true -j "$J" --quiet --out "$OUT/base-$task"
  "$BIN" eval --profile "mcnav-$task" --episodes "episodes/$task/$SPLIT" --agent mcnav --set oracle.perception=true --set oracle.vlm=true -j "$J" --quiet --out "$OUT/mcnav-$task"
done
python3 bench/scripts/table.py "$OUT"/base-* "$OUT"/mcnav-*
