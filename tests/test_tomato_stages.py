"""The Wang et al. harvester as stages on the runner: each stage replaceable, the event state machine's transitions,
the robot's belief (nominal) apart from the world's truth, and the simulated time of (11)."""

import math

import numpy as np
import pytest

from harvest_servo.analysis.harvest_time import SimulatedTimeModel
from harvest_servo.control.dual_camera_ibvs import DualCameraIbvs, DualCameraIbvsConfig
from harvest_servo.control.error_compensation import CumulativeErrorCompensation
from harvest_servo.control.scara_setpoint import (
    ArmFeedback,
    GraspContact,
    GripperParameters,
    MoveReport,
    ScaraCommand,
    ScaraState,
)
from harvest_servo.control.tomato_event import (
    EventConfig,
    EventEnd,
    EventPhase,
    EventStatus,
    FailureCause,
    OtherReason,
    TomatoEventController,
)
from harvest_servo.estimation.tomato_target import EihMeasurement, TargetIdentity, TomatoTargetEstimate
from harvest_servo.experiments.wang.event import run_event
from harvest_servo.experiments.wang.reproduction import STUDY_TARGET_B, WangSetup, clean_scene
from harvest_servo.geometry.se3 import SE3
from harvest_servo.perception.target_selection import EthDetection, SelectionStatus, TargetSelection
from harvest_servo.perception.tomato_detector import OccluderKind
from harvest_servo.robots.scara import DislocationSources, ScaraGeometry, forward_kinematics, inverse_kinematics
from harvest_servo.scenarios.tomato import TomatoPlacement
from harvest_servo.stages.records import CommandKind, Detection, EstimateStatus, Status
from harvest_servo.worlds.tomato_arm import IdealActuators
from harvest_servo.worlds.tomato_log import ArmMove, CameraRole, Capture, HarvestStage, JawsClosed, servo_time
from harvest_servo.worlds.tomato_rig import ETH_CAMERA, ETH_POSE_NOMINAL

# --- the event state machine on synthetic inputs (no world) -------------------------------------------------------

TARGET = EthDetection(380.0, 320.0, 0.55, 40.0, 0.9, True, 0)
SELECTED = TargetSelection(SelectionStatus.TARGET_SELECTED, TARGET)


class _Anywhere:
    def why_unreachable(self, position_m):
        return None


class _Nowhere:
    def why_unreachable(self, position_m):
        return "nowhere is reachable"


def _controller(max_iterations=4, lost_retries=1, workspace=None):
    law = DualCameraIbvs(DualCameraIbvsConfig(), ETH_CAMERA, ETH_POSE_NOMINAL)
    return TomatoEventController(law, CumulativeErrorCompensation(), workspace or _Anywhere(), GripperParameters(),
                                 EventConfig(max_iterations=max_iterations, lost_retries=lost_retries))


def _state(feedback=None, gripper=(-0.1, 0.3, 0.55)):
    return ScaraState(SE3.identity(), q=np.zeros(4), gripper_m=np.array(gripper), feedback=feedback or ArmFeedback())


def _eih(m, identity=TargetIdentity.SAME, chosen=0, occluder=OccluderKind.NONE, confidence=0.9):
    if m is None:
        return EihMeasurement(None, EstimateStatus.NO_MEASUREMENT, TargetIdentity.NO_BOX, None, confidence, occluder,
                              0.0)
    return EihMeasurement(np.array(m, float), EstimateStatus.VALID, identity, chosen, confidence, occluder, 0.0)


def _est(eih=None, selection=SELECTED):
    return TomatoTargetEstimate(selection, eih)


def _start(c):
    """SELECT (trigger the ETH) -> STANDOFF (k = 0)."""
    cmd = c.step(_est(selection=None), _state(), 0.0, 1.0)
    assert cmd.kind is CommandKind.NONE and cmd.capture == ("eth",) and c.phase is EventPhase.SELECT
    cmd = c.step(_est(selection=None), _state(), 1.0, 1.0)
    assert cmd.capture == ()  # triggered once; waits for the frame
    cmd = c.step(_est(), _state(), 2.0, 1.0)
    assert c.phase is EventPhase.STANDOFF and cmd.kind is CommandKind.SETPOINT and cmd.capture == ("eih",)
    return cmd


def test_converged_then_grasp_then_harvested():
    c = _controller()
    standoff = _start(c)
    cmd = c.step(_est(_eih((330.0, 245.0))), _state(ArmFeedback(MoveReport(False, 0))), 3.0, 1.0)
    assert c.phase is EventPhase.GRASP and isinstance(cmd, ScaraCommand)
    np.testing.assert_allclose(cmd.setpoint_m, standoff.setpoint_m + np.array([0.0, 0.05, 0.0]))
    assert cmd.jaw_opening_m == pytest.approx(GripperParameters().opening_for(40.0 * 0.55 / 390.0))
    assert len(c.compensation.history) == 1  # d(tau) of (9) recorded at convergence
    jaws = ArmFeedback(jaws=GraspContact((0,), False, False))
    cmd = c.step(_est(), _state(jaws, gripper=(-0.1, 0.35, 0.5512)), 4.0, 1.0)
    assert c.phase is EventPhase.RETRIEVE and not c.done
    np.testing.assert_allclose(cmd.setpoint_m, [-0.368, 0.141, 0.5512])  # home (x, y), the believed height
    cmd = c.step(_est(), _state(), 5.0, 1.0)
    assert c.done and cmd.kind is CommandKind.NONE and int(cmd.status[0]) == Status.HALTED
    o = c.outcome
    assert o.status is EventStatus.HARVESTED and o.cause is FailureCause.NONE and o.end is EventEnd.GRASPED
    assert o.iterations == 1 and o.converged and o.reason == "harvested" and o.other_key is None


@pytest.mark.parametrize("jaws, status, cause, reason", [
    (GraspContact((0,), True, False), EventStatus.FAILED, FailureCause.FOREIGN_OBJECT, "stem_gripped"),
    (GraspContact((0,), False, True), EventStatus.FAILED, FailureCause.FOREIGN_OBJECT, "leaf_gripped"),
    (GraspContact((1,), False, False), EventStatus.FAILED, FailureCause.OTHER,
     "fruit not between the jaws at stage B"),
])
def test_grasp_outcomes(jaws, status, cause, reason):
    c = _controller()
    _start(c)
    c.step(_est(_eih((320.0, 240.0))), _state(), 3.0, 1.0)
    c.step(_est(), _state(ArmFeedback(jaws=jaws)), 4.0, 1.0)
    c.step(_est(), _state(), 5.0, 1.0)
    o = c.outcome
    assert (o.status, o.cause, o.reason) == (status, cause, reason)
    assert o.other_key == (reason if cause is FailureCause.OTHER else None)


@pytest.mark.parametrize("occluder, contact, cause, key, reason", [
    (OccluderKind.PEDICEL, False, FailureCause.PEDICEL_OCCLUSION, None,
     "EIH target lost at k=1 (target confidence 0.45, occluder pedicel)"),
    (OccluderKind.LEAF, True, FailureCause.GRIPPER_MOTION, None,
     "EIH target lost at k=1 (target confidence 0.45, occluder leaf)"),
    (OccluderKind.LEAF, False, FailureCause.OTHER, "leaf occlusion without contact",
     "leaf occlusion without contact at k=1"),
    (OccluderKind.IMAGE_BORDER, True, FailureCause.OTHER, "EIH target lost",
     "EIH target lost at k=1 (target confidence 0.45, occluder image_border)"),
])
def test_lost_target_is_retried_then_attributed(occluder, contact, cause, key, reason):
    c = _controller()
    _start(c)
    lost = _est(_eih(None, occluder=occluder, confidence=0.45))
    cmd = c.step(lost, _state(ArmFeedback(leaf_contact=contact)), 3.0, 1.0)
    assert c.phase is EventPhase.ITERATE and cmd.capture == ("eih",) and int(cmd.status[0]) == Status.TARGET_LOST
    assert c.law.k == 0  # a retry is no iteration
    c.step(lost, _state(ArmFeedback(leaf_contact=contact)), 4.0, 1.0)
    o = c.outcome
    assert c.done and o.status is EventStatus.FAILED and o.end is EventEnd.TARGET_LOST
    assert o.cause is cause and o.other_key == key and o.reason == reason and o.iterations == 1


def test_target_out_of_view_and_swapped_target():
    c = _controller()
    _start(c)
    gone = _est(_eih(None, occluder=None, confidence=float("nan")))
    c.step(gone, _state(), 3.0, 1.0)
    c.step(gone, _state(), 4.0, 1.0)
    assert c.outcome.reason == "EIH target lost at k=1 (target confidence nan, occluder out of view)"
    assert c.outcome.other_reason is OtherReason.TARGET_LOST
    c = _controller()
    _start(c)
    swapped = _est(_eih((300.0, 250.0), TargetIdentity.OTHER_FRUIT, chosen=3, occluder=OccluderKind.FRUIT,
                        confidence=0.7))
    c.step(swapped, _state(), 3.0, 1.0)
    c.step(swapped, _state(), 4.0, 1.0)
    o = c.outcome
    assert o.end is EventEnd.TARGET_SWAPPED and o.cause is FailureCause.OTHER and o.swapped_for == 3
    assert o.other_key == "EIH target swapped for fruit 3" and len(o.errors_px) == 1


def test_a_retry_that_finds_the_target_continues():
    c = _controller()
    _start(c)
    c.step(_est(_eih(None)), _state(), 3.0, 1.0)
    cmd = c.step(_est(_eih((420.0, 240.0))), _state(), 4.0, 1.0)
    assert cmd.kind is CommandKind.SETPOINT and c.phase is EventPhase.ITERATE and c.law.k == 1 and not c.done


def _run_to_limit(c, swallowed):
    _start(c)
    t = 3.0
    for sw in swallowed:
        c.step(_est(_eih((420.0, 240.0))), _state(ArmFeedback(MoveReport(sw, 0))), t, 1.0)
        t += 1.0
        if c.done:
            break
    return c.outcome


def test_iteration_limit_with_swallowed_moves_is_hardware():
    o = _run_to_limit(_controller(max_iterations=4), [False, True, True, True, True])
    assert o.status is EventStatus.FAILED and o.cause is FailureCause.HARDWARE and o.end is EventEnd.ITERATION_LIMIT
    assert o.iterations == 4 and o.swallowed_moves == 3 and o.other_key is None
    assert o.reason == "no convergence in 4 iterations; servo commands below the dead band"


def test_iteration_limit_without_swallowed_moves_is_other():
    o = _run_to_limit(_controller(max_iterations=4), [False] * 5)
    assert o.cause is FailureCause.OTHER and o.other_reason is OtherReason.NO_CONVERGENCE
    assert o.other_key == "no convergence in 4 iterations"
    assert o.reason == "no convergence in 4 iterations (gain / divergence)"
    # only the last three moves count (hardware_window)
    c = _controller(max_iterations=6)
    o = _run_to_limit(c, [False, True, False, False, False, False, False])
    assert o.cause is FailureCause.OTHER and o.swallowed_moves == 1


def test_unreachable_standoff_stage_b_and_no_target():
    c = _controller(workspace=_Nowhere())
    c.step(_est(selection=None), _state(), 0.0, 1.0)
    c.step(_est(), _state(), 1.0, 1.0)
    o = c.outcome
    assert c.done and o.end is EventEnd.STANDOFF_UNREACHABLE and o.other_key == "standoff unreachable"
    assert o.reason == "standoff unreachable: nowhere is reachable" and o.iterations == 0
    c = _controller()
    c.step(_est(selection=None), _state(), 0.0, 1.0)
    c.step(_est(selection=TargetSelection(SelectionStatus.NO_TARGET)), _state(), 1.0, 1.0)
    assert c.outcome.status is EventStatus.NO_TARGET and c.outcome.reason == "no_target"


# --- stages replaced on the runner ------------------------------------------------------------------------------


class CentreStub:
    """An EIH perception stage that always outputs a box at the image centre (no identities)."""

    def detect(self, frame, rng):
        return (Detection(frame.model.principal_point.copy(), float("nan"), True),)


def test_eih_perception_stub_at_the_image_centre_converges_at_the_first_iteration():
    placement = TomatoPlacement(perception={"eih": CentreStub()})
    run = placement.run(clean_scene(STUDY_TARGET_B), np.random.default_rng(0))
    o = run.outcome
    assert o.converged and o.iterations == 1
    np.testing.assert_array_equal(o.errors_px[0], [0.0, 0.0])
    np.testing.assert_array_equal(o.dislocation_px, [0.0, 0.0])
    eih = [e for e in run.log if isinstance(e, Capture) and e.role is CameraRole.EIH]
    assert len(eih) == 1


def test_ideal_actuators_realise_every_joint_command():
    placement = TomatoPlacement(actuators=IdealActuators())
    run = placement.run(clean_scene(STUDY_TARGET_B), np.random.default_rng(0))
    assert run.outcome.success
    moves = [e for e in run.log if isinstance(e, ArmMove)]
    assert moves and not any(m.swallowed for m in moves)
    # the last command was the retrieve: the true joints are exactly the commanded ones
    retrieve = np.array([-0.368, 0.141, placement.robot.gripper_position()[2]])
    np.testing.assert_allclose(placement.arm.q_output, inverse_kinematics(ScaraGeometry(), retrieve), atol=1e-12)


def test_a_perfect_robot_converges_at_the_first_iteration():
    placement = TomatoPlacement(dislocation=DislocationSources.ideal(), actuators=IdealActuators())
    run = placement.run(clean_scene(STUDY_TARGET_B), np.random.default_rng(0))
    o = run.outcome
    assert o.success and o.iterations == 1
    np.testing.assert_allclose(run.log[1].position_m, o.commands_B[0], atol=1e-12)  # true = commanded


def test_runner_order_of_captures_and_moves():
    placement = WangSetup().placement()
    run = placement.run(clean_scene(STUDY_TARGET_B), np.random.default_rng(0))
    assert run.outcome.success
    kinds = [(type(e).__name__, e.stage) for e in run.log]
    n = run.outcome.iterations
    stage_a = [("Capture", HarvestStage.A), *[("ArmMove", HarvestStage.A), ("Capture", HarvestStage.A)] * n]
    assert kinds == [*stage_a, ("ArmMove", HarvestStage.B), ("JawsClosed", HarvestStage.B), ("ArmMove", HarvestStage.C)]
    assert run.log[0].role is CameraRole.ETH
    assert run.summary.stopped_early and run.summary.ticks <= placement.timing.steps + 1


def test_the_controller_keeps_its_compensation_memory_over_events():
    placement = WangSetup().placement()
    for tau in range(3):
        run_event(placement, clean_scene(STUDY_TARGET_B), np.random.default_rng([1, tau]))
    assert len(placement.compensation.history) == 3
    assert placement.controller.phase is EventPhase.DONE
    placement.runner(clean_scene(STUDY_TARGET_B))  # a new event starts from SELECT, the memory stays
    placement.controller.reset()
    assert placement.controller.phase is EventPhase.SELECT and len(placement.compensation.history) == 3


# --- belief apart from truth -----------------------------------------------------------------------------------


def test_the_robot_stage_uses_the_nominal_model_and_the_world_moves_the_true_arm():
    dz = DislocationSources()
    placement = TomatoPlacement(dislocation=dz)
    nominal = ScaraGeometry()
    world = placement.world(clean_scene(STUDY_TARGET_B))
    p = STUDY_TARGET_B - np.array([0.0, 0.07, 0.0])
    state = placement.robot.state(world, 0.0)
    jc = placement.robot.command(ScaraCommand(CommandKind.SETPOINT, np.array([0]), setpoint_m=p), state, 1.0)
    np.testing.assert_array_equal(jc.position, inverse_kinematics(nominal, p))  # nominal IK
    world.apply(jc)
    believed = placement.robot.state(world, 1.0).gripper_m
    assert np.max(np.abs(believed - p)) <= 0.5 * dz.lift_step_m + 1e-12  # FK_nominal(q): where it thinks it is
    true = world.truth().gripper.position
    offsets = np.array([dz.lift_offset_m, *dz.joint_offset_rad])
    np.testing.assert_allclose(true, forward_kinematics(dz.true_geometry(nominal), placement.arm.q_output + offsets)
                               .position)
    assert np.linalg.norm(true - p) > 0.01  # the dislocation of Sect. I
    # the true ETH pose differs from the nominal one the controller uses
    assert np.linalg.norm(world.eth_pose.t - placement.controller.law.eth_pose.t) > 0.01


def test_an_unreachable_setpoint_is_held_by_the_robot_stage():
    placement = TomatoPlacement()
    world = placement.world(clean_scene(STUDY_TARGET_B))
    q_before = placement.arm.q_output
    cmd = ScaraCommand(CommandKind.SETPOINT, np.array([0]), setpoint_m=np.array([2.0, 2.0, 0.5]))
    jc = placement.robot.command(cmd, placement.robot.state(world, 0.0), 1.0)
    assert jc.position is None and jc.status is Status.UNREACHABLE
    world.apply(jc)
    np.testing.assert_array_equal(placement.arm.q_output, q_before)
    assert world.truth().log == ()


# --- simulated time of (11) -------------------------------------------------------------------------------------


def test_servo_time_books_settles_sway_and_moves_in_order():
    tm = SimulatedTimeModel()
    dq0, dq1 = np.array([0.05, 0.2, -0.1, 0.3]), np.array([0.001, 0.01, 0.02, -0.005])
    log = [Capture(CameraRole.ETH, HarvestStage.A), ArmMove(HarvestStage.A, dq0, 1, False, np.zeros(3)),
           Capture(CameraRole.EIH, HarvestStage.A), Capture(CameraRole.EIH, HarvestStage.A),
           ArmMove(HarvestStage.A, dq1, 0, True, np.zeros(3)), Capture(CameraRole.EIH, HarvestStage.A),
           ArmMove(HarvestStage.B, dq1, 0, False, np.zeros(3)), JawsClosed(0.08)]
    t0 = tm.zeroth_iteration_s(dq0)
    t = t0
    t += tm.eih_settle_s  # the repeat observation of a lost target
    t += tm.eih_settle_s + tm.sway_wait_s(True)  # the move to this pose hit a leaf
    t += tm.move_time_s(dq1)
    t += tm.eih_settle_s + tm.sway_wait_s(False)
    got = servo_time(log, tm)
    assert got.t0_s == t0 and got.total_s == t  # exactly, in the same order
    assert math.isclose(got.total_s, t0 + 3 * tm.eih_settle_s + tm.sway_wait_s(True) + tm.move_time_s(dq1))
