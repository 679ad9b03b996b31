"""Shared helpers of the training scripts: dataset loading, augmentation, ONNX export.

Datasets are written by `untangle dataset hulk|loki|spiderman` (format: models/README.md).
Everything random is drawn from a seeded torch.Generator / numpy Generator.
"""
import json
import os
import random
import time

import numpy as np
import torch
import torch.nn.functional as F
from PIL import Image

FRAME_W, FRAME_H = 640, 480


def setup(seed, threads=2):
    """Seeds every RNG and caps torch's threads (the machine is shared)."""
    torch.set_num_threads(threads)
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)
    torch.use_deterministic_algorithms(True, warn_only=True)


def read_jsonl(path, image_key=None):
    """Rows of a labels/pairs file. A run stopped early leaves a truncated last line (and
    maybe images without labels): such a line is dropped, as is a row whose image is
    missing (`image_key` names the row's image path field)."""
    rows = []
    with open(path) as f:
        for line in f:
            try:
                rows.append(json.loads(line))
            except json.JSONDecodeError:
                break
    if image_key is not None:
        base = os.path.dirname(path)
        rows = [r for r in rows if os.path.exists(os.path.join(base, r[image_key]))]
    return rows


def load_png(path):
    return np.asarray(Image.open(path).convert("RGB"))


def pool_u8(img, k):
    """HxWx3 uint8 -> 3 x H/k x W/k float32 in [0, 1], k x k means: the same numbers the
    graph's AveragePool(k) computes from the frame, so training on pre-pooled images is
    training the exported graph."""
    h, w, _ = img.shape
    x = img.astype(np.float32).reshape(h // k, k, w // k, k, 3).mean(axis=(1, 3)) / 255.0
    return np.ascontiguousarray(x.transpose(2, 0, 1))


def photometric(x, gen):
    """The paper's image adjustments on a batch B x 3 x H x W in [0, 1]: brightness,
    contrast, per-channel gain (hue/saturation shift), gaussian noise."""
    b = x.shape[0]
    r = lambda *s: torch.rand(*s, generator=gen)
    bright = (r(b, 1, 1, 1) - 0.5) * 0.2
    contrast = 0.8 + 0.4 * r(b, 1, 1, 1)
    gain = 0.9 + 0.2 * r(b, 3, 1, 1)
    mean = x.mean(dim=(1, 2, 3), keepdim=True)
    x = (x - mean) * contrast + mean + bright
    x = x * gain
    x = x + torch.randn(x.shape, generator=gen) * (0.02 * r(b, 1, 1, 1))
    return x.clamp(0.0, 1.0)


def affine_matrices(b, gen, max_rot_deg, scale_range, max_shift_px, w, h):
    """Random affine maps in pixel coordinates (2x3, dst = A @ [src, 1]) about the image
    centre, for B images of w x h."""
    r = lambda: torch.rand(b, generator=gen)
    rot = (r() * 2 - 1) * np.deg2rad(max_rot_deg)
    sc = scale_range[0] + r() * (scale_range[1] - scale_range[0])
    tx = (r() * 2 - 1) * max_shift_px
    ty = (r() * 2 - 1) * max_shift_px
    cx, cy = (w - 1) / 2.0, (h - 1) / 2.0
    cos, sin = torch.cos(rot) * sc, torch.sin(rot) * sc
    a = torch.zeros(b, 2, 3)
    a[:, 0, 0], a[:, 0, 1] = cos, -sin
    a[:, 1, 0], a[:, 1, 1] = sin, cos
    a[:, 0, 2] = cx + tx - cos * cx + sin * cy
    a[:, 1, 2] = cy + ty - sin * cx - cos * cy
    return a, rot


def warp(x, a, padding="border"):
    """Warps B x C x H x W by pixel-space affine maps `a` (dst = A src): samples each
    destination pixel at A^-1 dst (pixel centres at integer coordinates)."""
    b, _, h, w = x.shape
    full = torch.cat([a, torch.tensor([0.0, 0.0, 1.0]).expand(b, 1, 3)], dim=1)
    inv = torch.linalg.inv(full)[:, :2, :]
    # normalised coords (align_corners=True): n = 2 p / (size - 1) - 1
    s = torch.tensor([[2.0 / (w - 1), 0, -1.0], [0, 2.0 / (h - 1), -1.0], [0, 0, 1.0]])
    s_inv = torch.linalg.inv(s)
    theta = s @ torch.cat([inv, torch.tensor([0.0, 0.0, 1.0]).expand(b, 1, 3)], dim=1) @ s_inv
    grid = F.affine_grid(theta[:, :2, :], x.shape, align_corners=True)
    return F.grid_sample(x, grid, mode="bilinear", padding_mode=padding, align_corners=True)


def apply_affine(a, pts):
    """pts B x K x 2 (pixels) -> transformed."""
    return torch.einsum("bij,bkj->bki", a[:, :, :2], pts) + a[:, None, :, 2]


def export(model, example, path, input_names, output_names, dynamic_axes=None):
    """ONNX export (opset 17) + onnx.checker; returns the file size in bytes."""
    import onnx

    model.eval()
    torch.onnx.export(
        model,
        (example,),
        path,
        input_names=input_names,
        output_names=output_names,
        opset_version=17,
        dynamic_axes=dynamic_axes,
        dynamo=False,
    )
    m = onnx.load(path)
    onnx.checker.check_model(m, full_check=True)
    return os.path.getsize(path)


class Timer:
    def __init__(self):
        self.t0 = time.time()

    def __str__(self):
        return f"{time.time() - self.t0:.0f} s"
