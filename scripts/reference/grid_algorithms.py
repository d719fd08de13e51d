#!/usr/bin/env python3
"""Reference outputs for gsnav-core's grid algorithms (FMM, EDT, DBSCAN, watershed).

Requirements (pinned; these are the versions the files in core/tests/data came from):

    pip install numpy==2.4.6 scipy==1.17.1 scikit-image==0.26.0 scikit-learn==1.9.1 \
        scikit-fmm==2025.6.23

Run from the repository root:

    python3 scripts/reference/grid_algorithms.py            # writes core/tests/data/*
    python3 scripts/reference/grid_algorithms.py --timings  # also times skfmm and DBSCAN

Inputs are either made here from fixed formulas / fixed seeds (and written next to the expected
outputs), or read from the shared habitat top-down grids (../shared/data/habitat/topdown, or
$GSNAV_DATA_DIR/habitat/topdown); those are not copied, only their expected outputs are written.
The Rust tests in core/tests/ read the same inputs and compare.
"""

import argparse
import json
import os
import time
import warnings
from pathlib import Path

import numpy as np
import scipy.ndimage as ndi
import skfmm
import skimage.morphology
import skimage.segmentation
from sklearn.cluster import DBSCAN

REPO = Path(__file__).resolve().parents[2]
OUT = REPO / "core" / "tests" / "data"
UNREACHED = -1.0  # how masked / unreached FMM cells are written to the expected files


def data_dir():
    env = os.environ.get("GSNAV_DATA_DIR")
    return Path(env) if env else (REPO / ".." / "shared" / "data").resolve()


def topdown(name):
    return np.load(data_dir() / "habitat" / "topdown" / f"{name}_topdown_binary.npy")


def source_cell(navigable):
    """The navigable cell nearest the grid centre (ties: first in row-major order)."""
    h, w = navigable.shape
    rows, cols = np.nonzero(navigable)
    d2 = (2 * rows - (h - 1)) ** 2 + (2 * cols - (w - 1)) ** 2
    k = int(np.argmin(d2))
    return int(rows[k]), int(cols[k])


def resample_nearest(grid, height, width):
    """Nearest-neighbour resampling: out[r, c] = grid[r * H // height, c * W // width]."""
    h, w = grid.shape
    rows = (np.arange(height) * h) // height
    cols = (np.arange(width) * w) // width
    return grid[rows][:, cols]


def fmm_from_source(navigable, src, dx):
    phi = np.ma.MaskedArray(np.ones(navigable.shape), mask=~navigable)
    phi[src] = 0.0
    return skfmm.distance(phi, dx=dx)


def filled(d):
    return np.ma.filled(d, UNREACHED) if isinstance(d, np.ma.MaskedArray) else np.asarray(d)


def l3mvn_field(obstacles, goal):
    """L3MVN's FMMPlanner distance: traversible = not obstacles dilated by disk(3); goal dilated by
    disk(10); skfmm over traversible cells with goal cells set to 0; masked = max + 1."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # binary_dilation is deprecated in 0.26, as L3MVN calls it
        traversible = skimage.morphology.binary_dilation(obstacles, skimage.morphology.disk(3)) != True  # noqa: E712
        goal = skimage.morphology.binary_dilation(goal, skimage.morphology.disk(10))
    traversible_ma = np.ma.masked_values(traversible * 1, 0)
    traversible_ma[goal] = 0
    dd = skfmm.distance(traversible_ma, dx=1)
    return np.ma.filled(dd, np.max(dd) + 1)


def small_fmm_cases():
    rng = np.random.default_rng(5)
    cases = []
    # The REFERENCE section 3 vectors.
    cases.append({"name": "ref_1d", "phi": [[-1.0, -1, -1, 1, 1, 1]], "mask": None, "dx": 1.0})
    phi = np.ones((3, 3))
    phi[1, 1] = -1
    cases.append({"name": "ref_2d", "phi": phi.tolist(), "mask": None, "dx": 1.0})
    # A circle level set on a 12x15 grid, dx = 0.05.
    yy, xx = np.mgrid[0:12, 0:15]
    phi = np.hypot(yy - 5.3, xx - 7.1) - 3.2
    cases.append({"name": "circle", "phi": phi.tolist(), "mask": None, "dx": 0.05})
    # Masked: random obstacles, one source, including unreachable pockets.
    mask = rng.random((14, 11)) < 0.25
    mask[6, 5] = False
    phi = np.ones((14, 11))
    phi[6, 5] = 0.0
    cases.append({"name": "masked_point", "phi": phi.tolist(), "mask": mask.tolist(), "dx": 1.0})
    # Multi-source with a wall and anisotropic-free dx.
    phi = np.ones((10, 16))
    phi[1, 1] = 0.0
    phi[8, 14] = 0.0
    phi[3, 9] = 0.0
    mask = np.zeros((10, 16), bool)
    mask[0:8, 6] = True
    mask[2:10, 11] = True
    cases.append({"name": "multi_source_wall", "phi": phi.tolist(), "mask": mask.tolist(), "dx": 0.05})
    # Random signed field with mask.
    phi = rng.normal(size=(9, 13))
    mask = rng.random((9, 13)) < 0.15
    cases.append({"name": "random_signed", "phi": phi.tolist(), "mask": mask.tolist(), "dx": 0.5})
    # First-order variants of two cases.
    cases += [dict(c, name=c["name"] + "_order1", order=1) for c in cases if c["name"] in ("circle", "masked_point")]
    for c in cases:
        c.setdefault("order", 2)
        phi = np.array(c["phi"], float)
        if c["mask"] is not None:
            phi = np.ma.MaskedArray(phi, mask=np.array(c["mask"], bool))
        d = skfmm.distance(phi, dx=c["dx"], order=c["order"])
        c["expected"] = filled(d).tolist()
        c["reached"] = (~np.ma.getmaskarray(d)).tolist()
    return cases


def small_edt_cases():
    rng = np.random.default_rng(7)
    cases = []
    g = np.ones((7, 9), np.uint8)
    g[3, 4] = 0
    cases.append(g)
    g = (rng.random((13, 17)) > 0.1).astype(np.uint8)
    cases.append(g)
    g = np.ones((1, 10), np.uint8)
    g[0, 0] = 0
    cases.append(g)
    g = np.zeros((4, 4), np.uint8)
    cases.append(g)
    return [{"input": g.tolist(), "expected": ndi.distance_transform_edt(g).tolist()} for g in cases]


def panorama_points():
    """Low-opacity pixels of a synthetic 360x150 panorama (1 degree per pixel), as
    (pitch_rad, yaw_rad). The opacity pattern is fixed blobs + a seeded noise term."""
    rng = np.random.default_rng(11)
    v, u = np.mgrid[0:150, 0:360]
    opacity = np.ones((150, 360))
    for cv, cu, r in [(40, 60, 42), (100, 200, 64), (75, 320, 28), (20, 250, 17), (130, 30, 35)]:
        opacity -= np.exp(-((v - cv) ** 2 + (u - cu) ** 2) / (2.0 * r * r))
    opacity = np.clip(opacity, 0.0, 1.0) + 0.3 * rng.random((150, 360))
    low = opacity < 0.3
    pitch = np.deg2rad(75.0 - (v[low] + 0.5))
    yaw = np.deg2rad(u[low] + 0.5)
    return np.stack([pitch, yaw], axis=1)


def dbscan_cases(timings):
    out = {}
    pts = panorama_points()
    eps = float(np.deg2rad(2.5))
    labels = DBSCAN(eps=eps, min_samples=10).fit(pts).labels_
    np.save(OUT / "dbscan_panorama_points.npy", pts)
    np.save(OUT / "dbscan_panorama_labels.npy", labels.astype(np.int32))
    out["panorama"] = {"eps": eps, "min_samples": 10, "n_points": len(pts),
                       "n_clusters": int(labels.max() + 1), "n_noise": int((labels < 0).sum())}
    # Gaussian blobs + uniform noise (seeded): many border points between clusters.
    rng = np.random.default_rng(3)
    centres = rng.uniform(0, 10, size=(8, 2))
    blobs = np.concatenate([c + 0.4 * rng.normal(size=(250, 2)) for c in centres])
    noise = rng.uniform(-1, 11, size=(400, 2))
    pts = np.concatenate([blobs, noise])
    rng.shuffle(pts)
    labels = DBSCAN(eps=0.3, min_samples=8).fit(pts).labels_
    np.save(OUT / "dbscan_blobs_points.npy", pts)
    np.save(OUT / "dbscan_blobs_labels.npy", labels.astype(np.int32))
    out["blobs"] = {"eps": 0.3, "min_samples": 8, "n_points": len(pts),
                    "n_clusters": int(labels.max() + 1), "n_noise": int((labels < 0).sum())}
    # Integer lattice points with eps exactly on a lattice distance: tests "distance <= eps".
    rng = np.random.default_rng(4)
    keep = rng.random((40, 40)) < 0.35
    r, c = np.nonzero(keep)
    pts = np.stack([r, c], axis=1).astype(float)
    labels = DBSCAN(eps=2.0, min_samples=5).fit(pts).labels_
    np.save(OUT / "dbscan_lattice_points.npy", pts)
    np.save(OUT / "dbscan_lattice_labels.npy", labels.astype(np.int32))
    out["lattice"] = {"eps": 2.0, "min_samples": 5, "n_points": len(pts),
                      "n_clusters": int(labels.max() + 1), "n_noise": int((labels < 0).sum())}
    if timings:
        pts = np.load(OUT / "dbscan_panorama_points.npy")
        big = pts
        ts = []
        for _ in range(7):
            t0 = time.perf_counter()
            DBSCAN(eps=eps, min_samples=10).fit(big)
            ts.append(time.perf_counter() - t0)
        out["timing_16k_ms"] = 1e3 * float(np.median(ts))
        out["timing_16k_points"] = len(big)
    return out


def watershed_cases():
    out = {}
    rng = np.random.default_rng(9)
    # Small integer image (many ties) with markers.
    image = rng.integers(0, 4, size=(20, 24)).astype(float)
    markers = np.zeros((20, 24), np.int32)
    for k, (r, c) in enumerate([(2, 3), (15, 20), (10, 10), (3, 21), (18, 2)]):
        markers[r, c] = k + 1
    mask = rng.random((20, 24)) > 0.1
    np.save(OUT / "watershed_small_image.npy", image)
    np.save(OUT / "watershed_small_markers.npy", markers)
    np.save(OUT / "watershed_small_mask.npy", mask)
    for conn in (1, 2):
        lab = skimage.segmentation.watershed(image, markers, connectivity=conn, mask=mask)
        np.save(OUT / f"watershed_small_labels_c{conn}.npy", lab.astype(np.int32))
        lab = skimage.segmentation.watershed(image, markers, connectivity=conn)
        np.save(OUT / f"watershed_small_nomask_labels_c{conn}.npy", lab.astype(np.int32))
    # Plateau: constant image, two markers with the same value: pure FIFO tie-breaking.
    image = np.zeros((9, 11))
    markers = np.zeros((9, 11), np.int32)
    markers[4, 1] = 1
    markers[4, 9] = 2
    markers[0, 5] = 3
    np.save(OUT / "watershed_plateau_markers.npy", markers)
    for conn in (1, 2):
        lab = skimage.segmentation.watershed(image, markers, connectivity=conn)
        np.save(OUT / f"watershed_plateau_labels_c{conn}.npy", lab.astype(np.int32))
    return out


def real_grid_cases(timings):
    out = {}
    # FMM from a source cell over each habitat grid, non-navigable cells masked.
    for name, dx in [("17DRP5sb8fy", 0.05), ("skokloster-castle", 0.05), ("van-gogh-room", 0.05)]:
        nav = topdown(name)
        src = source_cell(nav)
        d = filled(fmm_from_source(nav, src, dx))
        np.save(OUT / f"fmm_{name}.npy", d)
        out[f"fmm_{name}"] = {"source": list(src), "dx": dx, "shape": list(nav.shape)}
    # EDT of the navigable cells of a real grid.
    nav = topdown("17DRP5sb8fy")
    np.save(OUT / "edt_17DRP5sb8fy.npy", ndi.distance_transform_edt(nav))
    # Watershed on -EDT of a real grid with seeded markers inside the navigable area.
    nav = topdown("17DRP5sb8fy")
    dist = ndi.distance_transform_edt(nav)
    rng = np.random.default_rng(13)
    rows, cols = np.nonzero(nav)
    pick = rng.choice(len(rows), size=12, replace=False)
    markers = np.zeros(nav.shape, np.int32)
    markers[rows[pick], cols[pick]] = np.arange(1, 13)
    np.save(OUT / "watershed_17DRP5sb8fy_markers.npy", markers)
    for conn in (1, 2):
        lab = skimage.segmentation.watershed(-dist, markers, connectivity=conn, mask=nav)
        np.save(OUT / f"watershed_17DRP5sb8fy_labels_c{conn}.npy", lab.astype(np.int32))
    # L3MVN planner field: obstacles = not navigable; goal = a 3x3 block at a navigable cell.
    nav = topdown("skokloster-castle")
    obstacles = ~nav
    goal = np.zeros(nav.shape, bool)
    gr, gc = source_cell(nav)
    goal[gr - 1:gr + 2, gc - 1:gc + 2] = True
    np.save(OUT / "l3mvn_skokloster-castle.npy", l3mvn_field(obstacles, goal))
    out["l3mvn_skokloster-castle"] = {"goal_block_centre": [gr, gc], "goal_block_half": 1}
    if timings:
        big = resample_nearest(topdown("skokloster-castle"), 480, 480)
        src = source_cell(big)
        ts = []
        for _ in range(15):
            t0 = time.perf_counter()
            fmm_from_source(big, src, 0.05)
            ts.append(time.perf_counter() - t0)
        out["timing_fmm_480"] = {"ms_median": 1e3 * float(np.median(ts)), "source": list(src),
                                 "navigable_cells": int(big.sum())}
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--timings", action="store_true", help="time skfmm on 480x480 and DBSCAN on 16k points")
    args = ap.parse_args()
    OUT.mkdir(parents=True, exist_ok=True)
    summary = {
        "versions": {"numpy": np.__version__, "scikit-fmm": skfmm.__version__,
                     "scikit-image": skimage.__version__,
                     "scikit-learn": __import__("sklearn").__version__,
                     "scipy": __import__("scipy").__version__},
        "unreached_value": UNREACHED,
    }
    with open(OUT / "fmm_small.json", "w") as f:
        json.dump(small_fmm_cases(), f)
    with open(OUT / "edt_small.json", "w") as f:
        json.dump(small_edt_cases(), f)
    summary["dbscan"] = dbscan_cases(args.timings)
    summary["watershed"] = watershed_cases()
    summary["real"] = real_grid_cases(args.timings)
    timings = {}
    if args.timings:
        timings = {"dbscan_16k_ms": summary["dbscan"].pop("timing_16k_ms"),
                   "dbscan_16k_points": summary["dbscan"].pop("timing_16k_points"),
                   "fmm_480": summary["real"].pop("timing_fmm_480")}
        print(json.dumps(timings, indent=1))
    with open(OUT / "summary.json", "w") as f:
        json.dump(summary, f, indent=1)
        f.write("\n")


if __name__ == "__main__":
    main()
