"""Reproduction of Sect. V of Wang, Chu, Huang, Lian (dual-camera IBVS tomato harvester) in simulation.

* ``gain_analysis``: (17)-(20) for our cameras over the seed's depth box (Fig. 4, [0.1835, 0.2507]).
* ``gain_study``: the same event with s = 0.5, 0.2, 0.1 (Fig. 6: 6 / 4 / 10 iterations, under / critical /
  over damping); damping classified from the EIH error sequence (see :func:`classify_damping`).
* ``events``: seven consecutive events on a nearly still target, moved up 6 cm at event 6, with the cumulative
  compensation (9)-(10) on and off, same noise draws for both (Fig. 7).
* ``campaign``: randomized plant scenes (placements of the vehicle, five events each, compensation reset per
  placement) with the four failure mechanisms of ``worlds.tomato_world`` (Sect. V-D: 68.4 %, 3.10 iterations,
  21.20 s for the first event).

Every event runs on the stages of ``scenarios.tomato`` (a ``TomatoPlacement`` per placement of the vehicle, one
``Runner`` per event).

Every random draw comes from ``numpy.random.Generator`` seeded by ``seed``. :func:`run` returns the metrics
dict and does no I/O; the registry's writer (``harvest_servo.report.writers``) writes metrics.json, report.md and the
PNG figures.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field, replace
from enum import Enum
from typing import Any

import numpy as np
from tqdm import tqdm

from harvest_servo.analysis.dual_camera_gain import (
    PAPER_OPTIMAL_INTERVAL,
    PAPER_Z_EIH_RANGE_M,
    PAPER_Z_ETH_RANGE_M,
    analyze_dual_camera_gain,
)
from harvest_servo.analysis.harvest_time import PAPER_T0_S, PAPER_TK_S, SimulatedTimeModel
from harvest_servo.control.dual_camera_ibvs import DualCameraIbvsConfig
from harvest_servo.control.error_compensation import CumulativeErrorCompensation
from harvest_servo.control.tomato_event import EventConfig
from harvest_servo.errors import require_range
from harvest_servo.experiments.contract import Claim, ReproductionResult, Verdict
from harvest_servo.experiments.wang.event import EventResult, EventStatus, FailureCause, run_event
from harvest_servo.robots.scara import DislocationSources, ScaraGeometry
from harvest_servo.scenarios.tomato import TomatoPlacement
from harvest_servo.worlds.tomato_rig import CameraRig
from harvest_servo.worlds.tomato_scene import PlantParameters, PlantScene, Stem, make_tomato, sample_scene

PAPER = {
    "optimal_gain_interval": list(PAPER_OPTIMAL_INTERVAL),
    "gain_study_iterations": {"0.5": 6, "0.2": 4, "0.1": 10},
    "gain_study_damping": {"0.5": "under", "0.2": "critical", "0.1": "over"},
    "success_rate": 0.684,
    "mean_iterations_first_event": 3.10,
    "mean_time_first_event_s": 21.20,
    "t0_s": PAPER_T0_S,
    "Tk_s": PAPER_TK_S,
}
#: The seed's Table I event: gripper converged at (-0.102, 0.297, 0.561) m, i.e. a fruit ~7 cm further.
STUDY_TARGET_B = np.array([-0.10, 0.37, 0.56])


class DampingClass(Enum):
    UNDER = "under"
    CRITICAL = "critical"
    OVER = "over"
    UNSTABLE = "unstable"


def classify_damping(errors_px: list[np.ndarray], converged: bool, threshold_px: float = 20.0,
                     overshoot_ratio: float = -0.2, critical_ratio: float = 0.35) -> DampingClass:
    """Damping class from the EIH error sequence e(1..n).

    For consecutive pairs with ``|e(k)| > 2 threshold`` (noise and dead band dominate below), the step ratio
    ``rho = e(k+1).e(k) / |e(k)|^2`` is the realized pole of (17) along e. Unstable: not converged and the last
    error is larger than the first. Under: some ``rho < overshoot_ratio`` (the error changes sign: overshoot).
    Over: some ``rho > critical_ratio`` (slow monotone decay). Critical: otherwise (near dead-beat)."""
    e = [np.asarray(x, float) for x in errors_px]
    if not converged and len(e) >= 2 and np.linalg.norm(e[-1]) > np.linalg.norm(e[0]):
        return DampingClass.UNSTABLE
    rhos = [float(e[k + 1] @ e[k] / (e[k] @ e[k])) for k in range(len(e) - 1)
            if np.linalg.norm(e[k]) > 2 * threshold_px]
    if any(r < overshoot_ratio for r in rhos):
        return DampingClass.UNDER
    if any(r > critical_ratio for r in rhos):
        return DampingClass.OVER
    return DampingClass.CRITICAL


@dataclass(frozen=True)
class WangSetup:
    """Everything that defines the simulated robot; defaults are documented in their own records."""

    geometry: ScaraGeometry = field(default_factory=ScaraGeometry)
    dislocation: DislocationSources = field(default_factory=DislocationSources)
    rig: CameraRig = field(default_factory=CameraRig)
    plant: PlantParameters = field(default_factory=PlantParameters)
    time_model: SimulatedTimeModel = field(default_factory=SimulatedTimeModel)
    gain: float = 0.2
    max_iterations: int = 10

    def config(self, gain: float | None = None) -> DualCameraIbvsConfig:
        return DualCameraIbvsConfig(gain=self.gain if gain is None else gain,
                                    eih_rotation_rad=self.rig.eih_rotation_rad)

    def placement(self, gain: float | None = None, *, compensation: bool = True,
                  max_iterations: int | None = None) -> TomatoPlacement:
        """A new placement of the vehicle: the arm at the home pose (Table I, k = 0), an empty compensation memory
        (disabled when ``compensation`` is False)."""
        event = EventConfig(max_iterations=self.max_iterations if max_iterations is None else max_iterations)
        return TomatoPlacement(geometry=self.geometry, dislocation=self.dislocation, rig=self.rig,
                               ibvs=self.config(gain), event=event, time_model=self.time_model,
                               compensation=CumulativeErrorCompensation(enabled=compensation))


def clean_scene(centre_B: np.ndarray) -> PlantScene:
    """The controlled scene of Sect. V-A/B/C: one ripe fruit, pedicel leaning back and up, stem 12 cm away."""
    t = make_tomato(0, centre_B, 0.03, True, 0.93, np.array([0.0, 0.5, 1.0]), 0.03)
    return PlantScene([t], [], Stem(float(centre_B[0] + 0.12), float(centre_B[1] + 0.05), 0.006))


def _event_record(r: EventResult) -> dict[str, Any]:
    return {
        "status": r.status.value, "cause": r.cause.value, "reason": r.reason, "iterations": r.iterations,
        "converged": r.converged, "errors_px": [np.round(e, 2).tolist() for e in r.errors_px],
        "positions_B_m": [np.round(p, 5).tolist() for p in r.positions_B],
        "time_eq11_s": r.time_eq11_s, "time_sim_s": round(r.time_sim_s, 3), "leaves_hit": r.leaves_hit,
        "dislocation_px": np.round(r.dislocation_px, 2).tolist(),
    }


def gain_study(setup: WangSetup, gains: tuple[float, ...] = (0.5, 0.2, 0.1), seed: int = 0,
               max_iterations: int = 15) -> list[dict[str, Any]]:
    """Fig. 6: the same event (same scene, same noise draws) with each gain."""
    out = []
    for s in gains:
        placement = setup.placement(s, max_iterations=max_iterations)
        r = run_event(placement, clean_scene(STUDY_TARGET_B), np.random.default_rng(seed))
        rec = _event_record(r)
        rec["gain"] = s
        rec["damping"] = classify_damping(r.errors_px, r.converged).value
        out.append(rec)
    return out


def events_study(setup: WangSetup, seed: int = 0, n_events: int = 7, move_event: int = 6,
                 move_up_m: float = 0.06, jitter_m: float = 0.002) -> dict[str, Any]:
    """Fig. 7: consecutive events on one nearly still target (jitter ``jitter_m``), moved up at ``move_event``."""
    rng = np.random.default_rng(seed)
    centres = []
    for tau in range(1, n_events + 1):
        c = STUDY_TARGET_B + rng.normal(0.0, jitter_m, 3)
        if tau >= move_event:
            c = c + np.array([0.0, 0.0, move_up_m])
        centres.append(c)
    out: dict[str, Any] = {"target_centres_B_m": [np.round(c, 4).tolist() for c in centres]}
    for key, enabled in (("with_compensation", True), ("without_compensation", False)):
        placement = setup.placement(compensation=enabled)
        recs = []
        for tau, c in enumerate(centres, start=1):
            r = run_event(placement, clean_scene(c), np.random.default_rng([seed, tau]))
            rec = _event_record(r)
            rec["event"] = tau
            rec["compensation_px"] = np.round(placement.compensation.total_px, 2).tolist()
            recs.append(rec)
        out[key] = recs
        out[f"iterations_{key}"] = [r["iterations"] for r in recs]
    return out


def campaign(setup: WangSetup, n_events: int = 200, events_per_placement: int = 5, seed: int = 0,
             progress: bool = True) -> dict[str, Any]:
    """Randomized events; compensation carried within a placement and reset at the next one."""
    require_range("n_events", n_events, 1, 1e6)
    rng = np.random.default_rng(seed)
    results: list[tuple[int, EventResult]] = []
    skipped = 0
    placement = setup.placement()
    bar = tqdm(total=n_events, desc="wang campaign", disable=not progress, leave=False)
    while len(results) < n_events:
        idx = len(results) % events_per_placement
        if idx == 0:
            placement = setup.placement()
        r = run_event(placement, sample_scene(rng, setup.plant), rng)
        if r.status is EventStatus.NO_TARGET:
            skipped += 1
            continue
        results.append((idx, r))
        bar.update(1)
    bar.close()
    ok = [r for _, r in results if r.success]
    first = [r for i, r in results if i == 0 and r.converged]
    later = [r for i, r in results if i > 0 and r.converged]
    causes = Counter(r.cause.value for _, r in results if not r.success)
    failures = {c.value: int(causes.get(c.value, 0)) for c in FailureCause if c is not FailureCause.NONE}
    others = Counter(r.other_key for _, r in results if not r.success and r.cause is FailureCause.OTHER)
    failed_iter = Counter(r.iterations for _, r in results if r.cause is FailureCause.PEDICEL_OCCLUSION)
    return {
        "n_events": len(results),
        "events_per_placement": events_per_placement,
        "scenes_without_reachable_target": skipped,
        "success_rate": len(ok) / len(results),
        "mean_iterations_first_event": float(np.mean([r.iterations for r in first])) if first else float("nan"),
        "mean_iterations_later_events": float(np.mean([r.iterations for r in later])) if later else float("nan"),
        "mean_time_first_event_s": float(np.mean([r.time_sim_s for r in first])) if first else float("nan"),
        "mean_time_first_event_eq11_s": float(np.mean([r.time_eq11_s for r in first])) if first else float("nan"),
        "mean_t0_sim_s": float(np.mean([r.t0_sim_s for _, r in results])),
        "mean_Tk_sim_s": float(np.mean([(r.time_sim_s - r.t0_sim_s) / r.iterations for r in first + later
                                        if r.iterations > 0])) if first + later else float("nan"),
        "failures": failures,
        "other_reasons": dict(others),
        "pedicel_failures_by_iteration": {str(k): v for k, v in sorted(failed_iter.items())},
        "iteration_histogram_first_event": {str(k): v for k, v in
                                            sorted(Counter(r.iterations for r in first).items())},
        "leaf_collision_events": sum(1 for _, r in results if r.leaves_hit > 0),
    }


def _verdict(ok: bool) -> Verdict:
    return Verdict.MATCHED if ok else Verdict.DEVIATES


def comparison(metrics: dict[str, Any]) -> list[dict[str, Any]]:
    """Paper vs. ours, with a verdict and the reason for each difference."""
    ga, gs, ev, cp = metrics["gain_analysis"], metrics["gain_study"], metrics["events"], metrics["campaign"]
    rows = []
    opt = ga["optimal"]
    rows.append({"quantity": "optimal gain interval (Fig. 4)", "paper": PAPER["optimal_gain_interval"],
                 "ours": [round(float(opt[0]), 4), round(float(opt[1]), 4)],
                 "verdict": _verdict(abs(opt[0] - 0.1835) < 5e-4 and abs(opt[1] - 0.2507) < 5e-4),
                 "why": f"the seed gives no focal lengths; f_F = {ga['f_eth_px']:g} px, f_E = {ga['f_eih_px']:g} px "
                        "reproduce it (only the ratio f_E/f_F matters)"})
    z_f, z_e = float(np.mean(ga["z_eth_range_m"])), float(np.mean(ga["z_eih_range_m"]))
    m_mid = ga["f_eih_px"] * z_f / (ga["f_eth_px"] * z_e)
    for rec in gs:
        g = f"{rec['gain']:g}"
        pi, pd = PAPER["gain_study_iterations"][g], PAPER["gain_study_damping"][g]
        why = (f"same damping class; with m ~ {m_mid:.2f} the pole of (17) is 1 - s m = {1 - rec['gain'] * m_mid:.2f}, "
               "so fewer iterations than the seed's hardware needed") if rec["damping"] == pd else (
            f"s = {g} is outside the stable interval (0, {ga['stable'][1]:.3f}) of the seed's own analysis: "
            "the linear model (17) diverges and the target leaves the EIH view" if rec["damping"] == "unstable"
            else "realized pole differs from the seed's robot")
        # Table I (gain 0.2) lists k = 0..3 and the text calls it 4 iterations: Fig. 6 counts the zeroth move,
        # whereas (11)'s n (and our ``iterations``) counts the EIH measurements k >= 1 only.
        counted = rec["iterations"] + 1
        rows.append({"quantity": f"gain {g}: iterations incl. k = 0 / damping (Fig. 6, Table I count)",
                     "paper": f"{pi} / {pd}",
                     "ours": f"{counted} (n = {rec['iterations']}) / {rec['damping']}"
                             + ("" if rec["converged"] else " (failed)"),
                     "verdict": _verdict(rec["damping"] == pd and abs(counted - pi) <= 1), "why": why})
    on, off = ev["iterations_with_compensation"], ev["iterations_without_compensation"]
    fewer = all(on[i] < off[i] or on[i] == 1 for i in range(1, 5))
    rows.append({"quantity": "events 2-5 need fewer iterations with compensation (Fig. 7)",
                 "paper": "1-2 fewer", "ours": f"with {on}, without {off}",
                 "verdict": _verdict(fewer), "why": "compensation removes the repeatable bias"})
    rows.append({"quantity": "event 6 (target +6 cm): extra iterations with compensation", "paper": "+1",
                 "ours": f"{on[5] - on[4]:+d}", "verdict": _verdict(on[5] - on[4] <= 1),
                 "why": "position-dependent part of the bias (joint offsets, ETH rotation) changes with the move"})
    rows.append({"quantity": "event 7 converges at the first iteration", "paper": 1, "ours": on[6],
                 "verdict": _verdict(on[6] == 1), "why": "compensation now includes event 6's correction"})
    sr = cp["success_rate"]
    rows.append({"quantity": "success rate", "paper": PAPER["success_rate"], "ours": round(sr, 3),
                 "verdict": _verdict(abs(sr - 0.684) < 0.08),
                 "why": "emerges from the modelled mechanisms (not fitted); depends on leaf density, stem "
                        "distance and pedicel geometry, which the seed does not report"})
    mi = cp["mean_iterations_first_event"]
    rows.append({"quantity": "mean iterations, first event", "paper": 3.10, "ours": round(mi, 2),
                 "verdict": _verdict(abs(mi - 3.10) < 0.6),
                 "why": "s = 0.2 is near dead-beat for f_E/f_F = 1.28 at these depths ((17): pole 1 - s m with "
                        "m ~ 4.5), so most events need 2 iterations; the seed's Table I shows a pole of ~0.23, "
                        "a smaller loop gain than its own analysis"})
    mt = cp["mean_time_first_event_s"]
    rows.append({"quantity": "mean time, first event (s)", "paper": 21.20, "ours": round(mt, 2),
                 "verdict": _verdict(abs(mt - 21.20) < 3.0),
                 "why": "simulated joint speeds and detection settling; follows the iteration count"})
    return rows


@dataclass(frozen=True)
class WangConfig:
    """The simulated robot, the campaign size switch and the seed."""

    setup: WangSetup = field(default_factory=WangSetup)
    quick: bool = False  # 40-event campaign instead of 1000
    seed: int = 0


def claims_of(rows: list[dict[str, Any]]) -> list[Claim]:
    """The paper-vs-ours rows as claim records."""
    return [Claim(r["quantity"], str(r["paper"]), str(r["ours"]), r["verdict"], r["why"]) for r in rows]


def run(cfg: WangConfig, progress: bool = False) -> ReproductionResult:
    """All experiments (no I/O): the metrics and the paper-vs-ours claims."""
    setup, quick, seed = cfg.setup, cfg.quick, cfg.seed
    f_eth, f_eih = setup.rig.eth.fx, setup.rig.eih.fx
    ga = analyze_dual_camera_gain(f_eth, f_eih, PAPER_Z_ETH_RANGE_M, PAPER_Z_EIH_RANGE_M).to_dict()
    ga.update({"f_eth_px": f_eth, "f_eih_px": f_eih, "z_eth_range_m": list(PAPER_Z_ETH_RANGE_M),
               "z_eih_range_m": list(PAPER_Z_EIH_RANGE_M), "paper_optimal": list(PAPER_OPTIMAL_INTERVAL)})
    n_campaign = 40 if quick else 1000
    metrics: dict[str, Any] = {
        "seed": seed,
        "quick": quick,
        "paper": PAPER,
        "gain_analysis": ga,
        "gain_study": gain_study(setup, seed=seed),
        "events": events_study(setup, seed=seed),
        "campaign": campaign(setup, n_events=n_campaign, seed=seed, progress=progress),
        "setup": {
            "gain": setup.gain, "max_iterations": setup.max_iterations,
            "link_lengths_m": list(setup.geometry.link_lengths_m),
            "servo_resolution_deg": math.degrees(setup.dislocation.servo_resolution_rad),
            "backlash_deg": math.degrees(setup.dislocation.backlash_rad),
            "joint_offset_deg": [round(math.degrees(x), 3) for x in setup.dislocation.joint_offset_rad],
            "eth_rotation_error_deg": [round(math.degrees(x), 3) for x in setup.dislocation.eth_rotation_error_rad],
            "eth_translation_error_m": list(setup.dislocation.eth_translation_error_m),
            "leaf_count_mean": setup.plant.leaf_count_mean,
        },
    }
    coarse = WangSetup(geometry=setup.geometry, dislocation=replace(setup.dislocation,
                                                                    servo_resolution_rad=math.radians(2.5)),
                       rig=setup.rig, plant=setup.plant, time_model=setup.time_model, gain=setup.gain,
                       max_iterations=setup.max_iterations)
    metrics["campaign_coarse_servo_2p5deg"] = campaign(coarse, n_events=n_campaign // 2, seed=seed + 1,
                                                       progress=progress)
    rows = comparison(metrics)
    return ReproductionResult("wang", metrics, claims_of(rows), cfg)
