"""Figures (matplotlib Agg, PNG) and the Markdown report of the Wang et al. reproduction.

Inputs are the plain metrics dict of ``experiments.wang.run``; :func:`reproduce` runs it and writes the files, so the
report can be regenerated from a saved metrics.json.
"""

from __future__ import annotations

import json
import pathlib
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from harvest_servo.analysis.dual_camera_gain import loop_matrix, lyapunov_difference_matrix, seed_q_matrix


def _fig_gain_analysis(out: pathlib.Path, m: dict[str, Any]) -> pathlib.Path:
    ga = m["gain_analysis"]
    s = np.linspace(0.0, 0.6, 301)
    fig, ax = plt.subplots(figsize=(6, 4))
    for case in ga["cases"][:2]:
        M = loop_matrix(ga["f_eth_px"], ga["f_eih_px"], case["z_eth_m"], case["z_eih_m"])
        lam = [np.linalg.eigvalsh(lyapunov_difference_matrix(M, x))[-1] for x in s]
        lam_seed = [np.linalg.eigvalsh(seed_q_matrix(M, x))[-1] for x in s]
        line, = ax.plot(s, lam, label=f"{case['label']} (corrected 19)")
        ax.plot(s, lam_seed, "--", color=line.get_color(), alpha=0.6, label="  seed's printed (19)")
        ax.axvline(case["optimal"], color=line.get_color(), lw=0.8, ls=":")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlabel("gain s")
    ax.set_ylabel("max eig Q(s)")
    ax.set_title(f"Gain analysis: optimal [{ga['optimal'][0]:.4f}, {ga['optimal'][1]:.4f}]")
    ax.legend(fontsize=7)
    return _save(fig, out / "wang_gain_analysis.png")


def _fig_gain_study(out: pathlib.Path, m: dict[str, Any]) -> pathlib.Path:
    fig, axes = plt.subplots(1, 3, figsize=(11, 3.4))
    for rec in m["gain_study"]:
        e = np.array(rec["errors_px"]) if rec["errors_px"] else np.zeros((0, 2))
        pos = np.array(rec["positions_B_m"])
        lab = f"s={rec['gain']:g} ({rec['damping']}, n={rec['iterations']})"
        axes[0].plot(np.arange(1, len(e) + 1), np.max(np.abs(e), axis=1) if len(e) else [], "o-", label=lab)
        axes[1].plot(np.arange(1, len(pos)), np.diff(pos[:, 2]) if len(pos) > 1 else [], "o-", label=lab)
        axes[2].plot(np.arange(len(pos)), pos[:, 2], "o-", label=lab)
    axes[0].axhspan(0, 20, color="g", alpha=0.1)
    axes[0].set(xlabel="iteration k", ylabel="max(|e_u|, |e_v|) (px)", title="EIH error (box (8) shaded)")
    axes[1].set(xlabel="move", ylabel="u_z (m)", title="lift input")
    axes[2].set(xlabel="k", ylabel="x_z^B (m)", title="gripper height")
    axes[0].legend(fontsize=7)
    return _save(fig, out / "wang_gain_study.png")


def _fig_events(out: pathlib.Path, m: dict[str, Any]) -> pathlib.Path:
    ev = m["events"]
    fig, axes = plt.subplots(3, 2, figsize=(11, 6), sharex="col", sharey="row")
    for col, (key, style, title) in enumerate((("with_compensation", "o-", "with compensation (9)-(10)"),
                                               ("without_compensation", "x--", "without compensation"))):
        xs, ys, bounds = [], [], []
        i = 0
        for rec in ev[key]:
            bounds.append(i)
            for p in rec["positions_B_m"][:-1] if rec["status"] == "harvested" else rec["positions_B_m"]:
                xs.append(i)
                ys.append(p)
                i += 1
        ys_a = np.array(ys)
        iters = ev["iterations_" + key]
        for a in range(3):
            axes[a, col].plot(xs, ys_a[:, a], style, ms=3, color=f"C{col}")
            for b in bounds:
                axes[a, col].axvline(b - 0.5, color="k", ls=":", lw=0.7)
        axes[0, col].set_title(f"{title}: iterations {iters}")
        axes[2, col].set_xlabel("gripper moves (events separated by dotted lines)")
    for a, n in enumerate(("x", "y", "z")):
        axes[a, 0].set_ylabel(f"x_{n}^B (m)")
    fig.suptitle("Seven consecutive events (target moved up 6 cm at event 6)")
    return _save(fig, out / "wang_events.png")


def _save(fig: Any, p: pathlib.Path) -> pathlib.Path:
    fig.tight_layout()
    fig.savefig(p, dpi=110)
    plt.close(fig)
    return p


def _fig_campaign(out: pathlib.Path, m: dict[str, Any]) -> pathlib.Path:
    cp = m["campaign"]
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.4))
    f = cp["failures"]
    axes[0].bar(list(f.keys()), list(f.values()), color="tab:red")
    axes[0].set_title(f"failures (success {100 * cp['success_rate']:.1f} % of {cp['n_events']})")
    axes[0].tick_params(axis="x", rotation=30, labelsize=7)
    h = cp["iteration_histogram_first_event"]
    axes[1].bar([int(k) for k in h], list(h.values()))
    axes[1].set(xlabel="iterations n (first event)", ylabel="events",
                title=f"mean {cp['mean_iterations_first_event']:.2f} (paper 3.10)")
    return _save(fig, out / "wang_campaign.png")


def write_figures(out_dir: pathlib.Path, metrics: dict[str, Any]) -> list[pathlib.Path]:
    out = pathlib.Path(out_dir)
    return [_fig_gain_analysis(out, metrics), _fig_gain_study(out, metrics), _fig_events(out, metrics),
            _fig_campaign(out, metrics)]


def _fmt(x: Any) -> str:
    if isinstance(x, float):
        return f"{x:.4g}"
    if isinstance(x, list):
        return "[" + ", ".join(_fmt(v) for v in x) + "]"
    return str(x)


def write_report(out_dir: pathlib.Path, metrics: dict[str, Any]) -> pathlib.Path:
    """report.md: paper vs ours with a verdict per quantity, then the details."""
    m = metrics
    ga, cp = m["gain_analysis"], m["campaign"]
    lines = [
        "# Wang, Chu, Huang, Lian: dual-camera IBVS tomato harvester, simulated reproduction",
        "",
        f"seed {m['seed']}, quick = {m['quick']}. Units: m, s, rad; image quantities in px.",
        "",
        "## Paper vs ours",
        "",
        "| quantity | paper | ours | verdict | why |",
        "|---|---|---|---|---|",
    ]
    for r in m["comparison"]:
        lines.append(f"| {r['quantity']} | {_fmt(r['paper'])} | {_fmt(r['ours'])} | {r['verdict']} | {r['why']} |")
    lines += [
        "",
        "## Gain analysis (17)-(20)",
        "",
        f"f_F = {ga['f_eth_px']:g} px (ETH), f_E = {ga['f_eih_px']:g} px (EIH), z_F in {ga['z_eth_range_m']} m, "
        f"z_E in {ga['z_eih_range_m']} m: stable (0, {ga['stable'][1]:.4f}), optimal "
        f"[{ga['optimal'][0]:.4f}, {ga['optimal'][1]:.4f}] (paper [0.1835, 0.2507]).",
        "The seed's (19) drops an s on M^T M; the corrected dV = e^T (s^2 M^T M - s(M + M^T)) e is used. "
        "The seed's Fig. 4 caption swaps the depths of case 2 (it prints z_F = 0.18, z_E = 0.56).",
        "",
        "| case | z_F | z_E | m | stable upper | optimal |",
        "|---|---|---|---|---|---|",
    ]
    for c in ga["cases"]:
        lines.append(f"| {c['label']} | {c['z_eth_m']} | {c['z_eih_m']} | {c['m']:.3f} | "
                     f"{c['stable_upper']:.4f} | {c['optimal']:.4f} |")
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
              f"- success rate: {100 * cp['success_rate']:.1f} % (paper 68.4 %)",
              f"- mean iterations, first event: {cp['mean_iterations_first_event']:.2f} (paper 3.10); later events "
              f"{cp['mean_iterations_later_events']:.2f}",
              f"- mean time, first event: {cp['mean_time_first_event_s']:.2f} s simulated, "
              f"{cp['mean_time_first_event_eq11_s']:.2f} s by (11) with the paper's t0/T_k (paper 21.20 s)",
              f"- simulated t0 {cp['mean_t0_sim_s']:.2f} s (paper 6.26), T_k {cp['mean_Tk_sim_s']:.2f} s (paper 4.82)",
              f"- failures: {cp['failures']}; other: {cp['other_reasons']}",
              f"- pedicel failures by iteration: {cp['pedicel_failures_by_iteration']}",
              f"- events with a leaf collision: {cp['leaf_collision_events']}", ""]
    cc = m.get("campaign_coarse_servo_2p5deg")
    if cc:
        lines += ["### Sensitivity: a coarser servo (2.5 deg dead band)", "",
                  f"success {100 * cc['success_rate']:.1f} % of {cc['n_events']}, first-event iterations "
                  f"{cc['mean_iterations_first_event']:.2f}, failures {cc['failures']}", ""]
    for f in m.get("figures", []):
        lines.append(f"![{f}]({f})")
    p = pathlib.Path(out_dir) / "report.md"
    p.write_text("\n".join(lines) + "\n")
    return p


def reproduce(out_dir: pathlib.Path, quick: bool = False, seed: int = 0) -> dict[str, Any]:
    """Run every Wang experiment and write ``metrics.json``, ``report.md`` and the PNG figures into ``out_dir``."""
    from harvest_servo.experiments.wang.reproduction import run

    out_dir = pathlib.Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    metrics = run(quick=quick, seed=seed)
    figures = write_figures(out_dir, metrics)
    metrics["figures"] = [p.name for p in figures]
    (out_dir / "metrics.json").write_text(json.dumps(metrics, indent=2, default=float))
    write_report(out_dir, metrics)
    return metrics
