"""Trains LOKI (Sec. V-A): N x 3 x 200 x 200 crops -> (cos 2θ, sin 2θ) and a 200x200
heatmap of the recentred grasp point.

    python models/train/loki.py --data /work/data/loki --seed 0 --out models/loki.onnx

Crops come from `untangle dataset loki`, made by the runtime's own sampling
(src/perception/loki.rs crop_into: c + (60/200)((u, v) - (100, 100)), c clamped), so the
offset decoded at run time, c + γ(argmax H - (100, 100)), is unbiased.
Architecture (ours; the paper's is a ResNet-18): AveragePool(4) to 50x50, a small conv net;
θ head = global pooling + linear -> 2 (the doubled-angle form, no wrap-around); heatmap
head = 50x50 logits, bilinear x4 to 200x200 (a fixed ConvTranspose). Batch dimension symbolic.
Augmentation: image adjustments; affine: rotation about the crop centre (θ rotates with
it), flips (θ -> 180° - θ / -θ), small scale.
"""
import argparse
import json
import time

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

import common

SIZE, POOL = 200, 4
G = SIZE // POOL
SIGMA = 5.0  # crop px
GAMMA = 60.0 / 200.0


def block(cin, cout, stride=1, dil=1):
    return nn.Sequential(
        nn.Conv2d(cin, cout, 3, stride=stride, padding=dil, dilation=dil, bias=False),
        nn.BatchNorm2d(cout),
        nn.ReLU(inplace=True),
    )


def bilinear_up4():
    """Fixed ConvTranspose (k 8, stride 4, pad 2) = bilinear x4 upsampling with
    align_corners=False (output px u samples input (u + 0.5)/4 - 0.5), border aside.
    tract cannot run Resize with a symbolic batch, ConvTranspose it can."""
    up = nn.ConvTranspose2d(1, 1, 8, stride=4, padding=2, bias=False)
    f = np.array([1 - abs(i - 3.5) / 4 for i in range(8)], dtype=np.float32)
    with torch.no_grad():
        up.weight.copy_(torch.from_numpy(np.outer(f, f))[None, None])
    up.weight.requires_grad_(False)
    return up


class LokiNet(nn.Module):
    def __init__(self, c=16):
        super().__init__()
        self.e1 = block(3, c)  # 50
        self.e2 = nn.Sequential(block(c, 2 * c, 2), block(2 * c, 2 * c))  # 25
        self.e3 = nn.Sequential(block(2 * c, 4 * c, 2), block(4 * c, 4 * c, dil=2))  # 13
        self.theta = nn.Linear(8 * c, 2)
        self.u2 = nn.ConvTranspose2d(4 * c, 2 * c, 3, stride=2, padding=1)  # 13 -> 25
        self.d2 = nn.Sequential(nn.ReLU(inplace=True), block(4 * c, 2 * c))
        self.u1 = nn.ConvTranspose2d(2 * c, c, 4, stride=2, padding=1)  # 25 -> 50
        self.d1 = nn.Sequential(nn.ReLU(inplace=True), nn.Conv2d(2 * c, c, 1),
                                nn.ReLU(inplace=True), nn.Conv2d(c, 1, 3, padding=1))

    def forward(self, x):
        e1 = self.e1(x)
        e2 = self.e2(e1)
        e3 = self.e3(e2)
        g = torch.cat([e3.mean(dim=(2, 3)), e3.amax(dim=(2, 3))], 1)
        th = self.theta(g)
        d2 = self.d2(torch.cat([self.u2(e3), e2], 1))
        h = self.d1(torch.cat([self.u1(d2), e1], 1))  # N x 1 x 50 x 50 logits
        return th, h


class Exported(nn.Module):
    def __init__(self, net):
        super().__init__()
        self.net = net
        self.pool = nn.AvgPool2d(POOL)
        self.up = bilinear_up4()

    def forward(self, crop):
        th, h = self.net(self.pool(crop))
        return th, self.up(h)


def load(data):
    rows = in_window(common.read_jsonl(f"{data}/labels.jsonl", "crop"))
    xs = np.zeros((len(rows), 3, G, G), dtype=np.float16)
    tgt = np.zeros((len(rows), 2), dtype=np.float32)
    th = np.zeros(len(rows), dtype=np.float32)
    for i, r in enumerate(rows):
        xs[i] = common.pool_u8(common.load_png(f"{data}/{r['crop']}"), POOL)
        tgt[i] = r["target"]
        th[i] = r["theta_deg"]
    return rows, torch.from_numpy(xs), torch.from_numpy(tgt), torch.from_numpy(th)


def augment(x, tgt, th, gen):
    """Rotation about the crop centre, flips, scale; on the pooled 50x50 image. Crop
    coordinates: pooled cell q covers crop px 4q..4q+3, centre 4q + 1.5."""
    b = x.shape[0]
    a, rot = common.affine_matrices(b, gen, 180.0, (0.9, 1.1), 0.0, SIZE, SIZE)
    flip = torch.rand(b, generator=gen) < 0.5
    fm = torch.eye(3).repeat(b, 1, 1)
    fm[flip, 0, 0] = -1.0
    fm[flip, 0, 2] = SIZE - 1.0
    full = torch.cat([a, torch.tensor([0.0, 0, 1.0]).expand(b, 1, 3)], 1) @ fm
    new_t = common.apply_affine(full[:, :2, :], tgt[:, None, :])[:, 0]
    # Image y is down: a rotation matrix [[c,-s],[s,c]] in (x, y-down) turns directions by
    # +rot in the image-frame angle atan2(dy, dx); a flip in x maps angle a -> 180 - a.
    th_new = torch.where(flip, 180.0 - th, th) + torch.rad2deg(rot)
    s = torch.tensor([[POOL, 0, 1.5], [0, POOL, 1.5], [0, 0, 1.0]])
    ap = (torch.linalg.inv(s) @ full @ s)[:, :2, :]
    x = common.warp(x, ap, padding="border")
    return common.photometric(x, gen), new_t, th_new


def heat_target(tgt):
    """Normalised Gaussian (sigma 5 crop px) over the 50x50 cells (centres 4q + 1.5)."""
    c = torch.arange(G, dtype=torch.float32) * POOL + 1.5
    dx = c[None, None, :] - tgt[:, 0, None, None]
    dy = c[None, :, None] - tgt[:, 1, None, None]
    g = torch.exp(-(dx * dx + dy * dy) / (2 * SIGMA * SIGMA))
    return g / g.sum(dim=(1, 2), keepdim=True)


def loss_fn(th_pred, h, tgt, th):
    r = torch.deg2rad(2 * th)
    lt = F.mse_loss(th_pred, torch.stack([torch.cos(r), torch.sin(r)], 1))
    logp = F.log_softmax(h.flatten(1), 1)
    lh = -(heat_target(tgt).flatten(1) * logp).sum(1).mean()
    return lt, lh


def predict(model, x):
    """Runs the exported graph (pool + Resize) as the runtime does; x: N x 3 x 200 x 200."""
    with torch.no_grad():
        th, h = model(x)
    th = th.numpy()
    ang = np.rad2deg(np.arctan2(th[:, 1], th[:, 0])) / 2.0 % 180.0
    h = h[:, 0].numpy()
    flat = h.reshape(len(h), -1).argmax(1)
    return ang, np.stack([flat % SIZE, flat // SIZE], 1).astype(np.float64)


def seg_dist(line, p):
    """Distance (crop px) from p to the centre line (pieces separated by nulls)."""
    best = np.inf
    pts = [None if q[0] is None else np.array(q, dtype=np.float64) for q in line]
    for a, b in zip(pts[:-1], pts[1:]):
        if a is None or b is None:
            continue
        ab = b - a
        t = np.clip(np.dot(p - a, ab) / max(np.dot(ab, ab), 1e-12), 0, 1)
        best = min(best, np.linalg.norm(a + t * ab - p))
    return best


def in_window(rows):
    """Crops whose keypoint lies in the window (a keypoint that left the frame after a
    Node Deletion is clamped away from its window: no label to learn)."""
    return [r for r in rows if all(8 <= t <= SIZE - 9 for t in r["target"])]


def evaluate(net, data):
    rows = in_window(common.read_jsonl(f"{data}/labels.jsonl", "crop"))
    model = Exported(net).eval()
    angs, args_ = [], []
    for i in range(0, len(rows), 32):
        batch = np.stack([common.load_png(f"{data}/{r['crop']}").transpose(2, 0, 1)
                          for r in rows[i:i + 32]]).astype(np.float32) / 255.0
        a, m = predict(model, torch.from_numpy(batch))
        angs.append(a)
        args_.append(m)
    ang, am = np.concatenate(angs), np.concatenate(args_)
    th = np.array([r["theta_deg"] for r in rows])
    d = np.abs(ang - th) % 180.0
    ang_err = np.minimum(d, 180.0 - d)
    tgt = np.array([r["target"] for r in rows])
    # Frame pixels: gamma * crop px.
    point_err = GAMMA * np.linalg.norm(am - tgt, axis=1)
    line_err = np.array([GAMMA * seg_dist(r["centreline"], am[i]) for i, r in enumerate(rows)])
    start = GAMMA * np.linalg.norm(tgt - 100.0, axis=1)
    start_line = np.array([GAMMA * seg_dist(r["centreline"], np.array([100.0, 100.0]))
                           for r in rows])
    return {
        "crops": len(rows),
        "angle_median_deg": float(np.median(ang_err)),
        "angle_within_10deg": float((ang_err <= 10).mean()),
        "point_to_label_median_px": float(np.median(point_err)),
        "point_to_centreline_median_px": float(np.median(line_err)),
        "point_within_2px_of_centreline": float((line_err <= 2).mean()),
        "unrefined_to_centreline_median_px": float(np.median(start_line)),
        "unrefined_to_label_median_px": float(np.median(start)),
    }


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", required=True)
    ap.add_argument("--val")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", required=True)
    ap.add_argument("--epochs", type=int, default=20)
    ap.add_argument("--batch", type=int, default=32)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--minutes", type=float, default=1e9)
    args = ap.parse_args()
    common.setup(args.seed, args.threads)
    t = common.Timer()
    rows, x, tgt, th = load(args.data)
    print(f"loaded {len(x)} crops in {t}", flush=True)
    net = LokiNet()
    opt = torch.optim.AdamW(net.parameters(), lr=2e-3, weight_decay=1e-4)
    steps = args.epochs * ((len(x) + args.batch - 1) // args.batch)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=2e-3, total_steps=steps)
    gen = torch.Generator().manual_seed(args.seed)
    done = 0
    for epoch in range(args.epochs):
        net.train()
        perm = torch.randperm(len(x), generator=gen)
        tl = th_ = 0.0
        for i in range(0, len(x), args.batch):
            idx = perm[i:i + args.batch]
            xb, tb, thb = augment(x[idx].float(), tgt[idx], th[idx], gen)
            p_th, h = net(xb)
            lt, lh = loss_fn(p_th, h, tb, thb)
            loss = 4.0 * lt + lh
            opt.zero_grad()
            loss.backward()
            opt.step()
            if done < steps - 1:
                sched.step()
            done += 1
            tl += lt.item() * len(idx)
            th_ += lh.item() * len(idx)
        print(f"epoch {epoch} theta {tl / len(x):.4f} heat {th_ / len(x):.4f} ({t})", flush=True)
        if (time.time() - t.t0) / 60 > args.minutes:
            print("time budget reached", flush=True)
            break
    net.eval()
    res = {}
    if args.val:
        res["heldout"] = evaluate(net, args.val)
    size = common.export(Exported(net), torch.zeros(2, 3, SIZE, SIZE), args.out,
                         ["crop"], ["theta", "heatmap"],
                         {"crop": {0: "N"}, "theta": {0: "N"}, "heatmap": {0: "N"}})
    res.update({"bytes": size, "seed": args.seed, "epochs_run": epoch + 1, "train_time": str(t),
                "data": args.data})
    print(json.dumps(res, indent=1))
    with open(args.out + ".metrics.json", "w") as f:
        json.dump(res, f, indent=1)


if __name__ == "__main__":
    main()
