"""Small matplotlib helpers shared by the figure writers: legends of what is drawn only, readable log and symlog
ticks, saving."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib import ticker
from matplotlib.axes import Axes
from matplotlib.lines import Line2D

DPI = 110


def _drawn(artist: Any) -> bool:
    """A line is drawn if it has two consecutive finite points, or one finite point and a marker."""
    if not isinstance(artist, Line2D):
        return True
    x = np.asarray(artist.get_xdata(), float)
    y = np.asarray(artist.get_ydata(), float)
    if x.size == 0 or y.size == 0:
        return False
    ok = np.isfinite(x) & np.isfinite(y)
    has_marker = artist.get_marker() not in (None, "", "None", " ")
    if has_marker and ok.any():
        return True
    if artist.get_linestyle() in ("None", "", " ") or not np.any(ok[1:] & ok[:-1]):
        return False
    return bool(np.ptp(x[ok]) > 0 or np.ptp(y[ok]) > 0)  # a line of zero length is not visible


def legend(ax: Axes, extra: list[Any] | None = None, *, fig: Any = None, **kwargs: Any) -> None:
    """``ax.legend`` with the labelled artists that are actually drawn, then the ``extra`` proxy handles (for
    circles, rectangles and arrows drawn as patches: they must only be passed when drawn); no legend at all if
    there is nothing to list. With ``fig`` the legend is the figure's (e.g. below the panels)."""
    handles, labels = ax.get_legend_handles_labels()
    pairs = [(h, lab) for h, lab in zip(handles, labels, strict=True) if _drawn(h)]
    pairs += [(h, h.get_label()) for h in extra or []]
    if not pairs:
        return
    kwargs.setdefault("fontsize", 7)
    (fig if fig is not None else ax).legend([h for h, _ in pairs], [lab for _, lab in pairs], **kwargs)


def proxy(label: str, **style: Any) -> Line2D:
    """A legend handle (no data) for an artist drawn as a patch: ``proxy("CIH image", marker="s", mfc="none")``."""
    style.setdefault("ls", "none")
    return Line2D([], [], label=label, **style)


def _plain(x: float, _pos: int | None = None) -> str:
    if x == 0:
        return "0"
    a = abs(x)
    if 1e-3 <= a < 1e5:
        return f"{x:.6g}"
    return f"{x:.0e}"


def plain_log_axis(axis: Any, ticks: list[float] | None = None) -> None:
    """Log-axis ticks as plain numbers (1, 2, 5, 10, 20, ...) instead of ``2 x 10^1``; ``ticks`` pins the majors
    (e.g. the camera rates that were run)."""
    if ticks is not None:
        axis.set_major_locator(ticker.FixedLocator(ticks))
        axis.set_minor_locator(ticker.NullLocator())
    else:
        axis.set_major_locator(ticker.LogLocator(base=10.0, subs=(1.0, 2.0, 5.0), numticks=12))
        axis.set_minor_locator(ticker.LogLocator(base=10.0, subs=tuple(range(1, 10)), numticks=12))
        axis.set_minor_formatter(ticker.NullFormatter())
    axis.set_major_formatter(ticker.FuncFormatter(_plain))


def symlog_y(ax: Axes, linthresh: float, linscale: float = 1.5) -> None:
    """Symmetric-log y axis, linear within ``+-linthresh``, with ticks at 0 and +-10^k and plain labels: a 2 mm
    ball and a 2 m approach on one axis."""
    ax.set_yscale("symlog", linthresh=linthresh, linscale=linscale)
    k0 = int(np.floor(np.log10(linthresh)))
    ticks = [0.0] + [s * 10.0**k for k in range(k0, k0 + 12) for s in (-1.0, 1.0)]
    ax.yaxis.set_major_locator(ticker.FixedLocator(sorted(ticks)))
    ax.yaxis.set_minor_locator(ticker.NullLocator())
    ax.yaxis.set_major_formatter(ticker.FuncFormatter(_plain))


def power_of_ten_at_least(x: float) -> float:
    """The smallest 10^k >= ``x`` (a symlog threshold whose linear part contains a ball of size ``x / 2``)."""
    return float(10.0 ** np.ceil(np.log10(max(x, 1e-12))))


def save(fig: Any, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=DPI, bbox_inches="tight")  # keeps legends placed outside the axes
    plt.close(fig)
    return Path(path)
