"""Trains SPiDERMan's density comparison (Sec. V-B) in the embedding form:
spiderman_embed.onnx ([1,3,480,640] -> [1,D]) + spiderman_compare.onnx ([1,2D] -> [1,2]).

    python models/train/spiderman.py --data /work/data/s4 /work/data/s5 --limit 2000 \
        --val /work/data/val900 --val-ref /work/data/val900_ref --cache /work/data/cache \
        --arch m --seed 0 --out-embed models/spiderman_embed.onnx \
        --out-compare models/spiderman_compare.onnx

Architecture (ours; the paper's is a 6-channel ResNet-18 on the stacked pair): a frame is
embedded once (AveragePool(--pool) in the graph, a small conv net), so a decision costs one
backbone pass per new frame, in one of two heads (--head):
- linear: global mean + max pooling, linear -> D = 16; the comparison is logits =
  w (e1 - e2) (no bias): a learned scalar density score, compared.
- pair: the last map, 1x1-reduced to PAIR_C channels, flattened (D = PAIR_C x h x w);
  the comparison runs a small conv head on both maps (PairCompare), score = g(f1, f2) -
  g(f2, f1). It can tell where two frames' strands differ, which a summary cannot.
Either way d(I1, I2) and d(I2, I1) are exact complements.

Loss: binary cross-entropy (as the paper) on every ordered pair (pair head: up to
MAX_PAIRS unordered pairs) of a batch whose densities
(HIL density, hil/src/density.rs) differ by more than TIE — which includes the
consecutive-step pairs of the oracle's untangling runs when they share a batch — plus an
auxiliary regression (weight --aux) of a scalar score (linear: s(I) = w . e(I); pair: a
training-only linear map of the map's mean + max) onto the density
through a learned affine map: the label is a scalar, so every scene carries its own
supervision, not only its ordering against the other 31 of its batch. Augmentation (the
paper's): image adjustments and affine transforms (rotation, mirror, scale, shift),
density being invariant to them.

Inputs are cached as the pooled frames (160x120 or 320x240) rounded to uint8 (`--cache`),
so training reads thousands of scenes from memory; the exported graph pools the full frame itself.
Evaluation (held-out figures, the Eq. 4 reference comparison): spiderman_eval.py.
"""
import argparse
import json
import os
import time

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

import common
import spiderman_eval

POOL = 4  # input pooling inside the graph (--pool)
W, H = common.FRAME_W // POOL, common.FRAME_H // POOL


def set_pool(k):
    """Sets the input pooling the cache, augmentation and export use."""
    global POOL, W, H
    POOL, W, H = k, common.FRAME_W // k, common.FRAME_H // k
D = 16
PAIR_C = 32  # channels of the pair form's embedding map (--head pair)
MAX_PAIRS = 256  # pairs of a batch the pair form's loss reads
TIE = spiderman_eval.TIE

# Backbones: (channels, stride) of each 3x3 conv (BatchNorm + ReLU after each); channel
# counts are multiples of 16 (tract's kernels). "s" is the model shipped on 2026-12-14.
ARCHS = {
    "s": [(16, 2), (32, 2), (32, 1), (64, 2), (64, 1), (128, 2), (128, 1)],
    "m": [(16, 2), (32, 1), (32, 2), (64, 1), (64, 2), (128, 2), (128, 1)],
    "m2": [(16, 2), (32, 1), (32, 2), (64, 1), (64, 2), (64, 1), (128, 2), (128, 1), (128, 1)],
    # For --pool 2 (320x240: the over/under gaps, 1-2 frame px, survive a 2x2 mean and
    # not a 4x4 one): a stride-2 conv to 160x120, then m's layers at m's resolutions.
    "m_p2": [(16, 2), (16, 2), (32, 1), (32, 2), (64, 1), (64, 2), (128, 2), (128, 1)],
}


def block(cin, cout, stride=1):
    return nn.Sequential(nn.Conv2d(cin, cout, 3, stride=stride, padding=1, bias=False),
                         nn.BatchNorm2d(cout), nn.ReLU(inplace=True))


class EmbedNet(nn.Module):
    """The backbone. Linear form: global mean + max of its last map -> linear -> D. Pair
    form (`pair=True`): a 1x1 conv to PAIR_C channels, flattened (C, h, w order), so the
    comparison can look at where the strands are, not only at a summary; `aux_score` is
    the training-only scalar the density regression reads."""

    def __init__(self, arch="s", pair=False):
        super().__init__()
        layers, cin = [], 3
        for cout, stride in ARCHS[arch]:
            layers.append(block(cin, cout, stride))
            cin = cout
        self.f = nn.Sequential(*layers)
        self.pair = pair
        if pair:
            self.reduce = nn.Conv2d(cin, PAIR_C, 1)
            self.aux = nn.Linear(2 * PAIR_C, 1)
        else:
            self.fc = nn.Linear(2 * cin, D)

    def forward(self, x):
        f = self.f(x)
        if self.pair:
            return self.reduce(f).flatten(1)
        return self.fc(torch.cat([f.mean(dim=(2, 3)), f.amax(dim=(2, 3))], 1))

    def aux_score(self, e):
        m = e.view(e.shape[0], PAIR_C, -1)
        return self.aux(torch.cat([m.mean(2), m.amax(2)], 1))[:, 0]


class Compare(nn.Module):
    """logits = [-(w.(e1-e2))/2, +(w.(e1-e2))/2]: softmax[1] = sigmoid(w.(e1 - e2))."""

    def __init__(self):
        super().__init__()
        self.w = nn.Parameter(torch.randn(D) * 0.1)

    def score(self, e1, e2):
        return ((e1 - e2) * self.w).sum(-1)

    def matrix(self, e1, e2):
        """S[i, j] = score(e1[i], e2[j])."""
        return self.score(e1[:, None, :], e2[None, :, :])

    def forward(self, pair_embedding):
        e1, e2 = pair_embedding[:, :D], pair_embedding[:, D:]
        s = self.score(e1, e2)[:, None] * 0.5
        return torch.cat([-s, s], 1)


class PairCompare(nn.Module):
    """The pair form's head: g(f1, f2) = convs on [f1, f2, f1 - f2] (the two frames' maps,
    PAIR_C x h x w each), mean + max, linear; score = g(f1, f2) - g(f2, f1), so d(I1, I2)
    and d(I2, I1) stay exact complements. No BatchNorm: its batches are pairs."""

    def __init__(self, h, w):
        super().__init__()
        self.h, self.w = h, w
        self.dim = PAIR_C * h * w
        self.g = nn.Sequential(nn.Conv2d(3 * PAIR_C, 64, 3, padding=1), nn.ReLU(inplace=True),
                               nn.Conv2d(64, 64, 3, padding=1), nn.ReLU(inplace=True))
        self.fc = nn.Linear(128, 1)

    def raw(self, e1, e2):
        f1 = e1.reshape(-1, PAIR_C, self.h, self.w)
        f2 = e2.reshape(-1, PAIR_C, self.h, self.w)
        y = self.g(torch.cat([f1, f2, f1 - f2], 1))
        return self.fc(torch.cat([y.mean(dim=(2, 3)), y.amax(dim=(2, 3))], 1))[:, 0]

    def score(self, e1, e2):
        return self.raw(e1, e2) - self.raw(e2, e1)

    def matrix(self, e1, e2, chunk=512):
        """S[i, j] = score(e1[i], e2[j]), in chunks of pairs."""
        i, j = torch.meshgrid(torch.arange(len(e1)), torch.arange(len(e2)), indexing="ij")
        i, j = i.flatten(), j.flatten()
        s = torch.cat([self.score(e1[i[k:k + chunk]], e2[j[k:k + chunk]])
                       for k in range(0, len(i), chunk)])
        return s.view(len(e1), len(e2))

    def forward(self, pair_embedding):
        e1, e2 = pair_embedding[:, :self.dim], pair_embedding[:, self.dim:]
        s = self.score(e1, e2)[:, None] * 0.5
        return torch.cat([-s, s], 1)


class ExportedEmbed(nn.Module):
    def __init__(self, net):
        super().__init__()
        self.net = net
        self.pool = nn.AvgPool2d(POOL)

    def forward(self, image):
        return self.net(self.pool(image))


def cached_frames(data, rows, cache):
    """Pooled frames of `rows` as uint8 [N, 3, H, W], from `cache` (an .npz per data set,
    extended when the set has grown) or from the PNGs."""
    path = None
    if cache:
        os.makedirs(cache, exist_ok=True)
        name = os.path.basename(os.path.normpath(data)) + ("" if POOL == 4 else f"_p{POOL}")
        path = os.path.join(cache, name + ".npz")
    old = np.load(path)["x"] if path and os.path.exists(path) else np.zeros((0, 3, H, W))
    xs = np.zeros((len(rows), 3, H, W), dtype=np.uint8)
    n0 = min(len(old), len(rows))
    xs[:n0] = old[:n0]
    for i in range(n0, len(rows)):
        x = common.pool_u8(common.load_png(f"{data}/{rows[i]['image']}"), POOL)
        xs[i] = np.round(x * 255.0)
    if path and len(rows) > len(old):
        np.savez(path + ".tmp.npz", x=xs)
        os.replace(path + ".tmp.npz", path)
    return xs


def load(data, cache=None, limit=None):
    """Rows (labels.jsonl, the first `limit`), their pooled uint8 frames, densities."""
    rows = common.read_jsonl(f"{data}/labels.jsonl", "image")[:limit]
    for i, r in enumerate(rows):
        if r["id"] != i:
            raise ValueError(f"{data}/labels.jsonl: row {i} has id {r['id']}")
    xs = cached_frames(data, rows, cache)
    dens = torch.tensor([r["truth"]["density"] for r in rows], dtype=torch.float32)
    return rows, torch.from_numpy(xs), dens


def augment(x, gen):
    """uint8 batch -> float in [0, 1], mirrored at random, rotated/scaled/shifted, then
    the image adjustments."""
    x = x.float() / 255.0
    flip = torch.rand(x.shape[0], generator=gen) < 0.5
    x = torch.where(flip[:, None, None, None], x.flip(3), x)
    a, _ = common.affine_matrices(x.shape[0], gen, 180.0, (0.9, 1.1), 80.0 / POOL, W, H)
    return common.photometric(common.warp(x, a), gen)


def pair_loss(s, dens):
    """BCE of sigmoid(s_i - s_j) against [dens_i > dens_j] on the ordered pairs of a batch
    whose densities differ by more than TIE; None when there are none."""
    dd = dens[:, None] - dens[None, :]
    valid = dd.abs() > TIE
    if valid.sum() == 0:
        return None
    sd = s[:, None] - s[None, :]
    return F.binary_cross_entropy_with_logits(sd[valid], (dd[valid] > 0).float())


def pair_loss_pairwise(cmp, e, dens, gen):
    """The pair form's BCE on up to MAX_PAIRS unordered pairs i < j of a batch whose
    densities differ by more than TIE (the head is antisymmetric, so (j, i) adds
    nothing); None when there are none."""
    i, j = torch.triu_indices(len(e), len(e), 1)
    dd = dens[i] - dens[j]
    keep = dd.abs() > TIE
    i, j, dd = i[keep], j[keep], dd[keep]
    if len(i) == 0:
        return None
    if len(i) > MAX_PAIRS:
        pick = torch.randperm(len(i), generator=gen)[:MAX_PAIRS]
        i, j, dd = i[pick], j[pick], dd[pick]
    return F.binary_cross_entropy_with_logits(cmp.score(e[i], e[j]), (dd > 0).float())


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", required=True, nargs="+")
    ap.add_argument("--limit", type=int, help="first N scenes of each --data set")
    ap.add_argument("--val")
    ap.add_argument("--val-ref", help="I_ref rendered in the look of each --val scene")
    ap.add_argument("--cache", help="directory of pooled uint8 frame caches")
    ap.add_argument("--arch", default="s", choices=sorted(ARCHS))
    ap.add_argument("--pool", type=int, default=4, choices=(2, 4),
                    help="the graph's input AveragePool (4: 160x120, 2: 320x240)")
    ap.add_argument("--head", default="linear", choices=("linear", "pair"),
                    help="linear: a 16-d embedding, w.(e1-e2); pair: the flattened map and "
                         "a conv head on both (PairCompare)")
    ap.add_argument("--init-backbone", help="take only the backbone (f.*) from this .pt")
    ap.add_argument("--aux", type=float, default=0.5, help="weight of the density regression")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out-embed", required=True)
    ap.add_argument("--out-compare", required=True)
    ap.add_argument("--epochs", type=int, default=30)
    ap.add_argument("--batch", type=int, default=32)
    ap.add_argument("--lr", type=float, default=2e-3)
    ap.add_argument("--init", help="continue from the .pt a previous run saved")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--minutes", type=float, default=1e9,
                    help="stop after the epoch that passes this (the schedule is not cut)")
    args = ap.parse_args()
    common.setup(args.seed, args.threads)
    set_pool(args.pool)
    t = common.Timer()
    sets = [load(d, args.cache, args.limit) for d in args.data]
    x = torch.cat([s[1] for s in sets])
    dens = torch.cat([s[2] for s in sets])
    sizes = {d: len(s[0]) for d, s in zip(args.data, sets)}
    print(f"loaded {sizes} = {len(x)} scenes in {t}; density {dens.min():.2f}..{dens.max():.2f}",
          flush=True)
    val = load(args.val, args.cache) if args.val else None
    pair = args.head == "pair"
    net = EmbedNet(args.arch, pair)
    if pair:
        with torch.no_grad():
            fh, fw = net.f(torch.zeros(1, 3, H, W)).shape[2:]
        cmp = PairCompare(fh, fw)
    else:
        cmp = Compare()
    dim = cmp.dim if pair else D
    if args.init_backbone:
        state = torch.load(args.init_backbone)["net"]
        net.load_state_dict({k: v for k, v in state.items() if k.startswith("f.")}, strict=False)
    affine = nn.Parameter(torch.tensor([1.0, 0.0]))  # density ~ a * s + b (aux loss only)
    if args.init:
        state = torch.load(args.init)
        net.load_state_dict(state["net"])
        cmp.load_state_dict(state["cmp"])
        affine.data.copy_(state["affine"])
    n_params = sum(p.numel() for p in net.parameters())
    params = list(net.parameters()) + list(cmp.parameters()) + [affine]
    opt = torch.optim.AdamW(params, lr=args.lr, weight_decay=1e-4)
    per_epoch = len(x) // args.batch
    steps = args.epochs * per_epoch
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=args.lr, total_steps=steps)
    gen = torch.Generator().manual_seed(args.seed)
    log = []
    for epoch in range(args.epochs):
        net.train()
        perm = torch.randperm(len(x), generator=gen)
        tot, tot_aux, n = 0.0, 0.0, 0
        for i in range(per_epoch):
            idx = perm[i * args.batch:(i + 1) * args.batch]
            e = net(augment(x[idx], gen))
            if pair:
                s = net.aux_score(e)
                lp = pair_loss_pairwise(cmp, e, dens[idx], gen)
            else:
                s = cmp.w @ e.T  # the scalar score of each scene
                lp = pair_loss(s, dens[idx])
            la = F.smooth_l1_loss(affine[0] * s + affine[1], dens[idx])
            loss = la * args.aux if lp is None else lp + args.aux * la
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            tot += 0.0 if lp is None else lp.item()
            tot_aux += la.item()
            n += 1
        line = {"epoch": epoch, "pair_loss": tot / n, "aux_loss": tot_aux / n, "time": str(t)}
        if val is not None and (epoch % 3 == 2 or epoch == args.epochs - 1):
            line["val_pair_accuracy"] = spiderman_eval.evaluate(net, cmp, *val)["pair_accuracy"]
        log.append(line)
        print(json.dumps(line), flush=True)
        if (time.time() - t.t0) / 60 > args.minutes:
            print("time budget reached", flush=True)
            break
    net.eval()
    torch.save({"net": net.state_dict(), "cmp": cmp.state_dict(), "affine": affine.data},
               args.out_embed + ".pt")
    # the pair form runs its head once per ordered pair: its train figure reads fewer scenes
    n_train = 200 if pair else len(sets[0][0])
    res = {"train": spiderman_eval.evaluate(net, cmp, *[a[:n_train] for a in sets[0]],
                                            data=args.data[0])}
    if val is not None:
        ref = spiderman_eval.load_refs(args.val_ref, len(val[0]), POOL) if args.val_ref else None
        res["heldout"] = spiderman_eval.evaluate(net, cmp, *val, data=args.val, refs=ref)
    eb = common.export(ExportedEmbed(net), torch.zeros(1, 3, common.FRAME_H, common.FRAME_W),
                       args.out_embed, ["image"], ["embedding"])
    cb = common.export(cmp, torch.zeros(1, 2 * dim), args.out_compare, ["pair_embedding"],
                       ["logits"])
    res.update({"bytes_embed": eb, "bytes_compare": cb, "seed": args.seed, "arch": args.arch,
                "params": n_params, "pool": POOL, "epochs_run": epoch + 1, "train_time": str(t),
                "data": sizes, "init": args.init, "aux": args.aux, "batch": args.batch, "lr": args.lr, "D": dim, "head": args.head,
                "init_backbone": args.init_backbone,
                "log": log})
    print(json.dumps({k: v for k, v in res.items() if k != "log"}, indent=1))
    with open(args.out_embed + ".metrics.json", "w") as f:
        json.dump(res, f, indent=1)


if __name__ == "__main__":
    main()
