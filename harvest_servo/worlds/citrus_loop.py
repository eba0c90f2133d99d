"""Time-stepped closed loop of the citrus visual servo (Mehta 2016 Sect. 7), vectorised over trials.

Timing: the physics step ``dt`` integrates the camera (exactly, SE(3) exponential) and evaluates the fruit
motion; the controller runs every ``controller_period`` and the CIH camera captures every ``camera_period``;
both must be integer multiples of ``dt``, and the camera period a multiple of the controller period (checked).
A capture reaches the controller ``latency_s`` later (a multiple of ``dt``). Between ticks the command is held.

Per capture the CIH sees the true fruit: centroid ``p = A X / z`` plus Gaussian noise (``pixel_noise_px``), the
silhouette area of :func:`~harvest_servo.analysis.depth_from_size.projected_area` scaled by ``1/xi^2`` (so the
size-based depth estimate is ``z_hat ~ xi z``; ``xi > 1`` models partial detection), valid only when the
centroid is in the image and the fruit is in front. The fixed camera's estimate follows the fruit with a
constant bias (``estimate_b0 - fruit_b0``, the seed's [510 392 2650] vs [500 400 2500] mm); it is expressed in
the CIH frame with the known robot pose. The IR proximity switch fires when the fruit centre is within
``z_prox`` along the optical axis and within one fruit radius of it.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import NamedTuple, Protocol

import numpy as np
from tqdm import tqdm

from harvest_servo.estimation.fixed_camera import FixedCameraEstimator
from harvest_servo.control.gains import GainTable
from harvest_servo.control.supervisor import SupervisorConfig, SupervisorState, supervise
from harvest_servo.errors import require_multiple, require_positive, require_range
from harvest_servo.cameras.pinhole import PinholeCamera, add_pixel_noise, project
from harvest_servo.analysis.depth_from_size import FruitGeometry, depth_from_area, projected_area
from harvest_servo.analysis.fruit_estimate import base_to_cih
from harvest_servo.analysis.image_jacobian import J_v
from harvest_servo.geometry.se3 import SE3
from harvest_servo.worlds.fruit_motion import PendulumSway


class CameraWorld(Protocol):
    """What the loop needs from a world: the CIH pose and a way to command its twist."""

    def camera_pose(self) -> tuple[np.ndarray, np.ndarray]: ...

    def apply_camera_twist(self, v_c: np.ndarray, w_c: np.ndarray, dt: float) -> np.ndarray: ...


@dataclass(frozen=True)
class LoopTiming:
    """Periods in seconds. Defaults: 1 kHz camera and controller, 1/3 ms physics step."""

    dt: float = 1.0 / 3000.0
    controller_period: float = 1e-3
    camera_period: float = 1e-3
    latency_s: float = 0.0
    duration_s: float = 8.0

    def __post_init__(self) -> None:
        require_positive("dt", self.dt)
        require_positive("duration_s", self.duration_s)
        require_range("latency_s", self.latency_s, 0.0)
        require_multiple("controller_period", self.controller_period, "dt", self.dt)
        require_multiple("camera_period", self.camera_period, "controller_period", self.controller_period)
        if self.latency_s > 0:
            require_multiple("latency_s", self.latency_s, "dt", self.dt)

    @staticmethod
    def at_camera_rate(camera_hz: float, duration_s: float = 8.0, dt: float = 1.0 / 3000.0,
                       latency_s: float = 0.0) -> LoopTiming:
        """Controller running at the camera rate (one command per image)."""
        return LoopTiming(dt, 1.0 / camera_hz, 1.0 / camera_hz, latency_s, duration_s)

    @property
    def steps(self) -> int:
        return round(self.duration_s / self.dt)


@dataclass(frozen=True)
class CitrusScene:
    """Per-trial scene: true fruit, fixed-camera estimate (base frame, m), motion, depth ratio ``xi``."""

    fruit_b0: np.ndarray  # (B, 3)
    estimate_b0: np.ndarray  # (B, 3)
    motion: PendulumSway
    fruit: FruitGeometry
    xi: np.ndarray | float = 1.0
    z_prox: float = 0.15
    pixel_noise_px: float = 1.0
    # If given, the fixed camera (intrinsics, pose in the base frame) observes the true fruit at every controller
    # tick with ``pixel_noise_px`` noise and the estimate comes from (4)-(6) (``FixedCameraEstimator``) instead
    # of the constant bias ``estimate_b0 - fruit_b0``.
    fixed_camera: tuple[PinholeCamera, SE3] | None = None

    def fruit_position(self, t: float) -> np.ndarray:
        return self.fruit_b0 + self.motion.offset(t)


class Trace(NamedTuple):
    """Recorded signals at every controller tick: ``(T,)`` times and ``(T, B, ...)`` arrays."""

    t: np.ndarray
    phase: np.ndarray
    status: np.ndarray
    e_w: np.ndarray  # rad
    e_v1: np.ndarray  # px (from the measurement used, NaN when none)
    e_v2: np.ndarray  # m
    p_true: np.ndarray  # px, noise-free image of the true fruit
    z_true: np.ndarray  # m, true fruit depth in the CIH frame
    lateral_true: np.ndarray  # m, distance of the fruit centre from the optical axis
    area_px2: np.ndarray  # measured silhouette area
    v_c: np.ndarray  # m/s
    w_c: np.ndarray  # rad/s
    cam_t: np.ndarray  # m, CIH position in the base frame
    cam_z_axis: np.ndarray  # optical axis in the base frame
    fruit_b: np.ndarray  # m, true fruit position
    d_p: np.ndarray  # px/s, image velocity of the fruit due to its own motion ((14)'s d_p), noise-free
    v_fz: np.ndarray  # m/s, fruit velocity along the optical axis (d_z / (alpha xi) of (19))


def run_citrus_loop(world: CameraWorld, scene: CitrusScene, cam: PinholeCamera, gains: GainTable,
                    cfg: SupervisorConfig, timing: LoopTiming, rng: np.random.Generator, *,
                    record: bool = True, progress: bool = False, halt_at_proximity: bool = True) -> Trace | None:
    """Run ``timing.duration_s`` of closed loop for ``B`` trials; return the :class:`Trace` (or None).

    ``halt_at_proximity=False`` keeps servoing after the IR switch fired (the switch is still recorded in the
    ``status``-independent ``z_true``/``lateral_true`` signals), which is how the steady-state behaviour of the
    seed's Figs. 5-6 is measured.
    """
    R, tpos = world.camera_pose()
    B = R.shape[0]
    n_ctrl = round(timing.controller_period / timing.dt)
    n_cam = round(timing.camera_period / timing.dt)
    n_lat = round(timing.latency_s / timing.dt)
    state = SupervisorState.initial(B)
    held_v = np.zeros((B, 3))
    held_w = np.zeros((B, 3))
    last_p = np.full((B, 2), np.nan)
    last_area = np.full(B, np.nan)
    last_valid = np.zeros(B, bool)
    pending: deque[tuple[int, np.ndarray, np.ndarray, np.ndarray]] = deque()  # (arrival step, p, area, valid)
    bias = scene.estimate_b0 - scene.fruit_b0
    area_scale = 1.0 / np.asarray(scene.xi, float) ** 2
    radius = scene.fruit.radius
    estimator = None
    if scene.fixed_camera is not None:
        cam_f, pose_f = scene.fixed_camera
        estimator = FixedCameraEstimator(cam_f, pose_f, scene.fruit)
        pose_f_inv = pose_f.inverse()
    rec: dict[str, list[np.ndarray]] = {k: [] for k in Trace._fields}
    steps = timing.steps
    it = tqdm(range(steps + 1), disable=not progress, desc="closed loop", unit="step", leave=False)
    for k in it:
        if k % n_ctrl:  # between controller ticks only the held command acts (camera ticks are controller ticks)
            world.apply_camera_twist(held_v, held_w, timing.dt)
            continue
        t = k * timing.dt
        R, tpos = world.camera_pose()
        fruit_b = scene.fruit_position(t)
        X = base_to_cih(fruit_b, R, tpos)
        if k % n_cam == 0:
            p, z = project(X, cam.fx, cam.fy, cam.u0, cam.v0)
            p_noisy = add_pixel_noise(p, scene.pixel_noise_px, rng)
            with np.errstate(invalid="ignore"):
                valid = (z > 0) & cam.in_image(p_noisy)
            area = projected_area(z, cam.fx, cam.fy, scene.fruit) * area_scale
            pending.append((k + n_lat, p_noisy, area, valid))
        while pending and pending[0][0] <= k:
            _, last_p, last_area, last_valid = pending.popleft()
        if estimator is None:
            m_hat = base_to_cih(fruit_b + bias, R, tpos)
        else:
            pf, zf = project(pose_f_inv.apply(fruit_b), cam_f.fx, cam_f.fy, cam_f.u0, cam_f.v0)
            pf = add_pixel_noise(pf, scene.pixel_noise_px, rng)
            est = estimator.estimate(pf, projected_area(zf, cam_f.fx, cam_f.fy, scene.fruit))
            m_hat = base_to_cih(est.m_b, R, tpos)
        lateral = np.hypot(X[:, 0], X[:, 1])
        prox = (X[:, 2] > 0) & (X[:, 2] <= scene.z_prox) & (lateral <= radius)
        z_hat = depth_from_area(last_area, cam.fx, cam.fy, scene.fruit, validate=False)
        out = supervise(state, m_hat, last_p, z_hat, last_valid,
                        prox if halt_at_proximity else np.zeros(B, bool), timing.controller_period, cam,
                        gains, cfg)  # type: ignore[arg-type]
        state = out.state
        held_v, held_w = out.v_c, out.w_c
        if record:
            p_true, _ = project(X, cam.fx, cam.fy, cam.u0, cam.v0)
            v_f = np.einsum("bji,bj->bi", R, np.broadcast_to(scene.motion.velocity(t), (B, 3)))
            with np.errstate(invalid="ignore"):
                d_p = np.einsum("bij,bj->bi", J_v(p_true, cam.fx, cam.fy, cam.u0, cam.v0), v_f) / X[:, 2:3]
            for name, val in (("t", np.array(t)), ("phase", state.phase), ("status", out.status),
                              ("e_w", out.e_w), ("e_v1", out.e_v1), ("e_v2", out.e_v2), ("p_true", p_true),
                              ("z_true", X[:, 2]), ("lateral_true", lateral), ("area_px2", last_area),
                              ("v_c", held_v), ("w_c", held_w), ("cam_t", tpos.copy()),
                              ("cam_z_axis", R[:, :, 2].copy()), ("fruit_b", fruit_b),
                              ("d_p", d_p), ("v_fz", v_f[:, 2])):
                rec[name].append(np.array(val, copy=True))
        if k < steps:
            world.apply_camera_twist(held_v, held_w, timing.dt)
    if not record:
        return None
    return Trace(**{k: np.stack(v) for k, v in rec.items()})


__all__ = ["CameraWorld", "CitrusScene", "LoopTiming", "Trace", "run_citrus_loop"]
