"""Fixes the batch dimension of an exported ONNX model to 1 (input and outputs).

    python models/train/fix_batch.py models/loki_batchN.onnx models/loki.onnx

Why: in tract 0.23 a symbolic batch keeps LOKI's shapes symbolic through optimisation and
one batched call of 4 crops measured 72.8 ms against 10.4 ms per fixed-batch-1 call
(`untangle bench perception`, models/README.md), so the shipped loki.onnx has batch 1 and
the runtime refines the keypoints one call each. The graph and weights are unchanged.
"""
import sys

import onnx


def main():
    src, dst = sys.argv[1], sys.argv[2]
    m = onnx.load(src)
    for v in list(m.graph.input) + list(m.graph.output):
        d = v.type.tensor_type.shape.dim[0]
        d.ClearField("dim_param")
        d.dim_value = 1
    onnx.checker.check_model(m, full_check=True)
    onnx.save(m, dst)


if __name__ == "__main__":
    main()
