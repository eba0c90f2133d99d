"""Figures of the Mehta 2016 reproduction (PNG, matplotlib Agg): equivalents of Figs. 3-7 and B.13-B.15."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from harvest_servo.control.records import Phase


def _idx(cases: list[Any], controller: str, gamma_set: str, stem: float) -> int | None:
    for i, c in enumerate(cases):
        if c.controller == controller and c.gamma_set == gamma_set and abs(c.stem_m - stem) < 1e-9:
            return i
    return None


def image_plane(path: Path, cfg: Any, cases: list[Any], trace: Any, controller: str, gamma_set: str,
                title: str) -> None:
    stems = sorted({c.stem_m for c in cases})
    cols = min(3, len(stems))
    rows = int(np.ceil(len(stems) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.4 * rows), squeeze=False)
    cam = cfg.cam
    for ax, stem in zip(axes.ravel(), stems, strict=False):
        b = _idx(cases, controller, gamma_set, stem)
        if b is None:
            continue
        p = trace.p_true[:, b]
        ph = trace.phase[:, b]
        rot = ph == int(Phase.ROTATE)
        ax.plot(np.where(rot, p[:, 0], np.nan), np.where(rot, p[:, 1], np.nan), "r-", lw=0.8, label="rotation")
        ax.plot(np.where(~rot, p[:, 0], np.nan), np.where(~rot, p[:, 1], np.nan), "b-", lw=0.8, label="translation")
        tr_idx = np.nonzero(~rot)[0]
        if tr_idx.size:
            picks = tr_idx[np.linspace(0, tr_idx.size - 1, 6).astype(int)]
            for j, k in enumerate(picks):
                a = trace.area_px2[k, b]
                if np.isfinite(a) and np.all(np.isfinite(p[k])):
                    r = np.sqrt(a / np.pi)
                    ax.add_patch(plt.Circle(tuple(p[k]), r, fill=False, color=plt.cm.Blues(0.9 - 0.12 * j), lw=0.8))
        ax.add_patch(plt.Rectangle((0, 0), cam.width, cam.height, fill=False, color="k", lw=1))
        ax.plot(*cam.principal_point, "k+")
        ax.set_xlim(-0.5 * cam.width, 1.5 * cam.width)
        ax.set_ylim(1.5 * cam.height, -0.5 * cam.height)
        ax.set_aspect("equal")
        ax.set_title(f"r = {stem * 1e3:.0f} mm")
        ax.set_xlabel("u (px)")
        ax.set_ylabel("v (px)")
    axes.ravel()[0].legend(fontsize=7, loc="lower left")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def error_plots(path5: Path, path6: Path, cases: list[Any], trace: Any, stem: float,
                bounds: dict[str, float] | None = None) -> None:
    t = trace.t
    sets = [("robust", "paper"), ("robust", "bounding"), ("nonrobust", "paper")]
    labels = ["(a) robust, paper gammas", "(a') robust, bounding gammas", "(b) non-robust"]
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.4), sharey=True)
    for ax, (c, g), lab in zip(axes, sets, labels, strict=True):
        b = _idx(cases, c, g, stem)
        if b is None:
            continue
        for i in range(3):
            ax.plot(t, trace.e_w[:, b, i], lw=0.8, label=f"e_w{i + 1}")
        ax.set_title(lab)
        ax.set_xlabel("t (s)")
    axes[0].set_ylabel("e_w (rad)")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path5, dpi=110)
    plt.close(fig)

    fig, axes = plt.subplots(2, 3, figsize=(13, 5.5), sharex=True)
    for j, ((c, g), lab) in enumerate(zip(sets, labels, strict=True)):
        b = _idx(cases, c, g, stem)
        if b is None:
            continue
        axes[0, j].plot(t, trace.e_v1[:, b, 0], lw=0.6, label="e_v1x")
        axes[0, j].plot(t, trace.e_v1[:, b, 1], lw=0.6, label="e_v1y")
        if bounds is not None:
            for sgn in (-1, 1):
                axes[0, j].axhline(sgn * bounds["e_v1_inf_px"], color="k", ls="--", lw=0.6)
                axes[1, j].axhline(sgn * bounds["e_v2_inf_mm"], color="k", ls="--", lw=0.6)
        axes[0, j].set_title(lab)
        axes[1, j].plot(t, trace.e_v2[:, b] * 1e3, lw=0.8, color="C2", label="e_v2")
        axes[1, j].set_xlabel("t (s)")
    axes[0, 0].set_ylabel("e_v1 (px); dashed: +-e_v1_inf (41)")
    axes[1, 0].set_ylabel("e_v2 (mm)")
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path6, dpi=110)
    plt.close(fig)


def trajectory(path: Path, cases: list[Any], trace: Any, stem: float, gamma_set: str = "bounding") -> None:
    b = _idx(cases, "robust", gamma_set, stem)
    if b is None:
        return
    cam_t = trace.cam_t[:, b] * 1e3
    fr = trace.fruit_b[:, b] * 1e3
    ax_dir = trace.cam_z_axis[:, b]
    rot = trace.phase[:, b] == int(Phase.ROTATE)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
    for ax, (i, j, ni, nj) in zip(axes, [(0, 1, "x", "y"), (0, 2, "x", "z")], strict=True):
        ax.plot(np.where(rot, cam_t[:, i], np.nan), np.where(rot, cam_t[:, j], np.nan), "r-", label="rotation")
        ax.plot(np.where(~rot, cam_t[:, i], np.nan), np.where(~rot, cam_t[:, j], np.nan), "b-", label="translation")
        ax.plot(fr[:, i], fr[:, j], "-", color="orange", lw=0.6, label="fruit")
        for k in np.linspace(0, len(cam_t) - 1, 10).astype(int):
            ax.arrow(cam_t[k, i], cam_t[k, j], 150 * ax_dir[k, i], 150 * ax_dir[k, j], color="g", width=2,
                     head_width=25)
        ax.set_xlabel(f"{ni} (mm)")
        ax.set_ylabel(f"{nj} (mm)")
        ax.set_aspect("equal", adjustable="datalim")
    axes[0].legend(fontsize=7)
    fig.suptitle(f"End-effector (CIH) and fruit, robust controller, {gamma_set} gammas, r = {stem * 1e3:.0f} mm")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def appendix(out: Path, sweeps: list[dict[str, Any]]) -> list[str]:
    names = []
    rob = {s["figure"]: s for s in sweeps}
    pp = np.array(rob["B13"]["principal_point"])
    for key, fname, xl in (("B13", "figB13_depth_uncertainty.png", "gamma_z"),
                           ("B14", "figB14_centroid_uncertainty.png", "gamma_x = gamma_y")):
        d = rob[key]
        x = np.array(d["values"])
        fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
        for z, pts in d["p_true_by_range_m"].items():
            P = np.array(pts)
            axes[0].plot(P[:, 0], P[:, 1], "o-", ms=3, label=f"CIH range to estimate = {float(z) * 1e3:.0f} mm")
            axes[1].plot(x, np.linalg.norm(pp - P, axis=1), "o-", ms=3, label=f"{float(z) * 1e3:.0f} mm")
        w, h = d["image_size"]
        axes[0].add_patch(plt.Rectangle((0, 0), w, h, fill=False, color="k"))
        axes[0].set_xlabel("u (px)")
        axes[0].set_ylabel("v (px)")
        axes[0].invert_yaxis()
        axes[0].legend(fontsize=7)
        axes[1].set_xlabel(xl)
        axes[1].set_ylabel("||p_d - p_true|| (px)")
        fig.tight_layout()
        fig.savefig(out / fname, dpi=110)
        plt.close(fig)
        names.append(fname)
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    for alpha, rows in rob["B15"]["by_alpha"].items():
        for gz in sorted({r["gamma_z"] for r in rows}):
            sel = [r for r in rows if r["gamma_z"] == gz]
            gx = [r["gamma_xy"] for r in sel]
            if alpha == "1.1":
                P = np.array([r["p_true"] for r in sel])
                axes[0].plot(P[:, 0], P[:, 1], "o-", ms=3, label=f"gamma_z = {gz:g}")
            if gz == max(r["gamma_z"] for r in rows):
                axes[1].plot(gx, [r["lateral_mm"] for r in sel], "o-", ms=3, label=f"alpha = {alpha}")
    axes[0].set_xlabel("u (px)")
    axes[0].set_ylabel("v (px)")
    axes[0].invert_yaxis()
    axes[0].legend(fontsize=7)
    axes[1].set_xlabel("gamma_x = gamma_y")
    axes[1].set_ylabel("lateral offset of the true fruit (mm), gamma_z = 1.3")
    axes[1].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "figB15_translation_robustness.png", dpi=110)
    plt.close(fig)
    names.append("figB15_translation_robustness.png")
    return names


def camera_rate(path: Path, runs: list[dict[str, Any]]) -> None:
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6), sharey=True)
    for ax, (c, g) in zip(axes, [("robust", "bounding"), ("robust", "paper"), ("nonrobust", "paper")],
                          strict=True):
        for dc in sorted({r["d_c_mm"] for r in runs}):
            sel = sorted([r for r in runs if r["controller"] == c and r["gamma_set"] == g and r["d_c_mm"] == dc],
                         key=lambda r: r["camera_hz"])
            ax.plot([r["camera_hz"] for r in sel], [r["steady_rms_px"] for r in sel], "o-", label=f"d_c={dc:g} mm")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("camera / controller rate (Hz)")
        ax.set_title(f"{c}, {g} gammas")
    axes[0].set_ylabel("steady RMS image error (px)")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def arm_figure(path: Path, arm: dict[str, Any], principal_point: np.ndarray) -> None:
    traces = arm.get("_traces", {})
    if not traces:
        return
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.6))
    for (controller, world), tr in traces.items():
        n = np.linalg.norm(tr.p_true[:, 0] - principal_point, axis=-1)
        ls = "-" if world == "arm" else "--"
        axes[0].plot(tr.t, n, ls, lw=0.8, label=f"{controller}, {world}")
        axes[1].plot(tr.t, tr.z_true[:, 0] * 1e3, ls, lw=0.8, label=f"{controller}, {world}")
    axes[0].set_yscale("log")
    axes[0].set_ylabel("||p - p_d|| (px)")
    axes[1].set_ylabel("fruit depth in CIH (mm)")
    for ax in axes:
        ax.set_xlabel("t (s)")
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_all(out: Path, cfg: Any, traces: dict[float, tuple[list[Any], Any]], metrics: dict[str, Any]) -> list[str]:
    names: list[str] = []
    hz = max(traces)
    cases, trace = traces[hz]
    stems = sorted({c.stem_m for c in cases})
    fig_stem = 0.4 if any(abs(s - 0.4) < 1e-9 for s in stems) else stems[-1]
    for g in ("paper", "bounding"):
        f = f"fig3_image_robust_{g}.png"
        image_plane(out / f, cfg, cases, trace, "robust", g, f"Robust controller ({g} gammas), {hz:g} Hz")
        names.append(f)
    image_plane(out / "fig4_image_nonrobust.png", cfg, cases, trace, "nonrobust", "paper",
                f"Non-robust controller, {hz:g} Hz")
    names.append("fig4_image_nonrobust.png")
    error_plots(out / "fig5_rotation_error.png", out / "fig6_translation_error.png", cases, trace, fig_stem,
                metrics["bounds"])
    names += ["fig5_rotation_error.png", "fig6_translation_error.png"]
    trajectory(out / "fig7_trajectory.png", cases, trace, fig_stem)
    names.append("fig7_trajectory.png")
    names += appendix(out, metrics["robustness"])
    camera_rate(out / "fig_camera_rate.png", metrics["runs"])
    names.append("fig_camera_rate.png")
    if "arm" in metrics:
        arm_figure(out / "fig_arm_vs_free.png", metrics["arm"], cfg.cam.principal_point)
        names.append("fig_arm_vs_free.png")
        metrics["arm"].pop("_traces", None)
    return names
