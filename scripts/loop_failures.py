#!/usr/bin/env python3
"""What the closed loop's flight logs say about its failures (docs/closed-loop.md).

Reads the MCAP logs `untangle sim --out DIR` writes (one per trial; pass each run's
directories, e.g. /work/s9/NAME-t1 … -t4) and prints, over all of them:

- `kinds`: failures by referee kind, a two-strand close's jaw role (the decision's tuple
  with no motion is the hold) and the decision it ended at (2 = the first Node Deletion);
- `span`: the endpoints' distance on the table before and after the first primitive
  (the Reidemeister move), by outcome;
- `footprint`: the share of cable pixels (min RGB > 150) inside each Node Deletion jaw's
  footprint in the decision's frame (±4.45 mm along the closing axis, ±2 mm across, at
  400 px per 150 mm), for jaws that closed on one strand and for those that closed on two;
- `width`: the same jaws' cable run along the closing axis through the grasp point (px;
  one strand is about 13 px, `src/perception/clearance.rs` calls a run over 18.7 px two
  strands or a crossing), and the grasps the clearance check moved (`sim
  --grasp-clearance`) with what their jaws then closed on;
- `held`: for each jaw that closed on two strands, whether the strands it held were inside
  its capture box (the HIL gripper's: ±(4.45 + r/4) mm along the closing axis,
  ±(2 + r/2) mm across) in the decision's frame, from the logged cable (`/hil/cable`,
  projected with the HIL's default overhead camera). Strands outside it at the frame
  moved, or the jaw landed elsewhere, between the picture and the close.

- `closes`: from the world at each Node Deletion jaw's close (`/hil/close`, recorded by
  the HIL since session 13), by what the jaw caught and its role: how far the jaw began to
  close from its grasp point (and along its closing axis), its yaw error, how far the
  held nodes moved between the frame and the start of the close and during the close,
  whether each held strand was inside the jaw's box (the jaw as it began to close) at
  the frame and at the start, the tip's height as it began to close (above the 2 mm grasp
  height: the descent stopped on contact), whether the held strands lay one on the other, how far
  apart the two jaws were (and the two-strand rate by that), and how far the cable far
  from both jaws (60 mm or more) moved: its drift while settling.

- `plan DATASET DIR...`: for each Node Deletion, whether each jaw held the strand BRUCE
  planned on the decision's cable (DATASET: `untangle dataset hulk --from-logs DIR...` of
  the same DIRs) and how the crossing count changed by the next decision.

    python3 scripts/loop_failures.py kinds|span|footprint|width|held|closes DIR...
    python3 scripts/loop_failures.py plan DATASET DIR...

Needs `mcap`, `numpy` and `Pillow` (pip).
"""
import base64
import collections
import glob
import io
import json
import math
import sys

from mcap.reader import make_reader

PX_PER_MM = 400 / 150.0


def trials(dirs):
    """(messages by topic in log order, verdict) per trial log."""
    for d in dirs:
        for f in sorted(glob.glob(f"{d}/*.mcap")):
            topics = collections.defaultdict(list)
            with open(f, "rb") as fh:
                for _, ch, msg in make_reader(fh).iter_messages():
                    if ch.topic.startswith("/dvrk/"):
                        continue
                    topics[ch.topic].append(json.loads(msg.data))
            if topics["/sim/verdict"]:
                yield f, topics, topics["/sim/verdict"][0]


def two_strand_arm(verdict):
    det = verdict["verdict"]["detail"]
    if "strands at once" not in det:
        return None
    return 0 if "Left jaw" in det else 1


def role(decision, arm):
    if decision["state"] == "Reidemeister":
        return "endpoint"
    a = decision["actions"][arm]
    return "hold" if a[3] == 0 and a[4] == 0 else "pull"


def kinds(dirs):
    c = collections.Counter()
    for _, t, v in trials(dirs):
        if v["verdict"]["success"]:
            c["success"] += 1
            continue
        arm = two_strand_arm(v)
        what = f"two strands, {role(t['/perception/decision'][-1], arm)} jaw" if arm is not None \
            else v["verdict"]["detail"][:40]
        c[(v["verdict"]["failure"], what, f"decision {v['decisions']}")] += 1
    for k, n in sorted(c.items(), key=lambda x: -x[1]):
        print(n, k)


def span(dirs):
    import statistics as st
    rows = collections.defaultdict(list)
    for _, t, v in trials(dirs):
        cables = t["/hil/cable"]
        if len(cables) < 2:
            continue
        ends = [(c["points"][0][:2], c["points"][-1][:2]) for c in cables[:2]]
        before, after = (math.dist(a, b) * 1000 for a, b in ends)
        key = "success" if v["verdict"]["success"] else f"{v['verdict']['failure']} at decision {v['decisions']}"
        rows[key].append((before, after))
        rows["all"].append((before, after))
    for k, r in sorted(rows.items()):
        print(f"{k:24s} {len(r):4d} trials, endpoints apart: before {st.median(b for b, _ in r):.0f} mm,"
              f" after the first primitive {st.median(a for _, a in r):.0f} mm (median)")


def footprint_fill(mask, x, y, theta_deg):
    import numpy as np
    h, w = mask.shape
    t = math.radians(theta_deg)
    a = np.array([math.cos(t), math.sin(t)])
    b = np.array([-a[1], a[0]])
    us = np.linspace(-4.45 * PX_PER_MM, 4.45 * PX_PER_MM, 25)
    vs = np.linspace(-2.0 * PX_PER_MM, 2.0 * PX_PER_MM, 9)
    pts = np.array([[x, y] + u * a + v * b for u in us for v in vs])
    xi = np.clip(np.round(pts[:, 0]).astype(int), 0, w - 1)
    yi = np.clip(np.round(pts[:, 1]).astype(int), 0, h - 1)
    return float(mask[yi, xi].mean())


def node_deletion_jaws(dirs):
    """(decision, its frame as an RGB array, arm, what the jaw closed on) for every Node
    Deletion jaw whose outcome the log tells: "one strand" when the trial went on past
    the decision; at a two-strand failure "two strands" or "the other jaw"."""
    import numpy as np
    from PIL import Image
    for _, t, v in trials(dirs):
        frames = [m for m in t["/camera/image"] if m.get("frame_id") != "reference"]
        decisions = t["/perception/decision"]
        bad = two_strand_arm(v)
        # One frame per decision, in order (the log writes the frame, then the decision).
        for k, (d, fr) in enumerate(zip(decisions, frames)):
            if d["state"] != "NodeDeletion":
                continue
            last = k == len(decisions) - 1
            if last and not v["verdict"]["success"] and bad is None:
                continue
            img = np.asarray(Image.open(io.BytesIO(base64.b64decode(fr["data"]))).convert("RGB"))
            for arm in (0, 1):
                if d["actions"][arm] is None:
                    continue
                kind = ("two strands" if arm == bad else "the other jaw") if last and bad is not None \
                    else "one strand"
                yield d, img, arm, kind


def footprint(dirs):
    import numpy as np
    out = collections.defaultdict(list)
    for d, img, arm, kind in node_deletion_jaws(dirs):
        mask = (img.min(axis=2) > 150).astype(float)
        a = d["actions"][arm]
        out[(kind, role(d, arm))].append(footprint_fill(mask, a[0], a[1], a[2]))
    for k in sorted(out):
        x = np.array(out[k])
        q1, q3 = np.percentile(x, [25, 75])
        print(f"{k[0]:14s} {k[1]:5s} {len(x):4d} jaws: fill median {np.median(x):.2f}"
              f" (quartiles {q1:.2f}-{q3:.2f}), over 0.75 in {100 * (x > 0.75).mean():.0f} %")


def run_width(mask, x, y, theta_deg, cable_px=5 * PX_PER_MM, widest=2 * 1.4 * 5 * PX_PER_MM):
    """Length of the cable run along the closing axis nearest (x, y), within half a cable
    width of it (clearance.rs's `run_through`); 0 when there is none."""
    h, w = mask.shape
    t = math.radians(theta_deg)
    a = (math.cos(t), math.sin(t))

    def on(k):
        px, py = round(x + a[0] * k), round(y + a[1] * k)
        return 0 <= px < w and 0 <= py < h and mask[py, px] > 0

    reach = math.ceil(widest)
    seed = next((k for d in range(math.ceil(cable_px / 2) + 1) for k in (d, -d) if on(k)), None)
    if seed is None:
        return 0
    lo = hi = seed
    while lo > -reach and on(lo - 1):
        lo -= 1
    while hi < reach and on(hi + 1):
        hi += 1
    return hi - lo + 1


def width(dirs):
    import numpy as np
    out = collections.defaultdict(list)
    moved = collections.Counter()
    for d, img, arm, kind in node_deletion_jaws(dirs):
        # The host's cable mask: OpenCV's gray > 105 (src/perception/contour.rs).
        img = img.astype(int)
        mask = ((img[..., 0] * 4899 + img[..., 1] * 9617 + img[..., 2] * 1868 + 8192) >> 14) > 105
        a = d["actions"][arm]
        out[(kind, role(d, arm))].append(run_width(mask, a[0], a[1], a[2]))
        if role(d, arm) in [m["grasp"] for m in d["seen"].get("moved", [])]:
            moved[(role(d, arm), kind)] += 1
    for k in sorted(out):
        x = np.array(out[k])
        print(f"{k[0]:14s} {k[1]:5s} {len(x):4d} jaws: run width median {np.median(x):.0f} px,"
              f" over 18.7 px in {100 * (x > 18.7).mean():.0f} %")
    for k in sorted(moved):
        print(f"moved by the clearance check: {k[0]} grasp, then closed on {k[1]}: {moved[k]}")


def to_pixels(points):
    """World points (m) to pixels through the HIL's default camera (hil/src/camera.rs:
    0.40 m above w_c, looking straight down, 0.24 m of table across 640 px)."""
    import numpy as np
    p = np.asarray(points, dtype=float)
    f = 640 * 0.40 / 0.24
    depth = 0.40 - p[:, 2]
    return np.stack([f * p[:, 0] / depth + 320, -f * p[:, 1] / depth + 240], axis=1)


def held(dirs):
    import re
    import numpy as np
    radius_mm = 2.5
    u_cap = (4.45 + 0.25 * radius_mm) * PX_PER_MM
    v_cap = (2.0 + 0.5 * radius_mm) * PX_PER_MM
    counts = collections.Counter()
    outside = []
    for _, t, v in trials(dirs):
        arm = two_strand_arm(v)
        if arm is None:
            continue
        decisions = t["/perception/decision"]
        d = decisions[-1]
        detail = v["verdict"]["detail"]
        spans = [tuple(map(int, s.split("-"))) for s in re.findall(r"\d+-\d+", detail.split("nodes")[-1])]
        cable = to_pixels(t["/hil/cable"][len(decisions) - 1]["points"])
        x, y, theta = d["actions"][arm][:3]
        th = math.radians(theta)
        a = np.array([math.cos(th), math.sin(th)])
        b = np.array([-a[1], a[0]])
        inside = 0
        for lo, hi in spans:
            rel = cable[lo:hi + 1] - np.array([x, y])
            du = np.maximum(np.abs(rel @ a) - u_cap, 0)
            dv = np.maximum(np.abs(rel @ b) - v_cap, 0)
            gap = float(np.hypot(du, dv).min()) / PX_PER_MM
            inside += gap == 0
            outside.append(gap)
        counts[(d["state"], role(d, arm), f"{inside} of {len(spans)} held strands in the box at the frame")] += 1
    for k, n in sorted(counts.items()):
        print(n, k)
    if outside:
        x = np.array(outside)
        print(f"{len(x)} held strands: {100 * (x == 0).mean():.0f} % inside the box at the frame;"
              f" outside it by a median {np.median(x):.1f} mm, over 4 mm in {100 * (x > 4).mean():.0f} %")


def to_table(x, y):
    """A pixel to the table point (m) under it (the inverse of `to_pixels` at z = 0)."""
    f = 640 * 0.40 / 0.24
    return (x - 320) * 0.40 / f, -(y - 240) * 0.40 / f


def in_box(jaw, points, radius=2.5e-3):
    """Per point: inside the open jaw's capture box (hil/src/cable/gripper.rs `advance`:
    |u| <= half gap at the point's height + r/4, |v| <= w/2 + r/2, -r/2 <= z <= 12 mm),
    with the fingers at `jaw`'s opening; and the distance outside it (m, 0 inside)."""
    import numpy as np
    p = np.asarray(points, dtype=float) - np.asarray(jaw["position"])
    c, s = math.cos(jaw["yaw"]), math.sin(jaw["yaw"])
    u, v, z = p[:, 0] * c + p[:, 1] * s, -p[:, 0] * s + p[:, 1] * c, p[:, 2]
    half = np.maximum(0.5 * jaw["opening"] * (1 - np.clip(z, 0, None) / 0.012), 0)
    du = np.maximum(np.abs(u) - half - 0.25 * radius, 0)
    dv = np.maximum(np.abs(v) - 0.002 - 0.5 * radius, 0)
    dz = np.maximum(np.maximum(-0.5 * radius - z, z - 0.012), 0)
    out = np.sqrt(du ** 2 + dv ** 2 + dz ** 2)
    return out == 0, out


def node_deletion_closes(dirs):
    """Per Node Deletion jaw that caught cable: (role, strands held, the decision's action,
    the cable at the decision's frame, the close's start and its catch) from `/hil/close`.
    Only each jaw's first catch after the decision counts (a later one is a close on the
    way home). Logs from before 2026-12-18 07:00 took the start after the first closing
    frame, so a catch in that frame had no start before it and is left out."""
    for _, t, _ in trials(dirs):
        decisions = t["/perception/decision"]
        cables = t["/hil/cable"]
        closes = t["/hil/close"]
        for k, d in enumerate(decisions):
            if d["state"] != "NodeDeletion" or k >= len(cables):
                continue
            end = decisions[k + 1]["t"] if k + 1 < len(decisions) else math.inf
            mine = [c for c in closes if d["t"] <= c["t"] < end]
            for arm, name in ((0, "left"), (1, "right")):
                a = d["actions"][arm]
                caught = next((c for c in mine if c["arm"] == name and c["phase"] == "caught"), None)
                if a is None or caught is None:
                    continue
                began = [c for c in mine if c["arm"] == name and c["phase"] == "began" and c["t"] <= caught["t"]]
                if began:
                    yield role(d, arm), len(caught["held"]), a, cables[k]["points"], began[-1], caught


def closes(dirs):
    """Where the jaw was and where the held cable was, at the frame and at the close."""
    import numpy as np
    rows = collections.defaultdict(lambda: collections.defaultdict(list))
    by_apart = collections.defaultdict(list)
    for rl, strands, a, frame_cable, began, caught in node_deletion_closes(dirs):
        arm = 0 if caught["arm"] == "left" else 1
        key = (f"{min(strands, 2)} strand{'s' if strands > 1 else ''}", rl)
        r = rows[key]
        jaw = began["jaws"][arm]
        other = began["jaws"][1 - arm]
        gx, gy = to_table(a[0], a[1])
        th = math.radians(-a[2])  # image angles turn the other way on the table
        off = np.array(jaw["position"][:2]) - (gx, gy)
        r["landing mm"].append(1e3 * float(np.hypot(*off)))
        r["landing along closing mm"].append(1e3 * abs(off @ (math.cos(th), math.sin(th))))
        r["yaw error deg"].append(abs((math.degrees(jaw["yaw"] - th) + 90) % 180 - 90))
        # The grasp height is 2 mm; a tip higher when it closed stopped on contact.
        r["tip height at began mm"].append(1e3 * jaw["position"][2])
        r["tip over 3 mm at began %"].append(100.0 * (jaw["position"][2] > 3e-3))
        nodes = sorted({i for lo, hi in caught["held"] for i in range(lo, hi + 1)})
        f, b, c = (np.asarray(x)[nodes] for x in (frame_cable, began["cable"], caught["cable"]))
        r["held moved frame->began mm"].append(1e3 * float(np.linalg.norm(b - f, axis=1).max()))
        r["held moved began->caught mm"].append(1e3 * float(np.linalg.norm(c - b, axis=1).max()))
        # Per held strand: was it in the box (the jaw as it began to close) at the frame?
        for lo, hi in caught["held"]:
            span = list(range(lo, hi + 1))
            at_frame = in_box(jaw, np.asarray(frame_cable)[span])[0].any()
            at_began = in_box(jaw, np.asarray(began["cable"])[span])[0].any()
            r["strand in box at frame %"].append(100.0 * at_frame)
            r["strand in box at began %"].append(100.0 * at_began)
        # Stacked: the held strands' heights at the start differ by more than a radius.
        heights = [float(np.median(np.asarray(began["cable"])[lo:hi + 1, 2])) for lo, hi in caught["held"]]
        r["held strands stacked %"].append(100.0 * (max(heights) - min(heights) > 2.5e-3))
        apart = 1e3 * float(np.linalg.norm(np.subtract(jaw["position"][:2], other["position"][:2])))
        r["jaws apart mm"].append(apart)
        r["jaws under 15 mm apart %"].append(100.0 * (apart < 15))
        by_apart["under 15 mm" if apart < 15 else "15 mm or more"].append(strands > 1)
        # The whole cable's drift: nodes 60 mm or more from both jaws as the close began.
        fa, ba = np.asarray(frame_cable), np.asarray(began["cable"])
        jaws = np.array([jaw["position"][:2], other["position"][:2]])
        far = np.linalg.norm(ba[:, None, :2] - jaws[None], axis=2).min(axis=1) >= 0.06
        if far.any():
            r["nodes 60 mm from the jaws moved mm"].append(1e3 * float(np.median(np.linalg.norm((ba - fa)[far], axis=1))))
    for key in sorted(rows):
        r = rows[key]
        print(f"{key[0]}, {key[1]} jaw: {len(r['landing mm'])} closes")
        for m, x in r.items():
            x = np.asarray(x)
            if m.endswith("%"):
                print(f"    {m:34s} {x.mean():5.0f} (of {len(x)})")
            else:
                q1, q3 = np.percentile(x, [25, 75])
                print(f"    {m:34s} median {np.median(x):5.1f} (quartiles {q1:.1f}-{q3:.1f})")
    for k, x in sorted(by_apart.items()):
        print(f"jaws {k} apart: {sum(x)} of {len(x)} closes on two strands ({100 * np.mean(x):.1f} %)")


def plan(args):
    """Did each Node Deletion's jaws hold the strands BRUCE planned, and did it delete?
    args: DATASET DIR..., DATASET being `untangle dataset hulk --from-logs DIR...` of the
    same DIRs (its state k is the picture decision k was made on). A jaw holds BRUCE's
    strand when BRUCE's grasp node (the cable node nearest its label, projected) lies in a
    span the jaw caught, give or take TOL nodes (4.5 mm)."""
    import numpy as np
    TOL = 3
    dataset, dirs = args[0], args[1:]
    by_episode = collections.defaultdict(dict)
    with open(f"{dataset}/labels.jsonl") as fh:
        for line in fh:
            r = json.loads(line)
            by_episode[r["episode"]][r["step"] + (1 if r["reidemeister"] else 0)] = r
    rows, moved = collections.defaultdict(list), collections.defaultdict(list)
    logs = list(trials(dirs))
    assert len(logs) == len(by_episode), f"{len(logs)} logs, {len(by_episode)} episodes in {dataset}"
    for e, (f, t, v) in enumerate(logs):
        states = by_episode[e]
        assert states[0]["world_seed"] == t["/sim/trial"][0]["spec"]["seed"], f
        decisions, cables, closes = t["/perception/decision"], t["/hil/cable"], t["/hil/close"]
        for k, d in enumerate(decisions):
            s = states.get(k)
            if d["state"] != "NodeDeletion" or s is None or s["truth"]["oracle"] is None:
                continue
            after = states.get(k + 1)
            if after is None:
                continue  # the trial ended on this move with no picture after it
            px = to_pixels(cables[k]["points"])
            def node(p):
                return int(np.argmin(np.linalg.norm(px - np.asarray(p), axis=1)))
            planned = {"pull": node(s["truth"]["oracle"]["pull"]), "hold": node(s["truth"]["oracle"]["hold"])}
            end = decisions[k + 1]["t"] if k + 1 < len(decisions) else math.inf
            held = {}
            for arm, name in ((0, "left"), (1, "right")):
                if d["actions"][arm] is None:
                    continue
                caught = next((c for c in closes if d["t"] <= c["t"] < end and c["arm"] == name
                               and c["phase"] == "caught"), None)
                rl = role(d, arm)
                if caught is None:
                    held[rl] = "nothing"
                else:
                    ok = any(lo - TOL <= planned[rl] <= hi + TOL for lo, hi in caught["held"])
                    held[rl] = "BRUCE's" if ok else "another"
            key = f"pull {held.get('pull', 'no jaw')}, hold {held.get('hold', 'no jaw')}"
            rows[key].append(len(after["truth"]["crossings"]) - len(s["truth"]["crossings"]))
            # How far BRUCE's pull node moved by the next picture: a pull that held it
            # drags it the pull's length (130 px, 49 mm).
            moved[key].append(1e3 * float(np.linalg.norm(
                np.asarray(cables[k + 1]["points"][planned["pull"]]) - cables[k]["points"][planned["pull"]])))
    total = sum(len(x) for x in rows.values())
    for rl in ("pull", "hold"):
        n = {what: sum(len(x) for k, x in rows.items() if f"{rl} {what}" in k)
             for what in ("BRUCE's", "another", "nothing")}
        print(f"{rl} jaws: " + ", ".join(f"{w} {c} ({100 * c / max(total, 1):.0f} %)" for w, c in n.items()))
    print(f"{total} Node Deletions with a picture after them; crossings after minus before:")
    for key in sorted(rows, key=lambda k: -len(rows[k])):
        x = np.asarray(rows[key])
        print(f"  {key:34s} {len(x):4d} ({100 * len(x) / total:4.1f} %): fewer {100 * np.mean(x < 0):4.1f} %, "
              f"same {100 * np.mean(x == 0):4.1f} %, more {100 * np.mean(x > 0):4.1f} %, mean {x.mean():+.2f}; "
              f"pull node moved {np.median(moved[key]):4.1f} mm")


if __name__ == "__main__":
    modes = {"kinds": kinds, "span": span, "footprint": footprint, "width": width, "held": held,
             "closes": closes, "plan": plan}
    if len(sys.argv) < 3 or sys.argv[1] not in modes:
        sys.exit(__doc__)
    modes[sys.argv[1]](sys.argv[2:])
