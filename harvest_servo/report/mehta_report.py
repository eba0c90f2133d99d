"""Markdown reports of the Mehta 2016 reproduction and of the d_c = 140 mm demo (from JSON-able metrics, so a
report can be regenerated from a saved ``metrics.json``)."""

from __future__ import annotations

from typing import Any

from harvest_servo.experiments.contract import Claim
from harvest_servo.experiments.mehta2016.claims import fmt, select
from harvest_servo.report.markdown import claims_table, figure_links


def render(m: dict[str, Any], claims: list[Claim], figures: list[str]) -> str:
    """report.md: set-up, bounds, the run tables, the claims (paper vs ours, verdict, reason), gain design, arm."""
    runs = m["runs"]
    cfg = m["config"]
    sup = cfg["switching"]
    b = m["bounds"]
    L: list[str] = []
    L.append("# Reproduction: Mehta, MacKunis, Burks 2016 — robust visual servo with fruit motion\n")
    L.append(f"Seed {m['seed']}{' (quick mode)' if m['quick'] else ''}; wall time {m.get('wall_time_s', 0):.1f} s.\n")
    L.append("## Set-up and the values the seed leaves open\n")
    L.append(f"- CIH intrinsics A of (58), image 320 x 240 px (our choice); fruit 76 x 72 mm citrus; "
             f"pixel noise {cfg['pixel_noise_px']} px (1 sigma).")
    L.append(f"- z_d = {sup['z_d'] * 1e3:.0f} mm (desired fruit depth); the IR switch fires at z <= z_d within one "
             "fruit radius of the optical axis; the run keeps servoing afterwards (steady = last "
             f"{cfg['steady_window_s']:g} s of a {cfg['duration_s']:g} s run).")
    L.append(f"- Translation starts when the fruit is {sup['fov_margin_px']:g} px inside the CIH image and "
             f"||e_w|| <= {sup['rotation_tolerance']:g} rad; controller period = camera period; physics step "
             f"{cfg['dt'] * 1e3:.3f} ms.")
    L.append("- Sway (53)-(54): amplitude read as 10 degrees, so d_c = 2 r sin 10deg (34.7 ... 208 mm). "
             "Gains (55)-(57) read in mm and px (w = 0.5 mm/(s px^2), gamma_d = 10 mm/s, eps_z = 10 mm^2/s).")
    L.append("- `bounding` gammas: from the fruit's maximum speed along the approach "
             "(`harvest_servo.analysis.disturbance_bounds.bounding_gammas`). The non-robust law has no gamma: one "
             "run per case is listed under both gamma sets.\n")
    L.append("## Bounds (Sects. 5-6) for the gains (55)-(57)\n")
    L.append("| quantity | value |\n|---|---|")
    for k in ("e_omega_inf_rad", "e_v1_inf_px", "e_v2_inf_mm", "delta_mm", "t_e_omega_s", "t_e_v2_s",
              "cycle_time_bound_s", "cycle_time_bound_rigorous_s", "e_omega0_rad", "e_v2_0_mm"):
        L.append(f"| {k} | {fmt(b[k], 3)} |")
    L.append("")
    L.append("(51) drops the constant of (45); `cycle_time_bound_rigorous_s` applies the comparison lemma.\n")
    for hz in sorted({r["camera_hz"] for r in runs}, reverse=True):
        L.append(f"## Robust vs non-robust at {hz:g} Hz\n")
        L.append("| d_c (mm) | gammas | controller | gamma_p (px/s) | max d_p (px/s) | steady RMS (px) "
                 "| steady peak (px) | depth RMS (mm) | final depth err (mm) | t_fov (s) | t_depth (s) "
                 "| t_cycle (s) | reached |")
        L.append("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
        for r in sorted(select(runs, camera_hz=hz), key=lambda r: (r["d_c_mm"], r["gamma_set"], r["controller"])):
            L.append(f"| {r['d_c_mm']:.0f} | {r['gamma_set']} | {r['controller']} | "
                     f"{fmt(r['gamma_p_px_s'], 0) if r['controller'] == 'robust' else '—'} | "
                     f"{fmt(r['max_dp_px_s'], 0)} | {fmt(r['steady_rms_px'], 1)} | {fmt(r['steady_peak_px'], 1)} | "
                     f"{fmt(r['steady_depth_rms_mm'], 1)} | {fmt(r['final_depth_error_mm'], 1)} | "
                     f"{fmt(r['t_fov_s'])} | "
                     f"{fmt(r['t_depth_s'])} | {fmt(r['t_cycle_s'])} | {fmt(r['reached'])} |")
        L.append("")
    L.append("## Section 7 claims\n")
    L += claims_table(claims)
    L.append("")
    gd = m.get("gain_design")
    if gd:
        L.append("## Gain design for a requested cycle time (inverse of Sect. 6)\n")
        L.append(f"Balls: r_f = {gd['r_f_rad']} rad, r_b = {gd['r_b_mm']} mm, image ball {gd['image_ball_px']} px; "
                 f"checked on the d_c = {gd['d_c_mm']} mm sway with bounding gammas at 1 kHz.\n")
        L.append("| requested (s) | k_omega | k_z | bound (s) | simulated (s) | within |\n|---|---|---|---|---|---|")
        for c in gd["cases"]:
            L.append(f"| {c['requested_cycle_time_s']:g} | {c['k_omega']:.3f} | {c['k_z']:.3f} | "
                     f"{c['bound_total_s']:.2f} | {fmt(c['simulated_cycle_time_s'])} | {fmt(c['within_request'])} |")
        L.append("")
    arm = m.get("arm")
    if arm:
        L.append("## 7-DOF arm (Panda-like) vs free-flying camera\n")
        L.append(f"Scene scaled into the Panda workspace: fruit at {arm['scene']['fruit_m']} m, d_c = "
                 f"{arm['scene']['d_c_mm']} mm, bounding gammas, 1 kHz.\n")
        L.append("| controller | world | steady RMS (px) | t_depth (s) | reached | max |v| (m/s) | velocity-limited "
                 "| at position limit | near singular | peak qdot/qdot_max |")
        L.append("|---|---|---|---|---|---|---|---|---|---|")
        for r in arm["runs"]:
            L.append(f"| {r['controller']} | {r['world']} | {fmt(r['steady_rms_px'], 1)} | {fmt(r['t_depth_s'])} | "
                     f"{fmt(r['reached'])} | {fmt(r['max_speed_m_s'])} | {fmt(r.get('velocity_limited_fraction'))} "
                     f"| {fmt(r.get('position_limit_fraction'))} | {fmt(r.get('near_singular_fraction'))} | "
                     f"{fmt(r.get('peak_joint_speed_ratio'))} |")
        L.append("")
    L.append("## Figures\n")
    L += figure_links(figures)
    L.append("")
    return "\n".join(L)


def render_demo(res: dict[str, Any], figures: list[str]) -> str:
    L = [f"# harvest-servo demo: Mehta 2016, d_c = {res['d_c_mm']:.0f} mm, {res['camera_hz']:g} Hz\n",
         "| controller | gammas | gamma_p (px/s) | max d_p (px/s) | steady RMS (px) | steady peak (px) | t_fov (s) "
         "| t_depth (s) | reached |", "|---|---|---|---|---|---|---|---|---|"]
    for r in res["runs"]:
        gamma_p = fmt(r["gamma_p_px_s"], 0) if r["controller"] == "robust" else "—"
        L.append(f"| {r['controller']} | {r['gamma_set']} | {gamma_p} | {fmt(r['max_dp_px_s'], 0)} "
                 f"| {fmt(r['steady_rms_px'], 2)} | {fmt(r['steady_peak_px'], 1)} | {fmt(r['t_fov_s'])} | "
                 f"{fmt(r['t_depth_s'])} | {fmt(r['reached'])} |")
    b = res["bounds"]
    L.append(f"\nUltimate bounds: e_omega_inf = {b['e_omega_inf_rad']:.3f} rad, e_v1_inf = {b['e_v1_inf_px']:.2f} px, "
             f"e_v2_inf = {b['e_v2_inf_mm']:.2f} mm; cycle-time bound {b['cycle_time_bound_s']:.2f} s.\n")
    L += figure_links(figures)
    return "\n".join(L) + "\n"
