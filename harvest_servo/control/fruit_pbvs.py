"""PBVS on a fruit: servo the estimated 3-D fruit position to ``X* = (0, 0, z*)`` in the hand-camera frame, the
position-based baseline of issue 10's benchmark.

Chaumette & Hutchinson 2006 ("Visual servo control, part I", Sect. V-A, the choice ``s = (c t_o, theta u)``): with
the target's position ``X = c t_o`` (here the fruit centre, m, camera frame) and ``theta u`` the rotation taking the
optical axis onto the fruit's direction (Mehta 2016 (9)'s ``e_w``, planar: :func:`~harvest_servo.control.
fruit_ibvs.rotation_error`), the law

    ``v_c = lambda (X - X*) - lambda X x theta_u``,   ``w_c = -lambda theta_u``

gives ``dX/dt = -v_c + X x w_c = -lambda (X - X*)``: the fruit moves on a straight line in the camera frame to
``X*`` while the camera turns to face it. ``z* = z_d / alpha`` (the depth Mehta's (23) converges to); ``lambda``
constant or ViSP-adaptive of ``||(v, w)||_inf`` (:class:`~harvest_servo.control.adaptive_gain.AdaptiveGain`).

The 3-D position: the hand camera's centroid back-projected with the size-based depth (5)-(6), or the fixed
camera's estimate while the hand camera does not see the fruit; switching to ``REACHED`` on the infrared switch,
the errors, guards and limits are those of :class:`~harvest_servo.control.fruit_ibvs.FruitServoBase`.

Sign conventions: camera twist in the camera frame, ``v_cz > 0`` towards a fruit in front of the camera,
``theta_u = e_w`` of (9) (``w_c = -lambda e_w`` turns the camera towards the fruit, as (12)).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from harvest_servo.cameras.pinhole import PinholeCamera
from harvest_servo.control.adaptive_gain import AdaptiveGain, as_gain
from harvest_servo.control.fruit_ibvs import FeatureSource, FruitServoBase, rotation_error
from harvest_servo.control.rotate_then_translate import SwitchingConfig
from harvest_servo.errors import require_range
from harvest_servo.safety.limits import TwistLimits


@dataclass(frozen=True)
class FruitPbvsGains:
    """``gain``: a constant ``lambda`` (1/s) or ViSP's adaptive ``(l0, linf, l0')``; ``alpha`` of Mehta (18)."""

    gain: float | AdaptiveGain | tuple[float, float, float] = 2.0
    alpha: float = 1.1

    def __post_init__(self) -> None:
        object.__setattr__(self, "gain", as_gain(self.gain))
        require_range("alpha", self.alpha, 1.0, 100.0)


def fruit_pbvs_velocity(X: np.ndarray, X_star: np.ndarray, lam: float) -> tuple[np.ndarray, np.ndarray]:
    """The law of the module docstring for one gain value ``lam`` (1/s): ``(v, w)``."""
    tu = rotation_error(X)
    return lam * (X - X_star) - lam * np.cross(X, tu), -lam * tu


class FruitPbvs(FruitServoBase):
    """PBVS on the fruit (module docstring), batched over ``batch`` trials."""

    def __init__(self, cam: PinholeCamera, gains: FruitPbvsGains | None = None,
                 switching: SwitchingConfig | None = None, batch: int = 1, *, limits: TwistLimits | None = None,
                 camera_frame: str = "cih") -> None:
        self.gains = gains or FruitPbvsGains()
        super().__init__(cam, switching, batch, self.gains.alpha, limits, camera_frame)
        self.X_star = np.array([0.0, 0.0, self.z_star])

    def acquisition_gain(self, e_w: np.ndarray) -> float:
        gain = self.gains.gain
        assert isinstance(gain, AdaptiveGain)
        return float(gain.of_vector(e_w))

    def law(self, X: np.ndarray, source: FeatureSource) -> tuple[np.ndarray, np.ndarray]:
        v1, w1 = fruit_pbvs_velocity(X, self.X_star, 1.0)
        gain = self.gains.gain
        assert isinstance(gain, AdaptiveGain)
        lam = gain.of_vector(np.concatenate([v1, w1]))
        return lam * v1, lam * w1


__all__ = ["FruitPbvs", "FruitPbvsGains", "fruit_pbvs_velocity"]
