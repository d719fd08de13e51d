#!/usr/bin/env python3
"""Expected SSIM values for gsnav's `renderer/tests/ssim.rs`, computed with scikit-image.

Requirements (the versions this file's output was produced with):
    pip install numpy==2.4.6 scikit-image==0.26.0 pillow==13.0.0   # scipy 1.17.1 came with it

Run from the repository root (the data folder is `../shared/data`, or $GSNAV_DATA_DIR):
    python3 scripts/reference/ssim_skimage.py
It writes `renderer/tests/data/ssim_skimage.json`.

Every case names two real PNG colour frames of 3DMatch's studyroom seq-01 and how to turn them
into the compared arrays; the Rust test applies exactly the same steps to the same PNG bytes:
  1. decode the 8-bit RGB PNG, divide by 255 (float64 here, f32 in gsnav);
  2. if `crop` = [x0, y0, width, height] is given, keep rows y0..y0+height, columns x0..x0+width;
  3. if `stride` > 1, keep every stride-th row and column starting at the first (a[::s, ::s]);
  4. if `mode` is "gray", Y = 0.2125 R + 0.7154 G + 0.0721 B (skimage.color.rgb2gray's weights,
     written out here so both sides use the same formula).
SSIM is `structural_similarity(a, b, gaussian_weights=True, sigma=1.5,
use_sample_covariance=False, data_range=1.0)` with `channel_axis=2` for "rgb" (the mean of the
per-channel means) and none for "gray".
"""

import json
import os
import sys
from pathlib import Path

import numpy as np
import PIL
import scipy
import skimage
from PIL import Image
from skimage.metrics import structural_similarity

SEQ = "rgbd/3dmatch_studyroom/seq-01"

# (name, frame a, frame b, mode, crop [x0, y0, w, h] or None, stride)
CASES = [
    ("000000_vs_000001_rgb", "000000", "000001", "rgb", None, 1),
    ("000000_vs_000002_rgb", "000000", "000002", "rgb", None, 1),
    ("000001_vs_000116_rgb", "000001", "000116", "rgb", None, 1),
    ("000116_vs_000422_rgb", "000116", "000422", "rgb", None, 1),
    ("000000_vs_000001_gray", "000000", "000001", "gray", None, 1),
    ("000001_vs_000116_gray", "000001", "000116", "gray", None, 1),
    # A non-square crop with odd sides, and a crop that is then subsampled.
    ("000000_vs_000002_rgb_crop", "000000", "000002", "rgb", [101, 57, 161, 117], 1),
    ("000001_vs_000116_gray_crop_stride3", "000001", "000116", "gray", [40, 30, 301, 233], 3),
    # Smallest image skimage accepts with the 11x11 window: 11 x 13 (the averaged crop is 1 x 3).
    ("000000_vs_000116_rgb_tiny", "000000", "000116", "rgb", [300, 200, 13, 11], 1),
    ("000000_vs_000001_rgb_stride2", "000000", "000001", "rgb", None, 2),
    # Also stores skimage's full SSIM map (full=True), which shows the 'reflect' border.
    ("000000_vs_000116_gray_tiny_map", "000000", "000116", "gray", [300, 200, 14, 12], 1),
]
# Cases whose full (uncropped) SSIM map is stored too, row-major.
WITH_MAP = {"000000_vs_000116_gray_tiny_map"}

GRAY_WEIGHTS = np.array([0.2125, 0.7154, 0.0721], dtype=np.float64)


def data_dir() -> Path:
    env = os.environ.get("GSNAV_DATA_DIR")
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[2] / ".." / "shared" / "data"


def load(frame: str, mode: str, crop, stride: int) -> np.ndarray:
    path = data_dir() / SEQ / f"frame-{frame}.color.png"
    rgb8 = np.asarray(Image.open(path))
    if rgb8.dtype != np.uint8 or rgb8.ndim != 3 or rgb8.shape[2] != 3:
        sys.exit(f"{path}: expected 8-bit RGB, got {rgb8.dtype} {rgb8.shape}")
    img = rgb8.astype(np.float64) / 255.0
    if crop is not None:
        x0, y0, w, h = crop
        img = img[y0:y0 + h, x0:x0 + w, :]
    if stride > 1:
        img = img[::stride, ::stride, :]
    if mode == "gray":
        img = img @ GRAY_WEIGHTS
    return img


def main() -> None:
    cases = []
    for name, a, b, mode, crop, stride in CASES:
        ia = load(a, mode, crop, stride)
        ib = load(b, mode, crop, stride)
        kwargs = dict(gaussian_weights=True, sigma=1.5, use_sample_covariance=False, data_range=1.0)
        if mode == "rgb":
            kwargs["channel_axis"] = 2
        value = float(structural_similarity(ia, ib, **kwargs))
        full_map = None
        if name in WITH_MAP:
            _, full_map = structural_similarity(ia, ib, full=True, **kwargs)
        height, width = ia.shape[:2]
        print(f"{name:40s} {width:4d}x{height:<4d} ssim = {value:.10f}")
        cases.append({
            "name": name,
            "a": f"{SEQ}/frame-{a}.color.png",
            "b": f"{SEQ}/frame-{b}.color.png",
            "mode": mode,
            "crop": crop,
            "stride": stride,
            "width": width,
            "height": height,
            "ssim": value,
        })
        if full_map is not None:
            cases[-1]["map"] = [float(v) for v in full_map.ravel()]
    out = {
        "generator": "scripts/reference/ssim_skimage.py",
        "call": "structural_similarity(a, b, gaussian_weights=True, sigma=1.5, "
                "use_sample_covariance=False, data_range=1.0[, channel_axis=2])",
        "versions": {
            "python": sys.version.split()[0],
            "numpy": np.__version__,
            "scipy": scipy.__version__,
            "scikit-image": skimage.__version__,
            "pillow": PIL.__version__,
        },
        "cases": cases,
    }
    dest = Path(__file__).resolve().parents[2] / "renderer" / "tests" / "data" / "ssim_skimage.json"
    dest.parent.mkdir(parents=True, exist_ok=True)
    dest.write_text(json.dumps(out, indent=2) + "\n")
    print(f"wrote {dest}")


if __name__ == "__main__":
    main()
