import numpy as np
import pytest

from harvest_servo.errors import InvalidParameterError
from harvest_servo.worlds.fruit_motion import PendulumSway, sway_for_sweep


def test_sweep_matches_seed_dc():
    d_c = PendulumSway(np.array([0.1, 0.2, 0.3, 0.4, 0.5, 0.6])).sweep() * 1e3
    np.testing.assert_allclose(d_c, [35, 70, 105, 140, 175, 210], atol=2.0)
    assert np.isclose(sway_for_sweep(0.1389), 0.4, rtol=1e-3)


def test_velocity_is_derivative_of_offset():
    m = PendulumSway(0.4, phase=0.3)
    for t in (0.0, 0.1, 0.77, 2.0):
        h = 1e-6
        fd = (m.offset(t + h) - m.offset(t - h)) / (2 * h)
        np.testing.assert_allclose(m.velocity(t), fd, atol=1e-6)
    np.testing.assert_allclose(m.offset(0.0), 0.0)


def test_batched_and_validation():
    m = PendulumSway(np.array([0.1, 0.4]))
    assert m.offset(1.0).shape == (2, 3)
    assert m.max_speed().shape == (2,)
    assert np.isclose(m.max_speed()[1] / m.max_speed()[0], 4.0)
    with pytest.raises(InvalidParameterError, match="r"):
        PendulumSway(-0.1)
