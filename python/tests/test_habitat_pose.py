"""The Habitat adapter's pose from GPS and compass, against poses built independently: a
camera that has turned by theta looks along (-sin theta, 0, -cos theta) in habitat's start
frame, and gsnav's camera looks along its +z."""
import math
import os
import sys
import unittest

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
from gsnav_client.habitat import GsnavHabitatAgent, camera_pose  # noqa: E402


def rotate(q, v):
    x, y, z, w = q
    vx, vy, vz = v
    # v + 2 w (q x v) + 2 q x (q x v)
    cx, cy, cz = y * vz - z * vy, z * vx - x * vz, x * vy - y * vx
    cx2, cy2, cz2 = y * cz - z * cy, z * cx - x * cz, x * cy - y * cx
    return (vx + 2 * (w * cx + cx2), vy + 2 * (w * cy + cy2), vz + 2 * (w * cz + cz2))


class PoseTest(unittest.TestCase):
    def test_heading_tilt_and_position(self):
        for theta in (0.0, 0.5, -1.2, math.pi / 2):
            for tilt in (0.0, math.radians(30), math.radians(-30)):
                p = camera_pose([2.0, -0.5], theta, tilt, 0.88)
                forward = rotate(p["rotation"], (0, 0, 1))
                expected = (-math.sin(theta) * math.cos(tilt), math.sin(tilt), -math.cos(theta) * math.cos(tilt))
                for a, b in zip(forward, expected):
                    self.assertAlmostEqual(a, b, places=6)
                # gsnav's camera y points down: with no tilt, straight down in the world.
                if tilt == 0.0:
                    self.assertAlmostEqual(rotate(p["rotation"], (0, 1, 0))[1], -1.0, places=6)
                # GPS [-z, x]: forward 2 m and 0.5 m to the left of the start.
                self.assertEqual(p["translation"], [-0.5, 0.88, -2.0])

    def test_scene_axes_with_the_heading_sensor(self):
        # A start heading of phi in the scene's frame: the start frame turned by phi about +y.
        for phi in (0.3, -2.0):
            for theta in (0.0, 0.7):
                p = camera_pose([2.0, -0.5], theta, 0.0, 0.88, phi)
                forward = rotate(p["rotation"], (0, 0, 1))
                expected = (-math.sin(theta + phi), 0.0, -math.cos(theta + phi))
                for a, b in zip(forward, expected):
                    self.assertAlmostEqual(a, b, places=6)
                turn = (0.0, math.sin(phi / 2), 0.0, math.cos(phi / 2))
                for a, b in zip(p["translation"], rotate(turn, (-0.5, 0.88, -2.0))):
                    self.assertAlmostEqual(a, b, places=6)

    def test_imports_without_habitat_and_names_hm3d_goals(self):
        agent = GsnavHabitatAgent(url="http://127.0.0.1:9")
        agent.reset()
        self.assertEqual(agent.categories[1], "bed")


if __name__ == "__main__":
    unittest.main()
