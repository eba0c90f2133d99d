"""Markdown report of the Wang et al. reproduction (from JSON-able metrics and the claim records)."""

from __future__ import annotations

from typing import Any

from harvest_servo.experiments.contract import Claim
from harvest_servo.report.markdown import claims_table, figure_links


def _n(x: Any, nd: int = 2) -> str:
    """A number with ``nd`` decimals; ``—`` for a missing one (NaN is saved as ``null``)."""
    return "—" if x is None else f"{x:.{nd}f}"


def _pct(x: Any) -> str:
    return "—" if x is None else f"{100 * x:.1f} %"


def render(metrics: dict[str, Any], claims: list[Claim], figures: list[str]) -> str:
    """report.md: paper vs ours (the claims, with a verdict and the reason for each), then the details."""
    m = metrics
    ga, cp = m["gain_analysis"], m["campaign"]
    lines = [
        "# Wang, Chu, Huang, Lian: dual-camera IBVS tomato harvester, simulated reproduction",
        "",
        f"seed {m['seed']}, quick = {m['quick']}. Units: m, s, rad; image quantities in px.",
        "",
        "## Paper vs ours",
        "",
        *claims_table(claims),
        "",
        "## Gain analysis (17)-(20)",
        "",
        f"f_F = {ga['f_eth_px']:g} px (ETH), f_E = {ga['f_eih_px']:g} px (EIH), z_F in {ga['z_eth_range_m']} m, "
        f"z_E in {ga['z_eih_range_m']} m: stable (0, {_n(ga['stable'][1], 4)}), optimal "
        f"[{_n(ga['optimal'][0], 4)}, {_n(ga['optimal'][1], 4)}] (paper [0.1835, 0.2507]).",
        "The seed's (19) drops an s on M^T M; the corrected dV = e^T (s^2 M^T M - s(M + M^T)) e is used. "
        "The seed's Fig. 4 caption swaps the depths of case 2 (it prints z_F = 0.18, z_E = 0.56).",
        "",
        "| case | z_F | z_E | m | stable upper | optimal |",
        "|---|---|---|---|---|---|",
    ]
    for c in ga["cases"]:
        lines.append(f"| {c['label']} | {c['z_eth_m']} | {c['z_eih_m']} | {_n(c['m'], 3)} | "
                     f"{_n(c['stable_upper'], 4)} | {_n(c['optimal'], 4)} |")
    lines += ["", "## Gain study (Fig. 6)", "", "| gain | iterations | damping | outcome |", "|---|---|---|---|"]
    for r in m["gain_study"]:
        lines.append(f"| {r['gain']:g} | {r['iterations']} | {r['damping']} | {r['reason']} |")
    ev = m["events"]
    lines += ["", "## Seven events (Fig. 7)", "",
              f"iterations with compensation: {ev['iterations_with_compensation']}",
              f"iterations without compensation: {ev['iterations_without_compensation']}", "",
              "## Campaign", "",
              f"{cp['n_events']} events ({cp['events_per_placement']} per placement, compensation reset per "
              f"placement; {cp['scenes_without_reachable_target']} scenes had no reachable ripe target and were "
              "redrawn).", "",
              f"- success rate: {_pct(cp['success_rate'])} (paper 68.4 %)",
              f"- mean iterations, first event: {_n(cp['mean_iterations_first_event'])} (paper 3.10); later events "
              f"{_n(cp['mean_iterations_later_events'])}",
              f"- mean time, first event: {_n(cp['mean_time_first_event_s'])} s simulated, "
              f"{_n(cp['mean_time_first_event_eq11_s'])} s by (11) with the paper's t0/T_k (paper 21.20 s)",
              f"- simulated t0 {_n(cp['mean_t0_sim_s'])} s (paper 6.26), T_k {_n(cp['mean_Tk_sim_s'])} s (paper 4.82)",
              f"- failures: {cp['failures']}; other: {cp['other_reasons']}",
              f"- pedicel failures by iteration: {cp['pedicel_failures_by_iteration']}",
              f"- events with a leaf collision: {cp['leaf_collision_events']}", ""]
    cc = m.get("campaign_coarse_servo_2p5deg")
    if cc:
        lines += ["### Sensitivity: a coarser servo (2.5 deg dead band)", "",
                  f"success {_pct(cc['success_rate'])} of {cc['n_events']}, first-event iterations "
                  f"{_n(cc['mean_iterations_first_event'])}, failures {cc['failures']}", ""]
    lines += figure_links(figures)
    return "\n".join(lines) + "\n"
