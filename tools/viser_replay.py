#!/usr/bin/env python3
"""Shows a gsnav recording in viser, step by step: the Gaussian map at the step (as splats), the
camera with its image, the trajectory so far, the frontiers and clusters, the planner's last
answer. Reads the MCAP with the Python `mcap` package and Foxglove's published schemas; no
gsnav code: the map at a step is rebuilt here from the last keyframe and the per-step deltas.

Usage: tools/viser_replay.py REC.mcap [--port 8080] [--check | --selftest]
  --check: build every step's scene without serving, print a JSON summary and exit.
  --selftest: serve, move the step slider through every step (through viser's API, as a user's
  drag does), stop the server, print a JSON summary and exit.
Needs: pip install viser mcap zstandard foxglove-schemas-protobuf
"""
import argparse
import base64
import io
import json
import math
import sys

import numpy as np
from mcap.reader import make_reader

STEP_NS = 100_000_000
DTYPES = {"u8": ("<u1", 1), "u16": ("<u2", 1), "u32": ("<u4", 1), "i32": ("<i4", 1), "f32": ("<f4", 1), "f32x3": ("<f4", 3), "f32x4": ("<f4", 4)}
FIELDS = {"means": "f32x3", "rotations": "f32x4", "log_scales": "f32x3", "opacity_logits": "f32", "sh": "f32x3", "labels": "u32"}


def pixels(text, kind):
    dtype, n = DTYPES[kind]
    a = np.frombuffer(base64.b64decode(text), dtype=dtype)
    return a.reshape(-1, n) if n > 1 else a


def gaussians(g):
    """A serialised GaussianSet as numpy arrays."""
    out = {k: pixels(g[k], FIELDS[k]) for k in ("means", "rotations", "log_scales", "opacity_logits", "sh")}
    out["sh_degree"] = g["sh_degree"]
    return out


def empty(degree=0):
    k = (degree + 1) ** 2
    return {"means": np.zeros((0, 3), "<f4"), "rotations": np.zeros((0, 4), "<f4"), "log_scales": np.zeros((0, 3), "<f4"), "opacity_logits": np.zeros(0, "<f4"), "sh": np.zeros((0, 3), "<f4"), "sh_degree": degree, "_k": k}


def apply(m, d):
    """MapDelta: changed parameters (indices into the map before the step), appended splats,
    then the pruned indices (into the map after appending) removed."""
    if len(m["means"]) != d["base_len"]:
        raise ValueError(f"a delta for {d['base_len']} splats applied to {len(m['means'])}")
    k = (m["sh_degree"] + 1) ** 2
    app, ch = gaussians(d["appended"]), gaussians(d["changed"])
    idx = pixels(d["changed_indices"], "u32").astype(np.int64)
    m = {key: (v.copy() if isinstance(v, np.ndarray) else v) for key, v in m.items()}
    for key in ("means", "rotations", "log_scales", "opacity_logits"):
        m[key][idx] = ch[key]
        m[key] = np.concatenate([m[key], app[key]])
    sh = m["sh"].reshape(-1, k, 3)
    sh[idx] = ch["sh"].reshape(-1, k, 3)
    m["sh"] = np.concatenate([sh.reshape(-1, 3), app["sh"]])
    pruned = pixels(d["pruned"], "u32").astype(np.int64)
    if len(pruned):
        keep = np.ones(len(m["means"]), bool)
        keep[pruned] = False
        for key in ("means", "rotations", "log_scales", "opacity_logits"):
            m[key] = m[key][keep]
        m["sh"] = m["sh"].reshape(-1, k, 3)[keep].reshape(-1, 3)
    return m


def read(path):
    """Everything the viewer needs, by step."""
    steps, keyframes, deltas, poses, images, frontiers, answers = set(), {}, {}, {}, {}, {}, {}
    from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
    from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms

    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages(log_time_order=True):
            t = message.log_time // STEP_NS
            topic = channel.topic
            if topic == "/gsnav/map/keyframe":
                k = json.loads(message.data)
                keyframes[k["step"]] = gaussians(k["map"])
            elif topic.startswith("/gsnav/event/"):
                ((kind, body),) = json.loads(message.data)["event"].items()
                steps.add(body["step"])
                if kind == "MapUpdated":
                    deltas[body["step"]] = body["delta"]
                elif kind == "Frontiers":
                    frontiers[body["step"]] = (body["points_xz_m"], [g["representative_xz_m"] for g in body["groups"]])
                elif kind == "Planned":
                    answers[body["step"]] = body["answer"]
            elif topic == "/tf":
                for tr in FrameTransforms.FromString(message.data).transforms:
                    if tr.child_frame_id == "camera":
                        q, p = tr.rotation, tr.translation
                        poses[t] = ((q.w, q.x, q.y, q.z), (p.x, p.y, p.z))
            elif topic == "/camera/rgb":
                images[t] = CompressedImage.FromString(message.data).data
    return sorted(steps), keyframes, deltas, poses, images, frontiers, answers


class Maps:
    """The map at any step: the last keyframe at or before it, then the deltas."""

    def __init__(self, keyframes, deltas):
        self.keyframes, self.deltas = keyframes, deltas

    def at(self, step):
        ks = [k for k in self.keyframes if k <= step]
        start = max(ks) if ks else 0
        m = self.keyframes[start] if ks else empty()
        for s in sorted(d for d in self.deltas if start < d <= step):
            m = apply(m, self.deltas[s])
        return m


def splat_arrays(m):
    """Centres, covariances, colours and opacities as viser takes them."""
    q = m["rotations"] / np.linalg.norm(m["rotations"], axis=1, keepdims=True)
    w, x, y, z = q.T
    r = np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y), 2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x), 2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=1).reshape(-1, 3, 3)
    s = np.exp(m["log_scales"])
    cov = r @ (s[:, :, None] ** 2 * np.transpose(r, (0, 2, 1)))
    k = (m["sh_degree"] + 1) ** 2
    dc = m["sh"].reshape(-1, k, 3)[:, 0, :]
    rgb = np.clip(0.5 + 0.28209479 * dc, 0, 1)
    opacity = 1 / (1 + np.exp(-m["opacity_logits"].astype(np.float64)))
    return m["means"], cov, rgb, opacity[:, None]


def main():
    p = argparse.ArgumentParser()
    p.add_argument("recording")
    p.add_argument("--port", type=int, default=8080)
    p.add_argument("--check", action="store_true")
    p.add_argument("--selftest", action="store_true")
    a = p.parse_args()
    steps, keyframes, deltas, poses, images, frontiers, answers = read(a.recording)
    if not steps:
        print(f"{a.recording}: no gsnav events", file=sys.stderr)
        return 1
    maps = Maps(keyframes, deltas)
    if a.check:
        counts = {}
        for s in steps:
            m = maps.at(s)
            c, cov, rgb, op = splat_arrays(m)
            assert np.isfinite(cov).all() and (rgb >= 0).all() and len(c) == len(op)
            counts[s] = len(c)
        print(json.dumps({"steps": len(steps), "splats": counts, "poses": len(poses), "images": len(images), "planning_steps": sorted(answers)}))
        return 0
    import imageio.v3 as iio
    import viser

    server = viser.ViserServer(port=a.port)
    # gsnav's world is y up; viser's z up: a quarter turn about x.
    root = server.scene.add_frame("/world", show_axes=False, wxyz=(math.cos(math.pi / 4), math.sin(math.pi / 4), 0, 0))
    slider = server.gui.add_slider("step", steps[0], steps[-1], 1, steps[-1])
    answer_md = server.gui.add_markdown("")

    def show(step):
        c, cov, rgb, op = splat_arrays(maps.at(step))
        server.scene.add_gaussian_splats("/world/map", c, cov, rgb, op)
        past = [poses[s][1] for s in sorted(poses) if s <= step]
        if len(past) >= 2:
            seg = np.array([[past[i], past[i + 1]] for i in range(len(past) - 1)], dtype=np.float32)
            server.scene.add_line_segments("/world/trajectory", seg, (30, 100, 255), thickness=0.03)
        if step in poses:
            wxyz, pos = poses[step]
            img = iio.imread(io.BytesIO(images[step])) if step in images else None
            server.scene.add_camera_frustum("/world/camera", fov=math.radians(79), aspect=4 / 3, scale=0.3, image=img, wxyz=wxyz, position=pos)
        last = max((s for s in frontiers if s <= step), default=None)
        if last is not None:
            pts, reps = frontiers[last]
            y = poses.get(step, ((1, 0, 0, 0), (0, 0, 0)))[1][1] - 0.8
            if pts:
                server.scene.add_point_cloud("/world/frontiers", np.array([[x, y, z] for x, z in pts], np.float32), (255, 140, 0), point_size=0.05)
            if reps:
                server.scene.add_point_cloud("/world/clusters", np.array([[x, y, z] for x, z in reps], np.float32), (255, 30, 30), point_size=0.2)
        planned = max((s for s in answers if s <= step), default=None)
        if planned is not None:
            ans = answers[planned]
            answer_md.content = f"**step {planned}**: {ans['planner']} chose frontier {ans['chosen_frontier']}\n\n{ans['reasoning'][:600]}"

    shown = []

    def on_step(_):
        show(int(slider.value))
        shown.append(int(slider.value))

    slider.on_update(on_step)
    show(steps[-1])
    # Look down on the whole map at the start (viser's frame: gsnav's (x, y, z) is (x, -z, y)).
    means = maps.at(steps[-1])["means"]
    if len(means):
        cx, cy, cz = np.median(means, axis=0)
        extent = float(np.percentile(np.linalg.norm(means - [cx, cy, cz], axis=1), 90))
        server.initial_camera.look_at = (cx, -cz, cy)
        server.initial_camera.position = (cx, -cz - 1.2 * extent, cy + 1.6 * extent)
    if a.selftest:
        for s in steps:
            slider.value = s
        server.stop()
        print(json.dumps({"steps": len(steps), "shown": len(set(shown))}))
        return 0 if set(shown) >= set(steps) - {steps[-1]} else 1
    print(f"viser on http://localhost:{a.port} ({len(steps)} steps); Ctrl-C to stop")
    try:
        while True:
            import time

            time.sleep(1)
    except KeyboardInterrupt:
        return 0


if __name__ == "__main__":
    sys.exit(main())
