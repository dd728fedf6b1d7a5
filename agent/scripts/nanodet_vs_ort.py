#!/usr/bin/env python3
"""mcnav's NanoDet inference (rten, tract) vs ONNX Runtime's Python package, same model, inputs and thread count.

    pip install onnxruntime numpy
    cargo build --release
    python3 agent/scripts/nanodet_vs_ort.py [--mcnav target/release/mcnav] [--views 8] [--rounds 3]

In ``--rounds`` interleaved rounds:
1. ``mcnav bench perception --runtime R --dump D`` renders seeded 640x480 views of every bundled home, times
   the NanoDet path on one thread (pre-processing, inference, decoding, NMS) and writes the pre-processed input
   tensors and runtime R's raw outputs (R = rten, then tract, each in its own process);
2. this script loads the same ONNX file into an ``onnxruntime.InferenceSession`` with one intra-op and one
   inter-op thread (all graph optimisations on, the CPU provider), runs it on the same input tensors after a
   warm-up, and checks ORT's outputs against mcnav's;
3. each side's figure is the median over rounds of its mean inference ms/frame; the ratio is mcnav / ORT
   (goal of issue 17: <= 1.0).
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np
import onnxruntime as ort

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
MODEL = os.path.join(ROOT, "agent", "models", "nanodet-coco-416.onnx")


def mcnav_round(mcnav, runtime, views, dump):
    out = subprocess.run(
        [mcnav, "bench", "perception", "--runtime", runtime, "--views", str(views), "--dump", dump],
        cwd=ROOT, check=True, capture_output=True, text=True,
    ).stdout
    meta = json.load(open(os.path.join(dump, "meta.json")))
    line = next(l for l in out.splitlines() if l.startswith(runtime + ":"))
    return meta, line


def ort_round(inputs, threads):
    o = ort.SessionOptions()
    o.intra_op_num_threads = threads
    o.inter_op_num_threads = threads
    o.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    o.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    s = ort.InferenceSession(MODEL, o, providers=["CPUExecutionProvider"])
    name = s.get_inputs()[0].name
    s.run(None, {name: inputs[0:1]})
    outs, t = [], time.perf_counter()
    for i in range(inputs.shape[0]):
        outs.append(s.run(None, {name: inputs[i : i + 1]}))
    return 1e3 * (time.perf_counter() - t) / inputs.shape[0], outs


def max_diff(meta, dump, ort_outs):
    flat = np.fromfile(os.path.join(dump, "outputs.f32"), dtype="<f4")
    sizes = [int(np.prod(s)) for s in meta["output_shapes"]]
    per_frame = sum(sizes)
    d = 0.0
    for i, outs in enumerate(ort_outs):
        off = i * per_frame
        for size, o in zip(sizes, outs):
            d = max(d, float(np.abs(flat[off : off + size] - o.reshape(-1)).max()))
            off += size
    return d


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--mcnav", default=os.path.join(ROOT, "target", "release", "mcnav"))
    ap.add_argument("--views", type=int, default=8)
    ap.add_argument("--rounds", type=int, default=3)
    a = ap.parse_args()
    print(f"onnxruntime {ort.__version__}, model {MODEL}, 1 thread each side")
    figures = {"rten": [], "tract": [], "ort": []}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(a.rounds):
            for runtime in ("rten", "tract"):
                dump = os.path.join(tmp, runtime)
                meta, line = mcnav_round(a.mcnav, runtime, a.views, dump)
                figures[runtime].append(meta["runtime_inference_ms_mean"])
                print(f"round {r} mcnav {line}")
            inputs = np.fromfile(os.path.join(tmp, "rten", "inputs.f32"), dtype="<f4").reshape(-1, 3, 416, 416)
            ms, outs = ort_round(inputs, 1)
            figures["ort"].append(ms)
            d = {rt: max_diff(json.load(open(os.path.join(tmp, rt, "meta.json"))), os.path.join(tmp, rt), outs) for rt in ("rten", "tract")}
            print(f"round {r} ort: {inputs.shape[0]} frames, inference {ms:.2f} ms/frame; max |mcnav - ort| rten {d['rten']:.2e} tract {d['tract']:.2e}")
    med = {k: statistics.median(v) for k, v in figures.items()}
    print(f"inference ms/frame (median of {a.rounds} rounds): rten {med['rten']:.2f}, tract {med['tract']:.2f}, onnxruntime {med['ort']:.2f}")
    print(f"rten_over_ort={med['rten'] / med['ort']:.2f}")
    print(f"tract_over_ort={med['tract'] / med['ort']:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
