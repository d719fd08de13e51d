#!/usr/bin/env python3
"""The whole loop across processes: gsnav's simulator (`gsnav serve --sim`) and navigator
(`gsnav serve`) driven from Python, observations passed through as they come.

Usage: sim_episode.py NAV_URL SIM_URL [--house 1] [--target chair] [--size 96x72] [--max-steps 500]
Prints the actions (letters as `gsnav run` prints them) and the result JSON.
"""
import argparse
import json
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
from gsnav_client import NavigatorClient, SimulatorClient  # noqa: E402

LETTERS = {"Forward": "F", "TurnLeft": "L", "TurnRight": "R", "LookUp": "U", "LookDown": "D", "Stop": "S"}


def main():
    p = argparse.ArgumentParser()
    p.add_argument("nav")
    p.add_argument("sim")
    p.add_argument("--house", type=int, default=1)
    p.add_argument("--target", default="chair")
    p.add_argument("--size", default="320x240")
    p.add_argument("--max-steps", type=int, default=500)
    a = p.parse_args()
    nav, sim = NavigatorClient(a.nav), SimulatorClient(a.sim)
    r = sim.reset(house=a.house, target=a.target, size=a.size, max_steps=a.max_steps)
    nav.reset(r["target"], instance_categories=r["instance_categories"])
    obs, actions = r["observation"], []
    while True:
        act = nav.step(obs)["action"]
        actions.append(act)
        s = sim.step(act)
        obs = s["observation"]
        if s["done"]:
            print(json.dumps({"actions": "".join(LETTERS[x] for x in actions), "result": s["result"]}))
            return 0


if __name__ == "__main__":
    sys.exit(main())
