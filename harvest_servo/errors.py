"""Typed exceptions. Every error a caller can provoke with bad input is a ``ValueError`` too.

Each message names the offending field and the valid range, e.g.
``InvalidGainError("k_omega = -1.0 is outside the valid range (0, inf)")``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np


class HarvestServoError(Exception):
    """Base class of every error raised by harvest-servo."""


class InvalidParameterError(HarvestServoError, ValueError):
    """A parameter (geometry, camera, simulation setting) is outside its valid range."""


class InvalidGainError(InvalidParameterError):
    """A controller gain or design constant is outside its valid range."""


class InvalidMeasurementError(HarvestServoError, ValueError):
    """A measurement (pixel area, eccentricity, depth) cannot be used."""


class ConfigurationError(InvalidParameterError):
    """A configuration choice is not one of the valid options."""


class UnreachableTargetError(HarvestServoError, ValueError):
    """A target lies outside a robot's reachable workspace."""


class InfeasibleDesignError(InvalidParameterError):
    """No gain meets a requested design (cycle time, error balls).

    ``quantity`` is the parameter name of the requirement that cannot be met (e.g. ``"t_max"``, ``"e_w0"``),
    ``value`` its value and ``reason`` says why in words, without parameter names, so that a caller (the command
    line) can restate it under its own name for the quantity."""

    def __init__(self, quantity: str, value: float, reason: str) -> None:
        self.quantity = quantity
        self.value = value
        self.reason = reason
        super().__init__(f"{quantity} = {_fmt(float(value))} is infeasible: {reason}")


def _fmt(x: float) -> str:
    return "inf" if math.isinf(x) and x > 0 else "-inf" if math.isinf(x) else f"{x:g}"


def require_range(
    name: str,
    value: float,
    lo: float = -math.inf,
    hi: float = math.inf,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
    error: type[HarvestServoError] = InvalidParameterError,
) -> float:
    """Return ``float(value)`` if it is finite (or an allowed infinite bound) and inside the range.

    Raises ``error`` whose message names ``name`` and the valid interval.
    """
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise error(f"{name} = {value!r} is not a number; valid range {_interval(lo, hi, lo_open, hi_open)}") from exc
    bad = math.isnan(v) or (v < lo) or (v > hi) or (lo_open and v == lo) or (hi_open and v == hi)
    if bad:
        raise error(f"{name} = {_fmt(v)} is outside the valid range {_interval(lo, hi, lo_open, hi_open)}")
    return v


def _interval(lo: float, hi: float, lo_open: bool, hi_open: bool) -> str:
    left = "(" if (lo_open or math.isinf(lo)) else "["
    right = ")" if (hi_open or math.isinf(hi)) else "]"
    return f"{left}{_fmt(lo)}, {_fmt(hi)}{right}"


def require_positive(name: str, value: float, error: type[HarvestServoError] = InvalidParameterError) -> float:
    """``value`` must be a finite number > 0."""
    v = require_range(name, value, 0.0, math.inf, lo_open=True, hi_open=True, error=error)
    return v


def require_option(name: str, value: str, options: Iterable[str]) -> str:
    """``value`` must be one of ``options``; the message lists them."""
    opts = list(options)
    if value not in opts:
        raise ConfigurationError(f"{name} = {value!r} is not a valid option; choose one of {opts}")
    return value


def require_finite_array(name: str, value: object, shape: tuple[int, ...] | None = None) -> np.ndarray:
    """Return ``value`` as a float array, checking shape and finiteness."""
    arr = np.asarray(value, dtype=float)
    if shape is not None and arr.shape != shape:
        raise InvalidParameterError(f"{name} has shape {arr.shape}; expected {shape}")
    if not np.all(np.isfinite(arr)):
        raise InvalidParameterError(f"{name} contains NaN or inf; every entry must be finite")
    return arr


def require_multiple(name: str, period: float, base_name: str, base: float, rtol: float = 1e-9) -> int:
    """``period`` must be an integer multiple (>= 1) of ``base``; returns the ratio."""
    ratio = period / base
    n = round(ratio)
    if n < 1 or abs(ratio - n) > rtol * max(1.0, ratio):
        raise InvalidParameterError(
            f"{name} = {period:g} s must be an integer multiple (>= 1) of {base_name} = {base:g} s "
            f"(ratio is {ratio:g})"
        )
    return n
