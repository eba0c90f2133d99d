"""``harvest-servo analyze citrus-gains | dual-camera-gain``: the gain design of Mehta 2016 Sect. 6 for a requested
pick-cycle time, and the stable / optimal gain intervals of Wang (17)-(20). Units: s, rad, m, px (the library's)."""

from __future__ import annotations

import argparse
import json
import math
from typing import Any

from harvest_servo.analysis.dual_camera_gain import (
    DEFAULT_F_EIH_PX,
    DEFAULT_F_ETH_PX,
    PAPER_Z_EIH_RANGE_M,
    PAPER_Z_ETH_RANGE_M,
)
from harvest_servo.cli.inputs import CliInputError, NumberType, add_number, check_ordered, choices_metavar
from harvest_servo.errors import InfeasibleDesignError

#: parameter of ``design_gains_for_cycle_time`` -> (the flag that sets it, its attribute in the namespace)
CITRUS_FLAGS = {"t_max": ("--cycle-time", "cycle_time"), "e_w0": ("--e-omega0", "e_omega0"),
                "e_v20": ("--e-v2-0", "e_v2_0"), "r_f": ("--r-f", "r_f"), "r_b": ("--r-b", "r_b"),
                "zeta_sq": ("--image-ball", "image_ball"), "rotation_share": ("--rotation-share", "rotation_share")}
_PRESETS = ("simulation", "experiment")
#: a camera depth for the dual-camera gain analysis (m)
DEPTH = NumberType(0.001, 100.0, unit="m")


def _print_json(d: dict[str, Any]) -> None:
    print(json.dumps(d, allow_nan=False))


def _citrus_gains(ns: argparse.Namespace) -> int:
    from harvest_servo.analysis.citrus_bounds import design_gains_for_cycle_time
    from harvest_servo.control.gains import preset

    g = preset(ns.preset)
    try:
        d = design_gains_for_cycle_time(ns.cycle_time, ns.e_omega0, ns.e_v2_0, ns.r_f, ns.r_b, g.eps_w, g.eps_z, g.w,
                                        ns.image_ball**2, g.alpha, rotation_share=ns.rotation_share,
                                        rigorous=not ns.paper_form)
    except InfeasibleDesignError as exc:
        if exc.quantity not in CITRUS_FLAGS:
            raise
        flag, attr = CITRUS_FLAGS[exc.quantity]
        raise CliInputError(f"argument {flag}: {getattr(ns, attr):g} is infeasible: {exc.reason}") from exc
    out: dict[str, Any] = {"k_omega": d.k_w, "k_z": d.k_z, "k_z1": d.k_z1, "k_z2": d.k_z2,
                           "t_rotation_s": d.t_rotation_s, "t_depth_s": d.t_depth_s,
                           "cycle_time_bound_s": d.bound.total_s, "e_omega_inf_rad": d.bound.e_w_inf_rad,
                           "delta_m": d.bound.delta_m, "balls_valid": d.bound.valid}
    bad = [k for k, v in out.items() if isinstance(v, float) and not math.isfinite(v)]
    if bad:  # the design validates its inputs; this would be a bug, not bad input
        raise RuntimeError(f"the gain design returned non-finite {bad}")
    if ns.json:
        _print_json(out)
    else:
        for k, v in out.items():
            print(f"{k:>20}: {v if isinstance(v, bool) else format(v, '.6g')}")
        if not d.bound.valid:
            print("note: with --paper-form the balls are smaller than the ultimate bounds (33)/(48) for these gains, "
                  "so (51) does not guarantee them; drop --paper-form for the rigorous design")
    return 0


def _add_citrus(an: argparse._SubParsersAction) -> argparse.ArgumentParser:
    c = an.add_parser("citrus-gains", help="gains k_omega, k_z for a requested maximum pick-cycle time (Sect. 6)",
                      description="Design the rotation and depth gains so that the cycle-time bound t_e_w + t_e_v2 "
                                  "(Sect. 6, (51)) equals the requested time for the requested balls. Infeasible "
                                  "requests exit with code 2 and say which quantity cannot be met.")
    add_number(c, "--cycle-time", lo=0.0, hi=3600.0, lo_open=True, unit="s", required=True, metavar="S",
               help="requested maximum pick-cycle time (s)")
    add_number(c, "--e-omega0", lo=0.0, hi=math.pi, lo_open=True, unit="rad", default=0.785, metavar="RAD",
               help="initial pointing error ||e_w(0)|| (rad)")
    add_number(c, "--e-v2-0", lo=0.0, hi=100.0, lo_open=True, unit="m", default=2.1, metavar="M",
               help="initial depth error alpha z_hat - z_d (m)")
    add_number(c, "--r-f", lo=0.0, hi=math.pi, lo_open=True, unit="rad", default=0.1, metavar="RAD",
               help="rotation ball radius r_f (rad)")
    add_number(c, "--r-b", lo=0.0, hi=10.0, lo_open=True, unit="m", default=0.01, metavar="M",
               help="depth ball radius r_b (m)")
    add_number(c, "--image-ball", lo=0.0, hi=1e4, lo_open=True, unit="px", default=5.0, metavar="PX",
               help="image error ball bounding ||e_v1|| during the approach (px)")
    add_number(c, "--rotation-share", lo=0.0, hi=1.0, lo_open=True, hi_open=True, default=0.3, metavar="F",
               help="share of the cycle time given to the rotation")
    c.add_argument("--preset", choices=_PRESETS, default="simulation",
                   help="gain preset for eps_w, eps_z, w and alpha: the seed's simulation (55)-(57) or "
                        "experiment (59)-(61)")
    c.add_argument("--paper-form", action="store_true",
                   help="use (51) as printed (drops the constant of (45)) instead of the rigorous bound")
    c.add_argument("--json", action="store_true", help="print JSON instead of a table")
    c.set_defaults(func=_citrus_gains)
    return c


def _dual_camera_gain(ns: argparse.Namespace) -> int:
    from harvest_servo.analysis.dual_camera_gain import analyze_dual_camera_gain

    z_eth = check_ordered("--z-eth", ns.z_eth, DEPTH.interval)
    z_eih = check_ordered("--z-eih", ns.z_eih, DEPTH.interval)
    d = analyze_dual_camera_gain(ns.f_eth, ns.f_eih, z_eth, z_eih).to_dict()
    if ns.json:
        _print_json(d)
    else:
        print(f"stable gain interval  (0, {d['stable'][1]:.4f})")
        print(f"optimal gain interval [{d['optimal'][0]:.4f}, {d['optimal'][1]:.4f}]   (seed: [0.1835, 0.2507])")
        for c in d["cases"]:
            print(f"  {c['label']:28s} z_F={c['z_eth_m']:.3f} z_E={c['z_eih_m']:.3f} m={c['m']:.3f} "
                  f"stable<{c['stable_upper']:.4f} optimal={c['optimal']:.4f}")
    return 0


def add_dual_camera_gain_parser(an: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = an.add_parser("dual-camera-gain", help="stable/optimal gain of the dual-camera IBVS (Wang (17)-(20))",
                      description="Stable and optimal gain intervals of the dual-camera IBVS over a box of ETH and "
                                  "EIH depths (Wang (17)-(20), Fig. 4).")
    add_number(p, "--f-eth", lo=1.0, hi=1e5, unit="px", default=DEFAULT_F_ETH_PX, metavar="PX",
               help="ETH (eye-to-hand) focal length (px)")
    add_number(p, "--f-eih", lo=1.0, hi=1e5, unit="px", default=DEFAULT_F_EIH_PX, metavar="PX",
               help="EIH (eye-in-hand) focal length (px)")
    p.add_argument("--z-eth", type=DEPTH, nargs=2, metavar=("MIN", "MAX"), default=list(PAPER_Z_ETH_RANGE_M),
                   help=f"ETH depth range MIN <= MAX (m); each in {DEPTH.interval}")
    p.add_argument("--z-eih", type=DEPTH, nargs=2, metavar=("MIN", "MAX"), default=list(PAPER_Z_EIH_RANGE_M),
                   help=f"EIH depth range MIN <= MAX (m); each in {DEPTH.interval}")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.set_defaults(func=_dual_camera_gain)
    return p


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    an = sub.add_parser("analyze", help="gain analyses: citrus-gains, dual-camera-gain",
                        description="Gain analyses of the seed papers (no simulation).")
    groups = an.add_subparsers(dest="analysis", metavar="ANALYSIS", required=True)
    _add_citrus(groups)
    add_dual_camera_gain_parser(groups)
    groups.metavar = choices_metavar(groups)
    return an
