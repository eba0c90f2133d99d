"""The fruit IBVS / PBVS baselines: interaction matrix against finite differences, the PBVS law's straight-line
closed loop, convergence on a still fruit in the configured citrus world, and the guards."""

from __future__ import annotations

import numpy as np
import pytest

from harvest_servo.cameras.pinhole import PinholeCamera
from harvest_servo.config.load import load_config
from harvest_servo.control.fruit_ibvs import FruitIbvs, FruitIbvsGains, fruit_features, fruit_interaction_matrix
from harvest_servo.control.fruit_pbvs import FruitPbvs, fruit_pbvs_velocity
from harvest_servo.geometry.se3 import SE3
from harvest_servo.runs.citrus import run_citrus_config
from harvest_servo.scenarios.field_case import FieldCase
from harvest_servo.stages.records import FruitEstimate, RobotState, Status

CAM = PinholeCamera(400.0, 400.0, 160.0, 120.0, 320, 240)


def _skew(w: np.ndarray) -> np.ndarray:
    return np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])


@pytest.mark.parametrize("X", [np.array([0.1, -0.05, 0.8]), np.array([-0.3, 0.2, 1.5])])
def test_interaction_matrix_matches_finite_differences(X: np.ndarray) -> None:
    s = fruit_features(X)
    L = fruit_interaction_matrix(s[0], s[1], X[2])
    h = 1e-6
    for j in range(6):
        tw = np.zeros(6)
        tw[j] = 1.0
        v, w = tw[:3], tw[3:]
        Xdot = -v - np.cross(w, X)  # a still point seen from a camera moving with (v, w)
        num = (fruit_features(X + h * Xdot) - fruit_features(X - h * Xdot)) / (2 * h)
        np.testing.assert_allclose(L[:, j], num, rtol=1e-6, atol=1e-8)


def test_pbvs_law_moves_the_fruit_straight_to_the_goal() -> None:
    X = np.array([0.2, -0.1, 1.0])
    Xs = np.array([0.0, 0.0, 0.136])
    v, w = fruit_pbvs_velocity(X, Xs, 2.0)
    Xdot = -v + np.cross(X, w)
    np.testing.assert_allclose(Xdot, -2.0 * (X - Xs), atol=1e-12)


def _estimate(p: tuple[float, float], z: float, valid: bool = True) -> FruitEstimate:
    return FruitEstimate(np.array([[0.0, 0.0, 1.0]]), "cih", np.array([p]), np.array([z]), np.array([valid]),
                         np.array([0]), 0.0)


def _robot() -> RobotState:
    return RobotState(SE3(np.eye(3)[None], np.zeros((1, 3))))


@pytest.mark.parametrize("ctrl", [FruitIbvs(CAM), FruitIbvs(CAM, FruitIbvsGains(interaction="desired")),
                                  FruitIbvs(CAM, FruitIbvsGains(gain=(3.0, 1.0, 5.0))), FruitPbvs(CAM)])
def test_guards_and_limits(ctrl: FruitIbvs | FruitPbvs) -> None:
    cmd = ctrl.step(_estimate((200.0, 100.0), 0.8), _robot(), 0.0, 0.01)
    assert cmd.status[0] in (int(Status.OK), int(Status.SATURATED))
    assert np.all(np.isfinite(cmd.twist.v)) and np.linalg.norm(cmd.twist.v) <= ctrl.limits.v_max
    bad = ctrl.step(_estimate((np.nan, 100.0), 0.8), _robot(), 0.0, 0.01)
    assert bad.status[0] == int(Status.INVALID_ESTIMATE) and np.all(bad.twist.v == 0)


@pytest.mark.parametrize("kind,extra,steady_px", [("fruit_ibvs", {"controller.ibvs.interaction": "current"}, 3.0),
                                                   # the mean matrix's image error is still converging at 6 s
                                                   ("fruit_ibvs", {"controller.ibvs.interaction": "mean"}, 30.0),
                                                   ("fruit_pbvs", {}, 5.0)])
def test_closed_loop_reaches_a_still_fruit(kind: str, extra: dict[str, object], steady_px: float) -> None:
    case = FieldCase("still", 30.0, 0.0, amplitude_deg=0.0, random_phase=False, duration_s=6.0)
    ov = {**case.overrides(0), "controller.kind": kind, "controller.ibvs.lambda_": 1.5, **extra}
    m = run_citrus_config(load_config("mehta2016", ov), log=False).metrics
    assert m["reached"] and m["t_depth_s"] < 5.5
    assert m["steady_rms_px"] < steady_px < m["initial_image_error_px"]
