"""Held-out figures of exported HULKs, side by side on the same scenes:

    python models/train/hulk_eval.py --models models/hulk.onnx /tmp/old/hulk.onnx \
        --data /work/data/val900 /work/data/val902 [--arch u3p2] [--by-kind]

Each model's figures are `hulk.evaluate`'s (the runtime's decode; the card's columns),
per dataset and on all of them. With two models it also counts, scene by scene, which
one put pull and hold closer to the label: on a few dozen scenes a paired count says
more than two medians, and the exact sign test on those counts says how much; so does
the exact McNemar test on the states one has within 8 px and the other not
(models/README.md, "When a HULK ships"). `--by-kind` adds each set's rows split by the
kind of state: the generated knot (step 0), right after the Reidemeister move (step 0
of a `--reidemeister` set) and after 1-3 oracle Node Deletions (steps >= 1). `--roles`
counts how often pull and hold trade places: both on their own labels, swapped, or one
on the other's label while its own is further than 8 px.
"""
import argparse
import json
import math

import numpy as np
import torch

import bruce_regions
import common
import hulk


def errors(pred, pts, has_oracle):
    """Per-scene pull and hold errors (px) of the scenes with an oracle move."""
    d = np.linalg.norm(pred - pts.numpy(), axis=2)
    m = has_oracle.numpy()
    return d[m, 2], d[m, 3]


def kind(row):
    if row["step"] >= 1:
        return "after-deletions"
    return "after-reidemeister" if row.get("reidemeister") else "generated"


def by_kind(loaded):
    """The non-empty parts of one loaded set, by `kind`."""
    r, xs, p, h = loaded
    for k in ("generated", "after-reidemeister", "after-deletions"):
        idx = [i for i, row in enumerate(r) if kind(row) == k]
        if idx:
            t = torch.tensor(idx)
            yield k, ([r[i] for i in idx], xs[t], p[t], h[t])


def roles(pred, pts, has_oracle, within=8.0):
    """Of the scenes with an oracle move: pull and hold each within `within` px of its
    own label, of the other's (both: swapped), or one on the other's label alone."""
    m = has_oracle.numpy()
    p, t = pred[m], pts.numpy()[m]
    near = lambda a, b: np.linalg.norm(p[:, a] - t[:, b], axis=1) <= within
    own_p, own_h, p_at_h, h_at_p = near(2, 2), near(3, 3), near(2, 3), near(3, 2)
    return {
        "scenes_with_oracle": int(m.sum()),
        "both_on_their_labels": int((own_p & own_h).sum()),
        "swapped": int((p_at_h & h_at_p).sum()),
        "pull_on_hold_label_only": int((p_at_h & ~own_p & ~h_at_p).sum()),
        "hold_on_pull_label_only": int((h_at_p & ~own_h & ~p_at_h).sum()),
    }


def sign_test_p(first, second):
    """Exact two-sided sign test on the paired counts (ties left out): under "no
    difference" each state is a fair coin for which model is nearer its label."""
    n, k = first + second, max(first, second)
    if n == 0:
        return 1.0
    return min(1.0, 2 * sum(math.comb(n, i) for i in range(k, n + 1)) / 2**n)


TRACE_BINS = ((0, 20), (20, 40), (40, 10**6))


def by_trace(rows, pred, has_oracle):
    """Per kind of state: the pull grasp rate (`bruce_regions`) by how far along the cable,
    in segments from the right endpoint, BRUCE's crossing lies (the trace HULK must
    follow), with the median of that distance."""
    found = {}
    for i, r in enumerate(rows):
        reg = bruce_regions.regions(r) if has_oracle[i] else None
        if reg is None:
            continue
        poly = np.asarray(r["polyline"])
        last = len(poly) - 1
        right_is_first = poly[last][0] < poly[0][0]
        along = reg["under_at"] if right_is_first else last - reg["under_at"]
        grasp = bruce_regions.grasp_check(r, reg, "pull", pred[i, 2])[1]
        found.setdefault(kind(r), []).append((along, grasp))
    out = {}
    for k, v in found.items():
        t = np.array([a for a, _ in v])
        g = np.array([b for _, b in v])
        out[k] = {"states": len(v), "median_segments": float(np.median(t))}
        for lo, hi in TRACE_BINS:
            m = (t >= lo) & (t < hi)
            name = f"{lo}-{hi}" if hi < 10**6 else f"{lo}+"
            out[k][name] = {"states": int(m.sum()),
                            "pull_grasps": float(g[m].mean()) if m.any() else None}
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--models", nargs="+", required=True, help="exported HULKs (.onnx)")
    ap.add_argument("--data", nargs="+", required=True, help="held-out dataset dirs")
    ap.add_argument("--arch", choices=["auto"] + sorted(hulk.ARCHS), default="auto",
                    help="auto: each model's, by its number of convolutions")
    ap.add_argument("--by-kind", action="store_true", help="also split each set by kind of state")
    ap.add_argument("--roles", action="store_true",
                    help="also count pull and hold trading places (on the other's label)")
    ap.add_argument("--by-trace", action="store_true",
                    help="also the pull grasp rate by how far along the cable the crossing is")
    args = ap.parse_args()
    common.setup(0, 2)
    archs = [hulk.arch_of(p) if args.arch == "auto" else args.arch for p in args.models]
    pools = {hulk.ARCHS[a][1] for a in archs}
    if len(pools) != 1:
        raise SystemExit(f"the models pool their input differently ({archs}): one at a time")
    hulk.set_pool(pools.pop())
    sets = [(d, hulk.load(d)) for d in args.data]
    rows = [r for _, s in sets for r in s[0]]
    x, pts, ho = (torch.cat([s[i] for _, s in sets]) for i in (1, 2, 3))
    if args.by_kind:
        sets += [(f"{d}:{k}", part) for d, s in list(sets) for k, part in by_kind(s)]
    out, errs = {}, []
    for path, arch in zip(args.models, archs):
        net = hulk.ARCHS[arch][0](False)
        hulk.load_onnx_weights(net, path)
        net.eval()
        res = {}
        for d, (r, xs, p, h) in sets:
            res[d] = hulk.evaluate(net, xs, p, h, r)[0]
        res["all"], pred = hulk.evaluate(net, x, pts, ho, rows)
        if args.roles:
            res["roles"] = roles(pred, pts, ho)
        if args.by_trace:
            res["pull_grasp_by_trace"] = by_trace(rows, pred, ho.numpy())
        out[path] = res
        errs.append(errors(pred, pts, ho))
    if len(args.models) == 2:
        (pa, ha), (pb, hb) = errs
        out["paired"] = {
            "scenes_with_oracle": int(len(pa)),
            "pull_first_closer": int((pa < pb).sum()),
            "pull_second_closer": int((pb < pa).sum()),
            "hold_first_closer": int((ha < hb).sum()),
            "hold_second_closer": int((hb < ha).sum()),
        }
        c = out["paired"]
        for j, ea, eb in (("pull", pa, pb), ("hold", ha, hb)):
            c[f"{j}_sign_test_p"] = sign_test_p(c[f"{j}_first_closer"], c[f"{j}_second_closer"])
            # The target is a median within 8 px, i.e. a share within 8 px: the
            # states one model has within 8 px and the other not (exact McNemar).
            only_a, only_b = int(((ea <= 8) & (eb > 8)).sum()), int(((eb <= 8) & (ea > 8)).sum())
            c[f"{j}_within_8px_first_only"] = only_a
            c[f"{j}_within_8px_second_only"] = only_b
            c[f"{j}_within_8px_mcnemar_p"] = sign_test_p(only_a, only_b)
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
