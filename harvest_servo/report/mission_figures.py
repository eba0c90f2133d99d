"""The harvest mission's timeline (PNG, matplotlib Agg): one row per attempt, its steps as coloured bars on the
mission's clock (s), a failed attempt's last step hatched and labelled with its cause, harvested attempts ticked.

Reads the JSON form of :class:`~harvest_servo.mission.mission.MissionReport` (``attempts[i]``: ``fruit_id``,
``attempt``, ``steps``, ``step_s``, ``start_s``, ``ok``, ``cause``), so any world's mission can be drawn.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from matplotlib.patches import Patch

#: One colour per mission step (by its value).
STEP_COLORS: Mapping[str, str] = {"align": "#9ecae1", "approach": "#3182bd", "grip": "#31a354", "detach": "#e6550d",
                                  "retrieve": "#756bb1", "drop": "#636363"}


def mission_timeline(path: Path, mission: Mapping[str, Any], title: str = "Harvest mission") -> bool:
    """Draw the timeline of ``mission`` (the report's JSON) into ``path``; False (nothing written) when it has no
    attempt with step times."""
    attempts: Sequence[Mapping[str, Any]] = [a for a in mission.get("attempts", []) if a.get("step_s")]
    if not attempts:
        return False
    fig, ax = plt.subplots(figsize=(9.0, 0.45 * len(attempts) + 1.6), dpi=110)
    labels = []
    for row, a in enumerate(attempts):
        t = float(a["start_s"])
        for k, (step, dt) in enumerate(zip(a["steps"], a["step_s"], strict=True)):
            last_failed = (not a["ok"]) and k == len(a["steps"]) - 1
            ax.barh(row, float(dt), left=t, height=0.6, color=STEP_COLORS.get(step, "#bbbbbb"),
                    hatch="//" if last_failed else None, edgecolor="black" if last_failed else "none", linewidth=0.6)
            t += float(dt)
        ax.text(t + 0.1, row, "harvested" if a["ok"] else str(a["cause"]), va="center", fontsize=8,
                color="#006d2c" if a["ok"] else "#a50f15")
        labels.append(f"fruit {a['fruit_id']} #{a['attempt']}")
    ax.set_yticks(range(len(attempts)), labels, fontsize=8)
    ax.invert_yaxis()
    ax.set_xlabel("mission time (s)")
    end = max(float(a["start_s"]) + sum(a["step_s"]) for a in attempts)
    ax.set_xlim(0.0, end * 1.15 + 0.5)
    used = list(dict.fromkeys(s for a in attempts for s in a["steps"]))
    ax.legend(handles=[Patch(color=STEP_COLORS.get(s, "#bbbbbb"), label=s) for s in used], fontsize=7,
              loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    ax.set_title(title, fontsize=10)
    ax.grid(axis="x", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return True


__all__ = ["STEP_COLORS", "mission_timeline"]
