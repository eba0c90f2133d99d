"""Tomato perception from pixels (perception.tomato_pixels): the mask depth's dominant mode, the ETH stage on a
rendered greenhouse against its ground truth, the EIH stage's choice (ripe, > 0.8, nearest the centre)."""

import cv2
import numpy as np
import pytest

from harvest_servo.cameras.pinhole import PinholeCamera
from harvest_servo.errors import InvalidParameterError
from harvest_servo.perception.tomato_pixels import (
    PixelEihTomatoDetector,
    PixelEthTomatoDetector,
    PixelTomatoParameters,
    TomatoPerception,
    mask_depth_m,
)
from harvest_servo.stages.records import Frame, FruitClass

RED = (204, 26, 18)  # TOMATO_RIPE_RGBA
GREEN = (89, 158, 46)  # TOMATO_UNRIPE_RGBA
CAM = PinholeCamera(500.0, 500.0, 319.5, 239.5, 640, 480)


def _gl_ok() -> bool:
    from harvest_servo.worlds.mj.render import gl_backend

    try:
        return gl_backend() is not None
    except Exception:
        return False


def test_mask_depth_takes_the_dominant_mode_and_the_centre():
    rng = np.random.default_rng(1)
    fruit = 0.50 + 0.03 * rng.random(400)  # the sphere: one continuous mode
    leaf = np.full(60, 0.42)  # a leaf in front leaking into the mask
    back = np.full(40, 1.3)  # background behind the rim
    z = np.concatenate([fruit, leaf, back, [np.nan, 0.0]])
    assert mask_depth_m(z) == pytest.approx(np.median(fruit), abs=1e-9)
    inner = np.zeros(z.shape, bool)
    inner[:50] = True  # the centre pixels of the fruit
    inner[400:410] = True  # and a few leaf pixels: not of the mode
    assert mask_depth_m(z, inner=inner) == pytest.approx(np.median(fruit[:50]), abs=1e-9)
    assert np.isnan(mask_depth_m(np.array([np.nan, -1.0])))
    with pytest.raises(InvalidParameterError, match="depth_gap_m"):
        PixelTomatoParameters(depth_gap_m=0.0)


def _frame(circles, model=CAM):
    img = np.zeros((480, 640, 3), np.uint8)
    for (u, v, r, col) in circles:
        cv2.circle(img, (u, v), r, col, -1, lineType=cv2.LINE_8)
    return Frame("eih", 0.0, model, image=img)


def test_eih_outputs_the_ripe_box_nearest_the_centre():
    f = _frame([(320, 240, 40, GREEN), (400, 260, 45, RED), (120, 100, 45, RED)])
    dets = PixelEihTomatoDetector().detect(f, np.random.default_rng(0))
    out = [d for d in dets if bool(d.valid)]
    assert len(out) == 1 and dets[0] is out[0]
    assert out[0].label is FruitClass.RIPE and float(out[0].confidence) > 0.8
    np.testing.assert_allclose(out[0].centroid_px, (400, 260), atol=1.5)
    assert {d.label for d in dets[1:]} == {FruitClass.RIPE, FruitClass.UNRIPE}  # the rest: not output


def test_eih_rejects_a_box_below_the_threshold():
    # a ripe blob at the centre whose shape is far from a fruit's (a pac-man: confidence ~0.35), a clean fruit off
    # the centre: the clean one is output, the nearer one is not
    img = np.zeros((480, 640, 3), np.uint8)
    cv2.ellipse(img, (330, 240), (45, 45), 0, 40, 320, RED, -1)
    cv2.circle(img, (560, 420), 35, RED, -1)
    dets = PixelEihTomatoDetector().detect(Frame("eih", 0.0, CAM, image=img), np.random.default_rng(0))
    assert len(dets) == 2
    out = [d for d in dets if bool(d.valid)]
    assert len(out) == 1 and float(out[0].confidence) > 0.8
    np.testing.assert_allclose(out[0].centroid_px, (560, 420), atol=1.5)
    low = [d for d in dets if not bool(d.valid)]
    assert float(low[0].confidence) <= 0.8 and abs(float(low[0].centroid_px[0]) - 330) < 15
    # only the low-confidence box: nothing is output
    img[380:470, 510:610] = 0
    dets2 = PixelEihTomatoDetector().detect(Frame("eih", 0.0, CAM, image=img), np.random.default_rng(0))
    assert len(dets2) == 1 and not bool(dets2[0].valid)
    assert PixelEihTomatoDetector().detect(Frame("eih", 0.0, CAM), np.random.default_rng(0)) == ()


def test_eth_stage_finds_rendered_tomatoes_at_their_true_pixel_and_depth():
    if not _gl_ok():
        pytest.skip("no OpenGL backend (EGL or OSMesa) can be created here")
    from harvest_servo.runs.simulate_greenhouse import assemble_greenhouse
    from harvest_servo.worlds.mj.greenhouse import GreenhouseParams

    params = GreenhouseParams(seed=3, leaves_per_plant=0, plants_per_row=1, trusses_per_plant=1,
                              tomatoes_per_truss=(3, 3), ripe_fraction=0.5)
    asm = assemble_greenhouse(params, perception=TomatoPerception.COLOR)
    try:
        w, eth = asm.world, asm.cameras[0]
        frame = eth.capture(w, 0.0, np.random.default_rng(0))
        dets = asm.perception["eth"].detect(frame, np.random.default_rng(0))
        assert isinstance(asm.perception["eth"], PixelEthTomatoDetector)
        views = {v.fruit_id: v for v in frame.views}
        toms = {t.id: t for t in w.greenhouse.tomatoes}
        checked = 0
        for d in dets:
            assert d.fruit_id in views
            t, v = toms[d.fruit_id], views[d.fruit_id]
            assert d.label is (FruitClass.RIPE if t.ripe else FruitClass.UNRIPE)
            if float(np.mean(~np.any(v.hidden, axis=0))) < 0.95:
                continue  # partly hidden: the fitted centre, not checked here
            uv, _ = eth.model.project(w.eth_pose.apply_inverse(w.fruit_centres()[w.fruit_ids.index(t.id)]))
            np.testing.assert_allclose(d.centroid_px, uv, atol=3.0)
            assert abs(float(d.depth_m) - v.surface_depth_m) < 0.015  # the front surface
            assert abs(float(d.diameter_px) - v.diameter_px) < 0.15 * v.diameter_px
            checked += 1
        assert checked >= 2
    finally:
        asm.close()


LEAF = (41, 107, 31)  # the greenhouse's leaf colour (FOLIAGE, an occluder)


def test_confidence_is_how_whole_the_fruit_is_not_its_shape_score():
    # the seed's 0.8 means "sure this is a whole ripe tomato": the centre-weighted fraction of the fitted disc that
    # is the blob's own fruit colour; a whole tomato >= 0.8, one half hidden by a leaf < 0.8 (its fit is good)
    from harvest_servo.perception.tomato_pixels import fruit_confidence

    img = np.zeros((480, 640, 3), np.uint8)
    cv2.circle(img, (160, 240), 40, RED, -1)  # whole, unoccluded
    cv2.circle(img, (330, 240), 40, RED, -1)
    cv2.rectangle(img, (260, 180), (330, 300), LEAF, -1)  # the left half of the second one hidden
    cv2.circle(img, (520, 240), 40, RED, -1)  # a tomato touching another: each whole in its own circle
    cv2.circle(img, (598, 240), 38, RED, -1)
    dets = PixelEihTomatoDetector().detect(Frame("eih", 0.0, CAM, image=img), np.random.default_rng(0))
    ripe = sorted((d for d in dets if d.label is FruitClass.RIPE), key=lambda d: float(d.centroid_px[0]))
    assert len(ripe) == 4
    whole, half = ripe[0], ripe[1]
    np.testing.assert_allclose(half.centroid_px, (330, 240), atol=3.0)  # the fit recovers the full fruit
    assert float(whole.confidence) >= 0.8 > float(half.confidence)
    assert float(ripe[2].confidence) >= 0.8  # touching, not hidden: whole
    out = [d for d in dets if bool(d.valid)]
    assert len(out) == 1 and float(out[0].confidence) > 0.8  # the half-hidden one, nearest the centre, is not
    assert abs(float(out[0].centroid_px[0]) - 330) > 50
    # the score from the fields of a blob directly
    blobs = PixelEihTomatoDetector().detector.blobs(img, None, np.random.default_rng(0))
    conf = sorted((float(b.centroid_px[0]), fruit_confidence(b, img.shape)) for b in blobs)
    assert conf[0][1] >= 0.9 and conf[1][1] < 0.8
