"""Trains HULK (Sec. IV-B): 640x480 RGB -> 4 heatmaps (left, right, pull, hold).

    python models/train/hulk.py --data /work/data/hulk --seed 0 --out models/hulk.onnx

Architecture (ours, for the 40 ms budget; the paper's is a dilated ResNet-34 at full
resolution): AveragePool(4) to 160x120 inside the graph, a small encoder-decoder with
dilated convolutions and a skip, sigmoid heatmaps at stride 8 ([1, 4, 60, 80]).
Targets: Gaussians of sigma = 8 image px, peak 1, centred on each label; pull/hold are
masked out of the loss on states where the oracle has no move. Augmentation: the paper's
image adjustments and affine transforms (rotation, scale, shift), skipping a transform
that would swap which endpoint is left (the labels are defined by pixel x).
"""
import argparse
import json

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

import common

POOL = 4  # input pooling inside the graph: 640x480 -> 160x120
STRIDE = 8  # heatmap stride in frame pixels (contract: s in {1, 2, 4, 8})
W, H = common.FRAME_W // STRIDE, common.FRAME_H // STRIDE
PW, PH = common.FRAME_W // POOL, common.FRAME_H // POOL
SIGMA = 8.0


def block(cin, cout, stride=1, dil=1):
    return nn.Sequential(
        nn.Conv2d(cin, cout, 3, stride=stride, padding=dil, dilation=dil, bias=False),
        nn.BatchNorm2d(cout),
        nn.ReLU(inplace=True),
    )


class HulkNet(nn.Module):
    """Works on the pooled 160x120 image, heatmap logits at 80x60 (stride 8 in the frame);
    `Exported` adds the pooling and the sigmoid."""

    def __init__(self, c=12):
        super().__init__()
        self.e1 = nn.Sequential(block(3, c), block(c, 2 * c, 2))  # 60x80
        self.e2 = block(2 * c, 4 * c, 2)  # 30x40
        self.ctx = nn.Sequential(block(4 * c, 4 * c, dil=2), block(4 * c, 4 * c, dil=4))
        self.d1 = nn.Sequential(nn.Conv2d(4 * c + 2 * c, 2 * c, 1), nn.ReLU(inplace=True),
                                block(2 * c, 2 * c))
        self.head = nn.Conv2d(2 * c, 4, 1)

    def forward(self, x):
        e1 = self.e1(x)
        e2 = self.ctx(self.e2(e1))
        up = F.interpolate(e2, scale_factor=2.0, mode="nearest")
        return self.head(self.d1(torch.cat([up, e1], 1)))  # logits, 60x80


class Exported(nn.Module):
    def __init__(self, net):
        super().__init__()
        self.net = net
        self.pool = nn.AvgPool2d(POOL)

    def forward(self, image):
        return torch.sigmoid(self.net(self.pool(image)))


def cell_centres():
    u = (torch.arange(W, dtype=torch.float32) + 0.5) * STRIDE - 0.5
    v = (torch.arange(H, dtype=torch.float32) + 0.5) * STRIDE - 0.5
    return u, v


def targets(pts):
    """pts B x 4 x 2 (image px) -> B x 4 x H x W Gaussians (sigma 8 px, peak 1)."""
    u, v = cell_centres()
    dx = u[None, None, None, :] - pts[:, :, 0, None, None]
    dy = v[None, None, :, None] - pts[:, :, 1, None, None]
    return torch.exp(-(dx * dx + dy * dy) / (2 * SIGMA * SIGMA))


def decode(h, window=12.0):
    """The runtime's decode (src/perception/hulk.rs): first row-major peak, soft-argmax of
    max(h, 0) within +-12 image px. h: B x 4 x H x W (numpy) -> B x 4 x 2."""
    b, k = h.shape[:2]
    u, v = [t.numpy() for t in cell_centres()]
    out = np.zeros((b, k, 2))
    for i in range(b):
        for j in range(k):
            m = h[i, j]
            py, px = np.unravel_index(np.argmax(m), m.shape)
            cx, cy = u[px], v[py]
            mx = np.abs(u - cx) <= window
            my = np.abs(v - cy) <= window
            w = np.maximum(m[np.ix_(my, mx)], 0)
            s = w.sum()
            if s <= 0:
                out[i, j] = (cx, cy)
            else:
                out[i, j, 0] = (w.sum(0) * u[mx]).sum() / s
                out[i, j, 1] = (w.sum(1) * v[my]).sum() / s
    return out


def in_view(r):
    """Scenes whose keypoints are all in the frame: an oracle pull can push part of the
    cable out of view, and a keypoint HULK cannot see has no heatmap target."""
    pts = [r[k]["px"] for k in ("left", "right", "pull", "hold") if r[k] is not None]
    return all(0 <= x < common.FRAME_W and 0 <= y < common.FRAME_H for x, y in pts)


def load(data):
    rows = [r for r in common.read_jsonl(f"{data}/labels.jsonl", "image") if in_view(r)]
    xs = np.zeros((len(rows), 3, PH, PW), dtype=np.float16)
    pts = np.zeros((len(rows), 4, 2), dtype=np.float32)
    has_oracle = np.zeros(len(rows), dtype=bool)
    for i, r in enumerate(rows):
        xs[i] = common.pool_u8(common.load_png(f"{data}/{r['image']}"), POOL)
        pts[i, 0] = r["left"]["px"]
        pts[i, 1] = r["right"]["px"]
        if r["pull"] is not None:
            pts[i, 2] = r["pull"]["px"]
            pts[i, 3] = r["hold"]["px"]
            has_oracle[i] = True
    return rows, torch.from_numpy(xs), torch.from_numpy(pts), torch.from_numpy(has_oracle)


def augment(x, pts, gen):
    b = x.shape[0]
    a, _ = common.affine_matrices(b, gen, 20.0, (0.9, 1.1), 40.0, common.FRAME_W, common.FRAME_H)
    new = common.apply_affine(a, pts)
    # Keep the left/right labelling (by pixel x) and keep points in the frame.
    bad = (new[:, 0, 0] > new[:, 1, 0]) | (new[..., 0].min(1).values < 8) | \
        (new[..., 0].max(1).values > common.FRAME_W - 9) | (new[..., 1].min(1).values < 8) | \
        (new[..., 1].max(1).values > common.FRAME_H - 9)
    eye = torch.tensor([[1.0, 0, 0], [0, 1.0, 0]])
    a[bad] = eye
    new[bad] = pts[bad]
    # The warp runs on the pooled image: scale the translation into pooled pixels. Pooled
    # pixel q covers frame pixels 4q..4q+3, centre 4q + 1.5: p = 4 q + 1.5.
    s = torch.tensor([[POOL, 0, 1.5], [0, POOL, 1.5], [0, 0, 1.0]])
    full = torch.cat([a, torch.tensor([0.0, 0, 1.0]).expand(b, 1, 3)], 1)
    ap = (torch.linalg.inv(s) @ full @ s)[:, :2, :]
    x = common.warp(x, ap)
    return common.photometric(x, gen), new


def evaluate(net, x, pts, has_oracle, rows=None):
    net.eval()
    preds = []
    with torch.no_grad():
        for i in range(0, len(x), 32):
            preds.append(torch.sigmoid(net(x[i:i + 32].float())).numpy())
    pred = decode(np.concatenate(preds))
    err = np.linalg.norm(pred - pts.numpy(), axis=2)  # B x 4
    m = has_oracle.numpy()
    res = {
        "endpoint_median_px": float(np.median(err[:, :2])),
        "pull_median_px": float(np.median(err[m, 2])) if m.any() else None,
        "hold_median_px": float(np.median(err[m, 3])) if m.any() else None,
        "endpoint_within_8px": float((err[:, :2] <= 8).mean()),
        "pull_within_8px": float((err[m, 2] <= 8).mean()) if m.any() else None,
        "hold_within_8px": float((err[m, 3] <= 8).mean()) if m.any() else None,
        "scenes": int(len(x)),
        "scenes_with_oracle": int(m.sum()),
    }
    if rows is not None:
        # Right strand: the predicted point is nearer the labelled strand's stretch of
        # cable (+-3 nodes around the label's node) than any other stretch.
        ok = {"pull": [], "hold": []}
        for i, r in enumerate(rows):
            if not m[i]:
                continue
            poly = np.array(r["polyline"])
            for j, name in ((2, "pull"), (3, "hold")):
                p = pred[i, j]
                lab = pts[i, j].numpy()
                d_nodes = np.linalg.norm(poly - lab, axis=1)
                k = int(np.argmin(d_nodes))
                seg = segment_dist(poly, p)
                near = int(np.argmin(seg))
                ok[name].append(abs(near - k) <= 3 and seg[near] <= 8.0)
        res["pull_right_strand"] = float(np.mean(ok["pull"])) if ok["pull"] else None
        res["hold_right_strand"] = float(np.mean(ok["hold"])) if ok["hold"] else None
    return res, pred


def segment_dist(poly, p):
    """Distance from p to each segment of the polyline (len N-1)."""
    a, b = poly[:-1], poly[1:]
    ab = b - a
    t = np.clip(((p - a) * ab).sum(1) / np.maximum((ab * ab).sum(1), 1e-12), 0, 1)
    q = a + ab * t[:, None]
    return np.linalg.norm(q - p, axis=1)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", required=True)
    ap.add_argument("--val", help="held-out dataset dir (other seed)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", required=True)
    ap.add_argument("--epochs", type=int, default=30)
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--minutes", type=float, default=1e9, help="stop training after this")
    args = ap.parse_args()
    common.setup(args.seed, args.threads)
    t = common.Timer()
    rows, x, pts, has_o = load(args.data)
    print(f"loaded {len(x)} scenes ({int(has_o.sum())} with an oracle move) in {t}", flush=True)
    net = HulkNet()
    opt = torch.optim.AdamW(net.parameters(), lr=2e-3, weight_decay=1e-4)
    steps = args.epochs * ((len(x) + args.batch - 1) // args.batch)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=2e-3, total_steps=steps)
    gen = torch.Generator().manual_seed(args.seed)
    done = 0
    for epoch in range(args.epochs):
        net.train()
        perm = torch.randperm(len(x), generator=gen)
        tot = 0.0
        for i in range(0, len(x), args.batch):
            idx = perm[i:i + args.batch]
            xb, pb = augment(x[idx].float(), pts[idx], gen)
            tg = targets(pb)
            mask = torch.ones(len(idx), 4, 1, 1)
            mask[~has_o[idx], 2:] = 0.0
            logits = net(xb)
            # Positive cells are rare: weight them up so the peak is learned.
            w = mask * (1.0 + 20.0 * tg)
            loss = (F.binary_cross_entropy_with_logits(logits, tg, reduction="none") * w).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            if done < steps - 1:
                sched.step()
            done += 1
            tot += loss.item() * len(idx)
        print(f"epoch {epoch} loss {tot / len(x):.4f} ({t})", flush=True)
        if (time.time() - t.t0) / 60 > args.minutes:
            print("time budget reached", flush=True)
            break
    res = {"train": evaluate(net, x, pts, has_o)[0]}
    if args.val:
        vrows, vx, vpts, vo = load(args.val)
        res["heldout"] = evaluate(net, vx, vpts, vo, vrows)[0]
    size = common.export(Exported(net), torch.zeros(1, 3, common.FRAME_H, common.FRAME_W),
                         args.out, ["image"], ["heatmaps"])
    res.update({"bytes": size, "seed": args.seed, "epochs_run": epoch + 1, "train_time": str(t),
                "data": args.data})
    print(json.dumps(res, indent=1))
    with open(args.out + ".metrics.json", "w") as f:
        json.dump(res, f, indent=1)


import time  # noqa: E402

if __name__ == "__main__":
    main()
