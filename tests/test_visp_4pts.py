"""ViSP's tutorial-ibvs-4pts reproduced: documented iteration counts, loop semantics, the ``servo`` CLI."""

import argparse
import json
import math

import numpy as np
import pytest

from harvest_servo import cli_servo
from harvest_servo.errors import ConfigurationError, HarvestServoError, InvalidGainError, InvalidParameterError
from harvest_servo.geometry.so3 import exp_so3
from harvest_servo.scenarios.visp_4pts import (
    DOCUMENTED_ITERATIONS,
    POINTS_O,
    desired_pose,
    run_visp_4pts,
    start_pose,
    visp_homogeneous_matrix,
)

# ViSP, doc/tutorial/visual-servo/tutorial-boost-vs.dox: "Convergence in 191 iterations with a constant gain.",
# "Convergence in 91 iterations with an adaptive gain.", "Convergence in 98 iterations with an adaptive gain and
# continuous sequencing." (tutorial-ibvs-4pts-plotter*.cpp)
VISP_CONSTANT_0_5 = 191
VISP_ADAPTIVE_4_04_30 = 91
VISP_ADAPTIVE_CONTINUOUS = 98


def _check(res, expected):
    assert res.converged and res.status == "converged"
    assert res.iterations == expected
    assert res.control_steps == expected + 1 == len(res.error_sq) == len(res.velocities)
    assert res.final_error < 1e-4 and res.final_error == res.error_sq[-1]
    assert res.error_sq[-2] >= 1e-4  # ViSP would not have stopped one iteration earlier
    assert res.documented_iterations == expected
    assert res.camera_poses.shape == (expected + 2, 4, 4)
    assert res.n_saturated == 0


def test_constant_gain_gives_visps_191_iterations():
    res = run_visp_4pts(0.5)
    _check(res, VISP_CONSTANT_0_5)
    assert np.all(res.gains == 0.5)
    assert run_visp_4pts().iterations == VISP_CONSTANT_0_5  # lambda = 0.5 is the default


def test_adaptive_gain_gives_visps_91_iterations():
    res = run_visp_4pts(adaptive=(4, 0.4, 30))
    _check(res, VISP_ADAPTIVE_4_04_30)
    assert 0.4 < res.gains[0] < 0.41 and res.gains[-1] > 3.5  # small gain far away, large near the goal


def test_adaptive_gain_with_continuous_sequencing_gives_visps_98_iterations():
    res = run_visp_4pts(adaptive=(4, 0.4, 30), continuous=True)
    _check(res, VISP_ADAPTIVE_CONTINUOUS)
    np.testing.assert_allclose(res.velocities[0], 0.0, atol=1e-15)


def test_documented_table():
    assert DOCUMENTED_ITERATIONS[("lambda=0.5", "current", False)] == 191
    assert DOCUMENTED_ITERATIONS[("adaptive=4,0.4,30", "current", False)] == 91


@pytest.mark.parametrize("interaction", ["desired", "mean"])
@pytest.mark.parametrize("kw", [{}, {"adaptive": (4, 0.4, 30)}])
def test_desired_and_mean_variants_converge(interaction, kw):
    res = run_visp_4pts(interaction=interaction, **kw)
    assert res.converged and res.final_error < 1e-4 and res.documented_iterations is None
    assert res.interaction == interaction


def test_max_iterations_bounds_visps_counter():
    assert run_visp_4pts(0.5, max_iterations=191).converged
    r = run_visp_4pts(0.5, max_iterations=190)
    assert not r.converged and r.iterations == 190 and r.control_steps == 191 and r.status == "max_iterations"
    assert r.final_error >= 1e-4
    r0 = run_visp_4pts(0.5, max_iterations=0)
    assert r0.iterations == 0 and r0.control_steps == 1 and not r0.converged


def test_scenario_geometry_is_visps():
    # vpHomogeneousMatrix(tx, ty, tz, tux, tuy, tuz) takes a theta-u vector
    cMo = start_pose()
    np.testing.assert_allclose(cMo.t, [0.15, -0.1, 1.0])
    np.testing.assert_allclose(cMo.R, exp_so3(np.deg2rad([10.0, -10.0, 50.0])))
    np.testing.assert_allclose(visp_homogeneous_matrix(0, 0, 0, 0, 0, math.pi / 2).R @ [1, 0, 0], [0, 1, 0],
                               atol=1e-15)
    P = desired_pose().apply(POINTS_O)
    np.testing.assert_allclose(P[:, :2] / P[:, 2:], np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * 0.1 / 0.75)
    # the simulated camera ends near the desired pose (||e||^2 < 1e-4 is a loose test: ~1 cm here)
    res = run_visp_4pts(adaptive=(4, 0.4, 30))
    wMo = start_pose()  # wMc = identity at the start
    wMc = res.camera_poses[-1]
    cMo_end = np.linalg.inv(wMc) @ wMo.matrix()
    np.testing.assert_allclose(cMo_end[:3, 3], [0, 0, 0.75], atol=1e-2)
    np.testing.assert_allclose(cMo_end[:3, :3], np.eye(3), atol=1e-2)


@pytest.mark.parametrize("kw, err", [
    ({"lambda_": float("nan")}, InvalidGainError), ({"lambda_": -1.0}, InvalidGainError),
    ({"lambda_": float("inf")}, InvalidGainError), ({"lambda_": 1e308}, InvalidGainError),
    ({"lambda_": 0.5, "adaptive": (4, 0.4, 30)}, ConfigurationError),
    ({"adaptive": (4, 0.4)}, InvalidGainError), ({"adaptive": (60, 0.4, 30)}, InvalidGainError),
    ({"interaction": "both"}, ConfigurationError), ({"max_iterations": -1}, InvalidParameterError),
    ({"max_iterations": 2.5}, InvalidParameterError), ({"dt": 0.0}, InvalidParameterError),
])
def test_bad_arguments_raise_typed_errors(kw, err):
    with pytest.raises(err):
        run_visp_4pts(**kw)


# -- the CLI, through a locally built parser (the main CLI mounts the same function) ---------------------------

def _parser():
    p = argparse.ArgumentParser(prog="harvest-servo")
    sub = p.add_subparsers(dest="command", required=True)
    cli_servo.add_servo_parser(sub)
    return p


def _run(argv):
    args = _parser().parse_args(argv)
    return args.func(args)


def _strict_json(text):
    def bad(c):
        raise AssertionError(f"non-standard JSON constant {c}")
    return json.loads(text, parse_constant=bad)


def test_cli_json_constant_and_adaptive(capsys):
    assert _run(["servo", "visp-4pts", "--json"]) == 0
    d = _strict_json(capsys.readouterr().out)
    assert d == {"iterations": 191, "converged": True, "final_error": pytest.approx(9.6847e-05, rel=1e-4)}
    assert _run(["servo", "visp-4pts", "--adaptive", "4", "0.4", "30", "--json"]) == 0
    d = _strict_json(capsys.readouterr().out)
    assert d["iterations"] == 91 and d["converged"] is True and d["final_error"] < 1e-4
    assert _run(["servo", "visp-4pts", "--lambda", "0.5", "--interaction", "mean", "--max-iterations", "10",
                 "--json"]) == 0
    d = _strict_json(capsys.readouterr().out)
    assert d["iterations"] == 10 and d["converged"] is False and math.isfinite(d["final_error"])


def test_cli_text_output(capsys):
    assert _run(["servo", "visp-4pts"]) == 0
    out = capsys.readouterr().out
    assert "191 iterations" in out and "ViSP documents 191" in out


@pytest.mark.parametrize("value", ["nan", "-1", "inf", "0", "1e308", "-inf"])
def test_cli_bad_lambda_names_the_flag(value):
    with pytest.raises(InvalidGainError, match="--lambda") as ei:
        _run(["servo", "visp-4pts", f"--lambda={value}", "--json"])
    assert isinstance(ei.value, HarvestServoError) and isinstance(ei.value, ValueError)


@pytest.mark.parametrize("values, flag", [(["nan", "0.4", "30"], "--adaptive L0"),
                                          (["4", "inf", "30"], "--adaptive LINF"),
                                          (["4", "0.4", "-1"], "--adaptive SLOPE"),
                                          (["4", "0.4", "1e308"], "--adaptive SLOPE"),
                                          (["0.4", "4", "30"], "--adaptive LINF")])
def test_cli_bad_adaptive_names_the_flag(values, flag):
    with pytest.raises(InvalidGainError, match=flag):
        _run(["servo", "visp-4pts", "--adaptive", *values])


@pytest.mark.parametrize("value", ["-5", "nan", "inf", "1e308", "2.5", "ten"])
def test_cli_bad_max_iterations_names_the_flag(value):
    with pytest.raises(InvalidParameterError, match="--max-iterations"):
        _run(["servo", "visp-4pts", f"--max-iterations={value}"])


def test_cli_exclusive_gains_and_choices():
    with pytest.raises(SystemExit):
        _parser().parse_args(["servo", "visp-4pts", "--lambda", "0.5", "--adaptive", "4", "0.4", "30"])
    with pytest.raises(SystemExit):
        _parser().parse_args(["servo", "visp-4pts", "--interaction", "both"])


def test_cli_help_shows_defaults(capsys):
    with pytest.raises(SystemExit):
        _parser().parse_args(["servo", "visp-4pts", "--help"])
    out = capsys.readouterr().out
    for flag in ("--lambda", "--adaptive", "--interaction", "--max-iterations", "--json"):
        assert flag in out
    assert out.count("default") >= 5
