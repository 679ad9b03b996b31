#!/usr/bin/env python3
"""Single-convolution latency, tract vs onnxruntime, at the shapes HULK, LOKI and
SPiDERMan use: which channel counts does tract run well?

Writes one ONNX model per case (Conv 3x3, pad = dilation, + Relu; seeded weights) to
--dir, times each with `untangle bench onnx MODEL --shape ... --json` (tract as the
runtime loads models, then onnxruntime in the same minute, both 1 thread, zero
inputs), and writes a markdown table to --out.

    python3 scripts/conv_shapes.py --untangle target/release/untangle \
        --out /work/notes/tract-shapes.md [--iters 40] [--quick]

--plain also times tract on the file's graph as is (`bench onnx --plain`: no
load-time rewrites), as a second column.
"""
import argparse
import json
import os
import subprocess
import sys
import time

import numpy as np
import onnx
from onnx import TensorProto, helper

SIZES = [(160, 120), (80, 60), (40, 30), (50, 50)]  # W x H
CHANNELS = [12, 16, 24, 32, 48, 64]
# (stride, dilation) with C_in = C_out, then the nets' c -> 2c downsampling convs.
SAME = [(1, 1), (2, 1), (1, 2), (1, 4)]
WIDEN = [(12, 24), (16, 32), (24, 48), (32, 64)]


def conv_model(cin, cout, h, w, stride, dil, seed):
    rng = np.random.default_rng(seed)
    wt = (rng.standard_normal((cout, cin, 3, 3)) / np.sqrt(9 * cin)).astype(np.float32)
    b = (0.1 * rng.standard_normal(cout)).astype(np.float32)
    ho = (h + 2 * dil - 2 * dil - 1) // stride + 1
    wo = (w + 2 * dil - 2 * dil - 1) // stride + 1
    graph = helper.make_graph(
        [
            helper.make_node("Conv", ["x", "w", "b"], ["c"], kernel_shape=[3, 3],
                             strides=[stride, stride], dilations=[dil, dil],
                             pads=[dil, dil, dil, dil]),
            helper.make_node("Relu", ["c"], ["y"]),
        ],
        "conv",
        [helper.make_tensor_value_info("x", TensorProto.FLOAT, [1, cin, h, w])],
        [helper.make_tensor_value_info("y", TensorProto.FLOAT, [1, cout, ho, wo])],
        [onnx.numpy_helper.from_array(wt, "w"), onnx.numpy_helper.from_array(b, "b")],
    )
    m = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)])
    m.ir_version = 8
    onnx.checker.check_model(m)
    return m, ho, wo


def bench(untangle, path, shape, iters, plain):
    cmd = [untangle, "bench", "onnx", path, "--shape", shape, "--iters", str(iters), "--json"]
    if plain:
        cmd.append("--plain")
    out = subprocess.run(cmd, check=True, capture_output=True, text=True)
    return json.loads(out.stdout)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--untangle", default="target/release/untangle")
    ap.add_argument("--dir", default="/tmp/conv_shapes")
    ap.add_argument("--out", required=True)
    ap.add_argument("--iters", type=int, default=40)
    ap.add_argument("--plain", action="store_true")
    ap.add_argument("--quick", action="store_true", help="only 160x120 and 50x50")
    a = ap.parse_args()
    os.makedirs(a.dir, exist_ok=True)
    cases = []
    sizes = [SIZES[0], SIZES[3]] if a.quick else SIZES
    for w, h in sizes:
        for s, d in SAME:
            for c in CHANNELS:
                cases.append((w, h, c, c, s, d))
        for cin, cout in WIDEN:
            cases.append((w, h, cin, cout, 2, 1))
    rows = []
    started = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    load0 = os.getloadavg()[0]
    for i, (w, h, cin, cout, s, d) in enumerate(cases):
        m, ho, wo = conv_model(cin, cout, h, w, s, d, seed=i)
        path = os.path.join(a.dir, f"conv_{w}x{h}_{cin}_{cout}_s{s}_d{d}.onnx")
        onnx.save(m, path)
        shape = f"1x{cin}x{h}x{w}"
        r = bench(a.untangle, path, shape, a.iters, False)
        p = bench(a.untangle, path, shape, a.iters, True) if a.plain else None
        mflop = 2 * 9 * cin * cout * ho * wo / 1e6
        rows.append((w, h, cin, cout, s, d, mflop, r, p))
        ratio = r["tract_ms_min"] / r["ort_ms_min"]
        print(f"{w}x{h} {cin}->{cout} s{s} d{d}: tract min {r['tract_ms_min']:.3f} "
              f"ort min {r['ort_ms_min']:.3f} ratio {ratio:.2f}", file=sys.stderr)
    load1 = os.getloadavg()[0]
    with open(a.out, "w") as f:
        f.write("# Single 3x3 Conv + Relu: tract vs onnxruntime\n\n")
        f.write(f"Made {started} (load average {load0:.1f} -> {load1:.1f}, 2 cores) by\n\n")
        f.write("    " + " ".join(["python3", "scripts/conv_shapes.py"] + sys.argv[1:]) + "\n\n")
        f.write(
            "Each case is one ONNX model (Conv 3x3, pad = dilation, bias, Relu), timed by\n"
            f"`untangle bench onnx MODEL --shape 1xCxHxW --iters {a.iters} --json`: tract as\n"
            "the runtime loads models (load-time rewrites included), then onnxruntime\n"
            f"{onnx_ort_version()} right after it; both 1 thread, zero inputs, {a.iters} runs\n"
            "after 3 warm-ups. The machine is loaded by other jobs, so the **fastest** run\n"
            "(min) is the figure least disturbed by preemption; the ratio is of the minima\n"
            "(tract / onnxruntime; goal for the shipped models <= 1.3). med = median.\n"
            "GFLOP/s = 2*9*Cin*Cout*Ho*Wo / tract min.\n\n")
        plain_hdr = " tract file graph min |" if a.plain else ""
        plain_sep = "---:|" if a.plain else ""
        f.write(f"| input WxH | Cin->Cout | stride | dil | MFLOP | tract min ms | tract med |"
                f"{plain_hdr} ort min ms | ort med | ratio (min) | tract GFLOP/s | ort GFLOP/s |\n")
        f.write(f"|---|---|---:|---:|---:|---:|---:|{plain_sep}---:|---:|---:|---:|---:|\n")
        for w, h, cin, cout, s, d, mflop, r, p in rows:
            t, o = r["tract_ms_min"], r["ort_ms_min"]
            pc = f" {p['tract_ms_min']:.3f} |" if p else ""
            f.write(f"| {w}x{h} | {cin}->{cout} | {s} | {d} | {mflop:.1f} | {t:.3f} |"
                    f" {r['tract_ms_median']:.3f} |{pc} {o:.3f} | {r['ort_ms_median']:.3f} |"
                    f" {t / o:.2f} | {mflop / t:.1f} | {mflop / o:.1f} |\n")
        f.write("\nPer channel count (C_in = C_out rows, all sizes and configs), ratio of the\n"
                "minima and tract's throughput:\n\n")
        f.write("| C | median ratio | worst | best | median tract GFLOP/s | median ort GFLOP/s |\n"
                "|---:|---:|---:|---:|---:|---:|\n")
        for c in CHANNELS:
            sel = [(r, mf) for (_, _, ci, co, _, _, mf, r, _) in rows if ci == c and co == c]
            if not sel:
                continue
            rs = sorted(r["tract_ms_min"] / r["ort_ms_min"] for r, _ in sel)
            tg = sorted(mf / r["tract_ms_min"] for r, mf in sel)
            og = sorted(mf / r["ort_ms_min"] for r, mf in sel)
            f.write(f"| {c} | {rs[len(rs) // 2]:.2f} | {rs[-1]:.2f} | {rs[0]:.2f} |"
                    f" {tg[len(tg) // 2]:.1f} | {og[len(og) // 2]:.1f} |\n")
    print(f"wrote {a.out}", file=sys.stderr)


def onnx_ort_version():
    try:
        import onnxruntime
        return onnxruntime.__version__
    except ImportError:
        return "(absent)"


if __name__ == "__main__":
    main()
