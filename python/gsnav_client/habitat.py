"""habitat-lab's `Agent` interface over `gsnav serve`.

`GsnavHabitatAgent.act(observations)` takes habitat-lab's ObjectNav observations (`rgb` HxWx3
uint8, `depth` HxWx1 float, `gps` [2], `compass` [1], `objectgoal` [1]) and returns
`{"action": id}` with Habitat's ids (0 stop, 1 forward, 2 left, 3 right, 4 look up, 5 look
down). It imports without habitat (and without numpy until `act` is called).

Poses: habitat's GPS is the agent's position in the episode's start frame as [-z, x], its
compass the heading about +y (counter-clockwise, radians) from the start; the camera's tilt is
not observed, so the adapter counts the look actions it sent. With habitat-lab's
`HeadingSensor` on (`heading`: the heading in the scene's own frame), the navigator's frame
keeps the scene's axes (origin at the start): its axis-aligned grids then lie along the
scene's walls, as they do in `gsnav run`, instead of along the start heading.

Semantics: with a semantic sensor on (`semantic`, HxW or HxWx1 instance ids) and the scene's
instance categories given (`instance_categories`, from `sim.semantic_annotations()`), the
navigator's semantic detector and verifier see what they see in `gsnav run`.
"""
import math

from .client import NavigatorClient, image, pose_json

# HM3D ObjectNav v1 (habitat-lab's objectnav_hm3d): objectgoal index -> category.
HM3D_CATEGORIES = ["chair", "bed", "plant", "toilet", "tv_monitor", "sofa"]


def _quat_mul(a, b):
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz)


def camera_pose(gps, compass, tilt_rad, camera_height_m, frame_yaw_rad=0.0):
    """gsnav's `world_from_camera` (x, y, z, w; x, y, z) from habitat's GPS, compass, the
    camera's tilt (up positive) and height: in the episode's start frame (y up), or with
    `frame_yaw_rad` (the start heading in the scene's frame) in the frame with the scene's axes
    and the start as its origin."""
    sx, sz = float(gps[1]), -float(gps[0])
    c, s = math.cos(frame_yaw_rad), math.sin(frame_yaw_rad)
    # The start frame turned by frame_yaw_rad about +y.
    x, z = c * sx + s * sz, -s * sx + c * sz
    heading = float(compass) + frame_yaw_rad
    yaw = (0.0, math.sin(heading / 2), 0.0, math.cos(heading / 2))
    pitch = (math.sin(tilt_rad / 2), 0.0, 0.0, math.cos(tilt_rad / 2))
    # Habitat's camera looks along -z with y up; gsnav's along +z with y down: a half turn about x.
    flip = (1.0, 0.0, 0.0, 0.0)
    return pose_json(_quat_mul(_quat_mul(yaw, pitch), flip), (x, camera_height_m, z))


class GsnavHabitatAgent:
    """An `habitat.Agent` (reset / act) whose decisions come from `gsnav serve`."""

    def __init__(self, url="http://127.0.0.1:8090", hfov_deg=79.0, camera_height_m=0.88, min_depth_m=0.5, max_depth_m=5.0, normalized_depth=True, tilt_step_deg=30.0, categories=HM3D_CATEGORIES, instance_categories=None):
        self.client = NavigatorClient(url)
        self.hfov_deg, self.camera_height_m = hfov_deg, camera_height_m
        self.min_depth_m, self.max_depth_m, self.normalized_depth = min_depth_m, max_depth_m, normalized_depth
        self.tilt_step = math.radians(tilt_step_deg)
        self.categories = categories
        # Instance id -> category of the scene's objects (for a semantic sensor); set it for
        # each episode's scene before its first act().
        self.instance_categories = instance_categories
        self.tilt = 0.0
        self.target = None
        self.frame_yaw = None

    def reset(self):
        self.tilt = 0.0
        self.target = None
        self.frame_yaw = None

    def observation(self, observations):
        """gsnav's observation from habitat's."""
        import numpy as np

        rgb = np.ascontiguousarray(observations["rgb"][..., :3], dtype=np.uint8)
        h, w = rgb.shape[:2]
        depth = np.asarray(observations["depth"], dtype=np.float32).reshape(h, w)
        if self.normalized_depth:
            depth = self.min_depth_m + depth * (self.max_depth_m - self.min_depth_m)
        depth = np.where((depth > 0) & np.isfinite(depth), depth, 0).astype("<f4")
        f = (w / 2) / math.tan(math.radians(self.hfov_deg) / 2)
        semantic = None
        if observations.get("semantic") is not None:
            ids = np.asarray(observations["semantic"]).reshape(h, w).astype("<u4")
            semantic = image(w, h, "u32", ids.tobytes())
        compass = float(np.asarray(observations["compass"]).reshape(-1)[0])
        if self.frame_yaw is None:
            # Fixed at the episode's first observation: the start heading in the scene's frame.
            heading = observations.get("heading")
            self.frame_yaw = float(np.asarray(heading).reshape(-1)[0]) - compass if heading is not None else 0.0
        return {
            "rgb": image(w, h, "rgb8", rgb.tobytes()),
            "depth_m": image(w, h, "f32", depth.tobytes()),
            "semantic": semantic,
            "intrinsics": {"fx": f, "fy": f, "cx": w / 2, "cy": h / 2, "width": w, "height": h},
            "world_from_camera": camera_pose(observations["gps"], compass, self.tilt, self.camera_height_m, self.frame_yaw),
        }

    def act(self, observations):
        if self.target is None:
            goal = int(observations["objectgoal"][0]) if hasattr(observations["objectgoal"], "__len__") else int(observations["objectgoal"])
            self.target = self.categories[goal]
            self.client.reset(self.target, instance_categories=self.instance_categories)
        reply = self.client.step(self.observation(observations))
        action = int(reply["habitat_action"])
        if action == 4:
            self.tilt += self.tilt_step
        elif action == 5:
            self.tilt -= self.tilt_step
        return {"action": action}
