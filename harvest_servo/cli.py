"""Command line: ``harvest-servo demo | reproduce {mehta2016, wang} | analyze {citrus-gains, dual-camera-gain}``."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from harvest_servo.errors import HarvestServoError


def _demo(args: argparse.Namespace) -> int:
    from harvest_servo.report.mehta_output import demo

    res = demo(Path(args.out), seed=args.seed, progress=not args.no_progress)
    print(f"Mehta 2016, d_c = {res['d_c_mm']:.0f} mm, {res['camera_hz']:g} Hz camera, seed {args.seed}")
    hdr = (f"{'controller':<10} {'gammas':<9} {'steady RMS px':>13} {'peak px':>8} {'t_fov s':>8} {'t_depth s':>9} "
           f"{'reached':>8}")
    print(hdr)
    print("-" * len(hdr))
    for r in res["runs"]:
        t_depth = "—" if r["t_depth_s"] is None else f"{r['t_depth_s']:.2f}"
        t_fov = "—" if r["t_fov_s"] is None else f"{r['t_fov_s']:.2f}"
        print(f"{r['controller']:<10} {r['gamma_set']:<9} {r['steady_rms_px']:>13.2f} {r['steady_peak_px']:>8.1f} "
              f"{t_fov:>8} {t_depth:>9} {r['reached']!s:>8}")
    print(f"figures and report in {args.out}/")
    return 0


def _reproduce_mehta(args: argparse.Namespace) -> int:
    from harvest_servo.report.mehta_output import reproduce

    m = reproduce(Path(args.out), quick=args.quick, seed=args.seed, with_arm=not args.no_arm,
                  progress=not args.no_progress)
    n_ok = sum(c["verdict"] == "matched" for c in m["claims"])
    print(f"mehta2016: {len(m['runs'])} runs, {n_ok}/{len(m['claims'])} claims matched, "
          f"{m['wall_time_s']:.1f} s; see {args.out}/report.md")
    return 0


def _analyze_citrus(args: argparse.Namespace) -> int:
    from harvest_servo.control.gains import preset
    from harvest_servo.analysis.citrus_bounds import design_gains_for_cycle_time

    g = preset(args.preset)
    d = design_gains_for_cycle_time(args.cycle_time, args.e_omega0, args.e_v2_0, args.r_f, args.r_b, g.eps_w,
                                    g.eps_z, g.w, args.image_ball**2, g.alpha, rotation_share=args.rotation_share,
                                    rigorous=not args.paper_form)
    out: dict[str, Any] = {"k_omega": d.k_w, "k_z": d.k_z, "k_z1": d.k_z1, "k_z2": d.k_z2,
                           "t_rotation_s": d.t_rotation_s, "t_depth_s": d.t_depth_s,
                           "cycle_time_bound_s": d.bound.total_s, "e_omega_inf_rad": d.bound.e_w_inf_rad,
                           "delta_m": d.bound.delta_m}
    if args.json:
        print(json.dumps(out))
    else:
        for k, v in out.items():
            print(f"{k:>20}: {v:.6g}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="harvest-servo", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)

    d = sub.add_parser("demo", help="d_c = 140 mm citrus case, robust vs non-robust; prints a table, writes figures")
    d.add_argument("--out", default="out/demo")
    d.add_argument("--seed", type=int, default=0)
    d.add_argument("--no-progress", action="store_true")
    d.set_defaults(func=_demo)

    rep = sub.add_parser("reproduce", help="reproduce a seed paper").add_subparsers(dest="paper", required=True)
    m = rep.add_parser("mehta2016", help="Mehta, MacKunis, Burks 2016, Sect. 7 and App. B")
    m.add_argument("--out", required=True)
    m.add_argument("--quick", action="store_true", help="reduced grid for tests")
    m.add_argument("--seed", type=int, default=0)
    m.add_argument("--no-arm", action="store_true", help="skip the 7-DOF arm comparison")
    m.add_argument("--no-progress", action="store_true")
    m.set_defaults(func=_reproduce_mehta)

    an = sub.add_parser("analyze", help="gain analyses").add_subparsers(dest="analysis", required=True)
    c = an.add_parser("citrus-gains", help="gains k_omega, k_z for a requested maximum pick-cycle time (Sect. 6)")
    c.add_argument("--cycle-time", type=float, required=True, help="requested maximum cycle time (s)")
    c.add_argument("--e-omega0", type=float, default=0.785, help="initial pointing error (rad)")
    c.add_argument("--e-v2-0", type=float, default=2.1, help="initial depth error alpha z_hat - z_d (m)")
    c.add_argument("--r-f", type=float, default=0.1, help="rotation ball radius (rad)")
    c.add_argument("--r-b", type=float, default=0.01, help="depth ball radius (m)")
    c.add_argument("--image-ball", type=float, default=5.0, help="image error ball bounding ||e_v1|| (px)")
    c.add_argument("--rotation-share", type=float, default=0.3)
    c.add_argument("--preset", default="simulation", help="gain preset for eps and w: simulation | experiment")
    c.add_argument("--paper-form", action="store_true", help="use (51) as printed instead of the rigorous bound")
    c.add_argument("--json", action="store_true")
    c.set_defaults(func=_analyze_citrus)

    try:
        from harvest_servo import cli_wang
    except ImportError:  # pragma: no cover - the Wang system is part of the package
        cli_wang = None
    if cli_wang is not None:
        cli_wang.add_reproduce_parser(rep)
        cli_wang.add_analyze_parser(an)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except HarvestServoError as exc:
        print(f"harvest-servo: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
