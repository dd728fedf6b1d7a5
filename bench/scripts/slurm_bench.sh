#!/usr/bin/env bash
# Wall time of an evaluation as a Slurm array vs one process, on a one-machine Slurm (tests/slurm/local-cluster.sh;
# Debian's slurm-wlm and munge). Prints one line per measurement; BENCHMARKS.md records them.
#
#   bench/scripts/slurm_bench.sh [MCNAV_BINARY] [TASKS] [EVAL ARGS…]
#
# Default: target/release/mcnav, 3 tasks, the 20 bundled ObjectNav episodes with mcnav-base (oracle perception).
set -euo pipefail
cd "$(dirname "$0")/../.."
bin=$(realpath "${1:-target/release/mcnav}"); tasks=${2:-3}; shift $(( $# > 2 ? 2 : $# )) || true
eval_args=("$@")
[ ${#eval_args[@]} -gt 0 ] || eval_args=(--profile mcnav-on --episodes episodes/on/val_mini --agent mcnav-base --set oracle.perception=true -j 1)
work=$(mktemp -d); trap 'tests/slurm/local-cluster.sh stop "$work/slurm" >/dev/null; rm -rf "$work"' EXIT
export XDG_RUNTIME_DIR=${XDG_RUNTIME_DIR:-/tmp} MCNAV_CACHE="$work/cache"
port() { python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'; }
eval "$(tests/slurm/local-cluster.sh start "$work/slurm" "$(port)" "$(port)")"
now() { date +%s.%N; }
# Warm the navmesh cache first, so neither side pays the bakes.
"$bin" eval "${eval_args[@]}" --limit 1 --quiet --out "$work/warm" 2>/dev/null
t0=$(now); "$bin" eval "${eval_args[@]}" --quiet --out "$work/single" 2>/dev/null; t1=$(now)
"$bin" submit slurm --tasks "$tasks" --out "$work/array" --submit --wait -- "${eval_args[@]}" >/dev/null; t2=$(now)
cmp "$work/single/episodes.jsonl" "$work/array/episodes.jsonl" && echo "records: identical ($(wc -l < "$work/single/episodes.jsonl") episodes)"
python3 - "$work" "$t0" "$t1" "$t2" "$tasks" <<'PY'
import json, re, sys, glob
work, t0, t1, t2, n = sys.argv[1], *map(float, sys.argv[2:5]), int(sys.argv[5])
sub = json.load(open(f"{work}/array/slurm/jobs.json"))["submitted_unix_s"]
def field(path, tag, name):
    for l in open(path):
        if l.startswith(tag):
            m = re.search(rf"\b{name}=([0-9.]+)", l)
            if m: return float(m.group(1))
tasks = [(field(f"{work}/array/slurm/logs/task-{i}.log", "mcnav-task start", "start"), field(f"{work}/array/slurm/logs/task-{i}.log", "mcnav-task end", "end")) for i in range(n)]
merge_s, merge_e = field(f"{work}/array/slurm/logs/merge.log", "mcnav-merge start", "start"), field(f"{work}/array/slurm/logs/merge.log", "mcnav-merge end", "end")
print(f"single process: {t1 - t0:.1f} s")
print(f"{n}-task array, submit to merged: {t2 - t1:.1f} s (ratio {(t1 - t0) / (t2 - t1):.2f}x)")
print("task run times: " + ", ".join(f"{e - s:.1f} s" for s, e in tasks))
starts = sorted(s for s, _ in tasks); ends = sorted(e for _, e in tasks)
# Scheduling latency of each task: from the moment it could run (submit, or the end that freed its slot) to its start.
slots = sum(1 for s in starts if s - starts[0] < 1.0)
lat = [starts[k] - (sub if k < slots else ends[k - slots]) for k in range(n)]
print(f"scheduling latency per task (ready -> started): " + ", ".join(f"{x:.2f} s" for x in lat) + f" ({slots} slots)")
print(f"merge start after the last task ended: {merge_s - ends[-1]:.2f} s; merge ran {merge_e - merge_s:.2f} s")
PY
