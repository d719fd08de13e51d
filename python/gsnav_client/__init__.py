"""Drive gsnav's navigator (`gsnav serve`) and simulator (`gsnav serve --sim`) from Python.

- `NavigatorClient`: reset with a target, step with an observation, get the action.
- `SimulatorClient`: gsnav's simulated houses as an environment.
- `GsnavHabitatAgent` (in `gsnav_client.habitat`): habitat-lab's `Agent` interface; imports
  without habitat installed.
"""
from .client import NavigatorClient, SimulatorClient, GsnavError, image, pose_json

__all__ = ["NavigatorClient", "SimulatorClient", "GsnavError", "image", "pose_json"]
