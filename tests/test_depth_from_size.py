import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from harvest_servo.analysis.depth_from_size import (
    CITRUS,
    FruitGeometry,
    area_for_depth,
    depth_from_area,
    image_axes,
    projected_area,
)
from harvest_servo.cameras.pinhole import PinholeCamera
from harvest_servo.errors import InvalidMeasurementError

CAM = PinholeCamera(382.0, 384.0, 160.0, 120.0, 320, 240)
CAM400 = PinholeCamera(400.0, 400.0, 160.0, 120.0, 320, 240)


@given(st.floats(0.05, 5.0))
@settings(max_examples=50, deadline=None)
def test_area_for_depth_inverts_eq5(z):
    a = area_for_depth(z, CAM, CITRUS)
    assert np.isclose(depth_from_area(a, CAM, CITRUS), z, rtol=1e-12)


def test_sphere_projection_gives_true_depth():
    sphere = FruitGeometry(0.08, 0.08)
    for z in (0.2, 1.0, 2.5):
        assert np.isclose(depth_from_area(projected_area(z, CAM400, sphere), CAM400, sphere), z)


def test_axes_of_eq6():
    d_ix, d_iy = image_axes(1000.0, 0.6)
    assert np.isclose(np.pi * d_ix * d_iy / 4, 1000.0)
    assert np.isclose(d_iy / d_ix, np.sqrt(1 - 0.36))


def test_depth_scales_with_inverse_sqrt_area():
    z1 = depth_from_area(400.0, CAM, CITRUS)
    z2 = depth_from_area(100.0, CAM, CITRUS)
    assert np.isclose(z2 / z1, 2.0)


@pytest.mark.parametrize("area", [0.0, -5.0, float("nan"), float("inf")])
def test_bad_area_raises(area):
    with pytest.raises(InvalidMeasurementError, match="area_px"):
        depth_from_area(area, CAM, CITRUS)
    assert np.isnan(depth_from_area(area, CAM, CITRUS, validate=False)) or area == float("inf")


def test_bad_eccentricity_and_geometry():
    with pytest.raises(InvalidMeasurementError, match="eccentricity"):
        FruitGeometry(0.08, 0.07, eccentricity=1.0)
    with pytest.raises(ValueError, match="eccentricity"):
        image_axes(100.0, 1.2)
    with pytest.raises(InvalidMeasurementError, match="d_oy"):
        FruitGeometry(0.07, 0.08)
