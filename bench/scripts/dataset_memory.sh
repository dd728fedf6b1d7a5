#!/usr/bin/env bash
# Peak memory of loading a large ObjectNav split: the bundled episodes/on/val_mini with every content file's episodes
# repeated REPEAT times (default 5000 → 100,000 episodes), against the 20-episode split, same binary.
#   bench/scripts/dataset_memory.sh [MCNAV_BINARY] [REPEAT]
# Prints peak RSS (kB) and wall time of each run (the small split with --limit 1; the big one with --limit 1 and
# with a shard of 5 episodes); BENCHMARKS.md records them. Needs /usr/bin/time and python3.
set -euo pipefail
cd "$(dirname "$0")/../.."
bin=$(realpath "${1:-target/release/mcnav}"); repeat=${2:-5000}
work=$(mktemp -d); trap 'rm -rf "$work"' EXIT
export XDG_RUNTIME_DIR=${XDG_RUNTIME_DIR:-/tmp}
mkdir -p "$work/big/on/val/content"
cp episodes/on/val_mini/val.json.gz "$work/big/on/val/"
python3 - "$work/big/on/val/content" "$repeat" <<'PY'
import gzip, json, os, sys
out, n = sys.argv[1], int(sys.argv[2])
for f in sorted(os.listdir("episodes/on/val_mini/content")):
    c = json.load(gzip.open(f"episodes/on/val_mini/content/{f}"))
    c["episodes"] = [dict(e) for _ in range(n) for e in c["episodes"]]
    json.dump(c, gzip.open(f"{out}/{f}", "wt"))
PY
run() { # LABEL SPLIT ARGS…
    local label=$1 split=$2; shift 2
    /usr/bin/time -f "$label: peak_rss_kb=%M wall_s=%e" "$bin" eval --profile mcnav-on --episodes "$split" --agent forward \
        --set max_episode_steps=1 --quiet --out "$work/run-$RANDOM" "$@" >/dev/null
}
run "20 episodes, --limit 1" episodes/on/val_mini --limit 1
run "$((repeat * 20)) episodes, --limit 1" "$work/big/on/val" --limit 1
run "$((repeat * 20)) episodes, --shard 0/$((repeat * 4)) (5 episodes)" "$work/big/on/val" --shard "0/$((repeat * 4))"
