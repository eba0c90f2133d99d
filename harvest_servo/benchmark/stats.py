"""Statistics of the benchmark: the Wilson score interval of a success rate and the Student-t interval of a mean.

Wilson (1927): for ``k`` successes in ``n`` trials and ``z`` the standard normal quantile of the confidence level
(1.96 at 95 %), ``(p + z^2/(2n) +- z sqrt(p(1-p)/n + z^2/(4n^2))) / (1 + z^2/n)``, ``p = k/n``; it stays inside
[0, 1] and is not degenerate at ``k = 0`` or ``k = n`` (unlike the Wald interval). Means: ``m +- t_{n-1} s /
sqrt(n)`` (``s`` the sample standard deviation); with one value the interval is the value itself (``half = None``
in the report: no spread can be estimated). Both are deterministic (no resampling, so no seed is needed).
Non-finite values are dropped before the mean (and counted by the caller).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from scipy import stats as _st

from harvest_servo.errors import require_range


@dataclass(frozen=True)
class Interval:
    """A point estimate and its interval ``[lo, hi]`` at ``level``; ``n`` the sample size (``None`` values where
    nothing was measured)."""

    value: float | None
    lo: float | None
    hi: float | None
    n: int
    level: float = 0.95

    def as_dict(self) -> dict[str, float | int | None]:
        return {"value": self.value, "lo": self.lo, "hi": self.hi, "n": self.n}


def wilson_interval(successes: int, n: int, level: float = 0.95) -> Interval:
    """The Wilson score interval of ``successes`` out of ``n`` (module docstring); ``n = 0`` gives ``None``s."""
    require_range("level", level, 0.0, 1.0, lo_open=True, hi_open=True)
    require_range("n", n, 0, 1e12)
    require_range("successes", successes, 0, n)
    if n == 0:
        return Interval(None, None, None, 0, level)
    z = float(_st.norm.ppf(0.5 + level / 2.0))
    p = successes / n
    den = 1.0 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    lo = 0.0 if successes == 0 else max(0.0, mid - half)  # the exact ends (rounding leaves 1 - 1e-16)
    hi = 1.0 if successes == n else min(1.0, mid + half)
    return Interval(p, lo, hi, n, level)


def mean_interval(values: Sequence[float | None], level: float = 0.95, floor: float | None = None) -> Interval:
    """The mean of the finite ``values`` and its Student-t interval (module docstring); ``floor`` clips the lower
    end (0 for a time or an error norm, which cannot be negative)."""
    require_range("level", level, 0.0, 1.0, lo_open=True, hi_open=True)
    xs = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    n = len(xs)
    if n == 0:
        return Interval(None, None, None, 0, level)
    m = math.fsum(xs) / n
    if n == 1:
        return Interval(m, m, m, 1, level)
    s = math.sqrt(math.fsum((x - m) ** 2 for x in xs) / (n - 1))
    half = float(_st.t.ppf(0.5 + level / 2.0, n - 1)) * s / math.sqrt(n)
    lo = m - half if floor is None else max(floor, m - half)
    return Interval(m, lo, m + half, n, level)


__all__ = ["Interval", "mean_interval", "wilson_interval"]
