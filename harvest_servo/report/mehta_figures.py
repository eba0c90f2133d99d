"""Figures of the Mehta 2016 reproduction (PNG, matplotlib Agg): equivalents of Figs. 3-7 and B.13-B.15, the
camera-rate study and the arm comparison.

Every axis shows what its caption claims: the ultimate-bound balls of (33), (41), (47) are drawn as shaded bands
on axes whose scale makes them visible (symlog for the image and depth errors, which start at 150 px and 2 m),
every drawn marker and arrow kind has a legend entry, and log axes carry plain tick labels.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from harvest_servo.report.plotting import legend, plain_log_axis, power_of_ten_at_least, proxy, save, symlog_y
from harvest_servo.stages.records import Phase
from harvest_servo.worlds.fruit_motion import PendulumSway


def _idx(cases: list[Any], controller: str, gamma_set: str, stem: float) -> int | None:
    for i, c in enumerate(cases):
        if c.controller == controller and c.gamma_set == gamma_set and abs(c.stem_m - stem) < 1e-9:
            return i
    return None


def d_c_mm(stem_m: float) -> float:
    """``d_c`` of the seed's sway for stem length ``stem_m``, rounded as the metrics round it."""
    return round(float(PendulumSway(stem_m).sweep()) * 1e3, 1)


def _stem_title(stem: float) -> str:
    return f"r = {stem * 1e3:.0f} mm (d_c = {d_c_mm(stem):.0f} mm)"


def image_plane(path: Path, cfg: Any, cases: list[Any], trace: Any, controller: str, gamma_set: str,
                title: str) -> None:
    """Fig. 3/4: the true fruit's image path (rotation red, translation blue) and its silhouette at six instants
    of the translation, per stem length."""
    stems = sorted({c.stem_m for c in cases})
    cols = min(3, len(stems))
    rows = int(np.ceil(len(stems) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(4.4 * cols, 3.7 * rows), squeeze=False)
    cam = cfg.cam
    for ax in axes.ravel()[len(stems):]:
        ax.set_visible(False)
    first = None
    extra: list[Any] = []
    for ax, stem in zip(axes.ravel(), stems, strict=False):
        b = _idx(cases, controller, gamma_set, stem)
        if b is None:
            ax.set_visible(False)
            continue
        first = ax if first is None else first
        p = trace.p_true[:, b]
        ph = trace.phase[:, b]
        rot = ph == int(Phase.ROTATE)
        ax.plot(np.where(rot, p[:, 0], np.nan), np.where(rot, p[:, 1], np.nan), "r-", lw=0.8,
                label="fruit image, rotation phase")
        ax.plot(np.where(~rot, p[:, 0], np.nan), np.where(~rot, p[:, 1], np.nan), "b-", lw=0.8,
                label="fruit image, translation phase")
        tr_idx = np.nonzero(~rot)[0]
        n_circles = 0
        if tr_idx.size:
            picks = tr_idx[np.linspace(0, tr_idx.size - 1, 6).astype(int)]
            for j, k in enumerate(picks):
                a = trace.area_px2[k, b]
                if np.isfinite(a) and np.all(np.isfinite(p[k])):
                    r = np.sqrt(a / np.pi)
                    ax.add_patch(plt.Circle(tuple(p[k]), r, fill=False, color=plt.cm.Blues(0.95 - 0.1 * j), lw=0.8))
                    n_circles += 1
        ax.add_patch(plt.Rectangle((0, 0), cam.width, cam.height, fill=False, color="k", lw=1))
        if first is ax:
            extra = [proxy(f"CIH image ({cam.width} x {cam.height} px)", marker="s", mfc="none", color="k", ms=7)]
            if n_circles:
                extra.append(proxy(f"fruit silhouette (equal-area circle) at {n_circles} instants of the "
                                   "translation, dark = early", marker="o", mfc="none", color=plt.cm.Blues(0.8),
                                   ms=7))
        ax.plot(*cam.principal_point, "k+", ms=9, label="p_d (principal point)")
        ax.set_xlim(-0.5 * cam.width, 1.5 * cam.width)
        ax.set_ylim(1.5 * cam.height, -0.5 * cam.height)
        ax.set_aspect("equal")
        ax.set_title(_stem_title(stem), fontsize=10)
        ax.set_xlabel("u (px)")
        ax.set_ylabel("v (px)")
    if first is not None:
        legend(first, extra, fig=fig, loc="upper center", bbox_to_anchor=(0.5, 0.0), ncol=2 if cols > 1 else 1,
               fontsize=7)
    fig.suptitle(title)
    save(fig, path)


_SETS = [("robust", "paper"), ("robust", "bounding"), ("nonrobust", "paper")]
_SET_LABELS = ["(a) robust, paper gammas", "(a') robust, bounding gammas", "(b) non-robust"]


def error_plots(path5: Path, path6: Path, cases: list[Any], trace: Any, stem: float,
                bounds: dict[str, Any] | None = None) -> None:
    """Fig. 5 (rotation error e_w with the ball e_w_inf of (33)) and Fig. 6 (image error e_v1 and depth error
    e_v2 with the balls of (41) and (47), on symlog axes so that a 2 px / 2 mm ball and a 150 px / 2 m start are
    both visible)."""
    t = trace.t
    b = bounds or {}
    ew_inf, ev1_inf, ev2_inf = b.get("e_omega_inf_rad"), b.get("e_v1_inf_px"), b.get("e_v2_inf_mm")
    fig, axes = plt.subplots(1, 3, figsize=(14.5, 3.6), sharey=True)
    for ax, (c, g), lab in zip(axes, _SETS, _SET_LABELS, strict=True):
        k = _idx(cases, c, g, stem)
        ax.set_title(lab)
        ax.set_xlabel("t (s)")
        if k is None:
            ax.text(0.5, 0.5, "not run", transform=ax.transAxes, ha="center")
            continue
        for i in range(3):
            ax.plot(t, trace.e_w[:, k, i], lw=0.8, label=f"e_w{i + 1}")
        if ew_inf is not None:
            ax.axhspan(-ew_inf, ew_inf, color="0.85", zorder=0, label=f"+-e_w_inf = {ew_inf:.2f} rad (33)")
    axes[0].set_ylabel("e_w (rad)")
    legend(axes[-1], loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.suptitle(f"Rotation error, {_stem_title(stem)}")
    save(fig, path5)

    fig, axes = plt.subplots(2, 3, figsize=(14.5, 6.2), sharex=True)
    th1 = power_of_ten_at_least(2 * ev1_inf) if ev1_inf else 5.0
    th2 = power_of_ten_at_least(2 * ev2_inf) if ev2_inf else 5.0
    for j, ((c, g), lab) in enumerate(zip(_SETS, _SET_LABELS, strict=True)):
        a1, a2 = axes[0, j], axes[1, j]
        a1.set_title(lab)
        a2.set_xlabel("t (s)")
        k = _idx(cases, c, g, stem)
        if k is None:
            for a in (a1, a2):
                a.text(0.5, 0.5, "not run", transform=a.transAxes, ha="center")
            continue
        a1.plot(t, trace.e_v1[:, k, 0], lw=0.6, label="e_v1x")
        a1.plot(t, trace.e_v1[:, k, 1], lw=0.6, label="e_v1y")
        a2.plot(t, trace.e_v2[:, k] * 1e3, lw=0.8, color="C2", label="e_v2")
        if ev1_inf is not None:
            a1.axhspan(-ev1_inf, ev1_inf, color="0.8", zorder=0, label=f"+-e_v1_inf = {ev1_inf:.1f} px (41)")
        if ev2_inf is not None:
            a2.axhspan(-ev2_inf, ev2_inf, color="0.8", zorder=0, label=f"+-e_v2_inf = {ev2_inf:.1f} mm (47)")
        symlog_y(a1, th1)
        symlog_y(a2, th2)
        for a in (a1, a2):
            a.axhline(0.0, color="k", lw=0.4)
            a.grid(True, axis="y", lw=0.3, alpha=0.6)
    axes[0, 0].set_ylabel(f"e_v1 (px)\nsymlog, linear within +-{th1:g}")
    axes[1, 0].set_ylabel(f"e_v2 (mm)\nsymlog, linear within +-{th2:g}")
    legend(axes[0, -1], loc="upper left", bbox_to_anchor=(1.01, 1.0))
    legend(axes[1, -1], loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.suptitle(f"Translation errors, {_stem_title(stem)}")
    save(fig, path6)


def trajectory(path: Path, cases: list[Any], trace: Any, stem: float, gamma_set: str = "bounding") -> bool:
    """Fig. 7: the CIH (end-effector camera) path and the fruit path, with the optical axis at ten instants.
    Returns False (and writes nothing) if that case was not run."""
    b = _idx(cases, "robust", gamma_set, stem)
    if b is None:
        return False
    cam_t = trace.cam_t[:, b] * 1e3
    fr = trace.fruit_b[:, b] * 1e3
    ax_dir = trace.cam_z_axis[:, b]
    rot = trace.phase[:, b] == int(Phase.ROTATE)
    fig, axes = plt.subplots(1, 2, figsize=(12, 5.6), gridspec_kw={"width_ratios": [1.7, 0.8]})
    picks = np.linspace(0, len(cam_t) - 1, 10).astype(int)
    for ax, (i, j, ni, nj) in zip(axes, [(0, 1, "x", "y"), (0, 2, "x", "z")], strict=True):
        pts = np.concatenate([cam_t[:, [i, j]], fr[:, [i, j]]])
        span = float(np.max(np.ptp(pts, axis=0)))
        ax.plot(np.where(rot, cam_t[:, i], np.nan), np.where(rot, cam_t[:, j], np.nan), "r-", lw=1.2,
                label="CIH, rotation phase")
        ax.plot(np.where(~rot, cam_t[:, i], np.nan), np.where(~rot, cam_t[:, j], np.nan), "b-", lw=1.0,
                label="CIH, translation phase")
        ax.plot(cam_t[0, i], cam_t[0, j], "ko", ms=5, mfc="none", label="CIH start (rotates in place)"
                if not np.any(np.ptp(cam_t[rot][:, [i, j]], axis=0) > 1e-3 * span) else "CIH start")
        ax.plot(fr[:, i], fr[:, j], "-", color="orange", lw=1.2, label="fruit (swaying)")
        L = 0.08 * span
        ax.quiver(cam_t[picks, i], cam_t[picks, j], L * ax_dir[picks, i], L * ax_dir[picks, j], angles="xy",
                  scale_units="xy", scale=1.0, color="g", width=0.004, label="optical axis (CIH z), 10 instants")
        ax.set_xlabel(f"{ni} (mm)")
        ax.set_ylabel(f"{nj} (mm)")
        ax.set_aspect("equal", adjustable="box")
        ax.grid(True, lw=0.3, alpha=0.6)
    legend(axes[0], loc="upper left")
    fig.suptitle(f"End-effector camera (CIH) and fruit in the base frame, robust controller, {gamma_set} gammas, "
                 f"{_stem_title(stem)}", fontsize=10)
    save(fig, path)
    return True


_MARKERS = [("o", "-", 6), ("s", "--", 4.5), ("^", ":", 3)]


def appendix(out: Path, sweeps: list[dict[str, Any]]) -> list[str]:
    """B.13-B.15: where the true fruit lands in the CIH image for biased fixed-camera estimates."""
    names = []
    rob = {s["figure"]: s for s in sweeps}
    pp = np.array(rob["B13"]["principal_point"])
    for key, fname, xl, what in (
            ("B13", "figB13_depth_uncertainty.png", "gamma_z", "depth-estimate uncertainty"),
            ("B14", "figB14_centroid_uncertainty.png", "gamma_x = gamma_y", "centroid-estimate uncertainty")):
        d = rob[key]
        x = np.array(d["values"])
        fig, axes = plt.subplots(1, 2, figsize=(10.5, 4.0))
        w, h = d["image_size"]
        n_out = 0
        for z, pts in d["p_true_by_range_m"].items():
            P = np.array(pts)
            axes[0].plot(P[:, 0], P[:, 1], "o-", ms=3, label=f"{float(z) * 1e3:.0f} mm")
            axes[1].plot(x, np.linalg.norm(pp - P, axis=1), "o-", ms=3, label=f"{float(z) * 1e3:.0f} mm")
            n_out += int(np.sum((P[:, 0] < -w) | (P[:, 0] > 2 * w) | (P[:, 1] < -h) | (P[:, 1] > 2 * h)))
        axes[0].add_patch(plt.Rectangle((0, 0), w, h, fill=False, color="k"))
        axes[0].plot(*pp, "k+", ms=9)
        axes[0].set_xlabel("u (px)")
        axes[0].set_ylabel("v (px)")
        axes[0].set_xlim(-w, 2 * w)
        axes[0].set_ylim(2 * h, -h)
        axes[0].set_aspect("equal")
        if n_out:
            axes[0].text(0.02, 0.02, f"{n_out} points lie outside this window (see the right panel)",
                         transform=axes[0].transAxes, fontsize=7, color="0.3")
        axes[0].set_title("true fruit in the CIH image after rotation", fontsize=10)
        legend(axes[0], [proxy(f"CIH image ({w} x {h} px)", color="k", marker="s", mfc="none", ms=7),
                         proxy("p_d (principal point)", color="k", marker="+", ms=9)], loc="best")
        axes[1].set_xlabel(xl)
        axes[1].set_ylabel("||p_d - p_true|| (px)")
        if axes[1].get_ylim()[1] > 20 * max(w, h):
            axes[1].set_yscale("log")
            plain_log_axis(axes[1].yaxis)
        axes[1].set_title(f"distance from p_d vs {xl}", fontsize=10)
        legend(axes[1], title="CIH range to estimate", title_fontsize=7)
        fig.suptitle(f"Appendix {key[0]}.{key[1:]}: {what}", fontsize=11)
        save(fig, out / fname)
        names.append(fname)
    d15 = rob["B15"]
    fig, axes = plt.subplots(1, 2, figsize=(10.5, 4.0))
    gz_max = None
    left_curves: list[np.ndarray] = []
    for alpha, rows in d15["by_alpha"].items():
        gzs = sorted({r["gamma_z"] for r in rows})
        gz_max = max(gzs)
        for (mk, ls, ms), gz in zip(_MARKERS * 3, gzs, strict=False):
            sel = [r for r in rows if r["gamma_z"] == gz]
            gx = [r["gamma_xy"] for r in sel]
            if alpha == "1.1":
                P = np.array([r["p_true"] for r in sel])
                axes[0].plot(P[:, 0], P[:, 1], marker=mk, ls=ls, ms=ms, label=f"gamma_z = {gz:g}")
                left_curves.append(P)
                if len(left_curves) == 1:
                    _label_ends(axes[0], P, np.array(gx), "gamma_xy")
            if gz == gz_max:
                axes[1].plot(gx, [r["lateral_mm"] for r in sel], "o-", ms=3, label=f"alpha = {alpha}")
    axes[0].plot(*pp, "k+", ms=9, label="p_d (principal point)")
    axes[0].set_xlabel("u (px)")
    axes[0].set_ylabel("v (px)")
    axes[0].invert_yaxis()
    same = len(left_curves) > 1 and all(np.max(np.abs(c - left_curves[0])) < 0.5 for c in left_curves[1:])
    axes[0].set_title("true fruit in the image after translation, alpha = 1.1"
                      + ("\n(the gamma_z curves coincide within 0.5 px)" if same else ""), fontsize=9)
    legend(axes[0])
    axes[1].set_xlabel("gamma_x = gamma_y")
    axes[1].set_ylabel("lateral offset of the true fruit (mm)")
    axes[1].set_title(f"lateral offset at gamma_z = {gz_max:g}", fontsize=10)
    legend(axes[1])
    fig.suptitle("Appendix B.15: translation robustness", fontsize=11)
    save(fig, out / "figB15_translation_robustness.png")
    names.append("figB15_translation_robustness.png")
    return names


def _label_ends(ax: Any, P: np.ndarray, values: np.ndarray, name: str) -> None:
    """Name the swept parameter at both ends of a curve of image points."""
    for k in (0, len(P) - 1):
        ax.annotate(f"{name} = {values[k]:g}", P[k], textcoords="offset points", xytext=(6, -10 if k else 6),
                    fontsize=7, color="0.25")


def camera_rate(path: Path, runs: list[dict[str, Any]]) -> None:
    """Steady RMS image error against the camera (= controller) rate, per gamma set and d_c."""
    rates = sorted({r["camera_hz"] for r in runs})
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8), sharey=True)
    for ax, (c, g) in zip(axes, [("robust", "bounding"), ("robust", "paper"), ("nonrobust", "paper")],
                          strict=True):
        for dc in sorted({r["d_c_mm"] for r in runs}):
            sel = sorted([r for r in runs if r["controller"] == c and r["gamma_set"] == g and r["d_c_mm"] == dc],
                         key=lambda r: r["camera_hz"])
            if sel:
                ax.plot([r["camera_hz"] for r in sel], [r["steady_rms_px"] for r in sel], "o-",
                        label=f"d_c = {dc:.0f} mm")
        ax.axhline(5.0, color="k", ls=":", lw=0.8, label="5 px (threshold of the Sect. 7 claim)")
        ax.set_xscale("log")
        ax.set_yscale("log")
        plain_log_axis(ax.xaxis, rates)
        plain_log_axis(ax.yaxis)
        ax.grid(True, which="both", lw=0.3, alpha=0.6)
        ax.set_xlabel("camera / controller rate (Hz)")
        ax.set_title("non-robust" if c == "nonrobust" else f"{c}, {g} gammas")
    axes[0].set_ylabel("steady RMS image error (px)")
    legend(axes[0])
    save(fig, path)


def arm_figure(path: Path, arm_traces: dict[tuple[str, str], Any], principal_point: np.ndarray,
               z_d_m: float | None = None) -> bool:
    """The Panda-like arm against the free-flying camera: image error and fruit depth. False if no traces."""
    if not arm_traces:
        return False
    fig, axes = plt.subplots(1, 2, figsize=(11.5, 3.8))
    colors: dict[str, str] = {}
    for (controller, world), tr in sorted(arm_traces.items()):
        col = colors.setdefault(controller, f"C{len(colors)}")
        n = np.linalg.norm(tr.p_true[:, 0] - principal_point, axis=-1)
        style = {"ls": "-", "lw": 0.8} if world == "arm" else {"ls": "--", "lw": 1.6, "alpha": 0.55}
        lab = f"{controller}, {'7-DOF arm' if world == 'arm' else 'free-flying camera'}"
        axes[0].plot(tr.t, n, color=col, label=lab, **style)
        axes[1].plot(tr.t, tr.z_true[:, 0] * 1e3, color=col, label=lab, **style)
    axes[0].set_yscale("log")
    plain_log_axis(axes[0].yaxis)
    axes[0].set_ylabel("||p - p_d|| (px)")
    axes[0].set_title("image error")
    if z_d_m is not None:
        axes[1].axhline(z_d_m * 1e3, color="k", lw=0.6, ls=":", label=f"z_d = {z_d_m * 1e3:.0f} mm")
    axes[1].set_ylabel("fruit depth in CIH (mm)")
    axes[1].set_title("depth (approach)")
    for ax in axes:
        ax.set_xlabel("t (s)")
        ax.grid(True, which="both", lw=0.3, alpha=0.6)
    legend(axes[0], loc="lower left")
    legend(axes[1], loc="upper right")
    fig.suptitle("Arm vs free-flying camera (same noise draws; dashed: free-flying)", fontsize=10)
    save(fig, path)
    return True


def write_all(out: Path, cfg: Any, traces: dict[float, tuple[list[Any], Any]], metrics: dict[str, Any],
              arm_traces: dict[tuple[str, str], Any] | None = None) -> list[str]:
    """Every figure of the reproduction into ``out``; returns the file names written."""
    out = Path(out)
    names: list[str] = []
    hz = max(traces)
    cases, trace = traces[hz]
    stems = sorted({c.stem_m for c in cases})
    fig_stem = 0.4 if any(abs(s - 0.4) < 1e-9 for s in stems) else stems[-1]
    for g in ("paper", "bounding"):
        f = f"fig3_image_robust_{g}.png"
        image_plane(out / f, cfg, cases, trace, "robust", g, f"Fig. 3: robust controller ({g} gammas), {hz:g} Hz")
        names.append(f)
    image_plane(out / "fig4_image_nonrobust.png", cfg, cases, trace, "nonrobust", "paper",
                f"Fig. 4: non-robust controller, {hz:g} Hz")
    names.append("fig4_image_nonrobust.png")
    error_plots(out / "fig5_rotation_error.png", out / "fig6_translation_error.png", cases, trace, fig_stem,
                metrics["bounds"])
    names += ["fig5_rotation_error.png", "fig6_translation_error.png"]
    if trajectory(out / "fig7_trajectory.png", cases, trace, fig_stem):
        names.append("fig7_trajectory.png")
    names += appendix(out, metrics["robustness"])
    camera_rate(out / "fig_camera_rate.png", metrics["runs"])
    names.append("fig_camera_rate.png")
    if arm_traces and arm_figure(out / "fig_arm_vs_free.png", arm_traces, cfg.cam.principal_point, cfg.z_d):
        names.append("fig_arm_vs_free.png")
    return names


__all__ = ["appendix", "arm_figure", "camera_rate", "d_c_mm", "error_plots", "image_plane", "trajectory",
           "write_all"]
