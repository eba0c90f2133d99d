"""The sway predictor (estimation/sway_predictor.py): identifies a known swing frequency, predicts ahead better
than constant-velocity extrapolation, handles late (out-of-sequence) measurements, rejects bad input."""

import math

import numpy as np
import pytest

from harvest_servo.errors import InvalidMeasurementError, InvalidParameterError
from harvest_servo.estimation.sway_predictor import FrequencyBank, SwayModel, SwayPredictor, oscillator_transition
from harvest_servo.worlds.fruit_motion import PendulumSway

M0 = np.array([0.5, 0.4, 2.5])


def _feed(p: SwayPredictor, sway: PendulumSway, T: float, n: int, sigma: float, rng: np.random.Generator):
    for k in range(n):
        t = k * T
        p.update(M0 + sway.offset(t) + rng.normal(0.0, sigma, 3), t, sigma)


@pytest.mark.parametrize("omega", [3.0, 7.0, 12.0])
def test_identifies_a_known_frequency_within_a_few_percent(omega):
    sway = PendulumSway(0.4, np.deg2rad(10.0), omega, 0.3)
    p = SwayPredictor(SwayModel(omega0_rad_s=5.0))
    _feed(p, sway, 1 / 30, 180, 0.002, np.random.default_rng(1))
    assert abs(p.omega / omega - 1.0) < 0.02, p.omega


def test_bank_is_global_where_the_ekf_alone_locks_onto_the_subharmonic():
    sway = PendulumSway(0.4, np.deg2rad(10.0), 7.0, 0.3)
    bank = FrequencyBank()
    rng = np.random.default_rng(2)
    for k in range(60):
        t = k / 30
        bank.update(M0 + sway.offset(t) + rng.normal(0, 0.005, 3), t, 0.005**2)
    assert abs(bank.estimate() / 7.0 - 1.0) < 0.03


def test_predicts_133ms_ahead_far_better_than_constant_velocity():
    sway = PendulumSway(0.4, np.deg2rad(10.0), 7.0, 1.0)
    rng = np.random.default_rng(3)
    p = SwayPredictor()
    T, h, sigma = 1 / 30, 0.1 + 1 / 30, 0.0005
    err_p, err_cv = [], []
    prev = None
    for k in range(240):
        t = k * T
        z = M0 + sway.offset(t) + rng.normal(0, sigma, 3)
        p.update(z, t, sigma)
        truth = M0 + sway.offset(t + h)
        if k >= 120:
            err_p.append(np.linalg.norm(p.predict(t + h).position_m - truth))
            err_cv.append(np.linalg.norm(z + (z - prev) / T * h - truth))
        prev = z
    rms_p, rms_cv = np.sqrt(np.mean(np.square(err_p))), np.sqrt(np.mean(np.square(err_cv)))
    assert rms_p < 0.003  # m
    assert rms_p < rms_cv / 5


def test_velocity_is_the_derivative_of_the_predicted_position():
    sway = PendulumSway(0.4, np.deg2rad(10.0), 7.0)
    p = SwayPredictor()
    _feed(p, sway, 1 / 30, 90, 0.001, np.random.default_rng(4))
    t, d = 3.2, 1e-5
    fd = (p.predict(t + d).position_m - p.predict(t - d).position_m) / (2 * d)
    assert np.allclose(p.predict(t).velocity_m_s, fd, atol=1e-6)


def test_out_of_sequence_measurement_is_refiltered_in_order():
    rng = np.random.default_rng(5)
    zs = [(k / 30, M0 + rng.normal(0, 0.01, 3)) for k in range(12)]
    a, b = SwayPredictor(), SwayPredictor()
    for t, z in zs:
        a.update(z, t, 0.01)
    order = [*zs[:8], zs[9], zs[10], zs[11], zs[8]]  # the 9th arrives last
    for t, z in order:
        b.update(z, t, 0.01)
    assert np.allclose(a.predict(1.0).position_m, b.predict(1.0).position_m, atol=1e-12)


def test_measurement_older_than_the_history_is_dropped():
    p = SwayPredictor(SwayModel(history_s=0.5))
    for k in range(60):
        p.update(M0, k / 30, 0.01)
    before = p.predict(2.0).position_m
    assert p.update(M0 + 0.1, 0.1, 0.01) is False
    assert np.allclose(p.predict(2.0).position_m, before)


@pytest.mark.parametrize("bad", [[np.nan, 0, 0], [0, np.inf, 0], [1, 2]])
def test_non_finite_or_malformed_measurement_raises(bad):
    with pytest.raises(InvalidMeasurementError):
        SwayPredictor().update(np.array(bad, float), 0.0, 0.01)


def test_non_finite_stamp_or_sigma_raises():
    with pytest.raises(InvalidMeasurementError):
        SwayPredictor().update(M0, math.nan, 0.01)
    with pytest.raises(InvalidMeasurementError):
        SwayPredictor().update(M0, 0.0, 0.0)


def test_bad_model_parameters_name_the_field():
    with pytest.raises(InvalidParameterError, match="damping"):
        SwayModel(damping=1.5)
    with pytest.raises(InvalidParameterError, match="omega0_rad_s"):
        SwayModel(omega0_rad_s=100.0)
    with pytest.raises(InvalidParameterError, match="harmonics"):
        SwayModel(harmonics=(1, 1))


def test_before_any_measurement_the_prediction_is_nan():
    p = SwayPredictor()
    assert not p.initialised
    assert np.all(np.isnan(p.predict(0.0).position_m))


@pytest.mark.parametrize("zeta", [0.0, 0.3])
def test_oscillator_transition_is_exact(zeta):
    Om, dt = 6.0, 0.07
    a, b, c, d = oscillator_transition(Om, zeta, dt)
    # composition: two half steps equal one step; backwards undoes forwards
    h = np.array(oscillator_transition(Om, zeta, dt / 2)).reshape(2, 2)
    assert np.allclose(h @ h, [[a, b], [c, d]])
    back = np.array(oscillator_transition(Om, zeta, -dt)).reshape(2, 2)
    assert np.allclose(back @ np.array([[a, b], [c, d]]), np.eye(2))
