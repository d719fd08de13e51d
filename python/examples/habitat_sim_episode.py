#!/usr/bin/env python3
"""gsnav's simulator (`gsnav serve --sim`) seen as habitat-lab sees an environment (rgb, depth,
gps, compass, objectgoal), driven by `GsnavHabitatAgent` over `gsnav serve`: the agent never
sees gsnav's world frame, only the episode's start frame, as under habitat-lab.

Usage: habitat_sim_episode.py NAV_URL SIM_URL [--house 1] [--target chair] [--size 96x72]
    [--max-steps 500] [--sensors heading,semantic] [--check-poses]
Prints the actions and the result JSON. --sensors passes on habitat-lab's optional sensors
(HeadingSensor, a semantic sensor with the scene's instance categories). --check-poses: at
every step, the camera pose the adapter builds from GPS, compass and its tilt count must be
the simulator's camera pose moved into the adapter's frame (within 1e-4).
"""
import argparse
import base64
import json
import math
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
from gsnav_client import SimulatorClient  # noqa: E402
from gsnav_client.habitat import GsnavHabitatAgent  # noqa: E402

LETTERS = "SFLRUD"


def observations(h, sensors):
    w, hh = h["width"], h["height"]
    extra = {}
    if "heading" in sensors:
        extra["heading"] = np.array(h["heading"], np.float32)
    if "semantic" in sensors and h.get("semantic"):
        extra["semantic"] = np.frombuffer(base64.b64decode(h["semantic"]), "<u4").reshape(hh, w, 1).astype(np.int32)
    return extra | {
        "rgb": np.frombuffer(base64.b64decode(h["rgb"]), np.uint8).reshape(hh, w, 3),
        "depth": np.frombuffer(base64.b64decode(h["depth"]), "<f4").reshape(hh, w, 1),
        "gps": np.array(h["gps"], np.float32),
        "compass": np.array(h["compass"], np.float32),
        "objectgoal": np.array(h["objectgoal"]),
    }


def main():
    p = argparse.ArgumentParser()
    p.add_argument("nav")
    p.add_argument("sim")
    p.add_argument("--house", type=int, default=1)
    p.add_argument("--target", default="chair")
    p.add_argument("--size", default="320x240")
    p.add_argument("--max-steps", type=int, default=500)
    p.add_argument("--hfov-deg", type=float, default=79.0)
    p.add_argument("--check-poses", action="store_true")
    p.add_argument("--sensors", default="", help="habitat-lab's optional sensors to pass on: heading, semantic (comma-separated)")
    a = p.parse_args()
    sim = SimulatorClient(a.sim)
    r = sim.reset(house=a.house, target=a.target, size=a.size, max_steps=a.max_steps, habitat=True)
    sensors = set(filter(None, a.sensors.split(",")))
    unknown = sensors - {"heading", "semantic"}
    if unknown:
        p.error(f"--sensors: {', '.join(sorted(unknown))}: only heading and semantic")
    # What habitat-lab's sim.semantic_annotations() would give: instance id -> category.
    categories = {int(k): v for k, v in r["instance_categories"].items()} if "semantic" in sensors else None
    agent = GsnavHabitatAgent(a.nav, hfov_deg=a.hfov_deg, normalized_depth=False, instance_categories=categories)
    agent.reset()
    start_p = np.array(r["episode"]["start_position"], np.float64)
    start_q = r["episode"]["start_rotation"]  # x, y, z, w: a rotation about +y
    yaw0 = 2 * math.atan2(start_q[1], start_q[3])
    obs, actions, worst = observations(r["habitat"], sensors), [], 0.0
    world = r["observation"]["world_from_camera"]
    while True:
        if a.check_poses:
            worst = max(worst, pose_error(agent, obs, world, start_p, yaw0))
        act = agent.act(obs)["action"]
        actions.append(act)
        s = sim.step(act)
        obs, world = observations(s["habitat"], sensors), s["observation"]["world_from_camera"]
        if s["done"]:
            print(json.dumps({"actions": "".join(LETTERS[x] for x in actions), "result": s["result"], "worst_pose_error": worst}))
            return 0 if worst < 1e-4 else 1


def quat_mul(a, b):
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz)


def pose_error(agent, obs, world, start_p, yaw0):
    """The adapter's pose against the simulator's, moved into the adapter's frame: the start
    frame, or with the heading sensor the scene's axes about the start (turned by yaw0 from
    the start frame)."""
    from gsnav_client.habitat import camera_pose

    compass = float(obs["compass"][0])
    frame_yaw = agent.frame_yaw
    if frame_yaw is None:
        frame_yaw = float(obs["heading"][0]) - compass if "heading" in obs else 0.0
    mine = camera_pose(obs["gps"], compass, agent.tilt, agent.camera_height_m, frame_yaw)
    turn = frame_yaw - yaw0
    inv = (0.0, math.sin(turn / 2), 0.0, math.cos(turn / 2))
    d = np.array(world["translation"], np.float64) - start_p
    c, s_ = math.cos(turn), math.sin(turn)
    expected_t = (c * d[0] + s_ * d[2], d[1], -s_ * d[0] + c * d[2])
    expected_q = quat_mul(inv, world["rotation"])
    dq = min(sum((x - y) ** 2 for x, y in zip(mine["rotation"], expected_q)), sum((x + y) ** 2 for x, y in zip(mine["rotation"], expected_q)))
    dt = sum((x - y) ** 2 for x, y in zip(mine["translation"], expected_t))
    return math.sqrt(dq) + math.sqrt(dt)


if __name__ == "__main__":
    sys.exit(main())
