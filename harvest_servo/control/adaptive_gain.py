"""Constant and adaptive servo gains, exactly as ViSP's ``vpAdaptiveGain``.

ViSP (``modules/vs/src/vpAdaptiveGain.cpp``, ``vpAdaptiveGain(gain_at_zero, gain_at_infinity, slope_at_zero)``)::

    lambda(x) = (l0 - linf) * exp(-l0' x / (l0 - linf)) + linf

stored as ``a = l0 - linf``, ``b = l0' / a`` (``b = 0`` when ``|a| <= DBL_EPSILON``), ``c = linf`` and evaluated as
``a exp(-b x) + c``; so ``lambda(0) = l0``, ``lambda(x -> inf) = linf`` and ``lambda'(0) = -l0'`` (the constructor
argument is the magnitude of the slope at zero; the gain *decreases* from ``l0`` towards ``linf``). A constant gain
``c`` is ``a = 0, b = 1, c`` (``vpAdaptiveGain::initFromConstant``, what ``vpServo::setLambda(double)`` uses).

What ``x`` is in a servo loop (checked in ViSP's source, ``vpServo::computeControlLaw()``): ViSP computes
``e1 = J1^+ e`` (the un-scaled velocity, ``L^+ (s - s*)`` for an eye-in-hand camera) and returns
``v = -lambda(e1) * e1``, and ``vpAdaptiveGain::operator()(const vpColVector &x)`` evaluates
``value(x.infinityNorm())``. So the adaptive gain is a function of ``x = ||L^+ e||_inf`` -- the infinity norm of the
*velocity direction*, not of the feature error ``e`` (the tutorial "boost your visual servo" loosely calls it "the
infinity norm of the task Jacobian"). :meth:`AdaptiveGain.of_vector` is that operator; the controllers call it on
``L^+ e``. With ``x = ||e||_inf`` instead, ViSP's tutorial-ibvs-4pts with ``vpAdaptiveGain(4, 0.4, 30)`` would stop
after 45 iterations, not the 91 ViSP documents (see :mod:`harvest_servo.scenarios.visp_4pts`).

Units: gains in 1/s (the law is ``v = -lambda L^+ e``, held for one sampling period); ``x`` in the units of
``L^+ e`` (m/s-like for translations, rad/s-like for rotations, mixed as ViSP mixes them); the slope in 1/s per unit
of ``x``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from harvest_servo.errors import InvalidGainError, require_range

#: ViSP's defaults (vpAdaptiveGain::DEFAULT_LAMBDA_ZERO / _INFINITY / _SLOPE), used by ``vpAdaptiveGain()``.
VISP_DEFAULT_LAMBDA_ZERO = 1.666
VISP_DEFAULT_LAMBDA_INFINITY = 0.1666
VISP_DEFAULT_LAMBDA_SLOPE = 1.666

_DBL_EPSILON = float(np.finfo(float).eps)


def adaptive_gain_value(x: object, gain_at_zero: float, gain_at_infinity: float, slope_at_zero: float) -> np.ndarray:
    """``lambda(x) = (l0 - linf) exp(-l0' x / (l0 - linf)) + linf`` (vectorised over ``x``; no validation).

    Mirrors ``vpAdaptiveGain::initStandard`` + ``value_const``: ``b = 0`` when ``|l0 - linf| <= DBL_EPSILON``.
    """
    a = gain_at_zero - gain_at_infinity
    b = 0.0 if abs(a) <= _DBL_EPSILON else slope_at_zero / a
    return a * np.exp(-b * np.asarray(x, float)) + gain_at_infinity


def validate_adaptive(gain_at_zero: float, gain_at_infinity: float, slope_at_zero: float,
                      names: Sequence[str] = ("gain_at_zero", "gain_at_infinity", "slope_at_zero"),
                      max_gain: float = math.inf) -> tuple[float, float, float]:
    """Check ``0 < linf <= l0 <= max_gain`` (``< max_gain`` when finite) and ``0 <= l0' <= 1e6``; return floats.

    ``linf > l0`` would make ``b`` negative and the gain grow without bound (ViSP does not check this, we do);
    a slope above ``1e6`` per unit of ``||L^+ e||_inf`` is no longer a gain schedule but a step, and lets
    ``l0' / (l0 - linf)`` overflow. ``names`` are used in the messages (the CLI passes its flags).
    """
    l0 = require_range(names[0], gain_at_zero, 0.0, max_gain, lo_open=True, hi_open=True, error=InvalidGainError)
    linf = require_range(names[1], gain_at_infinity, 0.0, l0, lo_open=True, error=InvalidGainError)
    slope = require_range(names[2], slope_at_zero, 0.0, 1e6, error=InvalidGainError)
    return l0, linf, slope


@dataclass(frozen=True)
class AdaptiveGain:
    """ViSP's ``vpAdaptiveGain``: ``lambda(x) = (l0 - linf) exp(-l0' x / (l0 - linf)) + linf`` (1/s).

    Build with ``AdaptiveGain(gain_at_zero, gain_at_infinity, slope_at_zero)`` (ViSP's constructor order) or
    :meth:`constant`. Call it on a scalar ``x`` (``value``) or on a vector with :meth:`of_vector`, which uses the
    vector's infinity norm as ViSP's ``operator()(const vpColVector &)`` does.
    """

    gain_at_zero: float
    gain_at_infinity: float
    slope_at_zero: float
    _a: float = field(init=False, repr=False, compare=False, default=0.0)
    _b: float = field(init=False, repr=False, compare=False, default=0.0)

    def __post_init__(self) -> None:
        l0, linf, slope = validate_adaptive(self.gain_at_zero, self.gain_at_infinity, self.slope_at_zero)
        object.__setattr__(self, "gain_at_zero", l0)
        object.__setattr__(self, "gain_at_infinity", linf)
        object.__setattr__(self, "slope_at_zero", slope)
        a = l0 - linf
        object.__setattr__(self, "_a", a)
        object.__setattr__(self, "_b", 0.0 if abs(a) <= _DBL_EPSILON else slope / a)

    @staticmethod
    def constant(value: float) -> AdaptiveGain:
        """A constant gain ``lambda(x) = value`` (``vpServo::setLambda(double)``)."""
        v = require_range("lambda", value, 0.0, math.inf, lo_open=True, hi_open=True, error=InvalidGainError)
        return AdaptiveGain(v, v, 0.0)

    @staticmethod
    def visp_default() -> AdaptiveGain:
        """``vpAdaptiveGain()``: ``l0 = 1.666``, ``linf = 0.1666``, ``l0' = 1.666``."""
        return AdaptiveGain(VISP_DEFAULT_LAMBDA_ZERO, VISP_DEFAULT_LAMBDA_INFINITY, VISP_DEFAULT_LAMBDA_SLOPE)

    @property
    def is_constant(self) -> bool:
        return self._a == 0.0 or self._b == 0.0

    @property
    def max_value(self) -> float:
        """The largest value the gain takes, ``lambda(0) = l0`` (1/s)."""
        return self.gain_at_zero

    def value(self, x: float) -> float:
        """``lambda(x)`` for a scalar ``x >= 0`` (``vpAdaptiveGain::value``)."""
        return self._a * math.exp(-self._b * x) + self.gain_at_infinity

    def __call__(self, x: float) -> float:
        return self.value(x)

    def values(self, x: object) -> np.ndarray:
        """Vectorised ``lambda(x)``."""
        return self._a * np.exp(-self._b * np.asarray(x, float)) + self.gain_at_infinity

    def of_vector(self, v: object) -> float:
        """``lambda(||v||_inf)``: ViSP's ``vpAdaptiveGain::operator()(const vpColVector &x)``."""
        return self.value(float(np.max(np.abs(np.asarray(v, float)))))

    def slope(self, x: float = 0.0) -> float:
        """``d lambda / dx`` at ``x`` (``-l0'`` at 0)."""
        return -self._a * self._b * math.exp(-self._b * x)

    def __str__(self) -> str:
        # vpAdaptiveGain's operator<< prints "Zero= .. Inf= .. Slope= .." with Slope = a * b
        return (f"Zero= {self.gain_at_zero:g}\tInf= {self.gain_at_infinity:g}\t"
                f"Slope= {self._a * self._b:g}")


def as_gain(gain: float | AdaptiveGain | tuple[float, float, float]) -> AdaptiveGain:
    """Coerce a constant (float), an ``(l0, linf, l0')`` triple or an :class:`AdaptiveGain` to an AdaptiveGain."""
    if isinstance(gain, AdaptiveGain):
        return gain
    if isinstance(gain, tuple | list):
        if len(gain) != 3:
            raise InvalidGainError(f"an adaptive gain needs 3 values (gain_at_zero, gain_at_infinity, "
                                   f"slope_at_zero); got {len(gain)}")
        return AdaptiveGain(*(float(g) for g in gain))
    return AdaptiveGain.constant(gain)  # type: ignore[arg-type]


__all__ = [
    "VISP_DEFAULT_LAMBDA_INFINITY",
    "VISP_DEFAULT_LAMBDA_SLOPE",
    "VISP_DEFAULT_LAMBDA_ZERO",
    "AdaptiveGain",
    "adaptive_gain_value",
    "as_gain",
    "validate_adaptive",
]
