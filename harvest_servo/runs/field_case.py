"""Run issue 10's field cases (:mod:`harvest_servo.scenarios.field_case`) with our controller and the seed's, and
compare them on the same runs.

Controllers (all on the same stages, world, cameras and noise draws; only the law differs):

* ``ours``: :mod:`harvest_servo.control.predictive_robust` (``controller.kind = predictive_robust``);
* ``robust_paper``: Mehta 2016's robust laws (12), (20), (23) with the printed gains (55)-(57);
* ``robust_bounding``: the same laws with the gammas bounding this sway's disturbances
  (:func:`~harvest_servo.experiments.mehta2016.reproduction.gammas_for`, as the reproduction's "bounding" set);
* ``nonrobust``: the same laws without the robust terms (``gamma = 0``).

Metrics per run (:func:`~harvest_servo.worlds.citrus_metrics.citrus_trace_metrics` via
:func:`~harvest_servo.runs.citrus.run_citrus_config`): ``reached`` (the IR condition: the success), ``t_depth_s``
(time to reach, s), ``t_cycle_s``, ``steady_rms_px`` (last 2 s, true image error), and the command's
``steady_jerk_m_s3``: the RMS of the second difference of the commanded camera velocity over the steady window,
divided by ``T^2`` (m/s^3, ``T`` the controller period).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from harvest_servo.config.load import load_config
from harvest_servo.config.schema import RunConfig
from harvest_servo.experiments.mehta2016.config import Mehta2016Config
from harvest_servo.experiments.mehta2016.reproduction import gammas_for
from harvest_servo.runs.citrus import STEADY_WINDOW_S, run_citrus_config
from harvest_servo.scenarios.field_case import BASE_PRESET, FieldCase
from harvest_servo.worlds.fruit_motion import PendulumSway

CONTROLLERS = ("ours", "robust_paper", "robust_bounding", "nonrobust")


def field_config(case: FieldCase, controller: str, seed: int) -> RunConfig:
    """The validated run configuration of ``controller`` (one of :data:`CONTROLLERS`) on ``case`` with ``seed``."""
    ov: dict[str, Any] = dict(case.overrides(seed))
    if controller == "ours":
        ov["controller.kind"] = "predictive_robust"
    elif controller in ("robust_paper", "robust_bounding"):
        ov["controller.kind"] = "robust_citrus"
        if controller == "robust_bounding":
            motion = PendulumSway(case.stem_mm / 1000.0, np.deg2rad(case.amplitude_deg), case.omega_rad_s)
            gb = gammas_for(Mehta2016Config(), motion)
            ov["controller.gains.gamma_omega"] = min(float(gb.gamma_w), 1e4)
            ov["controller.gains.gamma_p_px_s"] = min(float(gb.gamma_p), 1e6)
            ov["controller.gains.gamma_d_mm_s"] = min(float(gb.gamma_d) * 1000.0, 1e6)
    elif controller == "nonrobust":
        ov["controller.kind"] = "nonrobust_citrus"
    else:
        raise ValueError(f"controller = {controller!r}; choose one of {list(CONTROLLERS)}")
    return load_config(BASE_PRESET, ov)


def steady_jerk(t: np.ndarray, v: np.ndarray, window_s: float = STEADY_WINDOW_S) -> float:
    """RMS of ``Delta^2 v / T^2`` (m/s^3) over the last ``window_s`` of the commanded velocity ``v`` (T, 3)."""
    if t.size < 3:
        return 0.0
    T = float(t[1] - t[0])
    d2 = np.diff(v, n=2, axis=0) / (T * T)
    steady = t[2:] >= t[-1] - window_s
    return float(np.sqrt(np.mean(np.sum(d2[steady] ** 2, axis=-1))))


def run_field_case(case: FieldCase, controller: str, seed: int) -> dict[str, Any]:
    """One run: the metrics of the module docstring (plus the run's other metrics) for ``controller``, ``seed``."""
    cfg = field_config(case, controller, seed)
    res = run_citrus_config(cfg, log=True)
    m = dict(res.metrics)
    assert res.log is not None
    cmd = next(s for s in res.log.scalars if s.topic == "/control/command")
    v = np.stack([cmd.columns["v_x"], cmd.columns["v_y"], cmd.columns["v_z"]], -1)
    m["steady_jerk_m_s3"] = steady_jerk(np.asarray(cmd.t, float), v)
    m["case"], m["controller_name"], m["seed"] = case.name, controller, seed
    m["phase_rad"] = case.phase_rad(seed)
    return m


def compare(case: FieldCase, seeds: Sequence[int], controllers: Sequence[str] = CONTROLLERS
            ) -> tuple[list[dict[str, Any]], dict[str, dict[str, Any]]]:
    """Every controller on every seed of ``case``: the runs, and per controller the success rate, the median and
    worst time to reach (s, over the runs that reached; ``None`` if none), the median and worst steady RMS (px) and
    the median steady jerk (m/s^3)."""
    runs = [run_field_case(case, c, s) for c in controllers for s in seeds]
    summary: dict[str, dict[str, Any]] = {}
    for c in controllers:
        rs = [r for r in runs if r["controller_name"] == c]
        reach = [r["t_depth_s"] for r in rs if r["reached"]]
        rms = [r["steady_rms_px"] for r in rs]
        summary[c] = {
            "success_rate": sum(r["reached"] for r in rs) / len(rs),
            "t_reach_median_s": float(np.median(reach)) if reach else None,
            "t_reach_max_s": float(np.max(reach)) if reach else None,
            "steady_rms_median_px": float(np.median(rms)),
            "steady_rms_max_px": float(np.max(rms)),
            "steady_jerk_median_m_s3": float(np.median([r["steady_jerk_m_s3"] for r in rs])),
            "max_speed_median_m_s": float(np.median([r["max_speed_m_s"] for r in rs])),
        }
    return runs, summary


__all__ = ["CONTROLLERS", "compare", "field_config", "run_field_case", "steady_jerk"]
