"""Where BRUCE would have accepted pull and hold, reconstructed from a dataset row.

BRUCE (`hil/src/oracle.rs`) deletes the first crossing the right endpoint's trace passes
under. It grasps the under strand on the far side of that crossing and the over strand on
either side of it, each at one of seven offsets from the crossing (6-20 mm along the
cable, 4-13.3 segments), the offset with the most image clearance. The label is one point
of a stretch about 37 px long (pull) or two such stretches (hold), so a pull/hold error
against the label alone mixes "wrong place" with "another offset of the same grasp".

The rows carry the cable's polyline (node order) and the labelled points, not the crossing
BRUCE chose, so `regions` recovers it: the label's position along the cable, minus each
allowed offset, is the crossing exactly when it lies on another strand. A row whose
reconstruction does not close within `TOL_PX` is reported, not guessed.
"""
import numpy as np

SEGMENT_M = 0.0015  # the rest segment, 1.5 mm in every tier (longer cables have more nodes)
OFFSETS_M = (0.006, 0.008, 0.010, 0.012, 0.014, 0.017, 0.020)  # oracle.rs OFFSETS
OFFSETS = tuple(o / SEGMENT_M for o in OFFSETS_M)  # in segments
SKIP = 5.0  # segments within which a strand is the point's own (2r / l0 = 3.3, rounded up)
TOL_PX = 2.0  # a reconstructed crossing must lie this close to the other strand


def point_at(poly, at):
    at = float(np.clip(at, 0, len(poly) - 1))
    i = min(int(np.floor(at)), len(poly) - 2)
    f = at - i
    return poly[i] + (poly[i + 1] - poly[i]) * f


def project(poly, p, exclude=None):
    """(position along the cable, distance) of the point of `poly` nearest `p`; with
    `exclude = (at, skip)`, segments within `skip` of `at` are ignored."""
    a, b = poly[:-1], poly[1:]
    ab = b - a
    t = np.clip(((p - a) * ab).sum(1) / np.maximum((ab * ab).sum(1), 1e-12), 0, 1)
    d = np.linalg.norm(a + ab * t[:, None] - p, axis=1)
    if exclude is not None:
        at, skip = exclude
        d = np.where(np.abs(np.arange(len(d)) + 0.5 - at) <= skip, np.inf, d)
    k = int(np.argmin(d))
    return k + float(t[k]), float(d[k])


def regions(row):
    """BRUCE's acceptable stretches for `row`: {"pull": [(a, b)], "hold": [(a, b), (c, d)]}
    in positions along the cable (segments), or None when the row has no move or the
    crossing cannot be recovered within TOL_PX."""
    if row.get("pull") is None:
        return None
    poly = np.asarray(row["polyline"], dtype=float)
    last = len(poly) - 1
    # Right endpoint: node 0 when it has the larger pixel x (oracle::endpoints).
    toward_right = -1.0 if poly[last][0] < poly[0][0] else 1.0
    pull_at, _ = project(poly, np.asarray(row["pull"]["px"]))
    best = None
    for o in OFFSETS:
        under_at = pull_at + toward_right * o
        if not 0 <= under_at <= last:
            continue
        over_at, gap = project(poly, point_at(poly, under_at), (under_at, SKIP))
        if best is None or gap < best[0]:
            best = (gap, under_at, over_at)
    if best is None or best[0] > TOL_PX:
        return None
    _, under_at, over_at = best
    lo, hi = OFFSETS[0], OFFSETS[-1]
    away = -toward_right
    pull = [tuple(sorted((under_at + away * lo, under_at + away * hi)))]
    hold = [(over_at - hi, over_at - lo), (over_at + lo, over_at + hi)]
    clip = lambda s: (max(0.0, s[0]), min(float(last), s[1]))
    return {"pull": [clip(s) for s in pull], "hold": [clip(s) for s in hold],
            "under_at": under_at, "over_at": over_at}


def grasp_check(row, reg, name, p, tol=8.0):
    """(distance from `p` to the acceptable stretches of `name`, whether `p` grasps one:
    the cable point nearest `p` lies in a stretch and within `tol` px)."""
    poly = np.asarray(row["polyline"], dtype=float)
    dist = np.inf
    for a, b in reg[name]:
        ts = np.linspace(a, b, max(2, int((b - a) * 4) + 1))
        pts = np.stack([point_at(poly, t) for t in ts])
        dist = min(dist, float(np.linalg.norm(pts - p, axis=1).min()))
    at, d = project(poly, np.asarray(p, dtype=float))
    inside = any(a - 0.5 <= at <= b + 0.5 for a, b in reg[name])
    return dist, bool(inside and d <= tol)


def main():
    """`python models/train/bruce_regions.py DIR...`: how many labelled rows rebuild, and
    whether each label hold falls inside the stretches rebuilt from its pull (a check
    that the rebuild is BRUCE's: the hold is not used to find the crossing)."""
    import json
    import sys

    for d in sys.argv[1:]:
        rows = [json.loads(line) for line in open(f"{d}/labels.jsonl")]
        moves = [r for r in rows if r.get("pull") is not None]
        rebuilt = [(r, regions(r)) for r in moves]
        rebuilt = [(r, g) for r, g in rebuilt if g is not None]
        holds = sum(grasp_check(r, g, "hold", np.asarray(r["hold"]["px"]), tol=1.0)[1]
                    for r, g in rebuilt)
        print(f"{d}: {len(moves)} rows with a move, {len(rebuilt)} rebuilt, "
              f"label hold inside its stretches in {holds}")


if __name__ == "__main__":
    main()
