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


def _random_sway(B: int, seed: int = 0) -> PendulumSway:
    rng = np.random.default_rng(seed)
    return PendulumSway(rng.uniform(0.1, 0.6, B), np.deg2rad(rng.uniform(5, 15, B)), rng.uniform(4, 10, B),
                        rng.uniform(0, 2 * np.pi, B))


def test_chunked_max_speed_and_sweep_are_the_unchunked_numbers_exactly():
    """The bounding gammas of the reproduction depend on these: the chunking must not change a bit."""
    for m in (PendulumSway(0.4), PendulumSway(np.array([0.1, 0.6])), _random_sway(300)):
        t = m._period_samples(4096)
        want_v = np.max(np.linalg.norm(m.velocity(t), axis=-1), axis=0)
        np.testing.assert_array_equal(m.max_speed(), want_v)
        t = m._period_samples(2048)
        eq = np.stack([np.zeros_like(np.asarray(m.r, float))] * 2 + [-np.asarray(m.r, float)], -1)
        want_d = 2.0 * np.max(np.linalg.norm(m._P(t) - eq, axis=-1), axis=0)
        np.testing.assert_array_equal(m.sweep(), want_d)


def test_max_speed_memory_is_flat_per_trial():
    """Peak allocation of max_speed / sweep for 4096 samples x B trials: O(1) per trial beyond the output (the
    unchunked sampling needed 4096 x 3 floats x several temporaries, ~390 KB per trial)."""
    import tracemalloc

    peaks = {}
    for B in (500, 4000):
        m = _random_sway(B)
        tracemalloc.start()
        m.max_speed()
        m.sweep()
        peaks[B] = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    assert peaks[4000] < 16e6  # unchunked: > 4096 * 4000 * 3 * 8 B = 393 MB
    assert peaks[4000] < 2.0 * peaks[500]  # flat in the number of trials (chunks of fixed size)
