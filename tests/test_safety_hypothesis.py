"""Property tests of the completed safety stage (every part on: acceleration, singularity on the Panda, collision
against a capsule scene, feature loss): any finite command and state give a finite, within-limit command with an
explicit status; any non-finite input gives NON_FINITE and a zero command."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from harvest_servo.geometry.se3 import SE3
from harvest_servo.geometry.twist import Twist
from harvest_servo.robots.panda import panda
from harvest_servo.safety.acceleration import TwistAccelerationLimits
from harvest_servo.safety.collision import CameraCapsule, CapsuleDistance, CapsuleSet, CollisionLimits, CollisionMonitor
from harvest_servo.safety.feature_loss import FeatureLossLimits
from harvest_servo.safety.limits import TwistLimits
from harvest_servo.safety.singularity import SingularityLimits, SingularityMonitor, camera_jacobian
from harvest_servo.safety.stage import SafetyStage
from harvest_servo.stages.records import Command, CommandKind, RobotState, Status
from harvest_servo.worlds.mj.arm import PANDA_CAM_IN_FLANGE

CHAIN = panda()
JAC = camera_jacobian(CHAIN, PANDA_CAM_IN_FLANGE)
SCENE = CapsuleSet(np.array([[0.5, -1.0, 0.3], [0.4, 0.2, 0.0]]), np.array([[0.5, 1.0, 0.3], [0.4, 0.2, 1.0]]),
                   np.array([0.02, 0.01]))
BIG = 1e300
finite = st.floats(-BIG, BIG, allow_nan=False, allow_infinity=False)
moderate = st.floats(-2.0, 2.0, allow_nan=False, allow_infinity=False)
nonfinite = st.sampled_from([math.nan, math.inf, -math.inf])
SCALING = {int(s) for s in (Status.NON_FINITE, Status.DECELERATE_SINGULARITY, Status.HALT_SINGULARITY,
                            Status.LEAVING_SINGULARITY, Status.DECELERATE_COLLISION, Status.HALT_COLLISION)}
DT, V_MAX, W_MAX, A_V, A_W = 0.01, 0.5, 1.0, 2.0, 4.0


def full_stage() -> SafetyStage:
    return SafetyStage(TwistLimits(V_MAX, W_MAX, timeout_s=0.1), acceleration=TwistAccelerationLimits(A_V, A_W),
                       singularity=SingularityMonitor(JAC, SingularityLimits(17.0, 30.0)),
                       collision=CollisionMonitor(CapsuleDistance(SCENE, CameraCapsule()), CollisionLimits(0.1, 0.02)),
                       feature_loss=FeatureLossLimits(hold_s=0.02, abort_s=0.05, backoff_speed_m_s=0.05))


def step(stage, v, w, R, t, q, valid, stamp, k):
    cmd = Command(CommandKind.TWIST, np.zeros(1, int), twist=Twist(np.asarray(v)[None], np.asarray(w)[None], "cih"))
    est = SimpleNamespace(stamp_s=stamp, image_valid=np.array([valid]), image_px=np.array([[160.0, 120.0]]))
    robot = RobotState(SE3(np.asarray(R)[None], np.asarray(t)[None]), q=np.asarray(q)[None])
    out = stage.filter(cmd, est, robot, k * DT, DT)
    return np.reshape(out.twist.v, 3), np.reshape(out.twist.w, 3), int(np.reshape(out.status, -1)[0])


@given(data=st.data(), ticks=st.integers(1, 6))
@settings(max_examples=120, deadline=None)
def test_any_finite_input_gives_a_finite_within_limit_command_with_a_status(data, ticks):
    stage = full_stage()
    last_v, last_w = np.zeros(3), np.zeros(3)
    for k in range(ticks):
        scale = data.draw(st.sampled_from([finite, moderate]))
        v = data.draw(hnp.arrays(float, 3, elements=scale))
        w = data.draw(hnp.arrays(float, 3, elements=scale))
        R = data.draw(st.one_of(st.just(np.eye(3)), hnp.arrays(float, (3, 3), elements=finite)))
        t = data.draw(hnp.arrays(float, 3, elements=st.one_of(moderate, finite)))
        q = data.draw(hnp.arrays(float, 7, elements=st.floats(-3.0, 3.0)))
        valid = data.draw(st.booleans())
        stamp = data.draw(st.sampled_from([math.nan, k * DT, -1.0]))
        v_out, w_out, s = step(stage, v, w, R, t, q, valid, stamp, k)
        assert np.all(np.isfinite(v_out)) and np.all(np.isfinite(w_out))
        assert np.linalg.norm(v_out) <= V_MAX and np.linalg.norm(w_out) <= W_MAX
        assert s in {int(m) for m in Status} and s != int(Status.NON_FINITE)
        if s not in SCALING:  # no halt or scale acted: the change is acceleration-limited
            assert np.linalg.norm(v_out - last_v) <= A_V * DT * (1 + 1e-12)
            assert np.linalg.norm(w_out - last_w) <= A_W * DT * (1 + 1e-12)
        last_v, last_w = v_out, w_out


@given(data=st.data(), which=st.sampled_from(["v", "w", "R", "t", "q"]))
@settings(max_examples=120, deadline=None)
def test_any_non_finite_input_gives_non_finite_and_a_zero_command(data, which):
    stage = full_stage()
    arrays = {"v": np.array([0.0, 0.0, 0.1]), "w": np.zeros(3), "R": np.eye(3), "t": np.zeros(3),
              "q": CHAIN.q_home.copy()}
    step(stage, *arrays.values(), True, 0.0, 0)  # a first, sane tick
    x = arrays[which].reshape(-1).copy()
    x[data.draw(st.integers(0, x.size - 1))] = data.draw(nonfinite)
    arrays[which] = x.reshape(arrays[which].shape)
    v_out, w_out, s = step(stage, *arrays.values(), data.draw(st.booleans()), data.draw(st.sampled_from([math.nan,
                                                                                                        0.01])), 1)
    assert s == int(Status.NON_FINITE) and np.all(v_out == 0) and np.all(w_out == 0)
