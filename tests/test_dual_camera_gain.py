"""Gain analysis (17)-(20) of Wang et al. against brute-force eigenvalue scans."""

import json
import math

import numpy as np
import pytest

from harvest_servo.analysis.dual_camera_gain import (
    analyze_dual_camera_gain,
    loop_matrix,
    lyapunov_difference_matrix,
    optimal_gain,
    seed_eq20_upper,
    spectral_gain_upper,
    stable_gain_upper,
)
from harvest_servo.analysis.harvest_time import (
    SimulatedTimeModel,
    harvest_time_from_iterations_s,
    harvest_time_s,
    iterations_from_time,
)
from harvest_servo.errors import InvalidParameterError


def _brute_upper(M, s_max=2.0, n=200001):
    s = np.linspace(1e-6, s_max, n)
    ok = np.array([np.linalg.eigvalsh(lyapunov_difference_matrix(M, x))[-1] < 0 for x in s[::100]])
    # refine around the first failure
    idx = np.argmin(ok) if not ok.all() else len(ok) - 1
    lo, hi = s[::100][max(idx - 1, 0)], s[::100][idx]
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if np.linalg.eigvalsh(lyapunov_difference_matrix(M, mid))[-1] < 0:
            lo = mid
        else:
            hi = mid
    return lo


def test_paper_interval_reproduced_with_our_focal_lengths():
    a = analyze_dual_camera_gain(390.0, 500.0, (0.56, 0.68), (0.16, 0.18))
    assert a.optimal[0] == pytest.approx(0.1835, abs=5e-4)
    assert a.optimal[1] == pytest.approx(0.2507, abs=5e-4)
    # optimal = 1/m at each extreme; stable = 2/m_max
    m1 = 500 * 0.68 / (390 * 0.16)
    assert a.stable[1] == pytest.approx(2 / m1, rel=1e-12)
    d = a.to_dict()
    assert set(d) == {"stable", "optimal", "cases"}
    json.dumps(d)


@pytest.mark.parametrize("theta,fy_eih", [(0.0, None), (0.4, 560.0), (-1.0, 450.0), (math.pi / 3, 700.0)])
def test_closed_form_stable_upper_matches_brute_force(theta, fy_eih):
    M = loop_matrix(390.0, 500.0, 0.6, 0.17, theta_rad=theta, fy_eih_px=fy_eih)
    if np.linalg.eigvalsh(M + M.T)[0] <= 0:
        assert stable_gain_upper(M) == 0.0
        return
    assert stable_gain_upper(M) == pytest.approx(_brute_upper(M), rel=1e-6)
    assert stable_gain_upper(M) <= seed_eq20_upper(M) + 1e-12
    assert stable_gain_upper(M) <= spectral_gain_upper(M) + 1e-12


def test_optimal_gain_minimises_worst_case_decrease():
    for M in (loop_matrix(390, 500, 0.6, 0.17), loop_matrix(390, 500, 0.6, 0.17, theta_rad=0.5, fy_eih_px=600)):
        s_opt = optimal_gain(M)
        grid = np.linspace(1e-4, stable_gain_upper(M), 4001)
        worst = [np.linalg.norm(np.eye(2) - s * M, 2) for s in grid]
        assert s_opt == pytest.approx(grid[int(np.argmin(worst))], abs=2 * (grid[1] - grid[0]))


def test_linear_error_dynamics_converge_inside_and_diverge_outside():
    a = analyze_dual_camera_gain(390.0, 500.0)
    hi = a.stable[1]
    rng = np.random.default_rng(3)
    for zf in (0.56, 0.62, 0.68):
        for ze in (0.16, 0.17, 0.18):
            M = loop_matrix(390.0, 500.0, zf, ze)
            for s, conv in ((0.5 * hi, True), (0.95 * hi, True), (2.0 / M[0, 0] * 1.05, False)):
                e = rng.normal(0, 100, 2)
                for _ in range(200):
                    e = (np.eye(2) - s * M) @ e
                assert (np.linalg.norm(e) < 1e-3) == conv


def test_seed_typo_is_not_the_lyapunov_difference():
    M = loop_matrix(390.0, 500.0, 0.6, 0.17)
    e = np.array([3.0, -2.0])
    s = 0.2
    dv = np.sum(((np.eye(2) - s * M) @ e) ** 2) - e @ e
    assert e @ lyapunov_difference_matrix(M, s) @ e == pytest.approx(dv, rel=1e-12)


def test_bad_inputs_name_the_field():
    with pytest.raises(InvalidParameterError, match="f_eth_px"):
        analyze_dual_camera_gain(-1.0, 500.0)
    with pytest.raises(InvalidParameterError, match=r"z_eih_range_m\[1\]"):
        analyze_dual_camera_gain(390.0, 500.0, (0.56, 0.68), (0.18, 0.16))
    with pytest.raises(ValueError):
        analyze_dual_camera_gain(390.0, 500.0, (0.0, 0.68))


def test_time_model_eq11():
    assert harvest_time_s(3.10) == pytest.approx(21.20, abs=0.01)
    assert iterations_from_time(21.20) == pytest.approx(3.10, abs=0.01)
    assert harvest_time_from_iterations_s(6.0, [4.0, 5.0]) == 15.0
    tm = SimulatedTimeModel()
    assert tm.iteration_s(np.zeros(4), collided=True) > tm.iteration_s(np.zeros(4))
    assert tm.move_time_s(np.array([0.06, 0.0, math.radians(30), 0.0])) == pytest.approx(2.0)
    with pytest.raises(InvalidParameterError, match="n_iterations"):
        harvest_time_s(-1)
