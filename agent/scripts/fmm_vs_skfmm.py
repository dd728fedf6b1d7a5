#!/usr/bin/env python3
"""mcnav's fast marching vs scikit-fmm's ``skfmm.distance`` on the same 720x720 masked grid, side by side.

    pip install scikit-fmm            # (numpy comes with it)
    cargo build --release
    python3 agent/scripts/fmm_vs_skfmm.py [--mcnav target/release/mcnav] [--runs 20]

1. ``mcnav bench fmm --write-grid G`` writes the benchmark grid (binary PGM: 0 obstacle, 255 free, 128 goal);
2. in ``--rounds`` interleaved rounds, ``mcnav bench fmm --grid G`` times mcnav's solver (full grid, from the goal
   cells, in its own process) and this script times ``skfmm.distance(phi, dx=1)`` on the same grid, phi = -1 on
   goal cells, +1 elsewhere, obstacles masked (the SemExp/UniGoal ``FMMPlanner`` call), orders 2 and 1, each
   after a warm-up; each side's figure is the median of its per-round medians;
3. it compares the two fields on the reached free cells (skfmm's zero level set lies half a cell outside the goal
   cells, where mcnav measures from goal cell centres, so skfmm + 0.5 is compared) and prints the speed ratio.
"""
import argparse
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
import skfmm


def read_pgm(path):
    with open(path, "rb") as f:
        data = f.read()
    tokens, i = [], 0
    while len(tokens) < 4:
        while data[i:i + 1].isspace():
            i += 1
        j = i
        while not data[j:j + 1].isspace():
            j += 1
        tokens.append(data[i:j].decode())
        i = j
    assert tokens[0] == "P5" and tokens[3] == "255", "binary PGM expected"
    w, h = int(tokens[1]), int(tokens[2])
    return np.frombuffer(data[i + 1:], dtype=np.uint8).reshape(h, w)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--mcnav", default="target/release/mcnav")
    ap.add_argument("--runs", type=int, default=10)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--order", type=int, default=2, help="mcnav's scheme order (skfmm.distance is run with order 2, its default, and 1)")
    args = ap.parse_args()

    tmp = tempfile.mkdtemp(prefix="fmm_vs_skfmm_")
    grid_p, field_p = os.path.join(tmp, "grid.pgm"), os.path.join(tmp, "field.f32")
    subprocess.run([args.mcnav, "bench", "fmm", "--write-grid", grid_p, "--runs", "1"], check=True, capture_output=True)
    grid = read_pgm(grid_p)
    h, w = grid.shape
    phi = np.ones((h, w))
    phi[grid == 128] = -1.0
    phi = np.ma.MaskedArray(phi, mask=(grid == 0))

    # Interleaved rounds, so both sides see the same machine load: each round runs mcnav (its own process,
    # `--runs` solves after a warm-up) and then `--runs` skfmm solves of each order.
    ours_rounds, sk_rounds, out = [], {1: [], 2: []}, ""
    sk = {}
    for r in range(args.rounds):
        out = subprocess.run([args.mcnav, "bench", "fmm", "--grid", grid_p, "--write-field", field_p,
                              "--runs", str(args.runs), "--order", str(args.order)], check=True, capture_output=True, text=True).stdout
        ours_rounds.append(float([l for l in out.splitlines() if l.startswith("fmm_ms_median=")][-1].split("=")[1]))
        for order in (2, 1):
            sk[order] = skfmm.distance(phi, dx=1, order=order)  # warm-up
            times = []
            for _ in range(args.runs):
                t = time.perf_counter()
                sk[order] = skfmm.distance(phi, dx=1, order=order)
                times.append((time.perf_counter() - t) * 1e3)
            sk_rounds[order].append(float(np.median(times)))
    print(out.rstrip().splitlines()[0])
    print(f"rounds: {args.rounds} x {args.runs} solves per side; per-round medians (ms):")
    print(f"  mcnav order {args.order}:      " + " ".join(f"{v:.1f}" for v in ours_rounds))
    for order in (2, 1):
        print(f"  skfmm.distance order {order}: " + " ".join(f"{v:.1f}" for v in sk_rounds[order]))
    ours_ms = float(np.median(ours_rounds))
    results = {o: (float(np.median(sk_rounds[o])), sk[o]) for o in (1, 2)}
    print(f"median of rounds: mcnav {ours_ms:.2f} ms; skfmm order 2 {results[2][0]:.2f} ms, order 1 {results[1][0]:.2f} ms")

    ours = np.fromfile(field_p, dtype="<f4").reshape(h, w)
    sk = results[args.order][1]
    sk_vals = np.ma.filled(sk, np.inf)
    cmp = (grid == 255) & np.isfinite(ours) & np.isfinite(sk_vals) & ~np.ma.getmaskarray(sk)
    diff = np.abs(ours[cmp] - (sk_vals[cmp] + 0.5))
    rel = diff / np.maximum(sk_vals[cmp] + 0.5, 1.0)
    only_ours = int(((grid == 255) & np.isfinite(ours) & ~np.isfinite(sk_vals)).sum())
    print(f"agreement on {cmp.sum()} free cells (|mcnav - (skfmm+0.5)|): median {np.median(diff):.3f} cells, "
          f"p99 {np.percentile(diff, 99):.3f}, max {diff.max():.3f}; relative p99 {np.percentile(rel, 99):.4f}; "
          f"cells reached only by mcnav: {only_ours}")
    sk_ms = results[args.order][0]
    print(f"python {sys.version.split()[0]}, numpy {np.__version__}, scikit-fmm {getattr(skfmm, '__version__', '?')}")
    print(f"speedup vs skfmm order 1: {results[1][0] / ours_ms:.1f}x")
    print(f"speedup_vs_skfmm_order{args.order}={sk_ms / ours_ms:.1f}")


if __name__ == "__main__":
    main()
