#!/usr/bin/env python3
"""Print SR / SPL with their 95 % intervals, outcome and failure-mode counts for run folders (their summary.json)."""
import json
import sys

rows = []
for d in sys.argv[1:]:
    s = json.load(open(f"{d}/summary.json"))
    pct = lambda x: f"{100 * x:.1f}"
    ci = lambda c: f"[{100 * c[0]:.1f}, {100 * c[1]:.1f}]"
    modes = ", ".join(f"{k} {v}" for k, v in sorted(s.get("failure_modes", {}).items(), key=lambda kv: -kv[1]))
    ub = " (upper bound: oracle " + ", ".join(s.get("oracle", [])) + ")" if s.get("upper_bound") else ""
    rows.append(f"| {d.rstrip('/').split('/')[-1]} | {s['agent']} | {s['num_episodes']} | {pct(s['success'])} | {ci(s['success_ci95'])} | {pct(s['spl'])} | {ci(s['spl_ci95'])} | {modes}{ub} |")
print("| run | agent | episodes | SR | SR 95 % | SPL | SPL 95 % | failure modes |")
print("|---|---|---|---|---|---|---|---|")
print("\n".join(rows))
