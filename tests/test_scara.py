"""SCARA model of Wang et al.: DH/FK consistency, IK round trips, limits, singularities, actuators."""

import math

import numpy as np
import pytest

from harvest_servo.errors import HarvestServoError, InvalidParameterError, UnreachableTargetError
from harvest_servo.robots.scara import (
    DislocationSources,
    ScaraActuators,
    ScaraGeometry,
    ScaraRobot,
    SingularConfigurationError,
    forward_kinematics,
    forward_kinematics_dh,
    inverse_kinematics,
    is_reachable,
    jacobian,
)

G = ScaraGeometry()


def test_dh_chain_matches_closed_form_fk():
    rng = np.random.default_rng(0)
    for _ in range(50):
        q = np.array([rng.uniform(0.3, 0.8), *rng.uniform(-2.5, 2.5, 3)])
        T = forward_kinematics_dh(G, q)
        p = forward_kinematics(G, q)
        np.testing.assert_allclose(T[:3, 3], p.position, atol=1e-12)
        np.testing.assert_allclose(T[:3, :3], p.R, atol=1e-12)


def test_gripper_y_axis_parallel_to_base_x_at_nominal_heading():
    q = inverse_kinematics(G, np.array([-0.2, 0.3, 0.5]))
    R = forward_kinematics(G, q).R
    np.testing.assert_allclose(R[:, 1], [1.0, 0.0, 0.0], atol=1e-12)  # y_X = x_B
    np.testing.assert_allclose(R[:, 2], [0.0, 1.0, 0.0], atol=1e-12)  # approach = y_B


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
