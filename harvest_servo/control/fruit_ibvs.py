"""Classic IBVS on a fruit: the fruit centroid's normalized image coordinates and its depth from size, with the current,
desired or mean interaction matrix and a constant or ViSP-adaptive gain -- the textbook baseline of issue 10's
benchmark, on the same stages (cameras, estimator, safety) as Mehta 2016's laws.

Features (Chaumette & Hutchinson 2006, "Visual servo control, part I", eq. (11) for the point; the point's depth
``Z`` as the third feature, part II (2007), Sect. II)::

    s = (x, y, Z),   x = X / Z, y = Y / Z               (X, Y, Z: the fruit centre in the hand-camera frame, m)
    s* = (0, 0, z*),  z* = z_d / alpha                   (the depth Mehta's translation law (23) converges to)

and, for the camera twist ``v_c = (v, w)`` (camera frame, linear first) and a still fruit, ``ds/dt = L v_c`` with

    L = [[-1/Z,    0, x/Z,   x y, -(1 + x^2),  y],
         [   0, -1/Z, y/Z, 1 + y^2,     -x y, -x],
         [   0,    0,   -1,   -y Z,      x Z,  0]]

(:func:`fruit_interaction_matrix`; the last row from ``dZ/dt = -v_z - w_x Y + w_y X``; ``Z`` rather than
``log Z``: with ``log Z`` the far-away command ``lambda Z log(Z / z*)`` is three times larger at 1.5 m and
overshoots the fruit behind a 100 ms latency). The law is ViSP's
``v_c = -lambda(||L^+ e||_inf) L^+ e`` (:func:`~harvest_servo.control.classic_ibvs.pseudo_inverse`,
:class:`~harvest_servo.control.adaptive_gain.AdaptiveGain`) with ``e = s - s*`` and ``L`` the CURRENT matrix (at the
measured ``x, y`` and the size-based depth (5)-(6) of Mehta 2016), the DESIRED one (at ``s*``, ``Z = z*``) or their
MEAN (:func:`~harvest_servo.control.classic_ibvs.select_interaction_matrix`).

Where the features come from (:class:`FruitServoBase`, shared with :mod:`harvest_servo.control.fruit_pbvs`): the
hand camera's newest centroid and size-based depth when it sees the fruit at least ``fov_margin_px`` inside its
image (phase ``TRANSLATE``: the law), else the fixed camera's estimate expressed in the hand-camera frame (the
input of Mehta (9); phase ``ROTATE``, the acquisition: ``v = 0``, ``w = -lambda(||e_w||_inf) e_w``, Mehta's rotation
law (12) without its robust term, until the hand camera sees the fruit -- the seed's "bring the fruit into the field
of view first"; without it the desired-matrix IBVS and PBVS servo the biased fixed estimate and never see the
fruit). The switching to ``REACHED`` is the citrus laws': the infrared proximity
switch (``z <= z_d`` on the optical axis) halts the camera (zero command, ``HALTED``) and ``REACHED`` is absorbing,
so the citrus metrics (reached, time to reach, steady RMS) apply unchanged. Errors for the logs: ``e_w`` of Mehta (9)
of the fruit direction used, ``e_v1 = p - p_d`` (px) of (17), ``e_v2 = alpha Z - z_d`` (m) of (18).

Sign conventions: ``e = s - s*``; a fruit in front of the camera has ``Z > 0``; ``v_cz > 0`` moves the camera
towards it. Guards: a non-finite pose or a non-finite measurement flagged valid gives a zero command and
``NON_FINITE`` / ``INVALID_ESTIMATE``; no usable feature (hand camera blind and the fixed estimate behind the camera
or missing) gives zero and ``TARGET_LOST``; the output is finite and within ``limits`` (direction-preserving
scaling of ``v`` and ``w`` separately, ``SATURATED``).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np

from harvest_servo.cameras.pinhole import PinholeCamera
from harvest_servo.control.adaptive_gain import AdaptiveGain, as_gain
from harvest_servo.control.classic_ibvs import InteractionType, pseudo_inverse, select_interaction_matrix
from harvest_servo.control.fruit_inputs import FruitInputs, mehta_error_buffers
from harvest_servo.control.point_features import VISP_MIN_DEPTH_M, interaction_matrix
from harvest_servo.control.rotate_then_translate import SwitchingConfig
from harvest_servo.errors import require_positive, require_range
from harvest_servo.geometry.twist import Twist
from harvest_servo.safety.limits import TwistLimits, limit_twist
from harvest_servo.stages.records import Command, CommandKind, FruitEstimate, Phase, RobotState, Status

_ROTATE, _TRANSLATE, _REACHED = int(Phase.ROTATE), int(Phase.TRANSLATE), int(Phase.REACHED)


class FeatureSource(enum.IntEnum):
    """Where one tick's fruit position came from."""

    NONE = 0
    HAND = 1
    FIXED = 2


def fruit_features(X: np.ndarray) -> np.ndarray:
    """``s = (X/Z, Y/Z, Z)`` of a camera-frame point ``X`` (3,) with ``Z > 0``."""
    return np.array([X[0] / X[2], X[1] / X[2], X[2]])


def fruit_interaction_matrix(x: float, y: float, Z: float) -> np.ndarray:
    """The (3, 6) interaction matrix of ``s = (x, y, Z)`` (module docstring) at ``x, y`` and depth ``Z`` (m)."""
    L = np.empty((3, 6))
    L[:2] = interaction_matrix(np.array([x]), np.array([y]), Z)
    L[2] = (0.0, 0.0, -1.0, -y * Z, x * Z, 0.0)
    return L


def rotation_error(X: np.ndarray) -> np.ndarray:
    """Mehta 2016 (9): ``e_w = u theta`` of the direction of ``X`` (camera frame) from the optical axis (planar)."""
    s = math.hypot(X[0], X[1])
    theta = math.atan2(s, X[2])
    if s > 1e-12 * abs(X[2]):
        return np.array([X[1] / s * theta, -X[0] / s * theta, 0.0])
    if X[2] < 0:
        return np.array([math.pi, 0.0, 0.0])
    return np.zeros(3)


@dataclass(frozen=True)
class FruitIbvsGains:
    """``gain``: a constant ``lambda`` (1/s) or ViSP's adaptive ``(l0, linf, l0')``; ``interaction``: which ``L``;
    ``alpha`` of Mehta (18) (the goal depth is ``z_d / alpha``)."""

    gain: float | AdaptiveGain | tuple[float, float, float] = 2.0
    interaction: InteractionType = InteractionType.CURRENT
    alpha: float = 1.1

    def __post_init__(self) -> None:
        object.__setattr__(self, "gain", as_gain(self.gain))
        object.__setattr__(self, "interaction", InteractionType(self.interaction))
        require_range("alpha", self.alpha, 1.0, 100.0)


class FruitServoBase:
    """The shared stage: feature source, ``REACHED`` switching, errors, limits; subclasses give :meth:`law`,
    the camera twist ``(v, w)`` from the fruit's camera-frame position ``X`` (m)."""

    def __init__(self, cam: PinholeCamera, switching: SwitchingConfig | None, batch: int, alpha: float,
                 limits: TwistLimits | None, camera_frame: str) -> None:
        self.cam = cam
        self.cfg = switching or SwitchingConfig()
        self.batch = int(require_range("batch", batch, 1, 1e6))
        self.alpha = float(require_range("alpha", alpha, 1.0, 100.0))
        self.z_star = self.cfg.z_d / self.alpha
        self.limits = limits or TwistLimits()
        self.frame = camera_frame
        self.reset()

    def reset(self) -> None:
        self._phase = np.full(self.batch, _ROTATE, int)

    @property
    def phase(self) -> np.ndarray:
        return self._phase.copy()

    def law(self, X: np.ndarray, source: FeatureSource) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover
        raise NotImplementedError

    def acquisition_gain(self, e_w: np.ndarray) -> float:  # pragma: no cover
        raise NotImplementedError

    def _position(self, m_cih: np.ndarray, p: np.ndarray, z: float, valid: bool
                  ) -> tuple[np.ndarray | None, FeatureSource, bool]:
        """``(X, source, invalid)``: the hand camera's back-projected centroid if it sees the fruit, else the fixed
        camera's estimate (``Z > 0``), else ``None``; ``invalid`` when a measurement flagged valid is unusable."""
        cam, m = self.cam, self.cfg.fov_margin_px
        if valid:
            if not (np.all(np.isfinite(p)) and math.isfinite(z)):
                return None, FeatureSource.NONE, True
            if z > VISP_MIN_DEPTH_M and m <= p[0] <= cam.width - m and m <= p[1] <= cam.height - m:
                X = np.array([(p[0] - cam.u0) / cam.fx * z, (p[1] - cam.v0) / cam.fy * z, z])
                return X, FeatureSource.HAND, False
        if not np.all(np.isfinite(m_cih)):
            return None, FeatureSource.NONE, True
        if float(m_cih @ m_cih) > 0 and m_cih[2] > VISP_MIN_DEPTH_M:
            return np.array(m_cih, float), FeatureSource.FIXED, False
        return None, FeatureSource.NONE, False

    def step(self, estimate: FruitEstimate, robot: RobotState, t: float, dt: float) -> Command:
        B = self.batch
        require_positive("dt", dt)
        inputs = FruitInputs(estimate, robot)
        v = np.zeros((B, 3))
        w = np.zeros((B, 3))
        status = np.zeros(B, int)
        e_w, e_v1, e_v2 = mehta_error_buffers(B)
        for b in range(B):
            trial = inputs.trial(b)
            if not trial.pose_finite:
                status[b] = int(Status.NON_FINITE)
                continue
            if self._phase[b] == _REACHED or (trial.proximity and self.cfg.halt_on_proximity):
                self._phase[b] = _REACHED
                status[b] = int(Status.HALTED)
                continue
            X, src, invalid = self._position(trial.position_m, trial.image_px, trial.depth_m, trial.image_valid)
            if invalid:
                status[b] = int(Status.INVALID_ESTIMATE)
                continue
            if X is None:
                status[b] = int(Status.TARGET_LOST)
                continue
            self._phase[b] = _TRANSLATE if src is FeatureSource.HAND else _ROTATE
            e_w[b] = rotation_error(X)
            e_v1[b] = (self.cam.fx * X[0] / X[2], self.cam.fy * X[1] / X[2])
            e_v2[b] = self.alpha * X[2] - self.cfg.z_d
            if src is FeatureSource.HAND:
                vb, wb = self.law(X, src)
            else:  # acquisition: turn towards the fixed camera's estimate, (12) without its robust term
                vb, wb = np.zeros(3), -self.acquisition_gain(e_w[b]) * e_w[b]
            v[b], w[b], status[b] = limit_twist(vb, wb, self.limits, int(Status.OK))
        errors = {"e_w": e_w, "e_v1": e_v1, "e_v2": e_v2}
        return Command(CommandKind.TWIST, status, twist=Twist(v, w, self.frame), phase=self.phase, errors=errors)


class FruitIbvs(FruitServoBase):
    """Classic IBVS on the fruit (module docstring), batched over ``batch`` trials."""

    def __init__(self, cam: PinholeCamera, gains: FruitIbvsGains | None = None,
                 switching: SwitchingConfig | None = None, batch: int = 1, *, limits: TwistLimits | None = None,
                 camera_frame: str = "cih") -> None:
        self.gains = gains or FruitIbvsGains()
        super().__init__(cam, switching, batch, self.gains.alpha, limits, camera_frame)
        self.s_star = np.array([0.0, 0.0, self.z_star])
        self.L_star = fruit_interaction_matrix(0.0, 0.0, self.z_star)

    def acquisition_gain(self, e_w: np.ndarray) -> float:
        gain = self.gains.gain
        assert isinstance(gain, AdaptiveGain)
        return float(gain.of_vector(e_w))

    def law(self, X: np.ndarray, source: FeatureSource) -> tuple[np.ndarray, np.ndarray]:
        s = fruit_features(X)
        e = s - self.s_star
        kind = self.gains.interaction
        L_cur = None if kind is InteractionType.DESIRED else fruit_interaction_matrix(s[0], s[1], X[2])
        L = select_interaction_matrix(L_cur, self.L_star, kind)
        Lp, _ = pseudo_inverse(L)
        e1 = Lp @ e
        gain = self.gains.gain
        assert isinstance(gain, AdaptiveGain)
        vw = -gain.of_vector(e1) * e1
        return vw[:3], vw[3:]


__all__ = ["FeatureSource", "FruitIbvs", "FruitIbvsGains", "FruitServoBase", "fruit_features",
           "fruit_interaction_matrix", "rotation_error"]
