"""Writes the rows of a HULK cache (hulk_cache.py) that are states after Node Deletions:

    python models/train/hulk_cache_subset.py DATASET_DIR CACHE.npz OUT.npz

DATASET_DIR is the set the cache was made from (`untangle dataset hulk --from-logs`); a
row is kept when `hulk_eval.kind` of its labels.jsonl row is "after-deletions" (the split
`hulk_eval.py --by-kind` reports). Listing OUT.npz beside the whole cache in `hulk.py --cache`
weighs those states up, since that is where the loop's pull and hold errors are.
"""
import json
import sys

import numpy as np

from hulk_eval import kind


def main():
    if len(sys.argv) != 4:
        raise SystemExit(__doc__)
    d, cache, out = sys.argv[1:]
    kinds = {}
    with open(f"{d}/labels.jsonl") as fh:
        for line in fh:
            r = json.loads(line)
            kinds[r["id"]] = kind(r)
    c = dict(np.load(cache))
    missing = [int(i) for i in c["ids"] if int(i) not in kinds]
    if missing:
        raise SystemExit(f"{cache}: {len(missing)} rows (first id {missing[0]}) are not in {d}")
    keep = np.array([kinds[int(i)] == "after-deletions" for i in c["ids"]], bool)
    np.savez(out, **{k: v[keep] for k, v in c.items()})
    print(f"{out}: {int(keep.sum())} of {len(keep)} rows, "
          f"{int(c['has_oracle'][keep].sum())} with an oracle move")


if __name__ == "__main__":
    main()
