"""Held-out figures of SPiDERMan's density comparison (Sec. V-B) and of the Eq. 4
reference comparison d(I_ref, I_t') ("untangled").

Used by spiderman.py on the torch model, and on its own on the exported ONNX pair through
onnxruntime from the full 640x480 frames (the figures models/README.md reports):

    python models/train/spiderman_eval.py --models models --data /work/data/val900 \
        --refs /work/data/val900_ref

Definitions (d(I_i, I_j) = "I_i denser than I_j" = score_i > score_j):
- pair_accuracy: ordered pairs i != j whose HIL densities differ by more than TIE (a tie
  has no order to learn), correct when d(I_i, I_j) == [density_i > density_j]. This is
  the card's figure.
- pair_accuracy_all: every ordered pair i != j against [density_i > density_j]; on an
  exact tie one of the two directions is necessarily wrong (d(I_i, I_j) and d(I_j, I_i)
  are complements), so ties cost half their pairs.
- consecutive_*: the pairs.jsonl pairs (a = the later state of one untangling run), as
  the chart's Eq. 3 reads them.
- reference_*: d(I_ref, I_t) per scene, I_ref = sim::reference's one-crossing knot-free
  cable rendered in that scene's look (`--refs`: NNNNNN.png per scene id). Against the
  ground truth `untangled`, and against [density_t < 1] (I_ref's density is 1) on the
  scenes whose density is not within TIE of 1 (one-crossing scenes tie with I_ref), plain
  and balanced (the mean of the rates below and above 1: a constant answer scores 0.5).
"""
import argparse
import json
import os

import numpy as np

import common

TIE = 0.05  # |Δdensity| below this: no order to learn
GAPS = [(0.05, 0.5), (0.5, 1.0), (1.0, 2.0), (2.0, 4.0), (4.0, 1e9)]


def pair_metrics(S, rows, pairs):
    """S[i, j] > 0 <=> d(I_i, I_j); rows: labels; pairs: pairs.jsonl rows."""
    n = len(rows)
    dens = np.array([r["truth"]["density"] for r in rows])
    tier = np.array([r["tier"] for r in rows])
    dd = dens[:, None] - dens[None, :]
    off = ~np.eye(n, dtype=bool)
    right = (S > 0) == (dd > 0)
    above = off & (np.abs(dd) > TIE)
    res = {"scenes": n, "pair_accuracy": float(right[above].mean()), "pairs": int(above.sum()),
           "pair_accuracy_all": float(right[off].mean()), "pairs_all": int(off.sum()),
           "by_gap": {}, "by_tier": {}}
    for lo, hi in GAPS:
        m = above & (np.abs(dd) > lo) & (np.abs(dd) <= hi)
        if m.any():
            res["by_gap"][f"{lo}-{hi:g}"] = [float(right[m].mean()), int(m.sum())]
    for t in sorted(set(tier.tolist())):
        m = above & (tier[:, None] == t) & (tier[None, :] == t)
        if m.any():
            res["by_tier"][str(t)] = [float(right[m].mean()), int(m.sum())]
    cons = [(p["a"], p["b"]) for p in pairs if p["a"] < n and p["b"] < n]
    if cons:
        ok = np.array([right[a, b] for a, b in cons])
        gap = np.array([abs(dd[a, b]) > TIE for a, b in cons])
        res["consecutive_pair_accuracy"] = float(ok[gap].mean()) if gap.any() else None
        res["consecutive_pairs"] = int(gap.sum())
        res["consecutive_pair_accuracy_all"] = float(ok.mean())
        res["consecutive_pairs_all"] = len(cons)
    return res


def reference_metrics(ref_s, rows):
    """ref_s[i] > 0 <=> d(I_ref, I_i): the chart's Eq. 4 second term says untangled."""
    said = ref_s > 0
    unt = np.array([r["truth"]["untangled"] for r in rows])
    dens = np.array([r["truth"]["density"] for r in rows])
    cross = np.array([len(r["truth"]["crossings"]) for r in rows])
    apart = np.abs(dens - 1.0) > TIE
    rate = lambda m: [float(said[m].mean()), int(m.sum())] if m.any() else None
    below, above = apart & (dens < 1.0), apart & (dens > 1.0)
    balanced = 0.5 * (said[below].mean() + (~said[above]).mean()) if below.any() and above.any() \
        else None
    return {
        "reference_accuracy_vs_untangled": float((said == unt).mean()),
        "reference_accuracy_vs_density": float((said == (dens < 1.0))[apart].mean()),
        "reference_scenes_apart_from_tie": int(apart.sum()),
        # mean of the rates on density < 1 and > 1: 0.5 for a constant answer
        "reference_balanced_accuracy_vs_density": None if balanced is None else float(balanced),
        "reference_said_untangled_rate": {
            "no_crossing": rate(unt & (cross == 0)),
            "one_crossing_untangled": rate(unt & (cross == 1)),
            "other_untangled": rate(unt & (cross > 1)),
            "knotted": rate(~unt),
        },
    }


def read_pairs(data):
    path = f"{data}/pairs.jsonl"
    return common.read_jsonl(path) if data and os.path.exists(path) else []


def evaluate(net, cmp, rows, x, dens=None, data=None, refs=None):
    """Figures of the torch model on pooled uint8 frames `x` (and refs, same form)."""
    import torch

    def embed(u8):
        net.eval()
        with torch.no_grad():
            return torch.cat([net(u8[i:i + 64].float() / 255.0) for i in range(0, len(u8), 64)])

    e = embed(x)
    with torch.no_grad():
        S = cmp.matrix(e, e).numpy()
    res = pair_metrics(S, rows, read_pairs(data))
    if refs is not None:
        with torch.no_grad():
            res.update(reference_metrics(cmp.score(embed(refs), e).numpy(), rows))
    return res


def load_refs(refdir, n, pool=4):
    import torch

    xs = np.stack([np.round(common.pool_u8(common.load_png(f"{refdir}/{i:06d}.png"), pool) * 255.0)
                   for i in range(n)]).astype(np.uint8)
    return torch.from_numpy(xs)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--models", required=True, help="dir of spiderman_embed/compare.onnx")
    ap.add_argument("--data", required=True)
    ap.add_argument("--refs")
    args = ap.parse_args()
    import onnxruntime as ort

    so = ort.SessionOptions()
    so.intra_op_num_threads = so.inter_op_num_threads = 1
    emb = ort.InferenceSession(f"{args.models}/spiderman_embed.onnx", so)
    cmp = ort.InferenceSession(f"{args.models}/spiderman_compare.onnx", so)

    def embed(path):
        x = common.load_png(path).astype(np.float32).transpose(2, 0, 1)[None] / 255.0
        return emb.run(None, {"image": x})[0][0]

    def score(e1, e2):
        pe = np.concatenate([e1, e2])[None].astype(np.float32)
        logits = cmp.run(None, {"pair_embedding": pe})[0][0]
        return logits[1] - logits[0]

    rows = common.read_jsonl(f"{args.data}/labels.jsonl", "image")
    e = [embed(f"{args.data}/{r['image']}") for r in rows]
    S = np.array([[score(a, b) for b in e] for a in e])
    res = pair_metrics(S, rows, read_pairs(args.data))
    if args.refs:
        ref_s = np.array([score(embed(f"{args.refs}/{i:06d}.png"), e[i])
                          for i in range(len(rows))])
        res.update(reference_metrics(ref_s, rows))
    print(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
