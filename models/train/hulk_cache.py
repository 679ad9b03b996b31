"""Caches a HULK dataset's in-view scenes pooled to 160x120, for fast epochs:

    python models/train/hulk_cache.py /work/data/s4 /tmp/hulk_s4.npz [POOL]

Writes x (N x 3 x 480/k x 640/k uint8 = round(255 * the AveragePool(k) of the frame; k =
POOL, 4 by default, the arch's: hulk.ARCHS), pts (N x
4 x 2: left, right, pull, hold in frame px; zeros where there is no oracle move),
has_oracle (N) and ids (N), rows in labels.jsonl order. Run again on a growing set: rows
already cached are kept and only new ones are added, so the file stays a prefix of
labels.jsonl (`hulk.py --cache PATH:N` takes its first N rows).
"""
import os
import sys

import numpy as np

import common
import hulk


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
    for i, r in enumerate(rows):
        img = common.load_png(f"{d}/{r['image']}")
        x[i] = np.round(common.pool_u8(img, hulk.POOL) * 255).astype(np.uint8)
        pts[i, 0], pts[i, 1] = r["left"]["px"], r["right"]["px"]
        if r["pull"] is not None:
            pts[i, 2], pts[i, 3] = r["pull"]["px"], r["hold"]["px"]
            ho[i] = True
        ids[i] = r["id"]
    if old is not None:
        x = np.concatenate([old["x"], x])
        pts = np.concatenate([old["pts"], pts])
        ho = np.concatenate([old["has_oracle"], ho])
        ids = np.concatenate([old["ids"], ids])
    tmp = out + ".tmp.npz"
    np.savez(tmp, x=x, pts=pts, has_oracle=ho, ids=ids)
    os.replace(tmp, out)
    print(f"{out}: added {n}, {len(ids)} rows, {int(ho.sum())} with an oracle move")


if __name__ == "__main__":
    main()
