"""CLI pieces for the Wang et al. dual-camera IBVS (mounted by ``harvest_servo.cli``).

``harvest-servo analyze dual-camera-gain --f-eth PX --f-eih PX --z-eth MIN MAX --z-eih MIN MAX [--json]``
``harvest-servo reproduce wang --out DIR [--quick] [--seed N]``
Focal lengths in px, depths in m (converted nowhere: both are the library's units).
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys

from harvest_servo.errors import HarvestServoError
from harvest_servo.analysis.dual_camera_gain import (
    DEFAULT_F_EIH_PX,
    DEFAULT_F_ETH_PX,
    PAPER_Z_EIH_RANGE_M,
    PAPER_Z_ETH_RANGE_M,
    analyze_dual_camera_gain,
)


def _analyze(ns: argparse.Namespace) -> int:
    try:
        res = analyze_dual_camera_gain(ns.f_eth, ns.f_eih, tuple(ns.z_eth), tuple(ns.z_eih))
    except HarvestServoError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    d = res.to_dict()
    if ns.json:
        print(json.dumps(d))
    else:
        print(f"stable gain interval  (0, {d['stable'][1]:.4f})")
        print(f"optimal gain interval [{d['optimal'][0]:.4f}, {d['optimal'][1]:.4f}]   (seed: [0.1835, 0.2507])")
        for c in d["cases"]:
            print(f"  {c['label']:28s} z_F={c['z_eth_m']:.3f} z_E={c['z_eih_m']:.3f} m={c['m']:.3f} "
                  f"stable<{c['stable_upper']:.4f} optimal={c['optimal']:.4f}")
    return 0


def add_analyze_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser("dual-camera-gain", help="stable/optimal gain of the dual-camera IBVS (Wang (17)-(20))")
    p.add_argument("--f-eth", type=float, default=DEFAULT_F_ETH_PX, help="ETH focal length (px)")
    p.add_argument("--f-eih", type=float, default=DEFAULT_F_EIH_PX, help="EIH focal length (px)")
    p.add_argument("--z-eth", type=float, nargs=2, metavar=("MIN", "MAX"), default=list(PAPER_Z_ETH_RANGE_M),
                   help="ETH depth range (m)")
    p.add_argument("--z-eih", type=float, nargs=2, metavar=("MIN", "MAX"), default=list(PAPER_Z_EIH_RANGE_M),
                   help="EIH depth range (m)")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=_analyze)
    return p


def _reproduce(ns: argparse.Namespace) -> int:
    from harvest_servo.report.wang_figures import reproduce

    try:
        m = reproduce(pathlib.Path(ns.out), quick=ns.quick, seed=ns.seed)
    except HarvestServoError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    cp = m["campaign"]
    print(f"wrote {ns.out}/metrics.json, report.md and {len(m['figures'])} figures")
    print(f"success {100 * cp['success_rate']:.1f} % (paper 68.4 %), first-event iterations "
          f"{cp['mean_iterations_first_event']:.2f} (3.10), time {cp['mean_time_first_event_s']:.2f} s (21.20)")
    return 0


def add_reproduce_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = subparsers.add_parser("wang", help="reproduce Wang et al. Sect. V in simulation")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--quick", action="store_true", help="small campaign (for tests)")
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=_reproduce)
    return p
