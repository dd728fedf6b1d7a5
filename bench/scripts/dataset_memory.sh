#!/usr/bin/env bash
# Peak memory of loading a large ObjectNav split: the bundled episodes/on/val with every content file's episodes
# repeated REPEAT times (default 5000 → 100,000 episodes), against the 20-episode split, same binary.
#   bench/scripts/dataset_memory.sh [MCNAV_BINARY] [REPEAT]
# Prints peak RSS (kB) and wall time of each; BENCHMARKS.md records them. Needs /usr/bin/time and python3.
set -euo pipefail
cd "$(dirname "$0")/../.."
bin=$(realpath "${1:-target/release/mcnav}"); repeat=${2:-5000}
work=$(mktemp -d); trap 'rm -rf "$work"' EXIT
export XDG_RUNTIME_DIR=${XDG_RUNTIME_DIR:-/tmp}
mkdir -p "$work/big/on/val/content"
cp episodes/on/val/val.json.gz "$work/big/on/val/"
python3 - "$work/big/on/val/content" "$repeat" <<'PY'
import gzip, json, os, sys
out, n = sys.argv[1], int(sys.argv[2])
for f in sorted(os.listdir("episodes/on/val/content")):
    c = json.load(gzip.open(f"episodes/on/val/content/{f}"))
    c["episodes"] = [dict(e) for _ in range(n) for e in c["episodes"]]
    json.dump(c, gzip.open(f"{out}/{f}", "wt"))
PY
for split in episodes/on/val "$work/big/on/val"; do
    /usr/bin/time -f "$split: peak_rss_kb=%M wall_s=%e" "$bin" eval --profile mcnav-on --episodes "$split" --agent forward \
        --limit 1 --set max_episode_steps=1 --quiet --out "$work/run-$(basename "$(dirname "$(dirname "$split")")")" >/dev/null
done
