"""Times one ONNX model in onnxruntime for `untangle bench perception` / `bench onnx`.

argv: MODEL ITERS THREADS SHAPE [SHAPE ...] (SHAPE like 1x3x480x640); prints
{"median_ms": .., "p90_ms": .., "min_ms": .., "cpu_ms_mean": ..}. Inputs are zeros:
latency does not depend on them. cpu_ms_mean is this thread's CPU time per timed run
from /proc/thread-self/schedstat (null without it), read as bench_timing.rs reads it
for tract: once before and once after the timed runs (which are 2 ms apart, as there).
"""
import json
import sys
import time

import numpy as np
import onnxruntime as ort


def thread_cpu_ns():
    try:
        with open("/proc/thread-self/schedstat") as f:
            return int(f.read().split()[0])
    except (OSError, ValueError, IndexError):
        return None


model, iters, threads = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
shapes = [[int(d) for d in s.split("x")] for s in sys.argv[4:]]
opts = ort.SessionOptions()
opts.intra_op_num_threads = threads
opts.inter_op_num_threads = 1
sess = ort.InferenceSession(model, opts, providers=["CPUExecutionProvider"])
feeds = {m.name: np.zeros(s, np.float32) for m, s in zip(sess.get_inputs(), shapes)}
for _ in range(3):
    sess.run(None, feeds)
times = []
cpu0 = thread_cpu_ns()
for _ in range(iters):
    time.sleep(0.002)  # the pause bench_timing.rs makes between timed runs
    t0 = time.perf_counter()
    sess.run(None, feeds)
    times.append((time.perf_counter() - t0) * 1000.0)
cpu1 = thread_cpu_ns()
cpu = None if cpu0 is None or cpu1 is None else (cpu1 - cpu0) / 1e6 / iters
times.sort()
print(json.dumps({"median_ms": times[len(times) // 2], "min_ms": times[0],
                  "p90_ms": times[min(len(times) - 1, (len(times) * 9) // 10)],
                  "cpu_ms_mean": cpu}))
