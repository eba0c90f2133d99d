"""The colour detector's fast paths give the same detections as before.

``tests/data/color_expected.json`` holds the detections of the detector as it was before the speed work (commit
ac4667b) on the four synthetic 640 x 480 frames built here (the benchmark's frame with three classes, a shaded
citrus cluster behind leaves and a stem, a survey-like view on a bark-coloured backdrop with a grey gripper in front
of a fruit, a greenhouse-like truss); the current detector must reproduce them (the same blobs in the same order,
flags and boxes equal, floats within 1e-6, the same pixel masks). The fast helpers are checked against the plain
expressions they replace on random and adversarial inputs.
"""

from __future__ import annotations

import json
import zlib
from pathlib import Path

import cv2
import numpy as np
import pytest

from bench.bench_perception import synthetic_frame
from harvest_servo.perception import boundary_fit as bf
from harvest_servo.perception import color_detector as cd
from harvest_servo.stages.records import FruitClass

DATA = Path(__file__).parent / "data" / "color_expected.json"
BARK = cd.ColorThresholds("bark", 8, 30, 90, cd.CITRUS_RIPE.s_lo - 1, 20, 119, FruitClass.FRUIT)
ORANGE, RED, GREEN = (255, 140, 13), (204, 26, 18), (89, 158, 46)
LEAF, STEM_RGB, TAN = (41, 107, 31), (97, 133, 51), (100, 76, 50)


def _shaded_disc(img: np.ndarray, c: tuple[float, float], r: float, rgb: tuple[int, int, int]) -> None:
    yy, xx = np.mgrid[0:img.shape[0], 0:img.shape[1]]
    d2 = ((xx - c[0]) ** 2 + (yy - c[1]) ** 2) / float(r * r)
    inside = d2 <= 1.0
    shade = (1.0 - 0.55 * d2)[inside][:, None]
    img[inside] = np.clip(np.array(rgb, float)[None] * shade, 0, 255).astype(np.uint8)


def _noise(img: np.ndarray, seed: int) -> np.ndarray:
    n = np.random.default_rng(seed).normal(0.0, 4.0, img.shape)
    return np.clip(img.astype(float) + n, 0, 255).astype(np.uint8)


def _citrus_cluster() -> np.ndarray:
    img = np.full((480, 640, 3), (70, 80, 75), np.uint8)
    for c, r in (((250, 200), 52), ((330, 215), 50), ((292, 285), 48), ((520, 330), 45), ((90, 120), 40)):
        _shaded_disc(img, c, r, ORANGE)
    cv2.ellipse(img, (300, 160), (60, 18), 25, 0, 360, LEAF, -1, cv2.LINE_AA)
    cv2.ellipse(img, (545, 300), (40, 14), -30, 0, 360, LEAF, -1, cv2.LINE_AA)
    cv2.line(img, (40, 470), (200, 60), STEM_RGB, 6, cv2.LINE_AA)
    _shaded_disc(img, (630, 40), 35, ORANGE)  # clipped by the border
    return _noise(img, 1)


def _survey() -> np.ndarray:
    img = np.full((480, 640, 3), TAN, np.uint8)
    img[:90] = (150, 160, 170)  # sky-ish grey
    for c, r in (((200, 250), 40), ((420, 230), 44), ((320, 380), 36)):
        _shaded_disc(img, c, r, ORANGE)
    cv2.rectangle(img, (395, 180), (430, 300), (128, 128, 128), -1)  # a gripper jaw in front of a fruit
    cv2.ellipse(img, (215, 280), (30, 12), 10, 0, 360, LEAF, -1, cv2.LINE_AA)
    return _noise(img, 2)


def _greenhouse() -> np.ndarray:
    img = np.full((480, 640, 3), (200, 200, 205), np.uint8)
    cv2.line(img, (320, 0), (320, 480), STEM_RGB, 8)
    cv2.line(img, (320, 150), (250, 230), STEM_RGB, 4)
    for c, r, col in (((250, 260), 34, RED), ((300, 280), 33, RED), ((275, 330), 32, RED), ((420, 250), 35, GREEN),
                      ((460, 300), 34, GREEN), ((150, 380), 30, RED)):
        _shaded_disc(img, c, r, col)
    cv2.ellipse(img, (280, 300), (45, 15), -20, 0, 360, LEAF, -1, cv2.LINE_AA)
    cv2.ellipse(img, (120, 120), (90, 30), 15, 0, 360, LEAF, -1, cv2.LINE_AA)
    return _noise(img, 3)


def cases() -> dict[str, tuple[np.ndarray, tuple[cd.ColorThresholds, ...], tuple[cd.ColorThresholds, ...]]]:
    """The frames, their classes and occluders."""
    return {
        "bench_3class": (synthetic_frame(), (cd.CITRUS_RIPE, cd.TOMATO_RIPE, cd.TOMATO_UNRIPE), (cd.FOLIAGE,)),
        "citrus_cluster": (_citrus_cluster(), (cd.CITRUS_RIPE,), (cd.FOLIAGE, cd.STEM)),
        "survey_backdrop": (_survey(), (cd.CITRUS_RIPE,), (cd.FOLIAGE, BARK)),
        "greenhouse": (_greenhouse(), (cd.TOMATO_RIPE, cd.TOMATO_UNRIPE), (cd.FOLIAGE, cd.STEM)),
    }


def summary(blobs: list) -> list[dict[str, object]]:
    """The detections as JSON-safe values (the mask as its pixel count and a CRC of its packed bits)."""
    out = []
    for b in blobs:
        m = np.asarray(b.mask, bool)
        out.append({
            "label": str(b.label), "class_name": b.class_name, "centroid_px": [float(x) for x in b.centroid_px],
            "area_px2": float(b.area_px2), "axes_px": [float(x) for x in b.axes_px],
            "visible_centroid_px": [float(x) for x in b.visible_centroid_px],
            "visible_area_px2": float(b.visible_area_px2), "visible_axes_px": [float(x) for x in b.visible_axes_px],
            "angle_deg": float(b.angle_deg), "solidity": float(b.solidity), "confidence": float(b.confidence),
            "fitted": bool(b.fitted), "fit_inlier_ratio": float(b.fit_inlier_ratio),
            "occluded_fraction": float(b.occluded_fraction), "touches_border": bool(b.touches_border),
            "split": bool(b.split), "bbox": [int(x) for x in b.bbox], "mask_px": int(m.sum()),
            "mask_crc": int(zlib.crc32(np.packbits(m).tobytes() + str(m.shape).encode())),
            "contour_len": len(np.asarray(b.contour).reshape(-1, 2))})
    return out


def _close(a: object, b: object, tol: float) -> bool:
    if isinstance(a, list):
        return isinstance(b, list) and len(a) == len(b) and all(_close(x, y, tol) for x, y in zip(a, b, strict=True))
    if isinstance(a, float) and isinstance(b, float):
        return (np.isnan(a) and np.isnan(b)) or abs(a - b) <= tol
    return a == b


@pytest.mark.parametrize("name", list(cases()))
def test_detections_are_those_of_the_detector_before_the_speed_work(name: str) -> None:
    expected = json.loads(DATA.read_text())[name]
    img, classes, occluders = cases()[name]
    got = summary(cd.detect_color(img, classes, occluders=occluders, rng=np.random.default_rng(0)))
    assert len(got) == len(expected), (len(got), len(expected))
    for k, (g, e) in enumerate(zip(got, expected, strict=True)):
        bad = [f for f in e if not _close(g[f], e[f], 1e-6)]
        assert not bad, (k, {f: (g[f], e[f]) for f in bad})


def test_the_cases_exercise_every_path() -> None:
    expected = json.loads(DATA.read_text())
    flat = [b for v in expected.values() for b in v]
    assert any(b["split"] for b in flat)  # a cluster split by its circles
    assert any(b["fitted"] and not b["split"] for b in flat)  # an occluded fruit's boundary fit
    assert any(not b["fitted"] for b in flat)  # a complete fruit
    assert any(b["touches_border"] for b in flat)
    # the survey-like frame has a backdrop and a thing of no known colour in front of a fruit
    img, _, occluders = cases()["survey_backdrop"]
    hsv = cv2.cvtColor(img, cv2.COLOR_RGB2HSV)
    occ = np.zeros(img.shape[:2], np.uint8)
    for t in occluders:
        occ |= t.mask(hsv)
    assert cd._backdrop(occ) is not None


def _hypot_inliers(px, py, cx, cy, r, tol):
    if np.ndim(cx):
        return np.abs(np.hypot(px[None] - cx[:, None], py[None] - cy[:, None]) - r[:, None]) < tol
    return np.abs(np.hypot(px - cx, py - cy) - r) < tol


def test_near_circle_is_the_hypot_test_exactly() -> None:
    rng = np.random.default_rng(5)
    for _ in range(200):
        n, m = int(rng.integers(1, 300)), int(rng.integers(1, 80))
        px, py = rng.integers(0, 640, n).astype(float), rng.integers(0, 480, n).astype(float)
        cx, cy = rng.uniform(-50, 700, m), rng.uniform(-50, 500, m)
        tol = float(rng.choice([0.5, 1.0, 1.5]))
        # radii that put points exactly at, or an ulp from, the inlier threshold
        j = rng.integers(0, n, m)
        r = np.hypot(px[j] - cx, py[j] - cy) + tol * rng.choice([-1.0, 1.0], m)
        r = np.where(rng.random(m) < 0.3, np.nextafter(r, np.inf), r)
        assert np.array_equal(bf._near_circle(px, py, cx, cy, r, tol), _hypot_inliers(px, py, cx, cy, r, tol))
        k = int(rng.integers(m))
        assert np.array_equal(bf._near_circle(px, py, float(cx[k]), float(cy[k]), float(r[k]), tol),
                              _hypot_inliers(px, py, cx[k], cy[k], r[k], tol))
    # integer geometry: points at exactly the tolerance (3-4-5 triangles)
    px, py = np.array([3.0, 0.0, 6.0]), np.array([4.0, 5.0, 8.0])
    assert np.array_equal(bf._near_circle(px, py, 0.0, 0.0, 4.0, 1.0), _hypot_inliers(px, py, 0.0, 0.0, 4.0, 1.0))


def test_nearest_circle_is_the_hypot_argmin_exactly() -> None:
    rng = np.random.default_rng(6)
    for trial in range(50):
        k = int(rng.integers(2, 6))
        circles = [bf.CircleFit(rng.uniform(0, 60, 2), float(rng.uniform(5, 30)), 1.0, np.zeros(0, bool))
                   for _ in range(k)]
        if trial % 2:  # two equal circles mirrored about a pixel column: exact ties
            circles[1] = bf.CircleFit(np.array([60.0 - circles[0].centre[0], circles[0].centre[1]]),
                                      circles[0].radius, 1.0, np.zeros(0, bool))
        off = (int(rng.integers(0, 5)), int(rng.integers(0, 5)))
        h, w = 55, 61
        uu = np.arange(w, dtype=float)[None, :] + off[0]
        vv = np.arange(h, dtype=float)[:, None] + off[1]
        ref = np.argmin(np.stack([np.hypot(uu - f.centre[0], vv - f.centre[1]) / f.radius for f in circles]), 0)
        assert np.array_equal(cd._nearest_circle((h, w), off, circles), ref)


def test_contour_bend_is_the_rolled_expression() -> None:
    rng = np.random.default_rng(7)
    for n in (3, 4, 5, 6, 17, 200):
        c = rng.integers(0, 100, (n, 2)).astype(float)
        for window in (1, 8):
            k = max(1, min(window, (n - 1) // 2))
            a, b = np.roll(c, k, axis=0), np.roll(c, -k, axis=0)
            t = b - a
            cross = t[:, 0] * (c[:, 1] - a[:, 1]) - t[:, 1] * (c[:, 0] - a[:, 0])
            x, y = c[:, 0], c[:, 1]
            sign = -1.0 if 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)) >= 0 else 1.0
            ref = sign * cross / np.maximum(np.hypot(t[:, 0], t[:, 1]), 1e-9)
            if n > 5:
                ref = np.convolve(np.r_[ref[-2:], ref, ref[:2]], np.ones(5) / 5, "valid")
            assert np.array_equal(bf.contour_bend(c, window), ref)
