"""``harvest-servo perception eval | detect``: score the detectors on rendered scenes, or run the colour detector
on your own fruit pictures.

* ``perception eval --world citrus|greenhouse --scenes N --occlusion 0,0.15,0.3,0.45 --out DIR [--seed S]
  [--json]``: :func:`~harvest_servo.runs.perception_eval.evaluate_perception`; writes ``DIR/perception.json``
  (also as ``metrics.json``, so that ``--out`` may be reused), ``DIR/report.md`` (a table per detector and the
  missed targets) and ``DIR/perception.png`` (recall, centroid error and depth error against the measured
  occlusion); ``--json`` prints the JSON.
* ``perception detect [FILE|DIR...] [--camera N [--frames K]] --out DIR [--classes citrus|tomato] [--every K]``:
  the colour detector on PNG / JPEG images, videos (anything imageio-ffmpeg reads: every ``K``-th frame), the
  images and videos in a directory, or a camera device (``cv2.VideoCapture(N)``, ``--frames`` frames; a device
  that cannot be opened is bad input, exit 2, naming ``--camera``); writes annotated images (``<name>_det.png``),
  an annotated ``<name>_det.mp4`` per video (``camera<N>_det.mp4`` for the camera), and ``detections.json`` (per
  image / frame: centroid, area, axes, label, confidence, fitted).
"""

from __future__ import annotations

import argparse
import json
import sys
from functools import partial
from pathlib import Path
from typing import Any

from harvest_servo.cli.inputs import CliInputError, add_number, add_out, add_seed, staged_output
from harvest_servo.report.markdown import format_value

_VIDEO = {".mp4", ".avi", ".mov", ".mkv", ".webm", ".m4v"}
_IMAGE = {".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff"}
_COLS = ("occlusion", "occlusion_measured", "precision", "recall", "precision_70", "recall_70",
         "centroid_px_median", "centroid_px_p95", "depth_error_pct_median", "depth_error_pct_median_without_fit",
         "n_fruit", "n_detections")

_value = partial(format_value, digits=3)


def parse_occlusions(text: str) -> list[float]:
    """``"0,0.15,0.3"`` -> levels in [0, 0.95]; anything else raises :class:`CliInputError` naming ``--occlusion``."""
    out = []
    for part in text.split(","):
        try:
            v = float(part)
        except ValueError:
            raise CliInputError(f"argument --occlusion: {part.strip()!r} is not a number; give levels in [0, 0.95] "
                                "separated by commas, e.g. 0,0.15,0.3") from None
        if not 0.0 <= v <= 0.95:
            raise CliInputError(f"argument --occlusion: {part.strip()} is outside the valid range [0, 0.95]")
        out.append(v)
    return out




def _report(res: dict[str, Any]) -> str:
    lines = [f"# Perception evaluation: {res['world']}", "",
             f"{res['scenes']} scenes per occlusion level, seed {res['seed']}. Occlusion = the level asked for; "
             "occlusion_measured = the mean occluded fraction of the fruit in view (rendered ground truth). "
             "Centroid errors in px, depth errors in % (size-based depth (5)-(6)).", ""]
    for det in dict.fromkeys(r["detector"] for r in res["levels"]):
        lines += [f"## {det}", "", "| " + " | ".join(_COLS) + " |", "|" + "---|" * len(_COLS)]
        for r in res["levels"]:
            if r["detector"] == det:
                lines.append("| " + " | ".join(_value(r[c]) for c in _COLS) + " |")
        lines.append("")
    lines += ["## Targets", ""] + [f"* {k}: {v}" for k, v in res["targets"].items()] + [""]
    lines += ["## Missed targets", ""] + ([f"* {m}" for m in res["missed"]] or ["None: every target is met."])
    return "\n".join(lines) + "\n"


def _plot(res: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(1, 3, figsize=(12, 3.6))
    for det in dict.fromkeys(r["detector"] for r in res["levels"]):
        rows = [r for r in res["levels"] if r["detector"] == det]
        x = [r["occlusion_measured"] if r["occlusion_measured"] is not None else r["occlusion"] for r in rows]
        for ax, key in zip(axs, ("recall_70", "centroid_px_median", "depth_error_pct_median"), strict=True):
            y = [float("nan") if r[key] is None else r[key] for r in rows]
            ax.plot(x, y, "o-", label=det)
        nofit = [float("nan") if r["depth_error_pct_median_without_fit"] is None
                 else r["depth_error_pct_median_without_fit"] for r in rows]
        axs[2].plot(x, nofit, "x--", label=f"{det}, visible area")
    for ax, title in zip(axs, ("recall (>= 70 % visible)", "median centroid error (px)", "median depth error (%)"),
                         strict=True):
        ax.set_xlabel("measured occlusion")
        ax.set_title(title)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _eval(ns: argparse.Namespace) -> int:
    levels = parse_occlusions(ns.occlusion)
    from harvest_servo.runs.perception_eval import evaluate_perception

    with staged_output("--out", ns.out) as tmp:
        res = evaluate_perception(ns.world, int(ns.scenes), levels, seed=int(ns.seed))
        text = json.dumps(res, indent=2, allow_nan=False)
        (tmp / "perception.json").write_text(text)
        (tmp / "metrics.json").write_text(text)
        (tmp / "report.md").write_text(_report(res))
        _plot(res, tmp / "perception.png")
    if ns.json:
        print(text)
    else:
        for r in res["levels"]:
            print(f"{r['detector']:>12} occlusion {r['occlusion']:g} (measured {_value(r['occlusion_measured'])}): "
                  f"precision {_value(r['precision'])}, recall {_value(r['recall'])}, "
                  f"centroid {_value(r['centroid_px_median'])} px, depth {_value(r['depth_error_pct_median'])} %")
        print(f"{len(res['missed'])} targets missed; wrote perception.json, report.md, perception.png to {ns.out}/")
    return 0


def _check_files(files: list[str]) -> list[Path]:
    """Image and video files; a directory stands for the images and videos directly in it (sorted by name)."""
    out = []
    for f in files:
        p = Path(f)
        if p.is_dir():
            inside = sorted(q for q in p.iterdir() if q.is_file() and q.suffix.lower() in _VIDEO | _IMAGE)
            if not inside:
                raise CliInputError(f"argument FILE: directory {f!r} holds no image ({', '.join(sorted(_IMAGE))}) "
                                    f"or video ({', '.join(sorted(_VIDEO))})")
            out += inside
            continue
        if not p.is_file():
            raise CliInputError(f"argument FILE: {f!r} is not a readable file or directory")
        if p.suffix.lower() not in _VIDEO | _IMAGE:
            raise CliInputError(f"argument FILE: {f!r} is neither an image ({', '.join(sorted(_IMAGE))}) nor a "
                                f"video ({', '.join(sorted(_VIDEO))})")
        out.append(p)
    return out


def _open_camera(index: int) -> Any:
    """``cv2.VideoCapture(index)`` that delivers a frame; :class:`CliInputError` naming ``--camera`` otherwise."""
    import cv2

    log = cv2.utils.logging
    level = log.getLogLevel()
    log.setLogLevel(log.LOG_LEVEL_SILENT)  # OpenCV's own warnings for a missing device: the error below says it
    try:
        cap = cv2.VideoCapture(int(index))
        ok = bool(cap.isOpened())
        frame = cap.read()[1] if ok else None
    finally:
        log.setLogLevel(level)
    if not ok or frame is None:
        cap.release()
        raise CliInputError(f"argument --camera: camera device {index} cannot be opened (no such device, or it "
                            "delivers no frame); give an existing device index, or image / video files instead")
    return cap, frame


def _blob_record(b: Any) -> dict[str, Any]:
    def fl(x: float) -> float | None:
        return None if x != x or x in (float("inf"), float("-inf")) else round(float(x), 3)

    return {"centroid_px": [fl(v) for v in b.centroid_px], "area_px2": fl(b.area_px2),
            "axes_px": [fl(v) for v in b.axes_px], "label": b.label.name.lower(), "class_name": b.class_name,
            "confidence": fl(b.confidence), "fitted": bool(b.fitted),
            "visible_centroid_px": [fl(v) for v in b.visible_centroid_px], "visible_area_px2": fl(b.visible_area_px2)}


def _annotate(rgb: Any, blobs: list[Any]) -> Any:
    import cv2
    import numpy as np

    img = np.ascontiguousarray(rgb[..., ::-1]).copy()
    for b in blobs:
        c = tuple(round(float(v)) for v in b.centroid_px)
        ax = tuple(max(1, round(float(v) / 2)) for v in b.axes_px)
        colour = (0, 255, 255) if b.fitted else (255, 0, 255)
        ang = float(b.angle_deg) if b.angle_deg == b.angle_deg else 0.0
        cv2.ellipse(img, c, ax, ang, 0, 360, colour, 1)
        cv2.drawMarker(img, c, colour, cv2.MARKER_CROSS, 8, 1)
        cv2.putText(img, f"{b.confidence:.2f}", (c[0] + 4, c[1] - 4), cv2.FONT_HERSHEY_SIMPLEX, 0.35, colour, 1)
    return img  # BGR


def _detect(ns: argparse.Namespace) -> int:
    if not ns.files and ns.camera is None:
        raise CliInputError("argument FILE: give image / video files or a directory, or --camera N")
    files = _check_files(ns.files)
    import cv2

    from harvest_servo.perception.color_detector import (
        CITRUS_RIPE,
        FOLIAGE,
        STEM,
        TOMATO_RIPE,
        TOMATO_UNRIPE,
        ColorDetector,
    )

    classes = (CITRUS_RIPE,) if ns.classes == "citrus" else (TOMATO_RIPE, TOMATO_UNRIPE)
    det = ColorDetector(classes=classes, occluders=(FOLIAGE, STEM))
    images = []
    for p in files:  # read the images first: an unreadable one is bad input (exit 2) before any output
        if p.suffix.lower() in _IMAGE:
            bgr = cv2.imread(str(p), cv2.IMREAD_COLOR)
            if bgr is None:
                raise CliInputError(f"argument FILE: {str(p)!r} is not a readable image")
            images.append((p, bgr[..., ::-1].copy()))
        else:
            images.append((p, None))
    camera = _open_camera(ns.camera) if ns.camera is not None else None
    records: list[dict[str, Any]] = []
    n_found = 0

    def frame_record(tmp: Path, writer: Any, rgb: Any, source: str, i: int) -> None:
        nonlocal n_found
        blobs = det.blobs(rgb)
        n_found += len(blobs)
        writer.append_data(_annotate(rgb, blobs)[..., ::-1])
        records.append({"file": source, "frame": i, "detections": [_blob_record(b) for b in blobs]})

    import imageio.v2 as imageio

    with staged_output("--out", ns.out) as tmp:
        for p, rgb in images:
            if rgb is not None:
                blobs = det.blobs(rgb)
                n_found += len(blobs)
                cv2.imwrite(str(tmp / f"{p.stem}_det.png"), _annotate(rgb, blobs))
                records.append({"file": str(p), "frame": None, "detections": [_blob_record(b) for b in blobs]})
                continue
            try:
                reader = imageio.get_reader(str(p), "ffmpeg")
                fps = float(reader.get_meta_data().get("fps", 10.0) or 10.0)
            except Exception as exc:
                raise CliInputError(f"argument FILE: {str(p)!r} is not a readable video ({exc})") from exc
            writer = imageio.get_writer(str(tmp / f"{p.stem}_det.mp4"), fps=max(1.0, fps / ns.every),
                                        macro_block_size=1)
            try:
                for i, frame in enumerate(reader):
                    if i % ns.every == 0:
                        frame_record(tmp, writer, frame[..., :3].copy(), str(p), i)
            finally:
                writer.close()
                reader.close()
        if camera is not None:
            cap, first = camera
            writer = imageio.get_writer(str(tmp / f"camera{ns.camera}_det.mp4"), fps=10.0, macro_block_size=1)
            try:
                bgr, i = first, 0
                while bgr is not None and i < ns.frames * ns.every:
                    if i % ns.every == 0:
                        frame_record(tmp, writer, bgr[..., ::-1].copy(), f"camera:{ns.camera}", i)
                    i += 1
                    ok, bgr = cap.read()
                    bgr = bgr if ok else None
            finally:
                writer.close()
                cap.release()
        (tmp / "detections.json").write_text(json.dumps({"classes": ns.classes, "images": records}, indent=2,
                                                        allow_nan=False))
        (tmp / "metrics.json").write_text(json.dumps({"n_images": len(records), "n_detections": n_found}))
    print(f"{n_found} fruit in {len(records)} images / frames; wrote detections.json and annotated images to "
          f"{ns.out}/", file=sys.stdout)
    return 0


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser("perception", help="score the fruit detectors on rendered scenes; detect fruit in pictures",
                       description=__doc__)
    ps = p.add_subparsers(dest="perception_command", metavar="{eval,detect}", required=True)
    e = ps.add_parser("eval", help="precision, recall, centroid and depth errors per occlusion level",
                      description=__doc__)
    e.add_argument("--world", choices=("citrus", "greenhouse"), default="citrus", help="the rendered world")
    add_number(e, "--scenes", lo=1, hi=10000, integer=True, default=10, help="seeded scenes per occlusion level")
    e.add_argument("--occlusion", default="0,0.15,0.3,0.45", metavar="LEVELS",
                   help="occlusion levels (fraction of the fruit hidden), comma separated, each in [0, 0.95]")
    add_out(e, what="evaluation's outputs")
    add_seed(e)
    e.add_argument("--json", action="store_true", help="print the JSON result")
    e.set_defaults(func=_eval)
    d = ps.add_parser("detect", help="the colour detector on image or video files", description=__doc__)
    d.add_argument("files", nargs="*", metavar="FILE",
                   help="PNG / JPEG images, videos (MP4, ...) or directories of them")
    add_number(d, "--camera", lo=0, hi=63, integer=True, default=None,
               help="also read frames from this camera device (cv2.VideoCapture index)")
    add_number(d, "--frames", lo=1, hi=100000, integer=True, default=30, help="--camera: frames to process")
    add_out(d, what="annotated images and detections.json")
    d.add_argument("--classes", choices=("citrus", "tomato"), default="citrus",
                   help="colour classes: citrus (orange) or tomato (red ripe, green unripe)")
    add_number(d, "--every", lo=1, hi=100000, integer=True, default=1, help="video: process every K-th frame")
    d.set_defaults(func=_detect)
    return p


__all__ = ["add_parser", "parse_occlusions"]
