"""The two cameras of the tomato world as ``Camera`` stages, both triggered by the controller (``period_s = None``):

* :class:`EthDepthCamera`: the ETH depth camera at its true pose (nominal pose + the extrinsic calibration error);
* :class:`EihCamera`: the EIH 2-D camera on the true gripper (setback and mount yaw error of the true arm).

A capture renders the occlusion-aware per-fruit views (``worlds.tomato_views``) into a
:class:`~harvest_servo.perception.tomato_detector.TomatoFrame` and logs the capture in the world (each one is a
stable detection, which costs simulated time, ``worlds.tomato_log``). Nothing random happens at capture: the
detector noise is drawn by the perception stages. Pixels in px, poses ``x_B = R x_C + t``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from harvest_servo.cameras.pinhole import PinholeCamera
from harvest_servo.errors import require_range
from harvest_servo.geometry.se3 import SE3
from harvest_servo.perception.tomato_detector import TomatoFrame, unit_disc
from harvest_servo.worlds.tomato_log import CameraRole
from harvest_servo.worlds.tomato_rig import EIH_CAMERA, ETH_CAMERA
from harvest_servo.worlds.tomato_views import render_views
from harvest_servo.worlds.tomato_world import TomatoWorld


@dataclass
class _TomatoCamera:
    """A triggered camera of the tomato world: the occlusion-aware views of the scene from its pose."""

    model: PinholeCamera
    n_samples: int = 64
    name: str = "camera"
    period_s: float | None = None
    latency_s: float = 0.0
    _disc: tuple[np.ndarray, np.ndarray] = field(init=False, repr=False)

    role = CameraRole.ETH

    def __post_init__(self) -> None:
        require_range("n_samples", self.n_samples, 8, 4096)
        self._disc = unit_disc(int(self.n_samples))

    def pose(self, world: TomatoWorld) -> SE3:
        raise NotImplementedError

    def capture(self, world: TomatoWorld, t: float, rng: np.random.Generator) -> TomatoFrame:
        views = render_views(world.scene, self.model, self.pose(world), self._disc)
        world.record_capture(self.role)
        return TomatoFrame(self.name, t, self.model, arrival_s=t + self.latency_s, views=views)


@dataclass
class EthDepthCamera(_TomatoCamera):
    """The eye-to-hand depth camera at its TRUE pose (intrinsics ``model``; ``n_samples`` samples per fruit)."""

    model: PinholeCamera = ETH_CAMERA
    name: str = "eth"
    role = CameraRole.ETH

    def pose(self, world: TomatoWorld) -> SE3:
        return world.eth_pose


@dataclass
class EihCamera(_TomatoCamera):
    """The eye-in-hand 2-D camera on the true arm (intrinsics ``model``; ``n_samples`` samples per fruit)."""

    model: PinholeCamera = EIH_CAMERA
    name: str = "eih"
    role = CameraRole.EIH

    def pose(self, world: TomatoWorld) -> SE3:
        return world.eih_pose_true()
