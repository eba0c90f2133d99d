"""A free-flying camera like ViSP's ``vpSimulatorCamera`` (modules/robot/src/robot-simulator/vpSimulatorCamera.cpp).

State: ``wMc``, the pose of the camera frame in the world frame (an :class:`~harvest_servo.geometry.se3.SE3`,
``x_world = R x_cam + t``; identity at construction, as ViSP). ``set_velocity(v)`` takes the camera twist
``v = [v_x, v_y, v_z, w_x, w_y, w_z]`` expressed in the camera frame (``vpRobot::CAMERA_FRAME``; m/s, rad/s) and
applies, exactly as ViSP::

    v_sat = vpRobot::saturateVelocities(v, v_max)     # one common scale factor for all six axes
    wMc   = wMc * vpExponentialMap::direct(v_sat, dt)  # body-frame exponential map over the sampling time

``vpExponentialMap::direct(v, dt)`` is the SE(3) exponential of ``v dt``: rotation by Rodrigues' formula of
``w dt`` and translation ``(sinc th I + (1 - sinc th)/th^2 u u^T + (1 - cos th)/th^2 [u]_x) v dt`` with
``u = w dt``, ``th = |u|``; that is :func:`harvest_servo.geometry.se3.integrate_body_twist` (exact for a twist held
over ``dt``; :func:`visp_exponential_map` is ViSP's formula term for term, used for a single camera). ViSP's
defaults: sampling time 0.04 s (``vpRobotSimulator``), saturation at 1 m/s per translation axis
and 90 deg/s per rotation axis (``vpSimulatorCamera::init``). If any ``|v_i|`` exceeds its limit the whole twist is
scaled by ``min_i v_max_i / |v_i|`` (direction kept).

Batched: ``wMc`` may hold ``B`` poses and ``v`` be ``(B, 6)``; saturation is then per twist.
"""

from __future__ import annotations

import math

import numpy as np

from harvest_servo.errors import InvalidParameterError, require_positive
from harvest_servo.geometry.se3 import SE3, integrate_body_twist

#: vpRobotSimulator's default sampling time (s).
VISP_DEFAULT_SAMPLING_TIME_S = 0.04
#: vpSimulatorCamera::init(): setMaxTranslationVelocity(1.) (m/s) and setMaxRotationVelocity(vpMath::rad(90)).
VISP_MAX_TRANSLATION_VELOCITY = 1.0
VISP_MAX_ROTATION_VELOCITY = math.pi / 2.0


def visp_exponential_map(v: object, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """``vpExponentialMap::direct(v, dt)`` for one twist, term for term (scalar floats, ViSP's small-angle
    thresholds of ``vpMath::sinc`` (1e-8), ``mcosc`` and ``msinc`` (2.5e-4)). Returns ``(dR (3, 3), dt (3,))``."""
    vx, vy, vz, ux, uy, uz = (float(a) * dt for a in np.asarray(v, float).reshape(6).tolist())
    th = math.sqrt(ux * ux + uy * uy + uz * uz)
    si, co = math.sin(th), math.cos(th)
    sinc = 1.0 - th * th / 6.0 if th < 1e-8 else si / th
    if th < 2.5e-4:
        mcosc, msinc = 0.5 - th * th / 24.0, 1.0 / 6.0 - th * th / 120.0
    else:
        mcosc, msinc = (1.0 - co) / th / th, (1.0 - si / th) / th / th
    dR = np.array([[co + mcosc * ux * ux, -sinc * uz + mcosc * ux * uy, sinc * uy + mcosc * ux * uz],
                   [sinc * uz + mcosc * uy * ux, co + mcosc * uy * uy, -sinc * ux + mcosc * uy * uz],
                   [-sinc * uy + mcosc * uz * ux, sinc * ux + mcosc * uz * uy, co + mcosc * uz * uz]])
    uxy, uxz, uyz = ux * uy * msinc, ux * uz * msinc, uy * uz * msinc
    dtr = np.array([vx * (sinc + ux * ux * msinc) + vy * (uxy - uz * mcosc) + vz * (uxz + uy * mcosc),
                    vx * (uxy + uz * mcosc) + vy * (sinc + uy * uy * msinc) + vz * (uyz - ux * mcosc),
                    vx * (uxz - uy * mcosc) + vy * (uyz + ux * mcosc) + vz * (sinc + uz * uz * msinc)])
    return dR, dtr


def saturate_velocities(v: object, v_max: object) -> tuple[np.ndarray, np.ndarray]:
    """``vpRobot::saturateVelocities``: scale each twist by ``min(1, min_i v_max_i / |v_i|)``.

    Returns ``(v_sat, scale)`` with ``scale`` of shape ``v.shape[:-1]`` (1.0 where nothing saturated).
    """
    v = np.asarray(v, float)
    vm = np.abs(np.asarray(v_max, float))
    av = np.abs(v)
    with np.errstate(divide="ignore"):
        ratio = np.where(av > vm, vm / np.where(av > 0, av, 1.0), 1.0)
    scale = np.min(ratio, axis=-1)
    return v * scale[..., None], scale


class SimulatorCamera:
    """Free-flying camera (``vpSimulatorCamera``). ``dt`` (s): sampling time; limits in m/s and rad/s per axis
    (``math.inf`` disables the saturation)."""

    def __init__(self, wMc: SE3 | None = None, dt: float = VISP_DEFAULT_SAMPLING_TIME_S, *,
                 max_translation_velocity: float = VISP_MAX_TRANSLATION_VELOCITY,
                 max_rotation_velocity: float = VISP_MAX_ROTATION_VELOCITY) -> None:
        self.wMc = SE3.identity() if wMc is None else SE3(np.array(wMc.R, float), np.array(wMc.t, float))
        self.sampling_time = require_positive("dt", dt)
        for name, val in (("max_translation_velocity", max_translation_velocity),
                          ("max_rotation_velocity", max_rotation_velocity)):
            if not (val > 0):  # NaN fails too
                raise InvalidParameterError(f"{name} = {val} is outside the valid range (0, inf]")
        self.max_translation_velocity = float(max_translation_velocity)
        self.max_rotation_velocity = float(max_rotation_velocity)
        self.n_saturated = 0  # number of set_velocity calls that had to scale the twist

    def get_position(self) -> SE3:
        """``vpSimulatorCamera::getPosition(wMc)``: the camera pose in the world."""
        return self.wMc

    def set_position(self, wMc: SE3) -> None:
        self.wMc = SE3(np.array(wMc.R, float), np.array(wMc.t, float))

    @property
    def v_max(self) -> np.ndarray:
        return np.array([self.max_translation_velocity] * 3 + [self.max_rotation_velocity] * 3)

    def set_velocity(self, v: object, dt: float | None = None) -> np.ndarray:
        """Apply the camera-frame twist ``v`` (``[v, w]``, (6,) or (B, 6)) for ``dt`` s (default: the sampling
        time): ``wMc <- wMc * exp(v_sat dt)``. Returns the applied (saturated) twist. A non-finite twist raises."""
        v = np.asarray(v, float)
        if v.shape[-1:] != (6,):
            raise InvalidParameterError(f"v must be a camera twist [v_x, v_y, v_z, w_x, w_y, w_z]; got {v.shape}")
        h = self.sampling_time if dt is None else require_positive("dt", dt)
        R0, t0 = self.wMc.R, self.wMc.t
        if v.ndim == 1 and np.ndim(R0) == 2:  # one camera: ViSP's scalar formulas (fast, no temporaries)
            vl = v.tolist()
            if not math.isfinite(sum(vl)):
                raise InvalidParameterError("v contains NaN or inf; a camera twist must be finite")
            vt, vr = self.max_translation_velocity, self.max_rotation_velocity
            scale = min([1.0, *(vt / abs(a) for a in vl[:3] if abs(a) > vt),
                         *(vr / abs(a) for a in vl[3:] if abs(a) > vr)])
            if scale < 1.0:
                self.n_saturated += 1
                v = v * scale
            dR, dtr = visp_exponential_map(v, h)
            self.wMc = SE3(R0 @ dR, t0 + R0 @ dtr)
            return v
        if not np.all(np.isfinite(v)):
            raise InvalidParameterError("v contains NaN or inf; a camera twist must be finite")
        v_sat, scales = saturate_velocities(v, self.v_max)
        self.n_saturated += int(np.count_nonzero(scales < 1.0))
        R, t = integrate_body_twist(R0, t0, v_sat[..., :3], v_sat[..., 3:], h)
        self.wMc = SE3(R, t)
        return v_sat


__all__ = [
    "VISP_DEFAULT_SAMPLING_TIME_S",
    "VISP_MAX_ROTATION_VELOCITY",
    "VISP_MAX_TRANSLATION_VELOCITY",
    "SimulatorCamera",
    "saturate_velocities",
    "visp_exponential_map",
]
