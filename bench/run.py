"""Run every benchmark and write JSON: ``python -m bench.run --out out/bench`` (``make bench``)."""

from __future__ import annotations

import argparse
import json
import platform
from pathlib import Path

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default="out/bench")
    args = ap.parse_args()
    from bench import bench_citrus

    results: dict[str, object] = {"machine": platform.platform(), "python": platform.python_version(),
                                  "numpy": np.__version__, "citrus": bench_citrus.run()}
    try:
        from bench import bench_wang
    except ImportError:
        bench_wang = None
    if bench_wang is not None:
        results["wang"] = bench_wang.run()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "bench.json").write_text(json.dumps(results, indent=1))
    print(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
