"""Trains SPiDERMan's density comparison (Sec. V-B) in the embedding form:
spiderman_embed.onnx ([1,3,480,640] -> [1,D]) + spiderman_compare.onnx ([1,2D] -> [1,2]).

    python models/train/spiderman.py --data /work/data/spiderman --seed 0 \
        --out-embed models/spiderman_embed.onnx --out-compare models/spiderman_compare.onnx

Architecture (ours; the paper's is a 6-channel ResNet-18 on the stacked pair): a frame is
embedded once (AveragePool(4) to 160x120, a small conv net, global mean + max pooling,
linear -> D); the comparison is logits = W (e1 - e2) (no bias), so d(I1, I2) and d(I2, I1)
are exact complements and a decision costs one backbone pass per new frame. Trained with
binary cross-entropy (as the paper) on every ordered pair of a batch whose densities
differ (HIL density, hil/src/density.rs), which includes the consecutive-step pairs of the
oracle's untangling runs. Augmentation: image adjustments and affine transforms (density is
invariant to them).
"""
import argparse
import json
import time

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

import common

POOL = 4
W, H = common.FRAME_W // POOL, common.FRAME_H // POOL
D = 16
TIE = 0.05  # |Δdensity| below this: no order to learn


def block(cin, cout, stride=1):
    return nn.Sequential(nn.Conv2d(cin, cout, 3, stride=stride, padding=1, bias=False),
                         nn.BatchNorm2d(cout), nn.ReLU(inplace=True))


class EmbedNet(nn.Module):
    def __init__(self, c=16):
        super().__init__()
        self.f = nn.Sequential(block(3, c, 2), block(c, 2 * c, 2), block(2 * c, 2 * c),
                               block(2 * c, 4 * c, 2), block(4 * c, 4 * c),
                               block(4 * c, 8 * c, 2), block(8 * c, 8 * c))
        self.fc = nn.Linear(16 * c, D)

    def forward(self, x):
        f = self.f(x)
        return self.fc(torch.cat([f.mean(dim=(2, 3)), f.amax(dim=(2, 3))], 1))


class Compare(nn.Module):
    """logits = [-(w.(e1-e2))/2, +(w.(e1-e2))/2]: softmax[1] = sigmoid(w.(e1 - e2))."""

    def __init__(self):
        super().__init__()
        self.w = nn.Parameter(torch.randn(D) * 0.1)

    def score(self, e1, e2):
        return ((e1 - e2) * self.w).sum(-1)

    def forward(self, pair_embedding):
        e1, e2 = pair_embedding[:, :D], pair_embedding[:, D:]
        s = self.score(e1, e2)[:, None] * 0.5
        return torch.cat([-s, s], 1)


class ExportedEmbed(nn.Module):
    def __init__(self, net):
        super().__init__()
        self.net = net
        self.pool = nn.AvgPool2d(POOL)

    def forward(self, image):
        return self.net(self.pool(image))


def load(data):
    rows = common.read_jsonl(f"{data}/labels.jsonl", "image")
    xs = np.zeros((len(rows), 3, H, W), dtype=np.float16)
    for i, r in enumerate(rows):
        xs[i] = common.pool_u8(common.load_png(f"{data}/{r['image']}"), POOL)
    dens = torch.tensor([r["truth"]["density"] for r in rows], dtype=torch.float32)
    return rows, torch.from_numpy(xs), dens


def augment(x, gen):
    b = x.shape[0]
    a, _ = common.affine_matrices(b, gen, 180.0, (0.9, 1.1), 20.0, W, H)
    return common.photometric(common.warp(x, a), gen)


def embed_all(net, x):
    net.eval()
    out = []
    with torch.no_grad():
        for i in range(0, len(x), 32):
            out.append(net(x[i:i + 32].float()))
    return torch.cat(out)


def evaluate(net, cmp, data, ref_id=None):
    rows, x, dens = load(data)
    e = embed_all(net, x)
    with torch.no_grad():
        s = cmp.score(e[:, None, :], e[None, :, :])  # s[i, j] > 0 <=> d(I_i, I_j)
    dd = dens[:, None] - dens[None, :]
    valid = dd.abs() > TIE
    acc = ((s > 0) == (dd > 0))[valid].float().mean().item()
    pairs = [p for p in common.read_jsonl(f"{data}/pairs.jsonl")
             if p["a"] < len(rows) and p["b"] < len(rows)]
    cons = [(p["a"], p["b"]) for p in pairs if abs(dens[p["a"]] - dens[p["b"]]) > TIE]
    cons_acc = float(np.mean([(s[a, b] > 0).item() == (dens[a] > dens[b]).item()
                              for a, b in cons])) if cons else None
    res = {"scenes": len(rows), "pair_accuracy": acc, "pairs": int(valid.sum()),
           "consecutive_pair_accuracy": cons_acc, "consecutive_pairs": len(cons)}
    if ref_id is not None:
        # Eq. 4: d(I_ref, I_t'), I_ref a knot-free one-crossing image (density 1).
        ref_e = ref_id if torch.is_tensor(ref_id) else e[ref_id]
        with torch.no_grad():
            d_ref = (cmp.score(ref_e[None, :], e) > 0).numpy()
        lower = (dens < 1.0 - TIE).numpy()
        unt = np.array([r["truth"]["untangled"] for r in rows])
        res["reference_accuracy_vs_density"] = float((d_ref == lower).mean())
        res["reference_accuracy_vs_untangled"] = float((d_ref == unt).mean())
        res["reference_untangled_scenes"] = int(unt.sum())
    return res


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", required=True)
    ap.add_argument("--val")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out-embed", required=True)
    ap.add_argument("--out-compare", required=True)
    ap.add_argument("--epochs", type=int, default=30)
    ap.add_argument("--batch", type=int, default=24)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--minutes", type=float, default=1e9)
    args = ap.parse_args()
    common.setup(args.seed, args.threads)
    t = common.Timer()
    rows, x, dens = load(args.data)
    print(f"loaded {len(x)} scenes in {t}; density range {dens.min():.2f}..{dens.max():.2f}",
          flush=True)
    net, cmp = EmbedNet(), Compare()
    params = list(net.parameters()) + list(cmp.parameters())
    opt = torch.optim.AdamW(params, lr=2e-3, weight_decay=1e-4)
    steps = args.epochs * ((len(x) + args.batch - 1) // args.batch)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=2e-3, total_steps=steps)
    gen = torch.Generator().manual_seed(args.seed)
    done = 0
    for epoch in range(args.epochs):
        net.train()
        perm = torch.randperm(len(x), generator=gen)
        tot, n = 0.0, 0
        for i in range(0, len(x), args.batch):
            idx = perm[i:i + args.batch]
            e = net(augment(x[idx].float(), gen))
            s = cmp.score(e[:, None, :], e[None, :, :])
            dd = dens[idx][:, None] - dens[idx][None, :]
            valid = dd.abs() > TIE
            if valid.sum() == 0:
                continue
            loss = F.binary_cross_entropy_with_logits(s[valid], (dd[valid] > 0).float())
            opt.zero_grad()
            loss.backward()
            opt.step()
            if done < steps - 1:
                sched.step()
            done += 1
            tot += loss.item()
            n += 1
        print(f"epoch {epoch} loss {tot / max(n, 1):.4f} ({t})", flush=True)
        if (time.time() - t.t0) / 60 > args.minutes:
            print("time budget reached", flush=True)
            break
    net.eval()
    res = {"train": evaluate(net, cmp, args.data)}
    if args.val:
        res["heldout"] = evaluate(net, cmp, args.val, ref_id=reference(args.data, net))
    eb = common.export(ExportedEmbed(net), torch.zeros(1, 3, common.FRAME_H, common.FRAME_W),
                       args.out_embed, ["image"], ["embedding"])
    cb = common.export(cmp, torch.zeros(1, 2 * D), args.out_compare, ["pair_embedding"],
                       ["logits"])
    res.update({"bytes_embed": eb, "bytes_compare": cb, "seed": args.seed,
                "epochs_run": epoch + 1, "train_time": str(t), "data": args.data, "D": D})
    print(json.dumps(res, indent=1))
    with open(args.out_embed + ".metrics.json", "w") as f:
        json.dump(res, f, indent=1)


def reference(data, net):
    """Embedding of I_ref: the training set's first knot-free one-crossing scene."""
    rows = common.read_jsonl(f"{data}/labels.jsonl", "image")
    cands = [r for r in rows if r["truth"]["untangled"] and len(r["truth"]["crossings"]) == 1]
    if not cands:
        return None
    r = cands[0]
    print(f"I_ref = {r['image']} of {data}", flush=True)
    x = torch.from_numpy(common.pool_u8(common.load_png(f"{data}/{r['image']}"), POOL))[None]
    with torch.no_grad():
        return net(x)[0]


if __name__ == "__main__":
    main()
