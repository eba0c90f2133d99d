"""The simulator on the other end of the wire (``harvest-servo ros sim``), ROS-free: the citrus scene of the config
(one fruit, static or swaying with ``world.motion``) seen by a free-flying hand camera (start pose
``robot.start_camera``) and the fixed camera (``cameras.fixed.extrinsics``), rendered as synthetic RGB images (an
orange ellipse of the fruit's projected size on a grey background) and depth images (m), and the camera twists it
receives applied exactly (:meth:`~harvest_servo.geometry.se3.SE3.integrate`).

The velocity interface has its own timeout, as a real arm's: a twist older than ``command_timeout_s`` is not
applied (the camera stops). Sign convention: the twist is the camera twist in the CIH frame (Mehta 2016 (12), (20),
(23)). Truth (for tests, never for the node): :meth:`SyntheticCitrusSim.truth`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from harvest_servo.config.presets import pose_of, to_camera, to_fruit, to_pose, to_sway
from harvest_servo.config.schema import RunConfig
from harvest_servo.geometry.se3 import SE3

BACKGROUND_RGB = (96, 96, 96)
FRUIT_RGB = (255, 140, 0)  # the citrus colour of runs/citrus.py, (1.0, 0.55, 0.0)


@dataclass(frozen=True)
class SimTruth:
    """The true fruit in the hand camera: its depth (m), its image (px), the image error to the principal point
    (px), the depth error to ``z_d`` (m) and whether the camera is within ``reach_tol_m`` of ``z_d`` and the
    image error within ``reach_tol_px``."""

    t_s: float
    depth_m: float
    image_px: tuple[float, float]
    image_error_px: float
    depth_error_m: float
    reached: bool


class SyntheticCitrusSim:
    """Kinematic citrus world with synthetic cameras (one robot)."""

    CAMERAS = ("hand", "fixed")

    def __init__(self, cfg: RunConfig, *, command_timeout_s: float | None = None, reach_tol_m: float = 0.02,
                 reach_tol_px: float = 20.0) -> None:
        self.cfg = cfg
        self.models = {n: to_camera(cfg, n) for n in self.CAMERAS}
        self.fixed_pose = to_pose(cfg, "fixed")
        self.pose = pose_of(cfg.robot.start_camera) if cfg.robot.kind == "free_flyer" else to_pose(cfg, "hand")
        self.fruit = to_fruit(cfg)
        self.fruit_b0 = np.array(cfg.world.fruit_position_mm, float) / 1000.0
        self.sway = to_sway(cfg) if cfg.world.motion.amplitude_deg > 0 else None
        self.z_d = cfg.controller.switching.z_d_mm / 1000.0
        self.command_timeout_s = cfg.safety.timeout_s if command_timeout_s is None else command_timeout_s
        self.reach_tol_m, self.reach_tol_px = reach_tol_m, reach_tol_px
        self.t = 0.0
        self._v, self._w = np.zeros(3), np.zeros(3)
        self._cmd_t = -np.inf
        self.ever_reached = False

    def fruit_b(self) -> np.ndarray:
        if self.sway is None:
            return self.fruit_b0
        return self.fruit_b0 + np.asarray(self.sway.offset(self.t), float).reshape(3)

    def camera_pose(self, name: str) -> SE3:
        return self.pose if name == "hand" else self.fixed_pose

    def command(self, v: np.ndarray, w: np.ndarray, stamp_s: float) -> None:
        """A camera twist (m/s, rad/s, CIH frame) received at sim time ``stamp_s``; non-finite ones are ignored."""
        v, w = np.asarray(v, float).reshape(3), np.asarray(w, float).reshape(3)
        if np.all(np.isfinite(v)) and np.all(np.isfinite(w)):
            self._v, self._w, self._cmd_t = v, w, float(stamp_s)

    def step(self, dt: float) -> None:
        """Advance ``dt`` s with the held twist (zero once it is older than the command timeout)."""
        if self.t - self._cmd_t <= self.command_timeout_s:
            self.pose = self.pose.integrate(self._v, self._w, dt)
        self.t += dt
        if self.truth().reached:
            self.ever_reached = True

    def render(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """The RGB (H, W, 3) uint8 and depth (H, W) float32 (m; NaN where nothing) images of camera ``name``."""
        cam = self.models[name]
        H, W = cam.height, cam.width
        rgb = np.empty((H, W, 3), np.uint8)
        rgb[...] = BACKGROUND_RGB
        depth = np.full((H, W), np.nan, np.float32)
        x = self.camera_pose(name).apply_inverse(self.fruit_b())
        z = float(x[2])
        if z <= self.fruit.d_ox / 2:
            return rgb, depth
        p, _ = cam.project(x[None])
        u, v = (float(c) for c in np.asarray(p).reshape(2))
        rx, ry = cam.fx * self.fruit.d_ox / 2 / z, cam.fy * self.fruit.d_oy / 2 / z
        u0, u1 = max(0, int(np.floor(u - rx))), min(W, int(np.ceil(u + rx)) + 1)
        v0, v1 = max(0, int(np.floor(v - ry))), min(H, int(np.ceil(v + ry)) + 1)
        if u0 >= u1 or v0 >= v1:
            return rgb, depth
        uu = (np.arange(u0, u1) - u) / rx
        vv = (np.arange(v0, v1) - v) / ry
        inside = vv[:, None] ** 2 + uu[None, :] ** 2 <= 1.0
        rgb[v0:v1, u0:u1][inside] = FRUIT_RGB
        depth[v0:v1, u0:u1][inside] = z
        return rgb, depth

    def truth(self) -> SimTruth:
        cam = self.models["hand"]
        x = self.pose.apply_inverse(self.fruit_b())
        z = float(x[2])
        if z > 0:
            p = (float(cam.u0 + cam.fx * x[0] / z), float(cam.v0 + cam.fy * x[1] / z))
        else:
            p = (float("nan"), float("nan"))
        err = float(np.hypot(p[0] - cam.u0, p[1] - cam.v0)) if z > 0 else float("inf")
        reached = bool(z > 0 and abs(z - self.z_d) <= self.reach_tol_m and err <= self.reach_tol_px)
        return SimTruth(self.t, z, p, err, z - self.z_d, reached)


__all__ = ["BACKGROUND_RGB", "FRUIT_RGB", "SimTruth", "SyntheticCitrusSim"]
