"""Forward kinematics and the geometric Jacobian of DH chains (Panda, standard vs modified convention)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from harvest_servo.errors import ConfigurationError, HarvestServoError, InvalidParameterError
from harvest_servo.geometry.se3 import SE3
from harvest_servo.geometry.so3 import exp_so3, log_so3
from harvest_servo.robots.dh import DHChain, forward_kinematics, geometric_jacobian, link_poses, manipulability
from harvest_servo.robots.panda import PANDA_Q_HOME, panda

CHAIN = panda()
TOOLS = [
    None,
    SE3(np.eye(3), np.array([0.0, 0.0, 0.1034])),  # Franka hand TCP
    SE3(exp_so3(np.array([0.3, -0.2, 0.9])), np.array([0.05, -0.03, 0.08])),  # an eye-in-hand camera
]


def _rand_q(rng: np.random.Generator, chain: DHChain = CHAIN) -> np.ndarray:
    return rng.uniform(chain.q_min, chain.q_max)


def test_panda_flange_at_zero_matches_published_values() -> None:
    P = forward_kinematics(CHAIN, np.zeros(7))
    np.testing.assert_allclose(P.t, [0.088, 0.0, 0.926], atol=1e-12)
    np.testing.assert_allclose(P.R, np.diag([1.0, -1.0, -1.0]), atol=1e-12)


def test_panda_home_matches_franka_ready_pose() -> None:
    # Franka's O_T_EE at the "ready" posture with the hand (TCP 0.1034 m past the flange) is ~[0.307, 0, 0.487].
    P = forward_kinematics(CHAIN, PANDA_Q_HOME, TOOLS[1])
    np.testing.assert_allclose(P.t, [0.3069, 0.0, 0.4869], atol=2e-4)
    c = np.cos(np.pi / 4)
    np.testing.assert_allclose(P.R, [[c, -c, 0.0], [-c, -c, 0.0], [0.0, 0.0, -1.0]], atol=1e-9)


def test_panda_limits_are_the_datasheet_values() -> None:
    np.testing.assert_allclose(CHAIN.q_max, [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])
    np.testing.assert_allclose(CHAIN.q_min, [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])
    np.testing.assert_allclose(CHAIN.qdot_max, [2.175] * 4 + [2.61] * 3)
    assert CHAIN.within_limits(CHAIN.q_home)
    assert CHAIN.n == 7 and CHAIN.convention == "modified"


def test_link_poses_chain_up_to_the_flange() -> None:
    poses = link_poses(CHAIN, PANDA_Q_HOME)
    assert len(poses) == CHAIN.n + 2
    np.testing.assert_allclose(poses[0].t, 0.0)
    np.testing.assert_allclose(poses[1].t, [0.0, 0.0, 0.333], atol=1e-12)
    last = poses[-2].compose(SE3(np.eye(3), np.array([0.0, 0.0, 0.107])))
    np.testing.assert_allclose(poses[-1].t, last.t, atol=1e-12)
    for p in poses:
        np.testing.assert_allclose(p.R @ p.R.T, np.eye(3), atol=1e-12)


def test_base_pose_is_applied() -> None:
    base = SE3(exp_so3(np.array([0.0, 0.0, 0.7])), np.array([1.0, -2.0, 0.5]))
    moved = panda(base=base)
    q = PANDA_Q_HOME + 0.1
    expect = base.compose(forward_kinematics(CHAIN, q))
    got = forward_kinematics(moved, q)
    np.testing.assert_allclose(got.t, expect.t, atol=1e-12)
    np.testing.assert_allclose(got.R, expect.R, atol=1e-12)


def _fd_jacobian(chain: DHChain, q: np.ndarray, tool: SE3 | None, h: float = 1e-6) -> np.ndarray:
    J = np.zeros((6, chain.n))
    for i in range(chain.n):
        dq = np.zeros(chain.n)
        dq[i] = h
        Pp, Pm = forward_kinematics(chain, q + dq, tool), forward_kinematics(chain, q - dq, tool)
        J[:3, i] = (Pp.t - Pm.t) / (2 * h)
        J[3:, i] = log_so3(Pp.R @ Pm.R.T) / (2 * h)  # base-frame angular velocity
    return J


@pytest.mark.parametrize("tool_idx", range(len(TOOLS)))
def test_jacobian_matches_finite_differences(tool_idx: int) -> None:
    rng = np.random.default_rng(10 + tool_idx)
    tool = TOOLS[tool_idx]
    for _ in range(5):
        q = _rand_q(rng)
        np.testing.assert_allclose(geometric_jacobian(CHAIN, q, tool), _fd_jacobian(CHAIN, q, tool), atol=1e-7)


def _random_standard_chain(rng: np.random.Generator, n: int) -> DHChain:
    return DHChain(
        a=rng.uniform(-0.3, 0.3, n), d=rng.uniform(-0.3, 0.3, n), alpha=rng.uniform(-np.pi, np.pi, n),
        theta_offset=rng.uniform(-1, 1, n), q_min=-np.pi * np.ones(n), q_max=np.pi * np.ones(n),
        qdot_max=np.ones(n), convention="standard",
        flange=SE3(exp_so3(rng.normal(size=3)), rng.normal(size=3) * 0.1),
    )


def _to_modified(std: DHChain) -> DHChain:
    """Same robot in the modified convention: shift (a, alpha) one row down; the last pair goes to the flange."""
    n = std.n
    a = np.concatenate([[0.0], std.a[:-1]])
    alpha = np.concatenate([[0.0], std.alpha[:-1]])
    Rx = exp_so3(np.array([std.alpha[-1], 0.0, 0.0]))
    tail = SE3(Rx, np.array([std.a[-1], 0.0, 0.0]))
    return DHChain(a=a, d=std.d, alpha=alpha, theta_offset=std.theta_offset, q_min=std.q_min, q_max=std.q_max,
                   qdot_max=np.ones(n), convention="modified", flange=tail.compose(std.flange))


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(1, 7))
def test_standard_and_modified_conventions_agree(seed: int, n: int) -> None:
    rng = np.random.default_rng(seed)
    std = _random_standard_chain(rng, n)
    mod = _to_modified(std)
    tool = SE3(exp_so3(rng.normal(size=3)), rng.normal(size=3) * 0.1)
    q = rng.uniform(-np.pi, np.pi, n)
    Ps, Pm = forward_kinematics(std, q, tool), forward_kinematics(mod, q, tool)
    np.testing.assert_allclose(Ps.t, Pm.t, atol=1e-12)
    np.testing.assert_allclose(Ps.R, Pm.R, atol=1e-12)
    np.testing.assert_allclose(geometric_jacobian(std, q, tool), geometric_jacobian(mod, q, tool), atol=1e-12)
    np.testing.assert_allclose(geometric_jacobian(std, q, tool), _fd_jacobian(std, q, tool), atol=1e-6)


def test_standard_planar_two_link_closed_form() -> None:
    l1, l2 = 0.4, 0.3
    arm = DHChain(a=[l1, l2], d=[0.0, 0.0], alpha=[0.0, 0.0], q_min=[-3.0, -3.0], q_max=[3.0, 3.0],
                  qdot_max=[1.0, 1.0], convention="standard")
    q = np.array([0.5, -1.1])
    P = forward_kinematics(arm, q)
    np.testing.assert_allclose(P.t, [l1 * np.cos(0.5) + l2 * np.cos(-0.6), l1 * np.sin(0.5) + l2 * np.sin(-0.6), 0],
                               atol=1e-12)
    J = geometric_jacobian(arm, q)
    np.testing.assert_allclose(J[5], [1.0, 1.0])
    np.testing.assert_allclose(J[0], [-P.t[1], -l2 * np.sin(-0.6)], atol=1e-12)


def test_panda_is_singular_when_stretched() -> None:
    assert manipulability(geometric_jacobian(CHAIN, np.zeros(7))) < 1e-12
    assert manipulability(geometric_jacobian(CHAIN, PANDA_Q_HOME)) > 1e-2


@pytest.mark.parametrize(
    ("q", "fragment"),
    [(np.zeros(6), "q has shape"), (np.array([0, 0, 0, np.nan, 0, 0, 0]), "q contains NaN")],
)
def test_bad_q_is_rejected_with_field_name(q: np.ndarray, fragment: str) -> None:
    with pytest.raises(InvalidParameterError, match=fragment):
        forward_kinematics(CHAIN, q)
    with pytest.raises(ValueError):
        geometric_jacobian(CHAIN, q)


def test_check_limits_names_joint_and_range() -> None:
    with pytest.raises(InvalidParameterError, match=r"q\[3\] = 0 rad is outside the valid range \[-3.0718, -0.0698\]"):
        CHAIN.check_limits(np.zeros(7))


def test_bad_chain_parameters_are_rejected() -> None:
    good = dict(a=[0.1], d=[0.0], alpha=[0.0], q_min=[-1.0], q_max=[1.0], qdot_max=[1.0])
    DHChain(**good)
    with pytest.raises(InvalidParameterError, match=r"q_min\[0\] = 1 must be < q_max\[0\] = -1"):
        DHChain(**{**good, "q_min": [1.0], "q_max": [-1.0]})
    with pytest.raises(InvalidParameterError, match="qdot_max"):
        DHChain(**{**good, "qdot_max": [0.0]})
    with pytest.raises(InvalidParameterError, match="d has shape"):
        DHChain(**{**good, "d": [0.0, 0.0]})
    with pytest.raises(ConfigurationError, match="convention"):
        DHChain(**good, convention="craig")
    with pytest.raises(InvalidParameterError, match="q_home"):
        DHChain(**good, q_home=[2.0])
    with pytest.raises(HarvestServoError, match=r"flange\.R"):
        DHChain(**good, flange=SE3(2 * np.eye(3), np.zeros(3)))
