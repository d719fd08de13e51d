"""The JSON-over-HTTP protocol of `gsnav serve` (see gsnav's docs/interop.md), standard library only."""
import base64
import json
import urllib.error
import urllib.request


class GsnavError(RuntimeError):
    """gsnav answered with an error (its message names what is wrong)."""


def _post(url, path, body, timeout_s):
    data = json.dumps(body).encode()
    req = urllib.request.Request(url.rstrip("/") + path, data=data, headers={"Content-Type": "application/json"})
    try:
        with urllib.request.urlopen(req, timeout=timeout_s) as r:
            return json.loads(r.read())
    except urllib.error.HTTPError as e:
        raise GsnavError(json.loads(e.read() or b"{}").get("error", str(e))) from None


def image(width, height, pixel, raw_bytes):
    """An image as gsnav reads it: `pixel` is rgb8 (3 bytes), f32 (metres, little-endian) or u32."""
    return {"width": int(width), "height": int(height), "pixel": pixel, "data": base64.b64encode(bytes(raw_bytes)).decode()}


def pose_json(rotation_xyzw, translation_xyz):
    """`world_from_camera` as gsnav reads it: camera x right, y down, z forward; world y up."""
    return {"rotation": [float(v) for v in rotation_xyzw], "translation": [float(v) for v in translation_xyz]}


class NavigatorClient:
    """The navigator behind `gsnav serve` (one episode at a time)."""

    def __init__(self, url="http://127.0.0.1:8090", timeout_s=600.0):
        self.url, self.timeout_s = url, timeout_s

    def reset(self, target, instance_categories=None, seed=0):
        """Starts an episode toward `target` (an ObjectNav category)."""
        body = {"target": target, "seed": seed}
        if instance_categories:
            body["instance_categories"] = {str(k): v for k, v in instance_categories.items()}
        return _post(self.url, "/reset", body, self.timeout_s)

    def step(self, observation, events=False):
        """One step: `observation` has rgb, depth_m, semantic (or None), intrinsics and
        world_from_camera; the reply has the action (its name and Habitat's id) and, with
        `events`, the step's navigator events."""
        return _post(self.url, "/step", {"observation": observation, "events": events}, self.timeout_s)


class SimulatorClient:
    """gsnav's simulator behind `gsnav serve --sim`: the episode `gsnav run` would run."""

    def __init__(self, url="http://127.0.0.1:8091", timeout_s=600.0):
        self.url, self.timeout_s = url, timeout_s

    def reset(self, house=1, target="chair", seed=0, size="320x240", max_steps=500, habitat=False):
        """The episode; with `habitat`, every reply also carries the observation as habitat-lab's
        ObjectNav sensors give it (`habitat`: rgb, depth, gps, compass, objectgoal)."""
        body = {"house": house, "target": target, "seed": seed, "size": size, "max_steps": max_steps, "habitat": habitat}
        return _post(self.url, "/reset", body, self.timeout_s)

    def step(self, action):
        return _post(self.url, "/step", {"action": action}, self.timeout_s)
