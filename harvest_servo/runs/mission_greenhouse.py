"""The tomato harvest mission on the MuJoCo greenhouse: consecutive harvest events of one vehicle placement
(:func:`~harvest_servo.runs.simulate_greenhouse.simulate_greenhouse`; the Wang controller selects each event's
target itself, Sect. IV-A, and carries the compensation memory (9)-(10)) until no reachable ripe target is left or
``max_events`` is reached, a fruit given up on after ``max_attempts`` failed events (left out of the selection by
its ETH image position), summarised as mission metrics.

``present`` counts the ripe tomatoes the SCARA can reach (the greenhouse's own reachability flags); ``detected`` and
``attempted`` the events that selected a target; ``harvested`` the events that ended with the fruit picked;
``failures`` the failed events by the seed's causes (A pedicel occlusion, B leaf over the fruit, C leaf gripped, D
hardware, other); ``cycle_s`` the physics time of each harvested event. A fruit can be attempted again in a later
event (the controller re-selects): ``attempted`` counts events, not fruit.
"""

from __future__ import annotations

from collections import Counter
from typing import Any

import mujoco
import numpy as np

from harvest_servo.errors import require_range
from harvest_servo.perception.tomato_pixels import TomatoPerception
from harvest_servo.runs.simulate_greenhouse import simulate_greenhouse
from harvest_servo.runs.simulation import SimulationResult
from harvest_servo.worlds.mj.greenhouse import GreenhouseParams, add_greenhouse


def reachable_ripe(params: GreenhouseParams) -> int:
    """Ripe tomatoes of the greenhouse the SCARA can reach."""
    info = add_greenhouse(mujoco.MjSpec(), params)
    return sum(1 for t in info.tomatoes if t.ripe and t.reachable)


def mission_metrics(result: SimulationResult, present: int) -> dict[str, Any]:
    """The mission metrics of the module docstring from the events of ``result``."""
    events = [f for f in result.fruits if f.fruit_id >= 0]
    harvested = [f for f in events if f.reached]
    cycles = np.array([f.cycle_s for f in harvested if f.cycle_s is not None], float)
    causes = Counter(str(f.extra.get("cause", "other")) for f in events if not f.reached)
    return {"present": present, "detected": len({f.fruit_id for f in events}), "attempted": len(events),
            "harvested": len(harvested), "harvested_fruit": len({f.fruit_id for f in harvested}),
            "success_rate": len(harvested) / len(events) if events else None,
            "cycle_s_mean": float(cycles.mean()) if cycles.size else None,
            "cycle_s_p95": float(np.percentile(cycles, 95)) if cycles.size else None,
            "failures": dict(causes)}


def run_greenhouse_mission(params: GreenhouseParams, *, seed: int = 0, gain: float = 0.2, max_iterations: int = 10,
                           max_attempts: int = 2, max_events: int | None = None, video: bool = True,
                           perception: TomatoPerception = TomatoPerception.COLOR, resolution_scale: float = 1.0
                           ) -> tuple[SimulationResult, dict[str, Any]]:
    """Run the mission: a fruit is left out of later selections after ``max_attempts`` failed events;
    ``max_events`` defaults to ``max_attempts`` times the reachable ripe fruit; ``perception`` the detectors
    (default the colour detector on the rendered pixels; ``MODEL`` the seed's confidence model);
    ``resolution_scale`` the cameras' resolution (fraction of 640x480)."""
    present = reachable_ripe(params)
    require_range("max_attempts", max_attempts, 1, 100)
    n = int(require_range("max_events", max(1, max_attempts * present) if max_events is None else max_events, 1,
                          10_000))
    result = simulate_greenhouse(params=params, n_events=n, seed=seed, gain=gain, max_iterations=max_iterations,
                                 video=video, max_attempts_per_fruit=max_attempts, perception=perception,
                                 resolution_scale=resolution_scale)
    return result, mission_metrics(result, present)


__all__ = ["mission_metrics", "reachable_ripe", "run_greenhouse_mission"]
