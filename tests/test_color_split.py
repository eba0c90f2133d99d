"""Colour detector on synthetic pictures with known geometry: clusters split into their fruit circles, the boundary
fit's depth behind a leaf, stems rejected by shape, fragments of one fruit merged."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from harvest_servo.analysis.depth_from_size import FruitGeometry, depth_from_area
from harvest_servo.cameras.pinhole import PinholeCamera
from harvest_servo.perception.color_detector import (
    CITRUS_RIPE,
    FOLIAGE,
    STEM,
    TOMATO_RIPE,
    TOMATO_UNRIPE,
    ColorDetector,
    ColorThresholds,
    detect_color,
)
from harvest_servo.stages.records import FruitClass

BG = (30, 30, 30)
ORANGE, RED, GREEN = (255, 140, 13), (204, 26, 18), (89, 158, 46)
LEAF, STEM_RGB = (41, 107, 31), (97, 133, 51)  # FOLIAGE (H ~ 56) and the greenhouse's stem colour (H ~ 43)
CAM = PinholeCamera(400.0, 400.0, 159.5, 119.5, 320, 240)
BALL = FruitGeometry(0.07, 0.07)


def _image() -> np.ndarray:
    return np.full((240, 320, 3), BG, np.uint8)


def _shaded_disc(img: np.ndarray, c: tuple[int, int], r: int, rgb: tuple[int, int, int]) -> None:
    """A disc whose brightness falls off towards its rim (like the renders' lit spheres)."""
    yy, xx = np.mgrid[0:img.shape[0], 0:img.shape[1]]
    d2 = ((xx - c[0]) ** 2 + (yy - c[1]) ** 2) / float(r * r)
    inside = d2 <= 1.0
    shade = (1.0 - 0.5 * d2)[inside][:, None]
    img[inside] = np.clip(np.array(rgb, float)[None] * shade, 0, 255).astype(np.uint8)


@pytest.mark.parametrize(("c1", "r1", "c2", "r2"), [
    ((120, 120), 30, ((172, 120)), 30),  # touching side by side, centre distance 1.73 r
    ((150, 110), 34, ((110, 140)), 26),  # the smaller one partly behind the larger one
])
def test_overlapping_same_colour_fruit_are_split_with_their_centres(c1, r1, c2, r2):
    img = _image()
    # the farther fruit first: the nearer one is drawn over it
    _shaded_disc(img, c2, r2, ORANGE)
    _shaded_disc(img, c1, r1, ORANGE)
    blobs = detect_color(img, CITRUS_RIPE, rng=np.random.default_rng(0))
    assert len(blobs) == 2
    assert all(b.split and b.fitted for b in blobs)
    for c, r in ((c1, r1), (c2, r2)):
        b = min(blobs, key=lambda b: float(np.linalg.norm(b.centroid_px - np.array(c, float))))
        assert np.linalg.norm(b.centroid_px - np.array(c, float)) < 1.5
        assert abs(0.5 * b.axes_px[0] / (r + 0.5) - 1.0) < 0.08
    # without the split the cluster is one blob
    assert len(detect_color(img, CITRUS_RIPE, split_touching=False, boundary_fit=False)) == 1


def test_a_cluster_of_three_tomatoes_gives_three_detections():
    img = _image()
    centres = [(100, 100), (148, 104), (124, 146)]
    for c in centres:
        _shaded_disc(img, c, 27, RED)
    blobs = detect_color(img, TOMATO_RIPE, rng=np.random.default_rng(1))
    assert len(blobs) == 3
    for c in centres:
        assert min(np.linalg.norm(b.centroid_px - np.array(c, float)) for b in blobs) < 2.0


def test_half_behind_a_leaf_keeps_the_size_depth_with_the_fit():
    z_true = 0.5
    r_px = CAM.fx * 0.035 / z_true  # 28 px
    img = _image()
    _shaded_disc(img, (150, 120), round(r_px), ORANGE)
    cv2.rectangle(img, (150, 60), (230, 190), LEAF, -1)  # the right half hidden
    fit = detect_color(img, CITRUS_RIPE, occluders=(FOLIAGE,), rng=np.random.default_rng(0))
    vis = detect_color(img, CITRUS_RIPE, occluders=(FOLIAGE,), boundary_fit=False, split_touching=False)
    assert len(fit) == 1 and len(vis) == 1 and fit[0].fitted
    assert 0.4 < fit[0].visible_area_px2 / fit[0].area_px2 < 0.6
    z_fit = float(depth_from_area(fit[0].area_px2, CAM, BALL))
    z_vis = float(depth_from_area(vis[0].area_px2, CAM, BALL))
    assert abs(z_fit / z_true - 1.0) < 0.05
    assert abs(z_vis / z_true - 1.0) > 0.3
    assert np.linalg.norm(fit[0].centroid_px - [150, 120]) < 1.5


def test_a_stem_is_not_an_unripe_tomato():
    img = _image()
    cv2.line(img, (40, 10), (60, 230), STEM_RGB, 9)  # a main stem
    cv2.line(img, (60, 120), (200, 60), STEM_RGB, 5)  # a truss
    _shaded_disc(img, (200, 100), 26, GREEN)  # an unripe tomato hanging from the truss
    blobs = detect_color(img, (TOMATO_RIPE, TOMATO_UNRIPE), occluders=(FOLIAGE, STEM),
                         rng=np.random.default_rng(0))
    assert [b.label for b in blobs] == [FruitClass.UNRIPE]
    assert np.linalg.norm(blobs[0].centroid_px - [200, 100]) < 1.5
    # a hue range wide enough to take in the stem: the stem is rejected by its shape, the tomato is kept
    wide = ColorThresholds("wide_unripe", 36, 52, 70, 255, 50, 255, FruitClass.UNRIPE)
    blobs = detect_color(img, wide, occluders=(FOLIAGE,), rng=np.random.default_rng(0))
    assert len(blobs) == 1
    assert np.linalg.norm(blobs[0].centroid_px - [200, 100]) < 2.0
    assert abs(0.5 * blobs[0].axes_px[0] / 26.5 - 1.0) < 0.1
    stem_only = _image()
    cv2.line(stem_only, (40, 10), (60, 230), STEM_RGB, 9)
    assert detect_color(stem_only, wide) == []


def test_a_fruit_cut_by_a_twig_is_one_detection():
    img = _image()
    _shaded_disc(img, (160, 120), 30, ORANGE)
    cv2.line(img, (100, 100), (230, 150), STEM_RGB, 4)
    blobs = detect_color(img, CITRUS_RIPE, occluders=(FOLIAGE, STEM), rng=np.random.default_rng(0))
    assert len(blobs) == 1
    assert np.linalg.norm(blobs[0].centroid_px - [160, 120]) < 1.5
    assert blobs[0].visible_area_px2 > 0.85 * blobs[0].area_px2
    assert len(detect_color(img, CITRUS_RIPE, occluders=(FOLIAGE, STEM), merge_fragments=False)) == 2


def test_detector_never_returns_non_finite_geometry():
    rng = np.random.default_rng(3)
    det = ColorDetector(classes=(CITRUS_RIPE, TOMATO_RIPE, TOMATO_UNRIPE), occluders=(FOLIAGE, STEM))
    for _ in range(5):
        img = _image()
        for _ in range(8):
            c = (int(rng.integers(0, 320)), int(rng.integers(0, 240)))
            _shaded_disc(img, c, int(rng.integers(4, 40)), [ORANGE, RED, GREEN][int(rng.integers(3))])
        for _ in range(4):
            p0, p1 = rng.integers(0, 240, 2), rng.integers(0, 320, 2)
            cv2.line(img, (int(p1[0]), int(p0[0])), (int(p1[1]), int(p0[1])), [LEAF, STEM_RGB][int(rng.integers(2))],
                     int(rng.integers(2, 15)))
        for b in det.blobs(img, rng=rng):
            assert np.all(np.isfinite(b.centroid_px)) and np.all(np.isfinite(b.axes_px))
            assert np.isfinite(b.area_px2) and b.area_px2 > 0 and 0.0 <= b.confidence <= 1.0
            assert b.visible_area_px2 <= b.area_px2 * 1.15


@pytest.mark.parametrize(("kw", "name"), [({"min_arc_coverage": 1.5}, "min_arc_coverage"),
                                          ({"max_fruit_per_blob": 0}, "max_fruit_per_blob"),
                                          ({"max_elongation": 0.5}, "max_elongation"),
                                          ({"min_fit_support": -0.1}, "min_fit_support")])
def test_bad_split_options_raise_naming_them(kw, name):
    from harvest_servo.errors import InvalidParameterError

    with pytest.raises(InvalidParameterError, match=name):
        detect_color(_image(), CITRUS_RIPE, **kw)


def _gl() -> bool:
    try:
        from harvest_servo.worlds.mj.render import gl_backend

        return gl_backend() is not None
    except Exception:
        return False


@pytest.mark.skipif(not _gl(), reason="no OpenGL backend (EGL or OSMesa) can be created here")
def test_the_citrus_missions_survey_view_finds_each_visible_fruit_once():
    # the seed-1 grove seen by the mission's fixed camera: the tan ground renders in the bark colour (an occluder
    # class that is the background here), three oranges touch in a cluster and one hangs behind the gripper's dark
    # fingers (a colour of no class); each is found once, the cluster split into its fruit
    from harvest_servo.config.load import load_config
    from harvest_servo.robots.panda import panda
    from harvest_servo.runs.mission_citrus import BARK, CitrusSkills, MissionCitrusWorld
    from harvest_servo.runs.simulate_citrus import START_CAMERA
    from harvest_servo.worlds.arm_world import place_arm_for_camera
    from harvest_servo.worlds.mj.arm import PANDA_CAM_IN_FLANGE
    from harvest_servo.worlds.mj.citrus_world import MjCitrusSetup
    from harvest_servo.worlds.mj.grove import GroveParams

    setup = MjCitrusSetup(grove=GroveParams(n_fruit=6, seed=1), physics_dt=1.0 / 600.0)
    world = MissionCitrusWorld(setup, 0, place_arm_for_camera(panda(), PANDA_CAM_IN_FLANGE, START_CAMERA))
    world.reset(np.random.default_rng([1, 1]))
    skills = CitrusSkills(world, load_config("mehta2016-panda"), perception="color", seed=1)
    rng = np.random.default_rng([1, 7])  # the survey's
    try:
        frame = skills.survey_cam.capture(world, world.time_s, rng)
    finally:
        skills.close()
    dets = ColorDetector((CITRUS_RIPE,), (FOLIAGE, BARK)).detect(frame, rng)
    uv = np.array([np.asarray(d.centroid_px, float).reshape(2) for d in dets if bool(d.valid[0])])
    # the projected fruit centres (px); all six are visible, (135.5, 60.4) half behind leaves
    truth = np.array([[107.8, 128.7], [215.3, 163.4], [174.1, 110.5], [135.5, 60.4], [164.1, 91.7], [182.5, 77.5]])
    owner = np.argmin(np.linalg.norm(uv[:, None] - truth[None], axis=2), axis=1)
    dist = np.linalg.norm(uv - truth[owner], axis=1)
    for k in (0, 1, 2, 4, 5):  # each clearly visible fruit once, within 2 px
        assert int((owner == k).sum()) == 1 and float(dist[owner == k][0]) <= 2.0
    # the one half behind leaves: found (its short visible arc may still give a second circle, a known defect)
    assert 1 <= int((owner == 3).sum()) <= 2 and float(dist[owner == 3].min()) <= 6.0
