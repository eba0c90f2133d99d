"""Time per frame of the colour detector (:class:`harvest_servo.perception.color_detector.ColorDetector`).

Run: ``.venv/bin/python -m bench.bench_perception`` (prints JSON). The frame is synthetic, 640x480 RGB drawn with
OpenCV in the project's rendered colours (a grey background with a brightness gradient, three citrus of which one
is half behind a leaf, two touching red tomatoes, an unripe tomato, a second leaf) so that every stage runs:
thresholding, morphology, contours, the boundary fit and the watershed split. Numbers are milliseconds per frame,
the median of ``repeat`` runs of ``frames`` frames:

* ``color_detect_640_ms``: citrus preset only (the grove's detector), boundary fit and split on;
* ``color_detect_640_3class_ms``: citrus, ripe and unripe tomato presets together;
* ``color_detect_640_nofit_ms``: citrus preset, boundary fit and split off (thresholding + contours + moments);
* ``color_threshold_640_ms``: HSV conversion + one threshold + open/close + findContours alone (the floor);
* ``color_detect_640_target_ms`` (3.0) and ``color_detect_640_within_target``; ``color_detect_640_blobs``;
* ``color_detect_640_rendered_citrus_ms`` / ``color_detect_640_rendered_greenhouse_ms``: the evaluation's detectors
  (:mod:`harvest_servo.runs.perception_eval`: citrus, or ripe and unripe tomato, with the leaf and stem occluders)
  on realistic frames, MuJoCo renders of the evaluation's scenes at 640 x 480 (its camera with doubled
  intrinsics; occlusion levels 0, 0.3 and 0.45, seed 0): the median over the scenes of each scene's median time
  (``None`` where MuJoCo cannot render); ``..._blobs`` the detections on them.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from typing import Any

import cv2
import numpy as np

from harvest_servo.perception.color_detector import (
    CITRUS_RIPE,
    FOLIAGE,
    STEM,
    TOMATO_RIPE,
    TOMATO_UNRIPE,
    ColorDetector,
)
from harvest_servo.stages.records import Frame

TARGET_MS = 3.0


def synthetic_frame(width: int = 640, height: int = 480) -> np.ndarray:
    """The benchmark's RGB frame (uint8)."""
    g = np.linspace(200, 240, width, dtype=np.float32)[None, :, None]
    img = np.broadcast_to(g, (height, width, 3)).astype(np.uint8).copy()
    orange, red, green, leaf = (255, 140, 13), (204, 26, 18), (89, 158, 46), (41, 107, 31)
    for c in ((120, 120), (320, 140)):
        cv2.ellipse(img, c, (40, 37), 0, 0, 360, orange, -1, cv2.LINE_AA)
    cv2.ellipse(img, (520, 120), (40, 37), 0, 0, 360, orange, -1, cv2.LINE_AA)
    cv2.rectangle(img, (520, 60), (600, 190), leaf, -1)
    cv2.circle(img, (200, 330), 28, red, -1, cv2.LINE_AA)
    cv2.circle(img, (256, 330), 28, red, -1, cv2.LINE_AA)
    cv2.circle(img, (420, 360), 26, green, -1, cv2.LINE_AA)
    cv2.rectangle(img, (40, 400), (140, 460), leaf, -1)
    return img


def rendered_frames(world: str, levels: tuple[float, ...] = (0.0, 0.3, 0.45)) -> list[np.ndarray]:
    """640 x 480 RGB renders of the perception evaluation's scenes of ``world`` (seed 0 per level)."""
    from harvest_servo.cameras.pinhole import MEHTA_CIH, PinholeCamera
    from harvest_servo.runs.perception_eval import render_scene

    c = MEHTA_CIH
    cam = PinholeCamera(2 * c.fx, 2 * c.fy, 2 * c.u0 + 0.5, 2 * c.v0 + 0.5, 640, 480)
    return [render_scene(world, lv, 0, cam).rgb for lv in levels]


def _time_ms(fn: Callable[[], object], frames: int, repeat: int) -> float:
    fn()
    runs = []
    for _ in range(repeat):
        t = time.perf_counter()
        for _ in range(frames):
            fn()
        runs.append((time.perf_counter() - t) / frames * 1e3)
    return float(np.median(runs))


def run(frames: int = 50, repeat: int = 5) -> dict[str, Any]:
    img = synthetic_frame()
    frame = Frame("bench", 0.0, None, image=img)
    rng = np.random.default_rng(0)
    citrus = ColorDetector(classes=(CITRUS_RIPE,))
    three = ColorDetector(classes=(CITRUS_RIPE, TOMATO_RIPE, TOMATO_UNRIPE))
    nofit = ColorDetector(classes=(CITRUS_RIPE,), options={"boundary_fit": False, "split_touching": False})
    k3 = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (3, 3))
    k5 = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5))

    def floor() -> object:
        hsv = cv2.cvtColor(img, cv2.COLOR_RGB2HSV)
        m = cv2.inRange(hsv, (CITRUS_RIPE.h_lo, CITRUS_RIPE.s_lo, CITRUS_RIPE.v_lo), (CITRUS_RIPE.h_hi, 255, 255))
        m = cv2.morphologyEx(cv2.morphologyEx(m, cv2.MORPH_OPEN, k3), cv2.MORPH_CLOSE, k5)
        return cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)

    ms = _time_ms(lambda: citrus.detect(frame, rng), frames, repeat)
    rendered: dict[str, Any] = {}
    for world, classes in (("citrus", (CITRUS_RIPE,)), ("greenhouse", (TOMATO_RIPE, TOMATO_UNRIPE))):
        try:
            imgs = rendered_frames(world)
        except Exception:  # no OpenGL context here: report no number
            rendered[f"color_detect_640_rendered_{world}_ms"] = None
            continue
        det = ColorDetector(classes=classes, occluders=(FOLIAGE, STEM))
        per = [_time_ms(lambda im=im, d=det: d.blobs(im, rng=np.random.default_rng(0)), max(1, frames // 5), repeat)
               for im in imgs]
        rendered[f"color_detect_640_rendered_{world}_ms"] = round(float(np.median(per)), 3)
        rendered[f"color_detect_640_rendered_{world}_blobs"] = [len(det.blobs(im)) for im in imgs]
    return {
        "color_detect_640_ms": round(ms, 3),
        "color_detect_640_3class_ms": round(_time_ms(lambda: three.detect(frame, rng), frames, repeat), 3),
        "color_detect_640_nofit_ms": round(_time_ms(lambda: nofit.detect(frame, rng), frames, repeat), 3),
        "color_threshold_640_ms": round(_time_ms(floor, frames, repeat), 3),
        "color_detect_640_blobs": len(three.detect(frame, rng)),
        "color_detect_640_target_ms": TARGET_MS,
        "color_detect_640_within_target": ms <= TARGET_MS,
        **rendered,
    }


if __name__ == "__main__":
    print(json.dumps(run(), indent=2))
