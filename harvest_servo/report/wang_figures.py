"""Figures (matplotlib Agg, PNG) of the Wang et al. reproduction, from its metrics dict (the ``metrics`` of the
``ReproductionResult``, or a saved metrics.json: the figures need no in-memory artefacts).

:func:`reproduce` (run, then write metrics.json, report.md and the figures into a directory) is kept for callers of
the former API; the command line uses :mod:`harvest_servo.report.writers`.
"""

from __future__ import annotations

import pathlib
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib import ticker

from harvest_servo.analysis.dual_camera_gain import loop_matrix, lyapunov_difference_matrix, seed_q_matrix
from harvest_servo.report.plotting import legend, save


def _fig_gain_analysis(out: pathlib.Path, m: dict[str, Any]) -> pathlib.Path:
    ga = m["gain_analysis"]
    s = np.linspace(0.0, 0.6, 301)
    fig, ax = plt.subplots(figsize=(6, 4))
    for case in ga["cases"][:2]:
        M = loop_matrix(ga["f_eth_px"], ga["f_eih_px"], case["z_eth_m"], case["z_eih_m"])
        lam = [np.linalg.eigvalsh(lyapunov_difference_matrix(M, x))[-1] for x in s]
        lam_seed = [np.linalg.eigvalsh(seed_q_matrix(M, x))[-1] for x in s]
        line, = ax.plot(s, lam, label=f"{case['label']}: corrected (19)")
        ax.plot(s, lam_seed, "--", color=line.get_color(), alpha=0.6, label=f"{case['label']}: seed's printed (19)")
        ax.axvline(case["optimal"], color=line.get_color(), lw=0.8, ls=":",
                   label=f"optimal s (20) = {case['optimal']:.4f}")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.axvspan(0.0, ga["stable"][1], color="g", alpha=0.06, label=f"stable: s < {ga['stable'][1]:.3f}")
    ax.set_xlabel("gain s")
    ax.set_ylabel("max eigenvalue of Q(s) (< 0: V decreases)")
    ax.set_title(f"Gain analysis: optimal [{ga['optimal'][0]:.4f}, {ga['optimal'][1]:.4f}] "
                 "(paper [0.1835, 0.2507])", fontsize=10)
    legend(ax, loc="upper left")
    return save(fig, out / "wang_gain_analysis.png")


def _fig_gain_study(out: pathlib.Path, m: dict[str, Any]) -> pathlib.Path:
    fig, axes = plt.subplots(1, 3, figsize=(11, 3.4))
    for rec in m["gain_study"]:
        e = np.array(rec["errors_px"]) if rec["errors_px"] else np.zeros((0, 2))
        pos = np.array(rec["positions_B_m"])
        lab = f"s={rec['gain']:g} ({rec['damping']}, n={rec['iterations']})"
        axes[0].plot(np.arange(1, len(e) + 1), np.max(np.abs(e), axis=1) if len(e) else [], "o-", label=lab)
        axes[1].plot(np.arange(1, len(pos)), np.diff(pos[:, 2]) if len(pos) > 1 else [], "o-", label=lab)
        axes[2].plot(np.arange(len(pos)), pos[:, 2], "o-", label=lab)
    axes[0].axhspan(0, 20, color="g", alpha=0.1, label="convergence box (8): 20 px")
    axes[0].set(xlabel="iteration k", ylabel="max(|e_u|, |e_v|) (px)", title="EIH error")
    axes[1].axhline(0.0, color="k", lw=0.5)
    axes[1].set(xlabel="move k", ylabel="u_z (m)", title="lift input")
    axes[2].set(xlabel="iteration k (0: before the first move)", ylabel="x_z^B (m)", title="gripper height")
    for ax in axes:
        ax.xaxis.set_major_locator(ticker.MaxNLocator(integer=True))
    legend(axes[0])
    return save(fig, out / "wang_gain_study.png")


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
    fig.suptitle("Seven consecutive events (target moved up 6 cm at event 6): gripper position x^B per move")
    return save(fig, out / "wang_events.png")


def _fig_campaign(out: pathlib.Path, m: dict[str, Any]) -> pathlib.Path:
    cp = m["campaign"]
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.4))
    f = cp["failures"]
    axes[0].bar([k.replace("_", " ") for k in f], list(f.values()), color="tab:red")
    axes[0].set(ylabel="events", title=f"failures (success {100 * cp['success_rate']:.1f} % of {cp['n_events']}; "
                                       "paper 68.4 %)")
    axes[0].tick_params(axis="x", rotation=25, labelsize=7)
    h = cp["iteration_histogram_first_event"]
    axes[1].bar([int(k) for k in h], list(h.values()))
    mi = cp["mean_iterations_first_event"]
    mean = "—" if mi is None or not np.isfinite(mi) else f"{mi:.2f}"
    axes[1].set(xlabel="iterations n (first event)", ylabel="events", title=f"mean {mean} (paper 3.10)")
    for ax in axes:
        ax.yaxis.set_major_locator(ticker.MaxNLocator(integer=True))
    axes[1].xaxis.set_major_locator(ticker.MaxNLocator(integer=True))
    return save(fig, out / "wang_campaign.png")


def write_figures(out_dir: pathlib.Path, metrics: dict[str, Any]) -> list[pathlib.Path]:
    out = pathlib.Path(out_dir)
    return [_fig_gain_analysis(out, metrics), _fig_gain_study(out, metrics), _fig_events(out, metrics),
            _fig_campaign(out, metrics)]
