"""Markdown report and claim checks of the Mehta 2016 reproduction."""

from __future__ import annotations

from typing import Any


def _sel(runs: list[dict[str, Any]], **kw: Any) -> list[dict[str, Any]]:
    return [r for r in runs if all(r.get(k) == v for k, v in kw.items())]


def _fmt(x: Any, nd: int = 2) -> str:
    if x is None:
        return "—"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, float):
        return f"{x:.{nd}f}"
    return str(x)


def evaluate_claims(m: dict[str, Any]) -> list[dict[str, Any]]:
    """Each claim of the seed's Section 7 (and Remark 3, Sect. 6) against our runs, per gamma set."""
    runs = m["runs"]
    hz_max = max(r["camera_hz"] for r in runs)
    hz_min = min(r["camera_hz"] for r in runs)
    b = m["bounds"]
    out: list[dict[str, Any]] = []

    def add(claim: str, gset: str, ok: bool, evidence: str, reason: str = "") -> None:
        out.append({"claim": claim, "gamma_set": gset, "verdict": "matched" if ok else "deviating",
                    "evidence": evidence, "reason": "" if ok else reason})

    for g in ("paper", "bounding"):
        rob = sorted(_sel(runs, controller="robust", gamma_set=g, camera_hz=hz_max), key=lambda r: r["d_c_mm"])
        non = sorted(_sel(runs, controller="nonrobust", gamma_set=g, camera_hz=hz_max), key=lambda r: r["d_c_mm"])
        moving = [r for r in rob if r["d_c_mm"] > 0]
        viol = [r for r in moving if r["gamma_p_holds"] is False]
        why = (f"the fruit's image velocity reaches {max(r['max_dp_px_s'] for r in viol):.0f} px/s > gamma_p = "
               f"{viol[0]['gamma_p_px_s']:.0f} px/s, so (38)-(39) do not hold" if viol else
               "see the table: the discrete-time chattering of the robust term at this rate")
        add("rotation control brings the fruit into the CIH field of view", g,
            all(r["t_fov_s"] is not None for r in rob),
            "t_fov = " + ", ".join(_fmt(r["t_fov_s"]) for r in rob) + " s")
        add("robust translation regulates the fruit close to the image centre (steady RMS <= 5 px)", g,
            all(r["steady_rms_px"] <= 5.0 for r in rob),
            "steady RMS = " + ", ".join(_fmt(r["steady_rms_px"], 1) for r in rob) + " px", why)
        inc = all(non[i + 1]["steady_rms_px"] >= 0.9 * non[i]["steady_rms_px"] for i in range(len(non) - 1))
        worse = all(n_["steady_rms_px"] > r_["steady_rms_px"] for n_, r_ in zip(non, rob, strict=True)
                    if r_["d_c_mm"] > 0)
        add("non-robust control oscillates, worse with larger fruit motion, and worse than robust", g, inc and worse,
            "non-robust steady RMS = " + ", ".join(_fmt(r["steady_rms_px"], 1) for r in non) + " px",
            "the robust controller is not better here: " + why if not worse else "not monotone in d_c")
        c140 = [r for r in rob if abs(r["d_c_mm"] - 139.4) < 2]
        n140 = [r for r in non if abs(r["d_c_mm"] - 139.4) < 2]
        if c140 and n140:
            add("d_c = 140 mm: robust errors become small, non-robust e_v1 and e_v2 oscillate", g,
                c140[0]["steady_rms_px"] <= 5.0 and n140[0]["steady_rms_px"] >= 3 * c140[0]["steady_rms_px"]
                and n140[0]["steady_depth_rms_mm"] > c140[0]["steady_depth_rms_mm"],
                f"robust {c140[0]['steady_rms_px']:.1f} px / {c140[0]['steady_depth_rms_mm']:.1f} mm, non-robust "
                f"{n140[0]['steady_rms_px']:.1f} px / {n140[0]['steady_depth_rms_mm']:.1f} mm (steady RMS image / "
                "depth error)", why)
        fr = [r["approach_centred_fraction"] for r in rob if r["approach_centred_fraction"] is not None]
        add("the robot approaches the fruit only after ||e_v1|| is small", g, bool(fr) and min(fr) >= 0.8,
            "share of the approach made within 20 px of p_d: " + ", ".join(_fmt(x) for x in fr),
            "the w ||e_v1||^2 term does not hold the approach back enough while e_v1 is large")
        held = [r for r in moving if r["gamma_p_holds"]]
        add("ultimate bound (41): ||e_v1|| ends within e_v1_inf", g,
            bool(held) and all(r["steady_peak_px"] <= b["e_v1_inf_px"] for r in held),
            f"e_v1_inf = {b['e_v1_inf_px']:.2f} px; steady peak = "
            + ", ".join(_fmt(r["steady_peak_px"], 1) for r in moving) + " px",
            "gamma_p does not bound d_p (assumption fails)" if not held else
            "the continuous-time bound is exceeded by the sampled loop (1 px noise and the robust term's chattering "
            "at a finite rate)")
        tc = [r["t_cycle_s"] for r in rob]
        add("pick-cycle time is below the bound t_e_w + t_e_v2 (51)", g,
            all(x is not None and x <= b["cycle_time_bound_s"] for x in tc),
            f"bound {b['cycle_time_bound_s']:.2f} s; measured " + ", ".join(_fmt(x) for x in tc) + " s",
            "some runs never settle inside B_b")
        ok_tc = [x for x in tc if x is not None]
        add("Remark 3: the cycle time does not depend on the fruit motion", g,
            len(ok_tc) == len(tc) and (max(ok_tc) - min(ok_tc)) <= 0.25 * (sum(ok_tc) / len(ok_tc)),
            "t_cycle = " + ", ".join(_fmt(x) for x in tc) + " s",
            (f"t_cycle spans {min(ok_tc):.2f}-{max(ok_tc):.2f} s across d_c (with bounding gammas the robust terms "
             "grow with the motion and speed the approach up)") if len(ok_tc) == len(tc) and ok_tc else
            "some runs never settle inside B_b")
        slow = sorted(_sel(runs, controller="robust", gamma_set=g, camera_hz=hz_min), key=lambda r: r["d_c_mm"])
        add(f"no high-frequency image feedback needed ({hz_min:g} Hz as good as {hz_max:g} Hz within 2x)", g,
            all(s_["steady_rms_px"] <= 2 * max(f_["steady_rms_px"], 1.0) and s_["reached"] == f_["reached"]
                for s_, f_ in zip(slow, rob, strict=True)),
            f"steady RMS at {hz_min:g} Hz: " + ", ".join(_fmt(r["steady_rms_px"], 1) for r in slow) + " px",
            "with gamma large enough to bound d_p, the robust term's local gain gamma^2/eps is huge: at a low "
            "rate it chatters by about gamma_p / rate pixels per frame")
    return out


def render(m: dict[str, Any]) -> str:
    runs = m["runs"]
    cfg = m["config"]
    sup = cfg["supervisor"]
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
             "(`harvest_servo.maths.disturbance_bounds.bounding_gammas`).\n")
    L.append("## Bounds (Sects. 5-6) for the gains (55)-(57)\n")
    L.append("| quantity | value |\n|---|---|")
    for k in ("e_omega_inf_rad", "e_v1_inf_px", "e_v2_inf_mm", "delta_mm", "t_e_omega_s", "t_e_v2_s",
              "cycle_time_bound_s", "cycle_time_bound_rigorous_s", "e_omega0_rad", "e_v2_0_mm"):
        L.append(f"| {k} | {_fmt(b[k], 3)} |")
    L.append("")
    L.append("(51) drops the constant of (45); `cycle_time_bound_rigorous_s` applies the comparison lemma.\n")
    for hz in sorted({r["camera_hz"] for r in runs}, reverse=True):
        L.append(f"## Robust vs non-robust at {hz:g} Hz\n")
        L.append("| d_c (mm) | gammas | controller | gamma_p (px/s) | max d_p (px/s) | steady RMS (px) "
                 "| steady peak (px) | depth RMS (mm) | final depth err (mm) | t_fov (s) | t_depth (s) "
                 "| t_cycle (s) | reached |")
        L.append("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
        for r in sorted(_sel(runs, camera_hz=hz), key=lambda r: (r["d_c_mm"], r["gamma_set"], r["controller"])):
            L.append(f"| {r['d_c_mm']:.0f} | {r['gamma_set']} | {r['controller']} | "
                     f"{_fmt(r['gamma_p_px_s'], 0) if r['controller'] == 'robust' else '—'} | "
                     f"{_fmt(r['max_dp_px_s'], 0)} | {_fmt(r['steady_rms_px'], 1)} | {_fmt(r['steady_peak_px'], 1)} | "
                     f"{_fmt(r['steady_depth_rms_mm'], 1)} | {_fmt(r['final_depth_error_mm'], 1)} | "
                     f"{_fmt(r['t_fov_s'])} | "
                     f"{_fmt(r['t_depth_s'])} | {_fmt(r['t_cycle_s'])} | {_fmt(r['reached'])} |")
        L.append("")
    L.append("## Section 7 claims\n")
    L.append("| claim | gammas | verdict | evidence | reason |\n|---|---|---|---|---|")
    for c in m["claims"]:
        L.append(f"| {c['claim']} | {c['gamma_set']} | **{c['verdict']}** | {c['evidence']} | {c['reason']} |")
    L.append("")
    gd = m.get("gain_design")
    if gd:
        L.append("## Gain design for a requested cycle time (inverse of Sect. 6)\n")
        L.append(f"Balls: r_f = {gd['r_f_rad']} rad, r_b = {gd['r_b_mm']} mm, image ball {gd['image_ball_px']} px; "
                 f"checked on the d_c = {gd['d_c_mm']} mm sway with bounding gammas at 1 kHz.\n")
        L.append("| requested (s) | k_omega | k_z | bound (s) | simulated (s) | within |\n|---|---|---|---|---|---|")
        for c in gd["cases"]:
            L.append(f"| {c['requested_cycle_time_s']:g} | {c['k_omega']:.3f} | {c['k_z']:.3f} | "
                     f"{c['bound_total_s']:.2f} | {_fmt(c['simulated_cycle_time_s'])} | {_fmt(c['within_request'])} |")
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
            L.append(f"| {r['controller']} | {r['world']} | {_fmt(r['steady_rms_px'], 1)} | {_fmt(r['t_depth_s'])} | "
                     f"{_fmt(r['reached'])} | {_fmt(r['max_speed_m_s'])} | {_fmt(r.get('velocity_limited_fraction'))} "
                     f"| {_fmt(r.get('position_limit_fraction'))} | {_fmt(r.get('near_singular_fraction'))} | "
                     f"{_fmt(r.get('peak_joint_speed_ratio'))} |")
        L.append("")
    L.append("## Figures\n")
    for f in m.get("figures", []):
        L.append(f"![{f}]({f})")
    L.append("")
    return "\n".join(L)


def render_demo(res: dict[str, Any]) -> str:
    L = [f"# harvest-servo demo: Mehta 2016, d_c = {res['d_c_mm']:.0f} mm, {res['camera_hz']:g} Hz\n",
         "| controller | gammas | gamma_p (px/s) | max d_p (px/s) | steady RMS (px) | steady peak (px) | t_fov (s) "
         "| t_depth (s) | reached |", "|---|---|---|---|---|---|---|---|---|"]
    for r in res["runs"]:
        L.append(f"| {r['controller']} | {r['gamma_set']} | {_fmt(r['gamma_p_px_s'], 0)} | {_fmt(r['max_dp_px_s'], 0)} "
                 f"| {_fmt(r['steady_rms_px'], 2)} | {_fmt(r['steady_peak_px'], 1)} | {_fmt(r['t_fov_s'])} | "
                 f"{_fmt(r['t_depth_s'])} | {_fmt(r['reached'])} |")
    b = res["bounds"]
    L.append(f"\nUltimate bounds: e_omega_inf = {b['e_omega_inf_rad']:.3f} rad, e_v1_inf = {b['e_v1_inf_px']:.2f} px, "
             f"e_v2_inf = {b['e_v2_inf_mm']:.2f} mm; cycle-time bound {b['cycle_time_bound_s']:.2f} s.\n")
    L += [f"![{f}]({f})" for f in res["figures"]]
    return "\n".join(L) + "\n"
