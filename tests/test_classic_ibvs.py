"""Classic IBVS / PBVS baselines with ViSP's conventions: interaction matrices, laws, gains, degenerate input."""

import math

import numpy as np
import pytest

from harvest_servo.control.adaptive_gain import AdaptiveGain, adaptive_gain_value, as_gain
from harvest_servo.control.classic_ibvs import (
    ClassicIbvs,
    InteractionType,
    ServoStatus,
    ibvs_step,
    ibvs_velocity,
    pseudo_inverse,
)
from harvest_servo.control.pbvs import Pbvs, pbvs_features, pbvs_interaction_matrix, pbvs_velocity
from harvest_servo.control.point_features import (
    feature_vector,
    interaction_matrix,
    interaction_matrix_from_points,
    point_features,
    project_points,
)
from harvest_servo.errors import ConfigurationError, InvalidGainError, InvalidParameterError
from harvest_servo.geometry.se3 import SE3
from harvest_servo.geometry.so3 import exp_so3, log_so3
from harvest_servo.worlds.simulator_camera import SimulatorCamera, saturate_velocities, visp_exponential_map

SQUARE_D = np.array([[-0.1, -0.1, 0.75], [0.1, -0.1, 0.75], [0.1, 0.1, 0.75], [-0.1, 0.1, 0.75]])


def _random_points(rng, n=4):
    P = rng.uniform(-0.3, 0.3, size=(n, 3))
    P[:, 2] = rng.uniform(0.5, 2.0, size=n)
    return P


# -- point features and their interaction matrix --------------------------------------------------------------

def test_features_are_normalized_coordinates_in_visp_order():
    P = np.array([[0.2, -0.1, 2.0], [0.3, 0.6, 1.5]])
    x, y, Z = project_points(P)
    np.testing.assert_allclose(x, [0.1, 0.2])
    np.testing.assert_allclose(y, [-0.05, 0.4])
    np.testing.assert_allclose(Z, [2.0, 1.5])
    np.testing.assert_allclose(point_features(P), [0.1, -0.05, 0.2, 0.4])
    np.testing.assert_allclose(feature_vector(x, y), [0.1, -0.05, 0.2, 0.4])


def test_interaction_matrix_rows_are_visps():
    x, y, Z = 0.3, -0.2, 1.7
    L = interaction_matrix(np.array([x]), np.array([y]), np.array([Z]))
    expected = np.array([[-1 / Z, 0, x / Z, x * y, -(1 + x * x), y],
                         [0, -1 / Z, y / Z, 1 + y * y, -x * y, -x]])
    np.testing.assert_allclose(L, expected)
    # batched over leading dimensions, scalar depth broadcast
    Lb = interaction_matrix(np.array([[x, 0.1]] * 3), np.array([[y, 0.2]] * 3), 1.7)
    assert Lb.shape == (3, 4, 6)
    np.testing.assert_allclose(Lb[1, :2], expected)


@pytest.mark.parametrize("seed", range(5))
def test_interaction_matrix_matches_finite_differences_of_the_projection(seed):
    """ds/dt = L v: move the camera by exp(xi h) (body twist, exponential map), the points in the new camera frame
    are exp(xi h)^-1 P; central differences of the projected features give L xi."""
    rng = np.random.default_rng(seed)
    P = _random_points(rng, 5)
    L = interaction_matrix_from_points(P)
    h = 1e-6
    for _ in range(3):
        xi = rng.normal(size=6)
        s_plus = point_features(SE3.exp(xi * h).apply_inverse(P))
        s_minus = point_features(SE3.exp(-xi * h).apply_inverse(P))
        np.testing.assert_allclose((s_plus - s_minus) / (2 * h), L @ xi, rtol=1e-6, atol=1e-7)


# -- the IBVS law ----------------------------------------------------------------------------------------------

@pytest.mark.parametrize("interaction", ["current", "desired", "mean"])
@pytest.mark.parametrize("gain", [0.5, (4.0, 0.4, 30.0)])
def test_fast_step_equals_visps_svd_law(interaction, gain):
    rng = np.random.default_rng(1)
    ctrl = ClassicIbvs.from_desired_points(SQUARE_D, interaction=interaction, gain=gain)
    for _ in range(20):
        P = SQUARE_D + rng.normal(scale=0.05, size=(4, 3))
        r = ctrl.step(P)
        L = ctrl.interaction_matrix(P)
        e = point_features(P) - ctrl.s_star
        v_ref, lam_ref, rank = ibvs_velocity(L, e, gain)
        assert r.status is ServoStatus.OK and rank == 6
        np.testing.assert_allclose(r.e, e, atol=1e-15)
        assert r.error_sq == pytest.approx(float(e @ e), rel=1e-12)
        assert r.gain == pytest.approx(lam_ref, rel=1e-12)
        np.testing.assert_allclose(r.v, v_ref, rtol=1e-9, atol=1e-12)
        # v = -lambda L^+ e with the exact pseudo-inverse
        np.testing.assert_allclose(r.v, -lam_ref * np.linalg.pinv(L) @ e, rtol=1e-9, atol=1e-12)


def test_mean_and_desired_interaction_matrices():
    rng = np.random.default_rng(2)
    P = SQUARE_D + rng.normal(scale=0.05, size=(4, 3))
    x_d, y_d, Z_d = project_points(SQUARE_D)
    L_star = interaction_matrix(x_d, y_d, Z_d)
    L_cur = interaction_matrix_from_points(P)
    des = ClassicIbvs.from_desired_points(SQUARE_D, interaction="desired")
    mean = ClassicIbvs.from_desired_points(SQUARE_D, interaction="mean")
    cur = ClassicIbvs.from_desired_points(SQUARE_D, interaction=InteractionType.CURRENT)
    np.testing.assert_allclose(des.interaction_matrix(P), L_star)
    np.testing.assert_allclose(des.interaction_matrix(P + 0.1), L_star)  # computed once, from s* and Z*
    np.testing.assert_allclose(mean.interaction_matrix(P), 0.5 * (L_cur + L_star))
    np.testing.assert_allclose(cur.interaction_matrix(P), L_cur)
    e = point_features(P) - des.s_star
    np.testing.assert_allclose(des.step(P).v, -0.5 * np.linalg.pinv(L_star) @ e, rtol=1e-10)
    np.testing.assert_allclose(mean.step(P).v, -0.5 * np.linalg.pinv(0.5 * (L_cur + L_star)) @ e, rtol=1e-9)
    np.testing.assert_allclose(ibvs_step(P, des.s_star, 0.5, "mean", Z_d).v, mean.step(P).v)
    # DESIRED and MEAN need the desired depths
    with pytest.raises(ConfigurationError):
        ClassicIbvs(des.s_star, interaction="mean")
    with pytest.raises(ConfigurationError):
        ClassicIbvs(des.s_star, Z_d, interaction="paraperspective")


def test_at_the_desired_pose_the_command_is_zero():
    ctrl = ClassicIbvs.from_desired_points(SQUARE_D)
    r = ctrl.step(SQUARE_D)
    assert r.status is ServoStatus.OK and r.error_sq == 0.0
    np.testing.assert_allclose(r.v, 0.0, atol=1e-15)


def test_constant_gain_gives_exponential_decrease_with_rate_one_minus_lambda_dt():
    """Close to the goal the sampled loop is e(k+1) = (1 - lambda dt) e(k) (+ O(|e|^2))."""
    lam, dt = 0.5, 0.04
    cdMo = SE3(np.eye(3), np.array([0.0, 0.0, 0.75]))
    P_o = SQUARE_D - [0.0, 0.0, 0.75]
    ctrl = ClassicIbvs.from_desired_points(cdMo.apply(P_o), gain=lam)
    small = SE3(exp_so3(np.array([0.01, -0.02, 0.03])), np.array([0.005, -0.004, 0.01]))
    robot = SimulatorCamera(dt=dt)
    wMo = robot.get_position() @ (small @ cdMo)
    norms = []
    for _ in range(60):
        r = ctrl.step((robot.get_position().inverse() @ wMo).apply(P_o))
        norms.append(math.sqrt(r.error_sq))
        robot.set_velocity(r.v)
    ratios = np.array(norms[1:]) / np.array(norms[:-1])
    assert norms[-1] < 0.35 * norms[0]
    np.testing.assert_allclose(ratios[-20:], 1.0 - lam * dt, atol=2e-4)


def test_rank_deficient_gives_visps_minimum_norm_command():
    P2 = SQUARE_D[:2] + np.array([0.01, 0.02, 0.05])
    ctrl = ClassicIbvs.from_desired_points(SQUARE_D[:2])
    r = ctrl.step(P2)
    assert r.status is ServoStatus.RANK_DEFICIENT and r.status.commanded
    L = interaction_matrix_from_points(P2)
    Lp, rank = pseudo_inverse(L)
    assert rank == 4
    np.testing.assert_allclose(r.v, -0.5 * Lp @ (point_features(P2) - ctrl.s_star), rtol=1e-10)


def test_ill_conditioned_l_falls_back_to_the_svd():
    # four almost collinear points: L^T L is nearly singular, the Cholesky path must not be trusted
    P = np.array([[-0.1, 0.0, 1.0], [0.0, 1e-7, 1.0], [0.1, 0.0, 1.0], [0.2, -1e-7, 1.0]])
    ctrl = ClassicIbvs(np.array([[-0.12, 0.01], [0.0, 0.0], [0.1, 0.02], [0.21, 0.0]]))
    r = ctrl.step(P)
    v_ref, _, rank = ibvs_velocity(interaction_matrix_from_points(P), point_features(P) - ctrl.s_star)
    np.testing.assert_allclose(r.v, v_ref, rtol=1e-8, atol=1e-12)
    assert r.status is (ServoStatus.OK if rank == 6 else ServoStatus.RANK_DEFICIENT)


@pytest.mark.parametrize("bad, status", [
    ((1, 2, np.nan), ServoStatus.NON_FINITE_INPUT),
    ((1, 0, np.nan), ServoStatus.NON_FINITE_INPUT),
    ((0, 0, np.nan), ServoStatus.NON_FINITE_INPUT),
    ((2, 0, np.inf), ServoStatus.NON_FINITE_INPUT),
    ((3, 1, -np.inf), ServoStatus.NON_FINITE_INPUT),
    ((1, 2, 0.0), ServoStatus.INVALID_DEPTH),
    ((0, 2, -0.5), ServoStatus.INVALID_DEPTH),
    ((3, 2, 1e-9), ServoStatus.INVALID_DEPTH),
])
@pytest.mark.parametrize("interaction", ["current", "desired", "mean"])
def test_nan_or_nonpositive_depth_gives_zero_command_and_status(bad, status, interaction):
    i, j, val = bad
    P = SQUARE_D + 0.02
    P[i, j] = val
    ctrl = ClassicIbvs.from_desired_points(SQUARE_D, interaction=interaction, gain=(4, 0.4, 30))
    r = ctrl.step(P)
    assert r.status is status and not r.status.commanded
    assert np.array_equal(r.v, np.zeros(6))
    assert r.error_sq == math.inf and r.gain == 0.0
    # the controller recovers on the next good measurement
    r2 = ctrl.step(SQUARE_D + 0.02)
    assert r2.status is ServoStatus.OK and np.all(np.isfinite(r2.v))


@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # the 1e303 case overflows in the products
def test_nan_in_x_y_and_overflow_never_give_nan_commands():
    ctrl = ClassicIbvs.from_desired_points(SQUARE_D)
    for P in (np.full((4, 3), np.nan), SQUARE_D * [1, 1, 1e-5] + [1e303, 0, 0]):
        r = ctrl.step(P)
        assert not r.status.commanded and np.array_equal(r.v, np.zeros(6))


def test_bad_shapes_and_desired_features_raise_typed_errors():
    ctrl = ClassicIbvs.from_desired_points(SQUARE_D)
    with pytest.raises(InvalidParameterError, match="shape"):
        ctrl.step(SQUARE_D[:3])
    with pytest.raises(InvalidParameterError):
        ClassicIbvs([0.1, np.nan])
    with pytest.raises(InvalidParameterError):
        ClassicIbvs([0.1, 0.2, 0.3])
    with pytest.raises(InvalidParameterError, match="Z_star"):
        ClassicIbvs([0.1, 0.2], Z_star=-1.0)
    with pytest.raises(InvalidGainError):
        ClassicIbvs.from_desired_points(SQUARE_D, gain=-0.5)
    with pytest.raises(InvalidGainError):
        ClassicIbvs.from_desired_points(SQUARE_D, gain=float("nan"))


def test_continuous_sequencing_starts_from_zero_velocity():
    """ViSP's computeControlLaw(t): v = -lambda e1 + lambda e1(0) exp(-mu t); v(0) = 0."""
    ctrl = ClassicIbvs.from_desired_points(SQUARE_D, gain=(4, 0.4, 30), continuous_mu=4.0)
    P = SQUARE_D + np.array([0.03, -0.02, 0.1])
    np.testing.assert_allclose(ctrl.step(P, t=0.0).v, 0.0, atol=1e-15)
    r = ctrl.step(P + 0.001, t=0.4)
    plain = ClassicIbvs.from_desired_points(SQUARE_D, gain=(4, 0.4, 30))
    e1_0 = -plain.step(P).v / plain.step(P).gain
    e1 = -plain.step(P + 0.001).v / plain.step(P + 0.001).gain
    np.testing.assert_allclose(r.v, -r.gain * e1 + r.gain * e1_0 * math.exp(-4.0 * 0.4), rtol=1e-9, atol=1e-12)
    with pytest.raises(InvalidParameterError):
        ctrl.step(P)  # t required
    with pytest.raises(InvalidParameterError):
        ctrl.step(P, t=float("nan"))


# -- gains -----------------------------------------------------------------------------------------------------

def test_adaptive_gain_values_and_slope_are_visps():
    g = AdaptiveGain(4.0, 0.4, 30.0)
    assert g(0.0) == pytest.approx(4.0)
    assert g(1e3) == pytest.approx(0.4)
    h = 1e-7
    assert (g(h) - g(0.0)) / h == pytest.approx(-30.0, rel=1e-5)
    assert g.slope(0.0) == pytest.approx(-30.0)
    x = np.linspace(0, 1, 11)
    np.testing.assert_allclose(g.values(x), 3.6 * np.exp(-30.0 / 3.6 * x) + 0.4)
    np.testing.assert_allclose(adaptive_gain_value(x, 4.0, 0.4, 30.0), g.values(x))
    # ViSP's operator()(vpColVector): the infinity norm of the vector
    assert g.of_vector([0.01, -0.05, 0.02]) == pytest.approx(g(0.05))
    assert str(g) == "Zero= 4\tInf= 0.4\tSlope= 30"
    d = AdaptiveGain.visp_default()
    assert (d.gain_at_zero, d.gain_at_infinity, d.slope_at_zero) == (1.666, 0.1666, 1.666)


def test_constant_gain_and_coercion():
    c = AdaptiveGain.constant(0.5)
    assert c.is_constant and c(0.0) == c(1e6) == 0.5 and c.slope() == 0.0
    assert as_gain(0.5) == c and as_gain((4, 0.4, 30)) == AdaptiveGain(4, 0.4, 30)
    assert AdaptiveGain(2.0, 2.0, 5.0).is_constant  # l0 == linf: ViSP sets b = 0


@pytest.mark.parametrize("args", [(float("nan"), 0.4, 30), (4, float("inf"), 30), (4, 0.4, -1), (-4, 0.4, 30),
                                  (0.4, 4, 30), (4, 0.4, 1e308), (4, 0.0, 30), (1e308 * 10, 0.4, 30)])
def test_adaptive_gain_validation(args):
    with pytest.raises(InvalidGainError):
        AdaptiveGain(*args)
    with pytest.raises(ValueError):
        AdaptiveGain(*args)


# -- PBVS ------------------------------------------------------------------------------------------------------

def test_pbvs_interaction_matrix_matches_finite_differences():
    rng = np.random.default_rng(3)
    cdMc = SE3(exp_so3(rng.normal(size=3) * 0.8), rng.normal(size=3))
    L = pbvs_interaction_matrix(cdMc)
    h = 1e-6
    for _ in range(3):
        xi = rng.normal(size=6)
        ds = (pbvs_features(cdMc @ SE3.exp(xi * h)) - pbvs_features(cdMc @ SE3.exp(-xi * h))) / (2 * h)
        np.testing.assert_allclose(ds, L @ xi, rtol=1e-6, atol=1e-7)


def test_pbvs_law_closed_form():
    rng = np.random.default_rng(4)
    cdMc = SE3(exp_so3(rng.normal(size=3) * 0.5), rng.normal(size=3) * 0.3)
    v, lam = pbvs_velocity(cdMc, 0.7)
    assert lam == 0.7
    np.testing.assert_allclose(v[:3], -0.7 * cdMc.R.T @ cdMc.t, atol=1e-12)
    np.testing.assert_allclose(v[3:], -0.7 * log_so3(cdMc.R), atol=1e-12)
    r = Pbvs(0.7).step(cdMc)
    np.testing.assert_allclose(r.v, v, atol=1e-12)
    assert r.status is ServoStatus.OK


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("gain", [0.5, (4.0, 0.4, 30.0)])
def test_pbvs_converges_from_a_random_pose(seed, gain):
    rng = np.random.default_rng(seed)
    cdMo = SE3(exp_so3(rng.normal(size=3) * 0.2), np.array([0.0, 0.0, 0.75]))
    cMo = SE3(exp_so3(rng.normal(size=3) * 0.7), rng.normal(size=3) * 0.3 + [0, 0, 1.0])
    robot = SimulatorCamera(dt=0.04, max_translation_velocity=math.inf, max_rotation_velocity=math.inf)
    wMo = robot.get_position() @ cMo
    ctrl = Pbvs(gain)
    for _ in range(1500):
        r = ctrl.step_from_poses(robot.get_position().inverse() @ wMo, cdMo)
        if r.error_sq < 1e-12:
            break
        robot.set_velocity(r.v)
    assert r.error_sq < 1e-12
    d, ang = (robot.get_position().inverse() @ wMo).distance_to(cdMo)
    assert d < 1e-6 and ang < 1e-6


def test_pbvs_non_finite_pose_gives_zero_command():
    r = Pbvs().step(SE3(np.eye(3), np.array([0.0, np.nan, 1.0])))
    assert r.status is ServoStatus.NON_FINITE_INPUT and np.array_equal(r.v, np.zeros(6))


# -- the simulated camera --------------------------------------------------------------------------------------

def test_simulator_camera_applies_the_exponential_map_on_the_right():
    rng = np.random.default_rng(5)
    wMc0 = SE3(exp_so3(rng.normal(size=3)), rng.normal(size=3))
    robot = SimulatorCamera(wMc0, dt=0.04)
    v = np.array([0.1, -0.2, 0.05, 0.3, 0.1, -0.4])
    applied = robot.set_velocity(v)
    np.testing.assert_array_equal(applied, v)
    expected = wMc0 @ SE3.exp(v * 0.04)
    np.testing.assert_allclose(robot.get_position().matrix(), expected.matrix(), atol=1e-14)
    # a constant twist held over two half steps equals one full step (exact integration)
    r2 = SimulatorCamera(wMc0, dt=0.02)
    r2.set_velocity(v)
    r2.set_velocity(v)
    np.testing.assert_allclose(r2.get_position().matrix(), expected.matrix(), atol=1e-14)
    with pytest.raises(InvalidParameterError):
        robot.set_velocity([np.nan] * 6)
    with pytest.raises(InvalidParameterError):
        SimulatorCamera(dt=0.0)


def test_saturation_scales_the_whole_twist_like_visp():
    v_max = [1, 1, 1, math.pi / 2, math.pi / 2, math.pi / 2]
    v_sat, scale = saturate_velocities([2.0, 0.5, 0.0, 0.0, 0.0, 3.0], v_max)
    s = min(1 / 2.0, (math.pi / 2) / 3.0)
    assert scale == pytest.approx(s)
    np.testing.assert_allclose(v_sat, np.array([2.0, 0.5, 0.0, 0.0, 0.0, 3.0]) * s)
    robot = SimulatorCamera()
    robot.set_velocity([0.0, 0.0, 5.0, 0, 0, 0])
    assert robot.n_saturated == 1
    np.testing.assert_allclose(robot.get_position().t, [0, 0, 0.04])


@pytest.mark.parametrize("angle", [0.0, 1e-9, 1e-5, 3e-4, 0.3, 2.5])
def test_visp_exponential_map_equals_the_se3_exponential(angle):
    rng = np.random.default_rng(6)
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    v = np.concatenate([rng.normal(size=3), axis * angle / 0.04])
    dR, dt = visp_exponential_map(v, 0.04)
    ref = SE3.exp(v * 0.04)
    np.testing.assert_allclose(dR, ref.R, atol=1e-13)
    np.testing.assert_allclose(dt, ref.t, atol=1e-13)


def test_batched_simulator_camera():
    rng = np.random.default_rng(7)
    v = rng.normal(size=(3, 6)) * 0.2
    v[1, 2] = 4.0  # saturates
    robot = SimulatorCamera(SE3.identity(3), dt=0.04)
    applied = robot.set_velocity(v)
    assert robot.n_saturated == 1
    for b in range(3):
        single = SimulatorCamera(dt=0.04)
        np.testing.assert_allclose(single.set_velocity(v[b]), applied[b])
        np.testing.assert_allclose(robot.get_position()[b].matrix(), single.get_position().matrix(), atol=1e-14)
