"""Section 7 claims of Mehta 2016 checked against the reproduction's metrics (orchestration layer, no I/O)."""

from __future__ import annotations

from typing import Any

from harvest_servo.experiments.contract import Claim, Verdict


def select(runs: list[dict[str, Any]], **kw: Any) -> list[dict[str, Any]]:
    return [r for r in runs if all(r.get(k) == v for k, v in kw.items())]


def fmt(x: Any, nd: int = 2) -> str:
    if x is None:
        return "—"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, float):
        return f"{x:.{nd}f}"
    return str(x)


#: Where the seed makes each claim (keyed by the claim's text up to its first parenthesis or colon).
PAPER_SOURCE = {
    "rotation control brings the fruit into the CIH field of view": "Sect. 7, Figs. 3-4",
    "robust translation regulates the fruit close to the image centre": "Sect. 7, Fig. 3",
    "non-robust control oscillates, worse with larger fruit motion, and worse than robust": "Sect. 7, Figs. 4-6",
    "d_c = 140 mm": "Sect. 7, Figs. 5-6",
    "the robot approaches the fruit only after ||e_v1|| is small": "Sect. 7, Fig. 7",
    "ultimate bound": "Sect. 5, (41)",
    "pick-cycle time is below the bound t_e_w + t_e_v2": "Sect. 6, (51)",
    "Remark 3": "Sect. 6, Remark 3",
    "no high-frequency image feedback needed": "Sects. 1 and 8",
}


def evaluate_claims(m: dict[str, Any]) -> list[Claim]:
    """Each claim of the seed's Section 7 (and Remark 3, Sect. 6) against our runs, per gamma set."""
    runs = m["runs"]
    hz_max = max(r["camera_hz"] for r in runs)
    hz_min = min(r["camera_hz"] for r in runs)
    b = m["bounds"]
    out: list[Claim] = []

    def add(claim: str, gset: str, ok: bool, evidence: str, reason: str = "") -> None:
        out.append(Claim(claim, PAPER_SOURCE[claim.split(" (")[0].split(":")[0]], evidence,
                         Verdict.MATCHED if ok else Verdict.DEVIATES, "" if ok else reason, f"{gset} gammas"))

    for g in ("paper", "bounding"):
        rob = sorted(select(runs, controller="robust", gamma_set=g, camera_hz=hz_max), key=lambda r: r["d_c_mm"])
        non = sorted(select(runs, controller="nonrobust", gamma_set=g, camera_hz=hz_max), key=lambda r: r["d_c_mm"])
        moving = [r for r in rob if r["d_c_mm"] > 0]
        viol = [r for r in moving if r["gamma_p_holds"] is False]
        why = (f"the fruit's image velocity reaches {max(r['max_dp_px_s'] for r in viol):.0f} px/s > gamma_p = "
               f"{viol[0]['gamma_p_px_s']:.0f} px/s, so (38)-(39) do not hold" if viol else
               "see the table: the discrete-time chattering of the robust term at this rate")
        add("rotation control brings the fruit into the CIH field of view", g,
            all(r["t_fov_s"] is not None for r in rob),
            "t_fov = " + ", ".join(fmt(r["t_fov_s"]) for r in rob) + " s")
        add("robust translation regulates the fruit close to the image centre (steady RMS <= 5 px)", g,
            all(r["steady_rms_px"] <= 5.0 for r in rob),
            "steady RMS = " + ", ".join(fmt(r["steady_rms_px"], 1) for r in rob) + " px", why)
        inc = all(non[i + 1]["steady_rms_px"] >= 0.9 * non[i]["steady_rms_px"] for i in range(len(non) - 1))
        worse = all(n_["steady_rms_px"] > r_["steady_rms_px"] for n_, r_ in zip(non, rob, strict=True)
                    if r_["d_c_mm"] > 0)
        add("non-robust control oscillates, worse with larger fruit motion, and worse than robust", g, inc and worse,
            "non-robust steady RMS = " + ", ".join(fmt(r["steady_rms_px"], 1) for r in non) + " px",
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
            "share of the approach made within 20 px of p_d: " + ", ".join(fmt(x) for x in fr),
            "the w ||e_v1||^2 term does not hold the approach back enough while e_v1 is large")
        held = [r for r in moving if r["gamma_p_holds"]]
        add("ultimate bound (41): ||e_v1|| ends within e_v1_inf", g,
            bool(held) and all(r["steady_peak_px"] <= b["e_v1_inf_px"] for r in held),
            f"e_v1_inf = {b['e_v1_inf_px']:.2f} px; steady peak = "
            + ", ".join(fmt(r["steady_peak_px"], 1) for r in moving) + " px",
            "gamma_p does not bound d_p (assumption fails)" if not held else
            "the continuous-time bound is exceeded by the sampled loop (1 px noise and the robust term's chattering "
            "at a finite rate)")
        tc = [r["t_cycle_s"] for r in rob]
        add("pick-cycle time is below the bound t_e_w + t_e_v2 (51)", g,
            all(x is not None and x <= b["cycle_time_bound_s"] for x in tc),
            f"bound {b['cycle_time_bound_s']:.2f} s; measured " + ", ".join(fmt(x) for x in tc) + " s",
            "some runs never settle inside B_b")
        ok_tc = [x for x in tc if x is not None]
        add("Remark 3: the cycle time does not depend on the fruit motion", g,
            len(ok_tc) == len(tc) and (max(ok_tc) - min(ok_tc)) <= 0.25 * (sum(ok_tc) / len(ok_tc)),
            "t_cycle = " + ", ".join(fmt(x) for x in tc) + " s",
            (f"t_cycle spans {min(ok_tc):.2f}-{max(ok_tc):.2f} s across d_c (with bounding gammas the robust terms "
             "grow with the motion and speed the approach up)") if len(ok_tc) == len(tc) and ok_tc else
            "some runs never settle inside B_b")
        slow = sorted(select(runs, controller="robust", gamma_set=g, camera_hz=hz_min), key=lambda r: r["d_c_mm"])
        works_fast = all(f_["reached"] for f_ in rob)
        add(f"no high-frequency image feedback needed ({hz_min:g} Hz as good as {hz_max:g} Hz within 2x)", g,
            works_fast and all(s_["steady_rms_px"] <= 2 * max(f_["steady_rms_px"], 1.0) and s_["reached"]
                               for s_, f_ in zip(slow, rob, strict=True)),
            f"steady RMS at {hz_min:g} Hz: " + ", ".join(fmt(r["steady_rms_px"], 1) for r in slow)
            + f" px; at {hz_max:g} Hz: " + ", ".join(fmt(r["steady_rms_px"], 1) for r in rob) + " px",
            ("with gamma large enough to bound d_p, the robust term's local gain gamma^2/eps is huge: at a low "
             "rate it chatters by about gamma_p / rate pixels per frame") if works_fast else
            "the controller does not regulate the swaying fruit at any rate with these gammas, so the claim is "
            "not supported")
    return out
