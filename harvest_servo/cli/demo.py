"""``harvest-servo demo``: the seed's d_c = 140 mm case (stem r = 400 mm; the sway of (53)-(54) gives
d_c = 2 r sin 10 deg = 139 mm), robust (paper and bounding gammas) vs non-robust at 1 kHz."""

from __future__ import annotations

import argparse

from harvest_servo.cli.inputs import add_no_progress, add_out, add_seed, show_progress, staged_output
from harvest_servo.report.mehta_figures import d_c_mm

DEMO_STEM_M = 0.4


def dc_label() -> str:
    """``d_c = 139 mm``: the demo's sway diameter, rounded as the printed table rounds it."""
    return f"d_c = {d_c_mm(DEMO_STEM_M):.0f} mm"


def _demo(ns: argparse.Namespace) -> int:
    from harvest_servo.experiments.mehta2016.reproduction import demo_run
    from harvest_servo.report.writers import write_demo

    with staged_output("--out", ns.out) as tmp:
        res, cases, trace, cfg = demo_run(seed=ns.seed, stem_m=DEMO_STEM_M, progress=show_progress(ns))
        files = write_demo(res, cases, trace, cfg, tmp)
    print(f"Mehta 2016, d_c = {res['d_c_mm']:.0f} mm (the seed's 140 mm case), {res['camera_hz']:g} Hz camera, "
          f"seed {ns.seed}")
    hdr = (f"{'controller':<10} {'gammas':<9} {'steady RMS px':>13} {'peak px':>8} {'t_fov s':>8} {'t_depth s':>9} "
           f"{'reached':>8}")
    print(hdr)
    print("-" * len(hdr))
    for r in res["runs"]:
        t_depth = "—" if r["t_depth_s"] is None else f"{r['t_depth_s']:.2f}"
        t_fov = "—" if r["t_fov_s"] is None else f"{r['t_fov_s']:.2f}"
        print(f"{r['controller']:<10} {r['gamma_set']:<9} {r['steady_rms_px']:>13.2f} {r['steady_peak_px']:>8.1f} "
              f"{t_fov:>8} {t_depth:>9} {r['reached']!s:>8}")
    print(f"wrote {len(files)} files to {ns.out}/ (see report.md)")
    return 0


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    label = dc_label()
    p = sub.add_parser(
        "demo", help=f"{label} (the seed's 140 mm case): robust vs non-robust; prints a table, writes figures",
        description=f"The seed's d_c = 140 mm citrus case (stem r = {DEMO_STEM_M * 1e3:.0f} mm, {label} for the "
                    "sway of (53)-(54)) with the robust controller (paper and bounding gammas) and the non-robust "
                    "one at 1 kHz. Prints a table and writes metrics.json, report.md and figures into --out.")
    add_out(p, default="out/demo", what="demo's outputs")
    add_seed(p)
    add_no_progress(p)
    p.set_defaults(func=_demo)
    return p
