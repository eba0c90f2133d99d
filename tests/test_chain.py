"""The one kinematic chain (revolute + prismatic joints, modified and standard DH): forward kinematics against
chained DH transforms, the geometric Jacobian against finite differences, validation, and the Panda."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from harvest_servo.errors import ConfigurationError, HarvestServoError, InvalidParameterError
from harvest_servo.geometry.se3 import SE3
from harvest_servo.geometry.so3 import exp_so3, log_so3, rot_x, rot_z
from harvest_servo.robots.chain import (
    JointType,
    KinematicChain,
    dh_link_transform,
    forward_kinematics,
    geometric_jacobian,
    joint_axes,
    link_poses,
    manipulability,
)
from harvest_servo.robots.panda import PANDA_Q_HOME, panda
from harvest_servo.robots.scara import ScaraGeometry, scara_chain

CHAIN = panda()
SCARA = scara_chain(ScaraGeometry())
TOOLS = [
    None,
    SE3(np.eye(3), np.array([0.0, 0.0, 0.1034])),  # Franka hand TCP
    SE3(exp_so3(np.array([0.3, -0.2, 0.9])), np.array([0.05, -0.03, 0.08])),  # an eye-in-hand camera
]
P, R = JointType.PRISMATIC, JointType.REVOLUTE


def _rand_q(rng: np.random.Generator, chain: KinematicChain = CHAIN) -> np.ndarray:
    return rng.uniform(chain.q_min, chain.q_max)


def _homogeneous(T: SE3) -> np.ndarray:
    return T.matrix()


def _dh_matrix(convention: str, a: float, d: float, alpha: float, theta: float) -> np.ndarray:
    """The DH link transform written as a product of elementary 4x4 matrices (independent of the library)."""
    Rx, Rz = np.eye(4), np.eye(4)
    Rx[:3, :3], Rz[:3, :3] = rot_x(alpha), rot_z(theta)
    Tx, Tz = np.eye(4), np.eye(4)
    Tx[0, 3], Tz[2, 3] = a, d
    return Rx @ Tx @ Rz @ Tz if convention == "modified" else Rz @ Tz @ Tx @ Rx


def _chained_dh(chain: KinematicChain, q: np.ndarray, tool: SE3 | None = None) -> list[np.ndarray]:
    """``[T_0, T_1, ..., T_n, T_flange(, T_tool)]`` (4x4, base frame) by multiplying the DH matrices."""
    T = _homogeneous(chain.base)
    out = [T]
    for i in range(chain.n):
        prismatic = chain.joint_types[i] is JointType.PRISMATIC
        theta = chain.theta_offset[i] + (0.0 if prismatic else q[i])
        d = chain.d[i] + (q[i] if prismatic else 0.0)
        T = T @ _dh_matrix(chain.convention, chain.a[i], d, chain.alpha[i], theta)
        out.append(T)
    out.append(T @ _homogeneous(chain.flange))
    if tool is not None:
        out.append(out[-1] @ _homogeneous(tool))
    return out


def _random_chain(rng: np.random.Generator, n: int, convention: str, prismatic: bool = True) -> KinematicChain:
    types = [P if prismatic and rng.random() < 0.3 else R for _ in range(n)]
    alpha = rng.choice([0.0, np.pi / 2, -np.pi / 2, np.pi], n) + rng.choice([0.0, 0.0, 0.4], n)
    return KinematicChain(
        a=rng.uniform(-0.3, 0.3, n) * rng.integers(0, 2, n), d=rng.uniform(-0.3, 0.3, n), alpha=alpha,
        theta_offset=rng.uniform(-1, 1, n) * rng.integers(0, 2, n), q_min=np.full(n, -np.pi),
        q_max=np.full(n, np.pi), qdot_max=np.ones(n), convention=convention, joint_types=types,
        flange=SE3(exp_so3(rng.normal(size=3)), rng.normal(size=3) * 0.1),
        base=SE3(exp_so3(rng.normal(size=3)), rng.normal(size=3)) if rng.random() < 0.5 else SE3.identity(),
    )


def _fd_jacobian(chain: KinematicChain, q: np.ndarray, tool: SE3 | None, h: float = 1e-6) -> np.ndarray:
    """Central differences: linear rows from the tool-origin positions, angular rows from the log of the relative
    rotation ``R(q + h e_i) R(q - h e_i)^T`` (base-frame angular velocity)."""
    J = np.zeros((6, chain.n))
    for i in range(chain.n):
        dq = np.zeros(chain.n)
        dq[i] = h
        Pp, Pm = forward_kinematics(chain, q + dq, tool), forward_kinematics(chain, q - dq, tool)
        J[:3, i] = (Pp.t - Pm.t) / (2 * h)
        J[3:, i] = log_so3(Pp.R @ Pm.R.T) / (2 * h)
    return J


# ---------------------------------------------------------------- forward kinematics against chained DH matrices
@pytest.mark.parametrize("tool_idx", range(len(TOOLS)))
def test_panda_fk_and_link_poses_match_chained_dh_matrices(tool_idx: int) -> None:
    rng = np.random.default_rng(tool_idx)
    tool = TOOLS[tool_idx]
    for _ in range(20):
        q = _rand_q(rng)
        ref = _chained_dh(CHAIN, q, tool)
        np.testing.assert_allclose(forward_kinematics(CHAIN, q, tool).matrix(), ref[-1], atol=1e-12)
        for Tk, Pk in zip(ref[:CHAIN.n + 2], link_poses(CHAIN, q), strict=True):
            np.testing.assert_allclose(Pk.matrix(), Tk, atol=1e-12)


def test_scara_fk_matches_chained_dh_matrices_with_the_prismatic_lift() -> None:
    rng = np.random.default_rng(1)
    for _ in range(50):
        q = _rand_q(rng, SCARA)
        ref = _chained_dh(SCARA, q)
        np.testing.assert_allclose(forward_kinematics(SCARA, q).matrix(), ref[-1], atol=1e-12)
        for Tk, Pk in zip(ref, link_poses(SCARA, q), strict=True):
            np.testing.assert_allclose(Pk.matrix(), Tk, atol=1e-12)
        assert forward_kinematics(SCARA, q).t[2] == pytest.approx(q[0])  # the lift moves the gripper up


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(1, 7), convention=st.sampled_from(["modified", "standard"]))
def test_random_mixed_chains_match_chained_dh_matrices(seed: int, n: int, convention: str) -> None:
    rng = np.random.default_rng(seed)
    chain = _random_chain(rng, n, convention)
    tool = SE3(exp_so3(rng.normal(size=3)), rng.normal(size=3) * 0.1)
    q = rng.uniform(-3, 3, n)
    ref = _chained_dh(chain, q, tool)
    np.testing.assert_allclose(forward_kinematics(chain, q, tool).matrix(), ref[-1], atol=1e-12)
    for Tk, Pk in zip(ref[:-1], link_poses(chain, q), strict=True):
        np.testing.assert_allclose(Pk.matrix(), Tk, atol=1e-12)


def test_dh_link_transform_is_the_elementary_product() -> None:
    rng = np.random.default_rng(2)
    for convention in ("modified", "standard"):
        for _ in range(10):
            a, d, alpha, theta = rng.normal(size=4)
            np.testing.assert_allclose(dh_link_transform(convention, a, d, alpha, theta).matrix(),
                                       _dh_matrix(convention, a, d, alpha, theta), atol=1e-15)
    with pytest.raises(ConfigurationError, match="convention"):
        dh_link_transform("craig", 0.0, 0.0, 0.0, 0.0)


@pytest.mark.parametrize("convention", ["modified", "standard"])
def test_chain_loop_equals_the_plain_matrix_recursion_bit_for_bit(convention: str) -> None:
    """R_i = R_{i-1} @ L_i, t_i = R_{i-1} @ t_link_i + t_{i-1} with numpy products: identical floats (the closed
    loop's snapshot metrics depend on it), signs of zero included."""
    rng = np.random.default_rng(3)
    for k in range(200):
        chain = CHAIN if convention == "modified" and k < 50 else _random_chain(rng, int(rng.integers(1, 8)),
                                                                                convention)
        q = rng.uniform(chain.q_min, chain.q_max) * rng.integers(0, 2, chain.n)  # exact zeros too
        Rk, tk = chain.base.R, chain.base.t
        expect = [(Rk, tk)]
        for i in range(chain.n):
            prismatic = chain.joint_types[i] is JointType.PRISMATIC
            L = dh_link_transform(chain.convention, chain.a[i], chain.d[i] + (q[i] if prismatic else 0.0),
                                  chain.alpha[i], (0.0 if prismatic else q[i]) + chain.theta_offset[i])
            Rk, tk = Rk @ L.R, Rk @ L.t + tk
            expect.append((Rk, tk))
        expect.append((Rk @ chain.flange.R, Rk @ chain.flange.t + tk))
        for (Re, te), Pk in zip(expect, link_poses(chain, q), strict=True):
            np.testing.assert_array_equal(Pk.R, Re)
            np.testing.assert_array_equal(Pk.t, te)
            assert np.array_equal(np.signbit(Pk.R), np.signbit(Re)) and np.array_equal(np.signbit(Pk.t),
                                                                                      np.signbit(te))


# ---------------------------------------------------------------- Jacobian
@pytest.mark.parametrize("tool_idx", range(len(TOOLS)))
def test_panda_jacobian_matches_finite_differences(tool_idx: int) -> None:
    rng = np.random.default_rng(10 + tool_idx)
    tool = TOOLS[tool_idx]
    for _ in range(5):
        q = _rand_q(rng)
        np.testing.assert_allclose(geometric_jacobian(CHAIN, q, tool), _fd_jacobian(CHAIN, q, tool), atol=1e-7)


def test_scara_jacobian_matches_finite_differences_including_the_prismatic_column() -> None:
    rng = np.random.default_rng(4)
    tool = SE3(np.eye(3), np.array([0.0, 0.01, 0.05]))  # a point ahead of the grasp centre
    for t in (None, tool):
        for _ in range(5):
            q = _rand_q(rng, SCARA)
            J = geometric_jacobian(SCARA, q, t)
            np.testing.assert_allclose(J, _fd_jacobian(SCARA, q, t), atol=1e-7)
            np.testing.assert_allclose(J[:, 0], [0.0, 0.0, 1.0, 0.0, 0.0, 0.0], atol=1e-15)  # lift: [z0; 0]
            np.testing.assert_allclose(J[3:, 1:], np.tile([[0.0], [0.0], [1.0]], 3), atol=1e-15)  # yaw joints


def test_prismatic_column_is_the_joint_axis_and_no_rotation() -> None:
    # a revolute base joint about z, then a prismatic joint along the (tilted) z of frame 1 (standard DH, alpha)
    chain = KinematicChain(a=[0.2, 0.0], d=[0.1, 0.05], alpha=[np.pi / 3, 0.0], q_min=[-3.0, 0.0],
                           q_max=[3.0, 0.5], qdot_max=[1.0, 0.2], convention="standard",
                           joint_types=["revolute", "prismatic"])
    rng = np.random.default_rng(5)
    for _ in range(5):
        q = _rand_q(rng, chain)
        z, _, poses = joint_axes(chain, q)
        J = geometric_jacobian(chain, q, TOOLS[2])
        np.testing.assert_allclose(J[:3, 1], z[1], atol=1e-15)
        np.testing.assert_allclose(J[3:, 1], 0.0, atol=0.0)
        np.testing.assert_allclose(z[1], poses[1].R[:, 2], atol=1e-15)
        np.testing.assert_allclose(J, _fd_jacobian(chain, q, TOOLS[2]), atol=1e-7)
    assert chain.is_revolute.tolist() == [True, False]


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(1, 7), convention=st.sampled_from(["modified", "standard"]))
def test_random_mixed_chain_jacobians_match_finite_differences(seed: int, n: int, convention: str) -> None:
    rng = np.random.default_rng(seed)
    chain = _random_chain(rng, n, convention)
    tool = SE3(exp_so3(rng.normal(size=3)), rng.normal(size=3) * 0.1)
    q = rng.uniform(-3, 3, n)
    np.testing.assert_allclose(geometric_jacobian(chain, q, tool), _fd_jacobian(chain, q, tool), atol=1e-6)


def _to_modified(std: KinematicChain) -> KinematicChain:
    """Same robot in the modified convention: shift (a, alpha) one row down; the last pair goes to the flange."""
    a = np.concatenate([[0.0], std.a[:-1]])
    alpha = np.concatenate([[0.0], std.alpha[:-1]])
    tail = SE3(exp_so3(np.array([std.alpha[-1], 0.0, 0.0])), np.array([std.a[-1], 0.0, 0.0]))
    return KinematicChain(a=a, d=std.d, alpha=alpha, theta_offset=std.theta_offset, q_min=std.q_min,
                          q_max=std.q_max, qdot_max=std.qdot_max, convention="modified", flange=tail @ std.flange,
                          base=std.base, joint_types=std.joint_types)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(1, 7))
def test_standard_and_modified_conventions_agree(seed: int, n: int) -> None:
    rng = np.random.default_rng(seed)
    std = _random_chain(rng, n, "standard")
    mod = _to_modified(std)
    tool = SE3(exp_so3(rng.normal(size=3)), rng.normal(size=3) * 0.1)
    q = rng.uniform(-np.pi, np.pi, n)
    Ps, Pm = forward_kinematics(std, q, tool), forward_kinematics(mod, q, tool)
    np.testing.assert_allclose(Ps.t, Pm.t, atol=1e-12)
    np.testing.assert_allclose(Ps.R, Pm.R, atol=1e-12)
    np.testing.assert_allclose(geometric_jacobian(std, q, tool), geometric_jacobian(mod, q, tool), atol=1e-12)


def test_standard_planar_two_link_closed_form() -> None:
    l1, l2 = 0.4, 0.3
    arm = KinematicChain(a=[l1, l2], d=[0.0, 0.0], alpha=[0.0, 0.0], q_min=[-3.0, -3.0], q_max=[3.0, 3.0],
                         qdot_max=[1.0, 1.0], convention="standard")
    q = np.array([0.5, -1.1])
    Pq = forward_kinematics(arm, q)
    np.testing.assert_allclose(Pq.t, [l1 * np.cos(0.5) + l2 * np.cos(-0.6), l1 * np.sin(0.5) + l2 * np.sin(-0.6),
                                      0], atol=1e-12)
    J = geometric_jacobian(arm, q)
    np.testing.assert_allclose(J[5], [1.0, 1.0])
    np.testing.assert_allclose(J[0], [-Pq.t[1], -l2 * np.sin(-0.6)], atol=1e-12)


def test_kinematics_gives_pose_and_jacobian_of_one_pass() -> None:
    tc = CHAIN.tool_constants(TOOLS[2])
    pose, J = CHAIN.kinematics(PANDA_Q_HOME, tc)
    np.testing.assert_array_equal(pose.matrix(), forward_kinematics(CHAIN, PANDA_Q_HOME, TOOLS[2]).matrix())
    np.testing.assert_array_equal(J, geometric_jacobian(CHAIN, PANDA_Q_HOME, TOOLS[2]))
    assert J.flags.c_contiguous


# ---------------------------------------------------------------- the Panda
def test_panda_flange_at_zero_matches_published_values() -> None:
    Pz = forward_kinematics(CHAIN, np.zeros(7))
    np.testing.assert_allclose(Pz.t, [0.088, 0.0, 0.926], atol=1e-12)
    np.testing.assert_allclose(Pz.R, np.diag([1.0, -1.0, -1.0]), atol=1e-12)


def test_panda_home_matches_franka_ready_pose() -> None:
    # Franka's O_T_EE at the "ready" posture with the hand (TCP 0.1034 m past the flange) is ~[0.307, 0, 0.487].
    Ph = forward_kinematics(CHAIN, PANDA_Q_HOME, TOOLS[1])
    np.testing.assert_allclose(Ph.t, [0.3069, 0.0, 0.4869], atol=2e-4)
    c = np.cos(np.pi / 4)
    np.testing.assert_allclose(Ph.R, [[c, -c, 0.0], [-c, -c, 0.0], [0.0, 0.0, -1.0]], atol=1e-9)


def test_panda_limits_are_the_datasheet_values() -> None:
    np.testing.assert_allclose(CHAIN.q_max, [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])
    np.testing.assert_allclose(CHAIN.q_min, [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])
    np.testing.assert_allclose(CHAIN.qdot_max, [2.175] * 4 + [2.61] * 3)
    assert CHAIN.within_limits(CHAIN.q_home)
    assert CHAIN.n == 7 and CHAIN.convention == "modified"
    assert CHAIN.joint_types == (JointType.REVOLUTE,) * 7 and CHAIN.joint_names[0] == "panda_joint1"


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


def test_panda_is_singular_when_stretched() -> None:
    assert manipulability(geometric_jacobian(CHAIN, np.zeros(7))) < 1e-12
    assert manipulability(geometric_jacobian(CHAIN, PANDA_Q_HOME)) > 1e-2


# ---------------------------------------------------------------- validation
@pytest.mark.parametrize(
    ("q", "fragment"),
    [(np.zeros(6), "q has shape"), (np.array([0, 0, 0, np.nan, 0, 0, 0]), "q contains NaN")],
)
def test_bad_q_is_rejected_with_field_name(q: np.ndarray, fragment: str) -> None:
    with pytest.raises(InvalidParameterError, match=fragment):
        forward_kinematics(CHAIN, q)
    with pytest.raises(ValueError, match=fragment):
        geometric_jacobian(CHAIN, q)
    with pytest.raises(ValueError, match=fragment):
        link_poses(CHAIN, q)


def test_check_limits_names_joint_and_range() -> None:
    with pytest.raises(InvalidParameterError, match=r"q\[3\] = 0 rad is outside the valid range \[-3.0718, -0.0698\]"):
        CHAIN.check_limits(np.zeros(7))
    with pytest.raises(InvalidParameterError, match=r"q\[0\] = 1 m is outside the valid range \[0.25, 0.85\]"):
        SCARA.check_limits(np.array([1.0, 0.0, 0.0, 0.0]))


def test_bad_chain_parameters_are_rejected() -> None:
    good = dict(a=[0.1], d=[0.0], alpha=[0.0], q_min=[-1.0], q_max=[1.0], qdot_max=[1.0])
    KinematicChain(**good)
    with pytest.raises(InvalidParameterError, match=r"q_min\[0\] = 1 must be < q_max\[0\] = -1 rad"):
        KinematicChain(**{**good, "q_min": [1.0], "q_max": [-1.0]})
    with pytest.raises(InvalidParameterError, match=r"q_min\[0\] = 1 must be < q_max\[0\] = -1 m"):
        KinematicChain(**{**good, "q_min": [1.0], "q_max": [-1.0]}, joint_types=[JointType.PRISMATIC])
    with pytest.raises(InvalidParameterError, match=r"qdot_max .* valid range \(0, inf\]"):
        KinematicChain(**{**good, "qdot_max": [0.0]})
    with pytest.raises(InvalidParameterError, match="d has shape"):
        KinematicChain(**{**good, "d": [0.0, 0.0]})
    with pytest.raises(ConfigurationError, match="convention"):
        KinematicChain(**good, convention="craig")
    with pytest.raises(InvalidParameterError, match="q_home"):
        KinematicChain(**good, q_home=[2.0])
    with pytest.raises(HarvestServoError, match=r"flange\.R"):
        KinematicChain(**good, flange=SE3(2 * np.eye(3), np.zeros(3)))
    with pytest.raises(HarvestServoError, match=r"base\.t"):
        KinematicChain(**good, base=SE3(np.eye(3), np.array([np.nan, 0.0, 0.0])))
    with pytest.raises(ConfigurationError, match=r"joint_types\[0\] = 'helical' is not a valid option.*'prismatic'"):
        KinematicChain(**good, joint_types=["helical"])
    with pytest.raises(InvalidParameterError, match="joint_types has 2 entries; expected 1"):
        KinematicChain(**good, joint_types=[R, P])
    with pytest.raises(InvalidParameterError, match="joint_names must hold 1 strings"):
        KinematicChain(**good, joint_names=("a", "b"))
    assert KinematicChain(**good, joint_types=["PRISMATIC"]).joint_types == (JointType.PRISMATIC,)
    assert KinematicChain(**good).joint_names == ("joint1",)
    assert JointType.PRISMATIC.unit == "m" and JointType.REVOLUTE.unit == "rad"


def test_tool_constants_validate_the_tool() -> None:
    with pytest.raises(InvalidParameterError, match=r"tool\.R"):
        CHAIN.tool_constants(SE3(np.ones((3, 3)), np.zeros(3)))
    with pytest.raises(InvalidParameterError, match=r"tool\.R"):
        forward_kinematics(CHAIN, PANDA_Q_HOME, SE3(np.ones((3, 3)), np.zeros(3)))
    tc = CHAIN.tool_constants(TOOLS[1])
    assert tc.R is None and tc.t_array is not None  # identity rotation skipped, translation kept
