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

import bruce_regions
import common

POOL = 4  # input pooling inside the graph: 640x480 -> 160x120
STRIDE = 8  # heatmap stride in frame pixels (contract: s in {1, 2, 4, 8})
W, H = common.FRAME_W // STRIDE, common.FRAME_H // STRIDE
PW, PH = common.FRAME_W // POOL, common.FRAME_H // POOL
SIGMA = 8.0


def block(cin, cout, stride=1, dil=1, bn=True):
    """3x3 conv + BatchNorm + ReLU; bn=False: the folded form (conv with bias + ReLU), the
    graph the ONNX file holds, so a shipped model's weights can be trained further."""
    conv = nn.Conv2d(cin, cout, 3, stride=stride, padding=dil, dilation=dil, bias=not bn)
    return nn.Sequential(conv, nn.BatchNorm2d(cout), nn.ReLU(inplace=True)) if bn else \
        nn.Sequential(conv, nn.ReLU(inplace=True))


class HulkNet(nn.Module):
    """Works on the pooled 160x120 image, heatmap logits at 80x60 (stride 8 in the frame);
    `Exported` adds the pooling and the sigmoid."""

    def __init__(self, c=12, bn=True):
        super().__init__()
        self.e1 = nn.Sequential(block(3, c, bn=bn), block(c, 2 * c, 2, bn=bn))  # 60x80
        self.e2 = block(2 * c, 4 * c, 2, bn=bn)  # 30x40
        self.ctx = nn.Sequential(block(4 * c, 4 * c, dil=2, bn=bn),
                                 block(4 * c, 4 * c, dil=4, bn=bn))
        self.d1 = nn.Sequential(nn.Conv2d(4 * c + 2 * c, 2 * c, 1), nn.ReLU(inplace=True),
                                block(2 * c, 2 * c, bn=bn))
        self.head = nn.Conv2d(2 * c, 4, 1)

    def forward(self, x):
        e1 = self.e1(x)
        e2 = self.ctx(self.e2(e1))
        up = F.interpolate(e2, scale_factor=2.0, mode="nearest")
        return self.head(self.d1(torch.cat([up, e1], 1)))  # logits, 60x80


class Residual(nn.Module):
    """x + conv(relu(conv(x))), then ReLU: a block that adds depth at one scale. Its second
    conv can start at zero, so a trained net grown by it computes what it did before."""

    def __init__(self, c, dil=1, bn=True):
        super().__init__()
        self.a = block(c, c, dil=dil, bn=bn)
        self.b = nn.Conv2d(c, c, 3, padding=dil, dilation=dil, bias=not bn)
        self.bn = nn.BatchNorm2d(c) if bn else nn.Identity()

    def forward(self, x):
        return F.relu(x + self.bn(self.b(self.a(x))))


class HulkNet2(nn.Module):
    """The larger HULK (2026-12-15): a U-net over three scales, widths tract runs well
    (multiples of 16, or 24; /work/notes/tract-shapes.md). With `stem` it reads the frame
    pooled 2x2 (320x240: the knot's over/under gaps, 1-2 frame px, survive; at 4x4 they
    do not) through conv 3->c0 stride 2 (160x120); without, the 4x4-pooled 160x120 frame.
    80x60: conv ->c1 stride 2, conv c1->c1; 40x30: conv c1->c2 stride 2, dilated conv
    (d 2); 20x15: conv c2->c3 stride 2, dilated convs (d 2, 4), the whole knot's context
    (Sec. IV-B: pull and hold depend on the knot's crossings, not on local appearance);
    back up by nearest x2 + concat + 1x1 + 3x3 at 40x30 and at 80x60, 1x1 -> 4 heatmap
    logits at 80x60 (stride 8). `res` residual blocks (dilations 1, 2, ...) deepen the
    20x15 bottleneck, where the knot's crossings meet."""

    def __init__(self, c0=16, c1=16, c2=64, c3=96, stem=False, bn=True, res=0):
        super().__init__()
        # Training-only heads (`--aux`): cable, traced stretch, crossings at 80x60 from
        # the decoder, and the same three at 20x15 from the bottleneck. The export runs
        # `forward`, which does not use them, so the shipped graph is unchanged.
        self.aux_head = nn.Conv2d(c1, AUX, 1)
        self.aux_deep = nn.Conv2d(c3, AUX, 1)
        self.stem = block(3, c0, 2, bn=bn) if stem else nn.Identity()
        cin = c0 if stem else 3
        self.e1 = nn.Sequential(block(cin, c1, 2, bn=bn), block(c1, c1, bn=bn))  # 60x80
        self.e2 = nn.Sequential(block(c1, c2, 2, bn=bn), block(c2, c2, dil=2, bn=bn))  # 30x40
        self.e3 = nn.Sequential(block(c2, c3, 2, bn=bn), block(c3, c3, dil=2, bn=bn),
                                block(c3, c3, dil=4, bn=bn),
                                *(Residual(c3, dil=1 + i % 2, bn=bn) for i in range(res)))  # 15x20
        self.d2 = nn.Sequential(nn.Conv2d(c3 + c2, c2, 1), nn.ReLU(inplace=True),
                                block(c2, c2, bn=bn))
        self.d1 = nn.Sequential(nn.Conv2d(c2 + c1, c1, 1), nn.ReLU(inplace=True),
                                block(c1, c1, bn=bn))
        self.head = nn.Conv2d(c1, 4, 1)

    def features(self, x):
        e1 = self.e1(self.stem(x))
        e2 = self.e2(e1)
        e3 = self.e3(e2)
        d2 = self.d2(torch.cat([F.interpolate(e3, scale_factor=2.0, mode="nearest"), e2], 1))
        d1 = self.d1(torch.cat([F.interpolate(d2, scale_factor=2.0, mode="nearest"), e1], 1))
        return d1, e3

    def forward(self, x):
        return self.head(self.features(x)[0])  # logits, 60x80

    def forward_aux(self, x):
        """(heatmap logits 60x80, aux logits 60x80, aux logits 15x20)."""
        d1, e3 = self.features(x)
        return self.head(d1), self.aux_head(d1), self.aux_deep(e3)


# name -> (net, input pooling k); the pooling is the exported graph's AveragePool(k).
ARCHS = {"small": (lambda bn: HulkNet(bn=bn), 4),
         "u3": (lambda bn: HulkNet2(bn=bn), 4),
         "u3p2": (lambda bn: HulkNet2(c0=16, c1=24, stem=True, bn=bn), 2),
         # u3p2 grown by two residual blocks at 20x15 (`--init` from a u3p2 HULK).
         "u3p2r2": (lambda bn: HulkNet2(c0=16, c1=24, stem=True, bn=bn, res=2), 2)}


def set_pool(k):
    """Sets the input pooling (POOL, PW, PH) the loaders, augmentation and export use."""
    global POOL, PW, PH
    POOL, PW, PH = k, common.FRAME_W // k, common.FRAME_H // k



def load_onnx_weights(net, path, grow=False):
    """Copies an exported HULK's convolutions (BatchNorm folded in) into a bn=False net:
    the graph's Conv nodes are in the order the net registers its Conv2d modules. With
    `grow`, a graph without the net's residual blocks fills the rest of the net, and the
    blocks start as the identity (first conv small and random, second conv zero)."""
    import onnx
    from onnx import numpy_helper
    g = onnx.load(path).graph
    init = {i.name: numpy_helper.to_array(i) for i in g.initializer}
    convs = [n for n in g.node if n.op_type == "Conv"]
    mods = [m for name, m in net.named_modules()
            if isinstance(m, nn.Conv2d) and not name.startswith("aux")]
    if grow and len(convs) < len(mods):
        blocks = [b for b in net.modules() if isinstance(b, Residual)]
        new = {id(m) for b in blocks for m in b.modules() if isinstance(m, nn.Conv2d)}
        with torch.no_grad():
            for b in blocks:
                b.b.weight.zero_()
                b.b.bias.zero_()
        mods = [m for m in mods if id(m) not in new]
    if len(convs) != len(mods):
        raise SystemExit(f"{path}: {len(convs)} Conv nodes, the net has {len(mods)}")
    with torch.no_grad():
        for n, m in zip(convs, mods):
            w, b = np.array(init[n.input[1]]), np.array(init[n.input[2]])
            if tuple(w.shape) != tuple(m.weight.shape):
                raise SystemExit(f"{path}: {n.name} weight {w.shape}, net {tuple(m.weight.shape)}")
            m.weight.copy_(torch.from_numpy(w))
            m.bias.copy_(torch.from_numpy(b))


def arch_of(path):
    """The `ARCHS` name of an exported HULK: the one with its number of convolutions."""
    import onnx
    convs = sum(n.op_type == "Conv" for n in onnx.load(path).graph.node)
    for name, (make, _) in ARCHS.items():
        net = make(False)
        if convs == sum(isinstance(m, nn.Conv2d) for n, m in net.named_modules()
                        if not n.startswith("aux")):
            return name
    raise SystemExit(f"{path}: {convs} Conv nodes, no HULK architecture has that many")


class Exported(nn.Module):
    def __init__(self, net, pool):
        super().__init__()
        self.net = net
        self.pool = nn.AvgPool2d(pool)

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


AUX = 3  # auxiliary target channels: cable, traced stretch, crossings
AUX_LINE_SIGMA = 6.0  # px: a cell whose centre is on the centre line scores 1


def seg_dist(cells, a, b):
    """cells M x 2, segments B x S x 2 (from a to b) -> B x M x S distances (px)."""
    ab = b - a
    ap = cells[None, :, None, :] - a[:, None, :, :]
    t = ((ap * ab[:, None]).sum(-1) / (ab * ab).sum(-1).clamp_min(1e-9)[:, None]).clamp(0, 1)
    q = a[:, None] + ab[:, None] * t[..., None]
    return (cells[None, :, None, :] - q).norm(dim=-1)


def aux_targets(poly, nodes, cross, right_first, pull, has_o, stride):
    """The auxiliary targets on a grid of `stride` px (B x AUX x H/stride x W/stride):
    the cable's centre line, the stretch BRUCE traces (Sec. IV-A: from the right
    endpoint to the pull point, past the first vertex it passes under), and the crossings
    (Gaussians, sigma 8 px). They teach the net the structure pull and hold depend on;
    the stretch is zero where there is no Node Deletion (masked in the loss)."""
    b, n, _ = poly.shape
    w, h = common.FRAME_W // stride, common.FRAME_H // stride
    u = (torch.arange(w, dtype=torch.float32) + 0.5) * stride - 0.5
    v = (torch.arange(h, dtype=torch.float32) + 0.5) * stride - 0.5
    cells = torch.stack(torch.meshgrid(v, u, indexing="ij")[::-1], -1).reshape(-1, 2)
    # NaN-padded past each line's `nodes`: those segments are at infinity.
    d = torch.nan_to_num(seg_dist(cells, poly[:, :-1], poly[:, 1:]), nan=torch.inf)
    # On a coarse grid the line and the Gaussians widen to half a cell, or they would fall
    # between cell centres.
    sl, sc = max(AUX_LINE_SIGMA, stride / 2), max(SIGMA, stride / 2)
    line = lambda dd: torch.exp(-dd * dd / (2 * sl * sl))
    cable = line(d.min(-1).values)
    pull_node = torch.nan_to_num((poly - pull[:, None]).norm(dim=-1), nan=torch.inf).argmin(1)
    right_node = torch.where(right_first, 0, nodes - 1)
    lo, hi = torch.minimum(pull_node, right_node), torch.maximum(pull_node, right_node)
    j = torch.arange(n - 1)[None]
    on = (j >= lo[:, None]) & (j < hi[:, None]) & has_o[:, None]
    trace = line(torch.where(on[:, None], d, torch.inf).min(-1).values)
    dc = (cells[None, :, None] - cross[:, None]).norm(dim=-1)  # B x M x K (NaN padded)
    dc = torch.nan_to_num(dc, nan=torch.inf).min(-1).values
    crossings = torch.exp(-dc * dc / (2 * sc * sc))
    return torch.stack([cable, trace, crossings], 1).reshape(b, AUX, h, w)


def soft_argmax(m, py, px, window):
    """Mean of max(m, 0) over the cells within ceil(window / STRIDE) cells of (py, px)
    (as src/perception/hulk.rs: +-2 cells for 12 px), in image px."""
    u, v = [t.numpy() for t in cell_centres()]
    cx, cy = u[px], v[py]
    r = int(np.ceil(window / STRIDE)) * STRIDE
    mx = np.abs(u - cx) <= r
    my = np.abs(v - cy) <= r
    w = np.maximum(m[np.ix_(my, mx)], 0)
    s = w.sum()
    if s <= 0:
        return cx, cy
    return (w.sum(0) * u[mx]).sum() / s, (w.sum(1) * v[my]).sum() / s


ENDPOINT_CANDIDATES = 8


def local_maxima(m):
    """The strongest ENDPOINT_CANDIDATES local maxima (cell >= its 8 neighbours) as
    (row, col), strongest first, ties in row-major order (src/perception/hulk/endpoints.rs)."""
    p = np.pad(m, 1, constant_values=-np.inf)
    nb = np.max(np.stack([p[dy:dy + m.shape[0], dx:dx + m.shape[1]]
                          for dy in range(3) for dx in range(3)]), 0)
    idx = np.flatnonzero(m.ravel() >= nb.ravel())
    idx = idx[np.argsort(-m.ravel()[idx], kind="stable")][:ENDPOINT_CANDIDATES]
    return [divmod(int(i), m.shape[1]) for i in idx]


def decode_endpoints(ml, mr, window):
    """The runtime's endpoint rule: the pair (a of the left map, b of the right map) of
    local maxima at least 2*window apart with the largest ml[a] + mr[b] (else the left
    peak and the right map's best cell that far), each soft-argmaxed in its own map,
    then left = the smaller pixel x."""
    sep = 2.0 * window
    best = None
    for a in local_maxima(ml):
        for b in local_maxima(mr):
            if np.hypot(a[0] - b[0], a[1] - b[1]) * STRIDE < sep:
                continue
            sc = ml[a] + mr[b]
            if best is None or sc > best[0]:
                best = (sc, a, b)
    if best is None:
        a = np.unravel_index(np.argmax(ml), ml.shape)
        vv, uu = np.mgrid[0:ml.shape[0], 0:ml.shape[1]]
        far = np.hypot(vv - a[0], uu - a[1]) * STRIDE >= sep
        b = np.unravel_index(np.argmax(np.where(far, mr, -np.inf)), mr.shape) if far.any() else a
    else:
        _, a, b = best
    pa, pb = soft_argmax(ml, *a, window), soft_argmax(mr, *b, window)
    return (pb, pa) if pb[0] < pa[0] else (pa, pb)


# Pull-hold spacing (BRUCE's two points of one Node Deletion), image px: the labels show
# 23.6-103.2 px over 490 in-view training states with a move (seed-3 set and s5), median
# 37; the lower end is 40 px, as PULL_HOLD_PX in Rust (why: its doc comment; jaws closer
# than 15 mm close on two strands at a crossing more often). Before 2026-12-18: 28 px.
PULL_HOLD_MIN_PX = 40.0
PULL_HOLD_MAX_PX = 110.0


def decode_pull_hold(mp, mh, window, dmin=PULL_HOLD_MIN_PX, dmax=PULL_HOLD_MAX_PX):
    """The runtime's pull/hold rule (src/perception/hulk/pull_hold.rs): of the pairs (a of
    the pull map, b of the hold map) - each of the strongest local maxima of one with each
    of the other's, then (the pull peak, the hold map's best cell spaced from it) and (the
    pull map's best cell spaced from the hold peak, that peak) - whose cell centres are
    dmin..dmax px apart, the one with the largest mp[a] + mh[b] (the first on a tie); if
    none is, the pull peak and the hold map's best cell other than it. Each point is
    soft-argmaxed in its own map (each at its cell's centre when the two soft-argmaxes of
    a spaced pair lean closer than dmin); no relabelling (pull and hold are distinct
    roles)."""
    rows, cols = mp.shape
    vv, uu = np.mgrid[0:rows, 0:cols]

    def spaced_from(c):
        dd = np.hypot(vv - c[0], uu - c[1]) * STRIDE
        return (dd >= dmin) & (dd <= dmax)

    def best_cell(m, keep):
        return np.unravel_index(np.argmax(np.where(keep, m, -np.inf)), m.shape) \
            if keep.any() else None

    pp = np.unravel_index(np.argmax(mp), mp.shape)
    hp = np.unravel_index(np.argmax(mh), mh.shape)
    pairs = [(a, b) for a in local_maxima(mp) for b in local_maxima(mh)]
    for a, b in ((pp, best_cell(mh, spaced_from(pp))), (best_cell(mp, spaced_from(hp)), hp)):
        if a is not None and b is not None:
            pairs.append((a, b))
    best = None
    for a, b in pairs:
        dd = np.hypot(a[0] - b[0], a[1] - b[1]) * STRIDE
        if not dmin <= dd <= dmax:
            continue
        sc = mp[a] + mh[b]
        if best is None or sc > best[0]:
            best = (sc, a, b)
    if best is None:
        a = pp
        other = np.ones_like(mp, dtype=bool)
        other[a] = False
        b = best_cell(mh, other) or a
    else:
        _, a, b = best
    pa, pb = soft_argmax(mp, *a, window), soft_argmax(mh, *b, window)
    if best is not None and np.hypot(pa[0] - pb[0], pa[1] - pb[1]) < dmin:
        return soft_argmax(mp, *a, 0.0), soft_argmax(mh, *b, 0.0)
    return pa, pb


def decode(h, window=12.0):
    """The runtime's decode (src/perception/hulk.rs): endpoints by decode_endpoints, pull
    and hold by decode_pull_hold (soft-argmax of max(h, 0) within +-12 image px of the
    chosen cells). h: B x 4 x H x W (numpy) -> B x 4 x 2."""
    b, k = h.shape[:2]
    out = np.zeros((b, k, 2))
    for i in range(b):
        out[i, 0], out[i, 1] = decode_endpoints(h[i, 0], h[i, 1], window)
        out[i, 2], out[i, 3] = decode_pull_hold(h[i, 2], h[i, 3], window)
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
    """Photometric + affine augmentation of a batch: (images, points, the frame-px affine
    maps applied, for `warp_maps`)."""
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
    # pixel q covers frame pixels kq..kq+k-1, centre kq + (k-1)/2.
    c = (POOL - 1) / 2.0
    s = torch.tensor([[POOL, 0, c], [0, POOL, c], [0, 0, 1.0]])
    full = torch.cat([a, torch.tensor([0.0, 0, 1.0]).expand(b, 1, 3)], 1)
    ap = (torch.linalg.inv(s) @ full @ s)[:, :2, :]
    x = common.warp(x, ap)
    return common.photometric(x, gen), new, a


def warp_maps(maps, a, stride):
    """Warps target maps on a grid of `stride` frame px (cell q's centre is at frame px
    stride q + (stride - 1) / 2) by the frame-px affine maps `a`; zeros outside."""
    c = (stride - 1) / 2.0
    s = torch.tensor([[stride, 0, c], [0, stride, c], [0, 0, 1.0]])
    full = torch.cat([a, torch.tensor([0.0, 0, 1.0]).expand(len(a), 1, 3)], 1)
    return common.warp(maps, (torch.linalg.inv(s) @ full @ s)[:, :2, :], padding="zeros")


def evaluate(net, x, pts, has_oracle, rows=None, scale=1.0):
    """x: the pooled scenes in any dtype, times `scale` to the net's 0-1 input. Each batch
    is converted and decoded on its own: the whole set as float (12 GB for 12 000 cached
    scenes, twice over for `x.float() / 255`) got the training run OOM-killed."""
    net.eval()
    preds = []
    with torch.no_grad():
        for i in range(0, len(x), 32):
            preds.append(decode(torch.sigmoid(net(x[i:i + 32].float() * scale)).numpy()))
    pred = np.concatenate(preds)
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
        res.update(grasp_figures(rows, pred, m))
    return res, pred


def grasp_figures(rows, pred, has_oracle):
    """Pull and hold against every point BRUCE would have accepted for the labelled Node
    Deletion (`bruce_regions`): the label is one offset of a ~37 px stretch, chosen by
    clearance. Median distance to the stretches; the rate at which the predicted point
    grasps one (nearest cable point inside, within 8 px); the rate for both at once."""
    dist = {"pull": [], "hold": []}
    grasp = {"pull": [], "hold": []}
    both, skipped = [], 0
    for i, r in enumerate(rows):
        if not has_oracle[i]:
            continue
        reg = bruce_regions.regions(r)
        if reg is None:
            skipped += 1
            continue
        for j, name in ((2, "pull"), (3, "hold")):
            d, g = bruce_regions.grasp_check(r, reg, name, pred[i, j])
            dist[name].append(d)
            grasp[name].append(g)
        both.append(grasp["pull"][-1] and grasp["hold"][-1])
    out = {"grasp_unreconstructed": skipped}
    for name in ("pull", "hold"):
        out[f"{name}_to_stretch_median_px"] = float(np.median(dist[name])) if dist[name] else None
        out[f"{name}_grasps_stretch"] = float(np.mean(grasp[name])) if grasp[name] else None
    out["pull_and_hold_grasp"] = float(np.mean(both)) if both else None
    return out


def segment_dist(poly, p):
    """Distance from p to each segment of the polyline (len N-1)."""
    a, b = poly[:-1], poly[1:]
    ab = b - a
    t = np.clip(((p - a) * ab).sum(1) / np.maximum((ab * ab).sum(1), 1e-12), 0, 1)
    q = a + ab * t[:, None]
    return np.linalg.norm(q - p, axis=1)


def spatial_ce(logits, tg):
    """Cross-entropy of softmax over each map's cells against the target normalised to
    sum 1 (B x K x H x W), averaged over maps: the loss falls only when the labelled peak
    outranks every other one."""
    lp = F.log_softmax(logits.flatten(2), dim=2)
    q = tg.flatten(2)
    q = q / q.sum(2, keepdim=True).clamp_min(1e-6)
    return -(q * lp).sum(2).mean()


def load_cache(spec):
    """`PATH[:N]`: an .npz of pooled scenes written by `cache.py` (x: N x 3 x 120 x 160
    uint8 = round(255 * pool_u8), pts, has_oracle), its first N rows if N is given (the
    file is in labels.jsonl order, so a prefix of a growing set is reproducible)."""
    path, _, n = spec.partition(":")
    z = np.load(path)
    k = int(n) if n else len(z["ids"])
    if k > len(z["ids"]):
        raise SystemExit(f"{path}: {len(z['ids'])} rows, --cache asks for {k}")
    if z["x"].shape[2:] != (PH, PW):
        raise SystemExit(f"{path}: images {z['x'].shape[2:]}, the arch takes {(PH, PW)}")
    aux = tuple(torch.from_numpy(z[f][:k]) for f in ("poly", "nodes", "cross", "right_first")) \
        if "poly" in z else None
    return (torch.from_numpy(z["x"][:k]), torch.from_numpy(z["pts"][:k]),
            torch.from_numpy(z["has_oracle"][:k]), aux)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", nargs="*", default=[], help="dataset dirs (labels.jsonl)")
    ap.add_argument("--cache", nargs="*", default=[], help="cache.py outputs, PATH[:N]")
    ap.add_argument("--val", help="held-out dataset dir (other seed)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", required=True)
    ap.add_argument("--arch", choices=sorted(ARCHS), default="small")
    ap.add_argument("--epochs", type=int, default=30)
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--minutes", type=float, default=1e9, help="stop training after this")
    ap.add_argument("--init", help="start from this exported HULK's weights (folded form);"
                    " a u3p2 HULK also starts a u3p2r2 (its residual blocks as the identity)")
    ap.add_argument("--resume", help="start from this --ckpt file's weights")
    ap.add_argument("--ckpt", help="save the weights here after every epoch")
    ap.add_argument("--lr", type=float, default=2e-3, help="one-cycle peak learning rate")
    ap.add_argument("--eval-every", type=int, default=0, help="held-out figures every N epochs")
    ap.add_argument("--ce", type=float, default=0.0,
                    help="weight of a spatial cross-entropy on the pull and hold maps (softmax"
                    " over the cells against the normalised target): it ranks the map's peaks,"
                    " which the per-cell loss does not")
    ap.add_argument("--aux", type=float, default=0.0,
                    help="weight of the auxiliary targets (cable, traced stretch, crossings;"
                    " training only, needs --cache files with them)")
    args = ap.parse_args()
    if not args.data and not args.cache:
        raise SystemExit("give --data and/or --cache")
    common.setup(args.seed, args.threads)
    make_net, pool = ARCHS[args.arch]
    set_pool(pool)
    t = common.Timer()
    parts = [load(d)[1:] + (None,) for d in args.data] + [load_cache(c) for c in args.cache]
    # Pooled images as uint8 (a float copy of thousands of scenes would not fit in RAM).
    x = torch.cat([p[0] if p[0].dtype == torch.uint8 else
                   (p[0].float() * 255).round().to(torch.uint8) for p in parts])
    pts = torch.cat([p[1] for p in parts])
    has_o = torch.cat([p[2] for p in parts])
    if args.aux > 0:
        if args.arch == "small" or any(p[3] is None for p in parts):
            raise SystemExit("--aux needs a u3 arch and --cache files with the aux labels")
        poly, nodes, cross, right_first = (torch.cat([p[3][i] for p in parts]) for i in range(4))
        # The targets of the unaugmented scenes, once (uint8); each batch warps them with
        # its images' affine maps.
        aux80, aux20 = ((torch.cat([
            (aux_targets(poly[i:i + 32], nodes[i:i + 32], cross[i:i + 32],
                         right_first[i:i + 32], pts[i:i + 32, 2], has_o[i:i + 32], st) * 255)
            .round().to(torch.uint8) for i in range(0, len(x), 32)])) for st in (STRIDE, 32))
        print(f"aux targets {tuple(aux80.shape)} + {tuple(aux20.shape)} in {t}", flush=True)
    print(f"loaded {len(x)} scenes ({int(has_o.sum())} with an oracle move) in {t}", flush=True)
    net = make_net(args.init is None)
    if args.init:
        load_onnx_weights(net, args.init, grow=True)
    if args.resume:
        net.load_state_dict(torch.load(args.resume))
    opt = torch.optim.AdamW(net.parameters(), lr=args.lr, weight_decay=1e-4)
    steps = args.epochs * ((len(x) + args.batch - 1) // args.batch)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=args.lr, total_steps=steps)
    gen = torch.Generator().manual_seed(args.seed)
    val = load(args.val) if args.val else None
    done = 0
    for epoch in range(args.epochs):
        net.train()
        perm = torch.randperm(len(x), generator=gen)
        tot = 0.0
        for i in range(0, len(x), args.batch):
            idx = perm[i:i + args.batch]
            xb, pb, a = augment(x[idx].float() / 255.0, pts[idx], gen)
            tg = targets(pb)
            mask = torch.ones(len(idx), 4, 1, 1)
            mask[~has_o[idx], 2:] = 0.0
            if args.aux > 0:
                logits, a80, a20 = net.forward_aux(xb)
            else:
                logits = net(xb)
            # Positive cells are rare: weight them up so the peak is learned.
            w = mask * (1.0 + 20.0 * tg)
            loss = (F.binary_cross_entropy_with_logits(logits, tg, reduction="none") * w).mean()
            if args.ce > 0 and has_o[idx].any():
                loss = loss + args.ce * spatial_ce(logits[has_o[idx], 2:], tg[has_o[idx], 2:])
            if args.aux > 0:
                am = torch.ones(len(idx), AUX, 1, 1)
                am[~has_o[idx], 1] = 0.0
                for pred_a, maps, stride in ((a80, aux80, STRIDE), (a20, aux20, 32)):
                    ta = warp_maps(maps[idx].float() / 255.0, a, stride)
                    la = F.binary_cross_entropy_with_logits(pred_a, ta, reduction="none")
                    loss = loss + args.aux * (la * am * (1.0 + 5.0 * ta)).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            if done < steps - 1:
                sched.step()
            done += 1
            tot += loss.item() * len(idx)
            if done % 25 == 0:
                print(f"  step {done}/{steps} loss {loss.item():.4f} ({t})", flush=True)
        print(f"epoch {epoch} loss {tot / len(x):.4f} ({t})", flush=True)
        if args.ckpt:
            torch.save(net.state_dict(), args.ckpt)
        if val and args.eval_every and (epoch + 1) % args.eval_every == 0:
            r = evaluate(net, val[1], val[2], val[3], val[0])[0]
            print("  held-out " + json.dumps({k: round(v, 3) for k, v in r.items()}), flush=True)
        if (time.time() - t.t0) / 60 > args.minutes:
            print("time budget reached", flush=True)
            break
    res = {"train": evaluate(net, x, pts, has_o, scale=1.0 / 255.0)[0]}
    if val:
        res["heldout"] = evaluate(net, val[1], val[2], val[3], val[0])[0]
    size = common.export(Exported(net, POOL), torch.zeros(1, 3, common.FRAME_H, common.FRAME_W),
                         args.out, ["image"], ["heatmaps"])
    res.update({"bytes": size, "seed": args.seed, "epochs_run": epoch + 1, "train_time": str(t),
                "data": args.data + args.cache, "arch": args.arch})
    print(json.dumps(res, indent=1))
    with open(args.out + ".metrics.json", "w") as f:
        json.dump(res, f, indent=1)


import time  # noqa: E402

if __name__ == "__main__":
    main()
