"""The completed safety stage (issue 10): acceleration limits, the singularity rule on the Panda's Jacobian, the
collision rule with the capsule and MuJoCo distance providers, the feature-loss state machine, latency, config."""

from __future__ import annotations

import math
from types import SimpleNamespace

import mujoco
import numpy as np
import pytest

from harvest_servo.config.schema import RunConfig, SafetySection
from harvest_servo.errors import ConfigurationError, InvalidParameterError
from harvest_servo.geometry.se3 import SE3
from harvest_servo.geometry.twist import Twist
from harvest_servo.robots.panda import panda
from harvest_servo.safety.acceleration import (
    JointAccelerationLimits,
    TwistAccelerationLimits,
    limit_change_joints,
    limit_change_norm,
)
from harvest_servo.safety.collision import (
    CameraCapsule,
    CapsuleDistance,
    CapsuleSet,
    ChainCapsules,
    CollisionLimits,
    CollisionMonitor,
    Proximity,
    capsule_distance,
    closest_points_segments,
    collision_scale,
)
from harvest_servo.safety.feature_loss import FeatureLossLimits, FeatureLossMonitor, FeatureState
from harvest_servo.safety.latency import LatencyMonitor
from harvest_servo.safety.limits import JointLimits, TwistLimits
from harvest_servo.safety.servo_safety import build_safety_stage, completed_safety_configured
from harvest_servo.safety.singularity import (
    SingularityLimits,
    SingularityMonitor,
    camera_jacobian,
    condition_number,
    singularity_scale,
)
from harvest_servo.safety.stage import SafetyStage
from harvest_servo.stages.records import Command, CommandKind, JointCommand, RobotState, Status
from harvest_servo.worlds.mj.arm import PANDA_CAM_IN_FLANGE
from harvest_servo.worlds.mj.citrus_world import MjCitrusSetup, build_citrus_model
from harvest_servo.worlds.mj.distance import (
    ROBOT_GROUP,
    SCENE_GROUPS_GROVE,
    MjDistance,
    capsule_scene_from_model,
    geoms_in_groups,
)

CHAIN = panda()
JAC = camera_jacobian(CHAIN, PANDA_CAM_IN_FLANGE)


def cmd(v, w, status=None) -> Command:
    v, w = np.atleast_2d(np.asarray(v, float)), np.atleast_2d(np.asarray(w, float))
    return Command(CommandKind.TWIST, np.zeros(v.shape[0], int) if status is None else np.asarray(status),
                   twist=Twist(v, w, "cih"))


def state(R=None, t=None, q=None) -> RobotState:
    pose = SE3.identity(1) if R is None else SE3(np.asarray(R, float)[None], np.asarray(t, float)[None])
    return RobotState(pose, q=q)


def est(stamp=math.nan, valid=None, px=(160.0, 120.0)) -> SimpleNamespace:
    if valid is None:
        return SimpleNamespace(stamp_s=stamp)
    return SimpleNamespace(stamp_s=stamp, image_valid=np.array([valid]), image_px=np.array([px], float))


def status_of(c: Command) -> Status:
    return Status(int(np.asarray(c.status).reshape(-1)[0]))


# --- acceleration ----------------------------------------------------------------------------------------------
def test_limit_change_bounds_the_step_and_keeps_its_direction():
    rng = np.random.default_rng(1)
    prev, target = rng.normal(size=(50, 3)), rng.normal(size=(50, 3))
    out, lim = limit_change_norm(prev, target, 0.1)
    d_out, d_in = out - prev, target - prev
    assert np.all(np.linalg.norm(d_out, axis=1) <= 0.1)
    assert np.allclose(np.cross(d_out, d_in), 0.0, atol=1e-12) and np.all(np.sum(d_out * d_in, axis=1) > 0)
    assert np.array_equal(lim, np.linalg.norm(d_in, axis=1) > 0.1)
    near = prev + 0.01
    out2, lim2 = limit_change_norm(prev, near, 0.1)
    assert not lim2.any() and np.array_equal(out2, near)
    step = np.array([0.1, 0.2, 0.3])
    q_out, q_lim = limit_change_joints(prev, target, step)
    assert np.all(np.abs(q_out - prev) <= step + 1e-15) and q_lim.any()
    ratio = (q_out - prev) / (target - prev)  # one scale per row
    assert np.allclose(ratio, ratio[:, :1])


def test_twist_acceleration_ramps_a_step_command():
    stage = SafetyStage(TwistLimits(v_max=0.5, w_max=1.0), acceleration=TwistAccelerationLimits(1.0, 2.0))
    dt, vs, sts = 0.01, [], []
    for k in range(60):
        out = stage.filter(cmd([0.0, 0.0, 0.4], [0.0, 0.5, 0.0]), est(), state(), k * dt, dt)
        vs.append(np.asarray(out.twist.v).reshape(3)[2])
        sts.append(status_of(out))
    dv = np.diff([0.0, *vs])
    assert np.all(dv <= 1.0 * dt + 1e-15) and np.all(dv >= 0)
    assert abs(vs[0] - 0.01) < 1e-12 and vs[-1] == 0.4
    assert sts[0] is Status.ACCELERATION_LIMIT and sts[-1] is Status.OK
    assert sts.index(Status.OK) == 40  # 0.4 m/s at 1 m/s^2, 10 ms ticks (the last step lands exactly)


def test_joint_acceleration_limit_in_filter_joints():
    n = CHAIN.n
    stage = SafetyStage(joints=JointLimits.from_chain(CHAIN, 0.1),
                        joint_acceleration=JointAccelerationLimits(np.full(n, 10.0)))
    q, prev = CHAIN.q_home.copy(), np.zeros(n)
    for _ in range(5):
        jc = stage.filter_joints(JointCommand(velocity=np.full(n, 1.0)), q, 0.01)
        assert np.all(np.abs(jc.velocity - prev) <= 0.1 + 1e-15)
        assert stage.last_joint_status is Status.ACCELERATION_LIMIT
        prev = jc.velocity
    alone = SafetyStage(joint_acceleration=JointAccelerationLimits(np.full(n, 10.0)))
    jc = alone.filter_joints(JointCommand(velocity=np.full(n, np.nan)), q, 0.01)
    assert np.all(jc.velocity == 0) and alone.last_joint_status is Status.NON_FINITE


# --- singularity -----------------------------------------------------------------------------------------------
def _camera_pose(q):
    return CHAIN.forward_kinematics(q, PANDA_CAM_IN_FLANGE)


def test_camera_jacobian_matches_finite_differences():
    q = np.array([0.3, -0.5, 0.2, -2.0, 0.4, 1.6, 0.5])
    J, P0 = JAC(q), _camera_pose(q)
    h = 1e-6
    for i in range(CHAIN.n):
        dq = np.zeros(CHAIN.n)
        dq[i] = h
        P = _camera_pose(q + dq)
        v = P0.R.T @ (P.t - P0.t) / h  # camera frame
        dR = P0.R.T @ P.R
        w = np.array([dR[2, 1] - dR[1, 2], dR[0, 2] - dR[2, 0], dR[1, 0] - dR[0, 1]]) / (2 * h)
        assert np.allclose(J[:3, i], v, atol=1e-5) and np.allclose(J[3:, i], w, atol=1e-5)


def _straight_arm(q4: float) -> np.ndarray:
    return np.array([0.0, 0.0, 0.0, q4, 0.0, 1.2, 0.0])


def test_condition_number_peaks_near_the_straight_arm():
    # the Panda's elbow is straight where the 0.0825 m offsets line up: q4 ~ -0.47 rad
    q4s = np.linspace(-1.5, -0.2, 27)
    c = np.array([condition_number(JAC(_straight_arm(x))) for x in q4s])
    assert c.max() > 100 and c[0] < 20 and abs(q4s[int(np.argmax(c))] + 0.47) < 0.06


def _towards(q: np.ndarray) -> np.ndarray:
    """The unit twist towards the singularity, by a finite-difference test independent of the module's."""
    U, _, _ = np.linalg.svd(JAC(q))
    u = U[:, -1]
    dq = np.linalg.pinv(JAC(q)) @ (1e-3 * u)
    return u if condition_number(JAC(q + dq)) > condition_number(JAC(q)) else -u


def test_singularity_scale_vs_condition_number_and_moving_away():
    q = _straight_arm(-0.9)
    c = condition_number(JAC(q))
    u = _towards(q)
    lim = SingularityLimits(lower=c - 6.0, hard_stop=c + 4.0)
    s, st, c_ = singularity_scale(lim, JAC, q, 0.1 * u)
    assert st == Status.DECELERATE_SINGULARITY and abs(s - 0.4) < 1e-9 and c_ == pytest.approx(c)
    s, st, _ = singularity_scale(lim, JAC, q, -0.1 * u)  # moving away: free
    assert (s, st) == (1.0, Status.OK)
    s, st, _ = singularity_scale(SingularityLimits(lower=c - 6.0, hard_stop=c + 4.0, leaving_multiplier=2.0), JAC, q,
                                 -0.1 * u)  # MoveIt's gentler leaving slope
    assert st == Status.LEAVING_SINGULARITY and abs(s - 0.7) < 1e-9
    s, st, _ = singularity_scale(SingularityLimits(lower=c - 6.0, hard_stop=c - 1.0), JAC, q, 0.1 * u)
    assert (s, st) == (0.0, Status.HALT_SINGULARITY)
    s, st, _ = singularity_scale(SingularityLimits(lower=c - 6.0, hard_stop=c - 1.0), JAC, q, -0.1 * u)
    assert (s, st) == (1.0, Status.OK)  # above the hard stop, leaving: let go
    assert singularity_scale(SingularityLimits(lower=c + 1.0, hard_stop=c + 5), JAC, q, u)[:2] == (1.0, Status.OK)
    assert singularity_scale(lim, JAC, q * np.nan, u)[:2] == (0.0, Status.HALT_SINGULARITY)
    with pytest.raises(InvalidParameterError, match="hard_stop"):
        SingularityLimits(lower=30.0, hard_stop=17.0)


def _drive_to_straight_arm(direction: str, ticks: int = 400):
    limits = SingularityLimits(lower=40.0, hard_stop=80.0, direction=direction)
    stage = SafetyStage(TwistLimits(v_max=0.5, w_max=1.0), singularity=SingularityMonitor(JAC, limits))
    q, dt = _straight_arm(-1.2), 0.01
    conds, sts, speed = [], [], []
    for k in range(ticks):  # command joint 4 towards the straight elbow, through the camera twist
        J = JAC(q)
        xi = J @ np.array([0, 0, 0, 0.5, 0, 0, 0])
        out = stage.filter(cmd(xi[:3], xi[3:]), est(), state(q=q[None]), k * dt, dt)
        xi_s = np.concatenate([np.reshape(out.twist.v, 3), np.reshape(out.twist.w, 3)])
        qdot = np.linalg.lstsq(J, xi_s, rcond=None)[0]
        q = q + qdot * dt
        conds.append(condition_number(JAC(q)))
        sts.append(status_of(out))
        speed.append(abs(qdot[3]))
    return stage, q, conds, sts, speed


def test_closed_loop_towards_the_straight_arm_stops_at_the_hard_stop_and_leaves_freely():
    stage, q, conds, sts, speed = _drive_to_straight_arm("motion")
    assert sts[0] is Status.OK and Status.DECELERATE_SINGULARITY in sts
    assert max(conds) <= 80.0 and conds[-1] > 79.0 and speed[-1] < 1e-3  # slowed down to a stop at the hard stop
    _, _, conds_moveit, _, _ = _drive_to_straight_arm("moveit", 200)
    assert max(conds_moveit) > 85.0  # MoveIt's probe overshoots near the hard stop and lets the arm through
    dt = 0.01
    J = JAC(q)
    xi = J @ np.array([0, 0, 0, -0.5, 0, 0, 0])  # back, away from the straight arm
    out = stage.filter(cmd(xi[:3], xi[3:]), est(), state(q=q[None]), 5.0, dt)
    assert status_of(out) is Status.OK and np.allclose(np.reshape(out.twist.v, 3), xi[:3])


# --- collision: geometry -------------------------------------------------------------------------------------------
def _brute(a0, a1, b0, b1, n=801):
    s = np.linspace(0, 1, n)[:, None]
    A, B = a0 + s * (a1 - a0), b0 + s * (b1 - b0)
    d = np.linalg.norm(A[:, None] - B[None], axis=-1)
    return d.min()


def test_segment_and_capsule_distances_against_brute_force_sampling():
    rng = np.random.default_rng(7)
    for k in range(40):
        a0, a1, b0, b1 = rng.normal(size=(4, 3))
        if k % 8 == 0:
            a1 = a0.copy()  # a sphere
        if k % 8 == 1:
            b1 = b0 + 1e-3 * (a1 - a0)  # near-parallel and short
        if k % 8 == 2:
            up = np.array([0.0, 0.0, 0.3])
            b0, b1 = a0 + up, a1 + up  # parallel
        ca, cb = closest_points_segments(a0, a1, b0, b1)
        d = np.linalg.norm(ca - cb)
        ref = _brute(a0, a1, b0, b1)
        L = np.linalg.norm(a1 - a0) + np.linalg.norm(b1 - b0)
        assert d <= ref + 1e-12 and d >= ref - L / 800, (k, d, ref)
        ra, rb = 0.05, 0.1
        dist, pa, pb = capsule_distance(a0, a1, ra, b0, b1, rb)
        assert abs(dist - (d - ra - rb)) < 1e-12
        if dist > 0:
            assert abs(np.linalg.norm(pa - pb) - dist) < 1e-9
    # sphere-sphere, exact
    d, _, _ = capsule_distance(np.zeros(3), np.zeros(3), 0.1, np.array([1.0, 0, 0]), np.array([1.0, 0, 0]), 0.2)
    assert d == pytest.approx(0.7)


def test_capsule_distance_provider_and_the_scale():
    branch = CapsuleSet(np.array([[0.3, -1.0, 0.0]]), np.array([[0.3, 1.0, 0.0]]), np.array([0.02]), ("branch",))
    prov = CapsuleDistance(branch, CameraCapsule(radius_m=0.03, front_m=0.0, back_m=0.0))
    R = np.array([[0.0, 0, 1], [0, 1, 0], [-1, 0, 0]])  # camera z along base +x
    rs = state(R, [0.2, 0.0, 0.0])
    p = prov.min_distance(rs)
    assert p.distance_m[0] == pytest.approx(0.05) and np.allclose(p.normal[0], [-1, 0, 0])
    assert np.allclose(p.point_m[0], [0.23, 0, 0]) and prov.last_obstacle == ["branch"]
    lim = CollisionLimits(decelerate_m=0.10, halt_m=0.02)
    s, st = collision_scale(lim, p, np.array([[0, 0, 0.1]]), np.zeros((1, 3)), rs.camera_pose)  # towards
    assert s[0] == pytest.approx((0.05 - 0.02) / 0.08) and st[0] == Status.DECELERATE_COLLISION
    s, st = collision_scale(lim, p, np.array([[0, 0, -0.1]]), np.zeros((1, 3)), rs.camera_pose)  # away
    assert s[0] == 1.0 and st[0] == Status.OK
    s, st = collision_scale(lim, p, np.array([[0.1, 0, 0]]), np.zeros((1, 3)), rs.camera_pose)  # along the branch
    assert s[0] == 1.0
    far = Proximity(np.array([np.inf]), np.zeros((1, 3)), np.full((1, 3), np.nan))
    assert collision_scale(lim, far, np.ones((1, 3)), np.zeros((1, 3)), rs.camera_pose)[0][0] == 1.0
    with pytest.raises(InvalidParameterError, match="halt_m"):
        CollisionLimits(decelerate_m=0.02, halt_m=0.05)


def test_closed_loop_approach_halts_at_the_halt_distance_and_backs_away():
    branch = CapsuleSet(np.array([[0.5, -1.0, 0.0]]), np.array([[0.5, 1.0, 0.0]]), np.array([0.02]))
    mon = CollisionMonitor(CapsuleDistance(branch, CameraCapsule(0.03, 0.0, 0.0)), CollisionLimits(0.10, 0.02))
    stage = SafetyStage(TwistLimits(), collision=mon)
    R = np.array([[0.0, 0, 1], [0, 1, 0], [-1, 0, 0]])
    x, dt = 0.0, 0.01
    for k in range(500):
        out = stage.filter(cmd([0, 0, 0.2], [0, 0, 0]), est(), state(R, [x, 0, 0]), k * dt, dt)
        x += float(np.reshape(out.twist.v, 3)[2]) * dt
    gap = 0.5 - 0.02 - 0.03 - x
    assert 0.02 <= gap < 0.021 and status_of(out) in (Status.DECELERATE_COLLISION, Status.HALT_COLLISION)
    out = stage.filter(cmd([0, 0, -0.2], [0, 0, 0]), est(), state(R, [x, 0, 0]), 6.0, dt)
    assert status_of(out) is Status.OK and np.reshape(out.twist.v, 3)[2] == -0.2


def test_chain_capsules_follow_the_arm():
    caps = ChainCapsules(CHAIN, 0.05, CameraCapsule())(state(q=CHAIN.q_home[None]), 0)
    poses = CHAIN.link_poses(CHAIN.q_home)
    assert np.allclose(caps.end[-2], poses[-1].t) and caps.names[-1] == "camera"
    assert np.all(caps.radius[:-1] == 0.05)


# --- collision: MuJoCo --------------------------------------------------------------------------------------------
_XML = """<mujoco><worldbody>
  <body name="robot" pos="0 0 0"><joint name="slide" type="slide" axis="1 0 0"/>
    <geom name="tool" type="sphere" size="0.05" group="3" contype="2" conaffinity="1"/></body>
  <geom name="branch" type="capsule" fromto="0.4 -0.5 0.1 0.4 0.5 0.1" size="0.02" group="2"/>
  <geom name="twig" type="capsule" fromto="0.0 0.5 0.0 0.0 0.5 1.0" size="0.01" group="2"/>
</worldbody></mujoco>"""


def test_mujoco_distance_against_a_known_geometry():
    m = mujoco.MjModel.from_xml_string(_XML)
    d = mujoco.MjData(m)
    prov = MjDistance(m, d, ["tool"], geoms_in_groups(m, [2]), cutoff_m=1.0)
    for x in (0.0, 0.1, 0.25, 0.33, 0.36):
        d.qpos[0] = x
        mujoco.mj_forward(m, d)
        p = prov.min_distance()
        axis_dist = math.hypot(0.4 - x, 0.1)
        expect = min(axis_dist - 0.07, 0.5 - 0.06)
        assert p.distance_m[0] == pytest.approx(expect, abs=1e-6)
        if axis_dist - 0.07 < 0.44:
            n = np.array([x - 0.4, 0.0, -0.1]) / axis_dist
            assert np.allclose(p.normal[0], n, atol=1e-6) and prov.last_pair == ("tool", "branch")
            assert np.allclose(p.point_m[0], [x, 0, 0] - 0.05 * n, atol=1e-6)  # the tool's side facing it
    far = MjDistance(m, d, ["tool"], ["branch"], cutoff_m=0.01)
    d.qpos[0] = 0.0
    mujoco.mj_forward(m, d)
    assert far.min_distance().distance_m[0] == math.inf
    with pytest.raises(InvalidParameterError, match="no geom"):
        MjDistance(m, d, ["nope"], ["branch"])


def test_capsule_model_of_the_grove_matches_mujoco():
    """The same geometry in both providers: the Panda's capsule/sphere geoms against the grove's branches."""
    model, _, _ = build_citrus_model(MjCitrusSetup())
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    T = mujoco.mjtGeom
    robot = [g for g in geoms_in_groups(model, [ROBOT_GROUP])
             if int(model.geom_type[g]) in (int(T.mjGEOM_CAPSULE), int(T.mjGEOM_SPHERE))]
    scene = geoms_in_groups(model, SCENE_GROUPS_GROVE)
    mj = MjDistance(model, data, robot, scene, cutoff_m=5.0).min_distance()
    robot_caps = capsule_scene_from_model(model, data, robot)
    cap = CapsuleDistance(capsule_scene_from_model(model, data, scene), lambda s, b: robot_caps, 5.0)
    p = cap.min_distance(state())
    assert len(robot_caps) == len(robot) and p.distance_m[0] == pytest.approx(mj.distance_m[0], abs=1e-6)
    assert np.allclose(p.normal[0], mj.normal[0], atol=1e-4)


# --- feature loss ---------------------------------------------------------------------------------------------------
def _run_feature(stage, presence, dt=0.01, frame_every=1, halted_from=None):
    out = []
    for k, present in enumerate(presence):
        t = k * dt
        stamp = (k // frame_every) * frame_every * dt
        status = [int(Status.HALTED)] if halted_from is not None and k >= halted_from else None
        c = stage.filter(cmd([0.0, 0.0, 0.1], [0, 0, 0], status), est(stamp, present), state(), t, dt)
        out.append((status_of(c), np.reshape(c.twist.v, 3).copy()))
    return out


def test_feature_loss_hold_search_abort_sequence():
    lim = FeatureLossLimits(hold_s=0.5, abort_s=2.0, backoff_speed_m_s=0.05, backoff_distance_m=0.03)
    stage = SafetyStage(feature_loss=lim)
    presence = [False] * 10 + [True] * 10 + [False] * 300  # never seen, seen, lost at t = 0.2 s
    out = _run_feature(stage, presence)
    sts = [s for s, _ in out]
    assert sts[:20] == [Status.OK] * 20  # not yet seen: the approach may start without it
    assert sts[20:70] == [Status.FEATURE_HOLD] * 50 and all(np.all(v == 0) for _, v in out[20:70])
    search = [i for i, s in enumerate(sts) if s is Status.FEATURE_SEARCH]
    assert search[0] == 70 and search[-1] == 219
    backed = -sum(v[2] for s, v in out if s is Status.FEATURE_SEARCH) * 0.01
    assert backed == pytest.approx(0.03) and out[70][1][2] == -0.05
    assert sts[220:] == [Status.ABORTED] * 100 and all(np.all(v == 0) for _, v in out[220:])
    # the feature coming back after an abort does not resume: latched until reset
    c = stage.filter(cmd([0, 0, 0.1], [0, 0, 0]), est(9.0, True), state(), 9.0, 0.01)
    assert status_of(c) is Status.ABORTED
    stage.reset()
    c = stage.filter(cmd([0, 0, 0.1], [0, 0, 0]), est(9.0, True), state(), 9.0, 0.01)
    assert status_of(c) is Status.OK


def test_feature_loss_recovers_and_counts_frames():
    stage = SafetyStage(feature_loss=FeatureLossLimits(hold_s=0.1, abort_s=10.0))
    out = _run_feature(stage, [True] * 5 + [False] * 20 + [True] * 5)
    sts = [s for s, _ in out]
    assert Status.FEATURE_SEARCH in sts and sts[-5:] == [Status.OK] * 5
    framed = SafetyStage(feature_loss=FeatureLossLimits(hold_s=0.1, abort_s=10.0, abort_frames=4))
    sts = [s for s, _ in _run_feature(framed, [True] * 3 + [False] * 30, frame_every=5)]
    assert sts.index(Status.ABORTED) == 20  # the 4th lost frame: new frames at ticks 5, 10, 15, 20
    halted = SafetyStage(feature_loss=FeatureLossLimits(hold_s=0.0, abort_s=0.05))
    sts = [s for s, _ in _run_feature(halted, [True] * 3 + [False] * 30, halted_from=3)]
    assert sts[3:] == [Status.HALTED] * 30
    mon = FeatureLossMonitor()
    assert mon.update(np.array([True, False]), np.nan, 0.0)[0] == FeatureState.TRACKING
    with pytest.raises(InvalidParameterError, match="abort_s"):
        FeatureLossLimits(hold_s=2.0, abort_s=1.0)


# --- latency ------------------------------------------------------------------------------------------------------
def test_latency_is_measured_per_new_frame():
    stage = SafetyStage()
    dt = 0.001
    for k in range(1000):  # 30 ms frames, delivered 12 ms late, the tick that first sees each one
        t = k * dt
        stamp = math.floor((t - 0.012) / 0.03) * 0.03 if t >= 0.012 else math.nan
        stage.filter(cmd([0, 0, 0], [0, 0, 0]), est(stamp), state(), t, dt)
    s = stage.latency.summary()
    assert s.n == 33 and s.median_s == pytest.approx(0.012, abs=1.5e-3) and s.max_s < 0.0135
    mon = LatencyMonitor()
    mon.update(np.array([0.0, 0.0]), 0.05)
    mon.update(np.array([0.0, 0.1]), 0.15)
    assert np.allclose(np.sort(mon.samples_s), [0.05, 0.05, 0.05])
    assert LatencyMonitor().summary().n == 0


# --- composition, configuration --------------------------------------------------------------------------------------
def test_non_binding_parts_leave_the_numbers_bit_identical():
    rng = np.random.default_rng(3)
    plain = SafetyStage(TwistLimits(v_max=0.5, w_max=1.0))
    far = CapsuleSet.spheres(np.array([[50.0, 0, 0]]), 0.1)
    full = SafetyStage(TwistLimits(v_max=0.5, w_max=1.0), acceleration=TwistAccelerationLimits(1e4, 1e4),
                       singularity=SingularityMonitor(JAC, SingularityLimits(1e9, 1e10)),
                       collision=CollisionMonitor(CapsuleDistance(far, CameraCapsule())),
                       feature_loss=FeatureLossLimits())
    q = CHAIN.q_home[None]
    for k in range(200):
        v, w = rng.normal(size=(1, 3)) * 0.4, rng.normal(size=(1, 3))
        e = est(k * 0.01, True)
        a = plain.filter(cmd(v, w), e, state(q=q), k * 0.01, 0.01)
        b = full.filter(cmd(v, w), e, state(q=q), k * 0.01, 0.01)
        assert np.array_equal(a.twist.v, b.twist.v) and np.array_equal(a.twist.w, b.twist.w)
        assert np.array_equal(a.status, b.status)


def test_safety_section_defaults_are_off_and_the_builder_wires_each_part():
    s = SafetySection()
    assert not completed_safety_configured(s) and not completed_safety_configured(RunConfig().safety)
    plain = build_safety_stage(TwistLimits(), s)
    assert plain.acceleration is plain.singularity is plain.collision is plain.feature_loss is None
    on = SafetySection(v_accel_max_m_s2=1.0, singularity_lower=17.0, collision_decelerate_m=0.1, feature_hold_s=0.5,
                       feature_abort_frames=30)
    dist = CapsuleDistance(CapsuleSet.spheres(np.zeros((1, 3)), 0.1), CameraCapsule())
    st = build_safety_stage(TwistLimits(), on, jacobian=JAC, distance=dist)
    assert st.acceleration == TwistAccelerationLimits(1.0, 1e4)
    assert st.singularity.limits == SingularityLimits(17.0, 30.0)
    assert st.collision.limits == CollisionLimits(0.1, 0.02)
    assert st.feature_loss.limits == FeatureLossLimits(0.5, 5.0, 30)
    with pytest.raises(ConfigurationError, match="singularity_lower"):
        build_safety_stage(TwistLimits(), on, distance=dist)
    with pytest.raises(ConfigurationError, match="collision_decelerate_m"):
        build_safety_stage(TwistLimits(), on, jacobian=JAC)
    for bad in ({"singularity_lower": 40.0}, {"collision_decelerate_m": 0.01}, {"feature_hold_s": 6.0}):
        with pytest.raises(ValueError):
            SafetySection(**bad)
