"""SCARA model of Wang et al.: the kinematic chain (prismatic lift + 3 revolute) against its closed forms, IK round
trips, limits, singularities, actuators."""

import math

import numpy as np
import pytest

from harvest_servo.errors import HarvestServoError, InvalidParameterError, UnreachableTargetError
from harvest_servo.geometry.so3 import rot_z
from harvest_servo.robots.chain import JointType, geometric_jacobian
from harvest_servo.robots.chain import forward_kinematics as chain_fk
from harvest_servo.robots.scara import (
    DislocationSources,
    ScaraActuators,
    ScaraGeometry,
    ScaraRobot,
    SingularConfigurationError,
    forward_kinematics,
    inverse_kinematics,
    is_reachable,
    jacobian,
    scara_chain,
)

G = ScaraGeometry()


def _random_q(rng: np.random.Generator) -> np.ndarray:
    return np.array([rng.uniform(0.3, 0.8), *rng.uniform(-2.5, 2.5, 3)])


@pytest.mark.parametrize("geom", [G, ScaraGeometry(link_lengths_m=(0.3, 0.2, 0.1), tool_height_m=0.04)])
def test_closed_form_fk_equals_the_chain_fk(geom: ScaraGeometry) -> None:
    chain = scara_chain(geom)
    rng = np.random.default_rng(0)
    for _ in range(200):
        q = _random_q(rng)
        T = chain_fk(chain, q)
        p = forward_kinematics(geom, q)
        np.testing.assert_allclose(p.position, T.t, rtol=0.0, atol=1e-12)
        np.testing.assert_allclose(p.R, T.R, rtol=0.0, atol=1e-12)
        np.testing.assert_allclose(p.R, rot_z(p.heading_rad) @ chain.flange.R, atol=1e-15)


def test_chain_is_the_fig2_table() -> None:
    chain = scara_chain(G)
    assert chain.joint_types == (JointType.PRISMATIC, JointType.REVOLUTE, JointType.REVOLUTE, JointType.REVOLUTE)
    assert chain.convention == "standard" and chain.n == 4
    np.testing.assert_array_equal(chain.a, [0.0, *G.link_lengths_m])
    np.testing.assert_array_equal(chain.q_min, G.lower)
    np.testing.assert_array_equal(chain.q_max, G.upper)
    assert scara_chain(G) is chain  # cached per geometry


def test_gripper_y_axis_parallel_to_base_x_at_nominal_heading():
    q = inverse_kinematics(G, np.array([-0.2, 0.3, 0.5]))
    R = forward_kinematics(G, q).R
    np.testing.assert_allclose(R[:, 1], [1.0, 0.0, 0.0], atol=1e-12)  # y_X = x_B
    np.testing.assert_allclose(R[:, 2], [0.0, 1.0, 0.0], atol=1e-12)  # approach = y_B


def test_ik_round_trip_through_the_chain_fk():
    chain = scara_chain(G)
    n_ok = 0
    for x in np.linspace(-0.45, 0.3, 9):
        for y in np.linspace(0.0, 0.5, 7):
            for z in (0.3, 0.8):
                p = np.array([x, y, z])
                if not is_reachable(G, p):
                    continue
                q = inverse_kinematics(G, p)
                T = chain_fk(chain, q)
                np.testing.assert_allclose(T.t, p, atol=1e-10)
                np.testing.assert_allclose(T.R[:, 1], [1.0, 0.0, 0.0], atol=1e-10)  # gripper y-axis = base x
                assert chain.within_limits(q, tol=1e-12)
                n_ok += 1
    assert n_ok > 50


def test_ik_round_trip_over_workspace():
    n_ok = 0
    for x in np.linspace(-0.45, 0.3, 16):
        for y in np.linspace(0.0, 0.5, 11):
            for z in (0.3, 0.55, 0.8):
                p = np.array([x, y, z])
                if not is_reachable(G, p):
                    continue
                q = inverse_kinematics(G, p)
                fk = forward_kinematics(G, q)
                np.testing.assert_allclose(fk.position, p, atol=1e-10)
                assert math.isclose(math.remainder(fk.heading_rad - G.heading_rad, 2 * math.pi), 0.0,
                                    abs_tol=1e-10)
                assert np.all(q >= G.lower - 1e-12) and np.all(q <= G.upper + 1e-12)
                n_ok += 1
    assert n_ok > 200


def test_unreachable_targets_raise_typed_errors_naming_the_field():
    with pytest.raises(UnreachableTargetError, match="wrist radius"):
        inverse_kinematics(G, np.array([0.0, 1.2, 0.5]))
    with pytest.raises(UnreachableTargetError, match="lift"):
        inverse_kinematics(G, np.array([-0.2, 0.3, 1.5]))
    with pytest.raises(ValueError):
        inverse_kinematics(G, np.array([0.0, 1.2, 0.5]))
    assert issubclass(SingularConfigurationError, HarvestServoError)
    assert not is_reachable(G, np.array([0.0, 1.2, 0.5]))


def test_singular_stretched_arm():
    l1, l2, l3 = G.link_lengths_m
    # wrist exactly at full stretch (q2 = 0)
    p = np.array([0.0, l1 + l2 + l3 - 1e-6, 0.5])
    with pytest.raises(SingularConfigurationError, match="singularity margin"):
        inverse_kinematics(G, p)


def test_jacobian_is_the_chain_jacobian_with_the_prismatic_lift_column():
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = _random_q(rng)
        J6 = geometric_jacobian(scara_chain(G), q)
        np.testing.assert_array_equal(jacobian(G, q), J6[[0, 1, 2, 5]])
        np.testing.assert_allclose(J6[:, 0], [0.0, 0.0, 1.0, 0.0, 0.0, 0.0], atol=1e-15)
        np.testing.assert_allclose(J6[3:5], 0.0, atol=1e-15)  # planar arm: no roll/pitch rate
        l1, l2, l3 = G.link_lengths_m
        a = np.cumsum(q[1:])
        np.testing.assert_allclose(J6[0, 1], -(l1 * np.sin(a[0]) + l2 * np.sin(a[1]) + l3 * np.sin(a[2])),
                                   atol=1e-12)
        np.testing.assert_allclose(J6[1, 3], l3 * np.cos(a[2]), atol=1e-12)
    with pytest.raises(InvalidParameterError, match="q has shape"):
        jacobian(G, np.zeros(3))


def test_jacobian_matches_finite_difference():
    q = np.array([0.5, 0.3, 1.1, 0.2])
    J = jacobian(G, q)
    h = 1e-7
    for i in range(4):
        dq = np.zeros(4)
        dq[i] = h
        a, b = forward_kinematics(G, q + dq), forward_kinematics(G, q - dq)
        num = np.r_[(a.position - b.position) / (2 * h), (a.heading_rad - b.heading_rad) / (2 * h)]
        np.testing.assert_allclose(J[:, i], num, atol=1e-6)


def test_invalid_geometry_rejected():
    with pytest.raises(InvalidParameterError, match="link_lengths_m"):
        ScaraGeometry(link_lengths_m=(0.2, -0.1, 0.05))
    with pytest.raises(InvalidParameterError, match="elbow"):
        ScaraGeometry(elbow=0)


def test_dead_band_swallows_small_commands_and_backlash_on_reversal():
    dz = DislocationSources(servo_resolution_rad=math.radians(1.0), backlash_rad=math.radians(0.4))
    act = ScaraActuators(dz)
    act.reset(np.array([0.5, 0.0, 0.0, 0.0]))
    res = act.command(np.array([0.5, math.radians(0.5), 0.0, 0.0]))
    assert res.swallowed[1] and not res.moved[1]
    res = act.command(np.array([0.5, math.radians(2.0), 0.0, 0.0]))
    assert res.moved[1]
    assert math.isclose(res.q_output[1], math.radians(2.0) - math.radians(0.2), abs_tol=1e-12)
    res = act.command(np.array([0.5, math.radians(0.0), 0.0, 0.0]))  # reversal: play taken up the other side
    assert math.isclose(res.q_output[1], math.radians(0.2), abs_tol=1e-12)


def test_ideal_robot_reaches_commanded_position():
    robot = ScaraRobot(G, DislocationSources.ideal())
    robot.reset_joints(inverse_kinematics(G, np.array([-0.368, 0.141, 0.36])))
    out = robot.move_to(np.array([-0.1, 0.3, 0.55]))
    np.testing.assert_allclose(out.pose.position, [-0.1, 0.3, 0.55], atol=1e-12)
    biased = ScaraRobot(G)
    biased.reset_joints(inverse_kinematics(G, np.array([-0.368, 0.141, 0.36])))
    out = biased.move_to(np.array([-0.1, 0.3, 0.55]))
    assert np.linalg.norm(out.pose.position - [-0.1, 0.3, 0.55]) > 0.005  # dislocation exists
