"""Caches a HULK dataset's in-view scenes pooled to 160x120, for fast epochs:

    python models/train/hulk_cache.py /work/data/s4 /tmp/hulk_s4.npz [POOL]

Writes x (N x 3 x 480/k x 640/k uint8 = round(255 * the AveragePool(k) of the frame; k =
POOL, 4 by default, the arch's: hulk.ARCHS), pts (N x
4 x 2: left, right, pull, hold in frame px; zeros where there is no oracle move),
has_oracle (N) and ids (N), rows in labels.jsonl order; for the auxiliary targets
(`hulk.py --aux`) also poly (N x MAX_NODES x 2: the projected centre line, frame px, NaN after its nodes[i]
nodes), cross (N x
MAX_CROSSINGS x 2, NaN-padded: the crossings) and right_first (N: the right endpoint is
node 0 of poly). Run again on a growing set: rows
already cached are kept and only new ones are added, so the file stays a prefix of
labels.jsonl (`hulk.py --cache PATH:N` takes its first N rows).
"""
import os
import sys

import numpy as np

import common
import hulk

MAX_CROSSINGS = 32  # tiers 1-4 draw up to about 20 crossings
MAX_NODES = 192  # the projected centre line has 101-149 nodes (the cable's length varies)


def main():
    if len(sys.argv) not in (3, 4):
        raise SystemExit("usage: hulk_cache.py DATASET_DIR OUT.npz [POOL]")
    d, out = sys.argv[1:3]
    hulk.set_pool(int(sys.argv[3]) if len(sys.argv) == 4 else 4)
    old = dict(np.load(out)) if os.path.exists(out) else None
    done = set(old["ids"].tolist()) if old is not None else set()
    rows = [r for r in common.read_jsonl(f"{d}/labels.jsonl", "image")
            if hulk.in_view(r) and r["id"] not in done]
    n = len(rows)
    x = np.zeros((n, 3, hulk.PH, hulk.PW), np.uint8)
    pts = np.zeros((n, 4, 2), np.float32)
    ho = np.zeros(n, bool)
    ids = np.zeros(n, np.int64)
    poly = np.full((n, MAX_NODES, 2), np.nan, np.float32)
    nodes = np.zeros(n, np.int64)
    cross = np.full((n, MAX_CROSSINGS, 2), np.nan, np.float32)
    right_first = np.zeros(n, bool)
    for i, r in enumerate(rows):
        img = common.load_png(f"{d}/{r['image']}")
        x[i] = np.round(common.pool_u8(img, hulk.POOL) * 255).astype(np.uint8)
        pts[i, 0], pts[i, 1] = r["left"]["px"], r["right"]["px"]
        if r["pull"] is not None:
            pts[i, 2], pts[i, 3] = r["pull"]["px"], r["hold"]["px"]
            ho[i] = True
        ids[i] = r["id"]
        line = np.asarray(r["polyline"], np.float32)
        if len(line) > MAX_NODES:
            raise SystemExit(f"{d}: scene {r['id']} has {len(line)} nodes, over {MAX_NODES}")
        poly[i, :len(line)] = line
        nodes[i] = len(line)
        cs = [(c["x"], c["y"]) for c in r["truth"]["crossings"]][:MAX_CROSSINGS]
        if cs:
            cross[i, :len(cs)] = cs
        right_first[i] = np.hypot(*(line[0] - r["right"]["px"])) < \
            np.hypot(*(line[-1] - r["right"]["px"]))
    if old is not None:
        if "poly" not in old:
            raise SystemExit(f"{out}: an older cache without the auxiliary labels; delete it")
        poly = np.concatenate([old["poly"], poly])
        cross = np.concatenate([old["cross"], cross])
        right_first = np.concatenate([old["right_first"], right_first])
        nodes = np.concatenate([old["nodes"], nodes])
        x = np.concatenate([old["x"], x])
        pts = np.concatenate([old["pts"], pts])
        ho = np.concatenate([old["has_oracle"], ho])
        ids = np.concatenate([old["ids"], ids])
    tmp = out + ".tmp.npz"
    np.savez(tmp, x=x, pts=pts, has_oracle=ho, ids=ids, poly=poly, cross=cross,
             right_first=right_first, nodes=nodes)
    os.replace(tmp, out)
    print(f"{out}: added {n}, {len(ids)} rows, {int(ho.sum())} with an oracle move")


if __name__ == "__main__":
    main()
