"""One harvesting event of Wang, Chu, Huang, Lian (Fig. 3 flowchart, Table I stages A-C), orchestrated over the
tomato world:

A) ETH detection and target selection (Sect. IV-A), the compensated move to the standoff (3) (iteration 0,
   time t_0), then the IBVS iterations (4)-(8) until the EIH error is inside (8) (n iterations, times t_k);
B) open the jaws from the estimated fruit size (ETH diameter px x depth / f), approach 5 cm, close;
C) retrieve to the home (x, y) keeping the height.
The event's dislocation (9) is handed to the cumulative compensation (10) when the IBVS converged.

Failure attribution (Sect. V-D) follows the mechanism that ended the event: a lost or swapped EIH target is
cause A when the target's main occluder is a pedicel and B when it is a leaf; C is a stem or leaf between the
jaws; D is an event that reached the iteration limit while servo commands were being swallowed by the dead
band. Anything else is reported as "other" with its own reason (never folded into the four).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from harvest_servo.analysis.harvest_time import PAPER_T0_S, PAPER_TK_S, SimulatedTimeModel, harvest_time_s
from harvest_servo.control.dual_camera_ibvs import DualCameraIbvs, DualCameraIbvsConfig, IbvsStatus
from harvest_servo.control.error_compensation import CumulativeErrorCompensation
from harvest_servo.errors import UnreachableTargetError
from harvest_servo.perception.target_selection import ReachableImageRegion, SelectionStatus, select_target
from harvest_servo.robots.scara import is_reachable
from harvest_servo.worlds.tomato_world import HOME_POSITION, GraspOutcome, OccluderKind, TomatoWorld


class FailureCause(Enum):
    NONE = "none"
    PEDICEL_OCCLUSION = "pedicel_occlusion"  # A
    GRIPPER_MOTION = "gripper_motion"  # B (leaf moved over the target by a collision)
    FOREIGN_OBJECT = "gripping_foreign_objects"  # C
    HARDWARE = "hardware"  # D (servo resolution)
    OTHER = "other"


class EventStatus(Enum):
    HARVESTED = "harvested"
    FAILED = "failed"
    NO_TARGET = "no_target"


@dataclass
class EventResult:
    """Outcome and trace of one event. ``iterations`` is the seed's n (EIH measurements up to and including
    the one inside (8)); positions are the true gripper positions (m) after each move, k = 0..n."""

    status: EventStatus
    cause: FailureCause
    reason: str
    iterations: int
    converged: bool
    errors_px: list[np.ndarray] = field(default_factory=list)
    positions_B: list[np.ndarray] = field(default_factory=list)  # noqa: N815 (base frame)
    commands_B: list[np.ndarray] = field(default_factory=list)  # noqa: N815 (base frame)
    time_eq11_s: float = 0.0
    time_sim_s: float = 0.0
    t0_sim_s: float = 0.0
    leaves_hit: int = 0
    target_id: int = -1
    dislocation_px: np.ndarray = field(default_factory=lambda: np.zeros(2))
    swallowed_moves: int = 0

    @property
    def success(self) -> bool:
        return self.status is EventStatus.HARVESTED


def _lost_cause(occ: OccluderKind | None, leaf_was_hit: bool) -> FailureCause:
    """A pedicel hiding the target is cause A; a leaf is cause B only when the gripper moved a leaf (a leaf
    that hid the fruit without any contact is reported as "other")."""
    if occ is OccluderKind.PEDICEL:
        return FailureCause.PEDICEL_OCCLUSION
    if occ is OccluderKind.LEAF and leaf_was_hit:
        return FailureCause.GRIPPER_MOTION
    return FailureCause.OTHER


def run_event(world: TomatoWorld, config: DualCameraIbvsConfig, compensation: CumulativeErrorCompensation,
              *, max_iterations: int = 10, time_model: SimulatedTimeModel | None = None,
              home_B: np.ndarray = HOME_POSITION, lost_retries: int = 1, do_grasp: bool = True) -> EventResult:
    """Run stages A-C once in ``world`` (which is mutated: leaves move, the arm moves)."""
    tm = time_model or SimulatedTimeModel()
    rig = world.rig
    geom = world.robot.nominal
    region = ReachableImageRegion(rig.eth, rig.eth_pose_nominal, geom, config.standoff_m, world.gripper.approach_m)
    sel = select_target(world.eth_detections(), region, world.detector.confidence_threshold)
    if sel.status is not SelectionStatus.TARGET_SELECTED or sel.target is None:
        return EventResult(EventStatus.NO_TARGET, FailureCause.NONE, sel.status.value, 0, False)
    det = sel.target
    ctrl = DualCameraIbvs(config, rig.eth, rig.eth_pose_nominal,
                          reachable=lambda x: is_reachable(geom, x) and
                          is_reachable(geom, x + np.array([0.0, world.gripper.approach_m, 0.0])))
    res = EventResult(EventStatus.FAILED, FailureCause.OTHER, "", 0, False, target_id=det.truth_id)
    cmd = ctrl.start_event(det.m_px, det.depth_m, compensation.total_px)
    try:
        mv = world.move_gripper(cmd)
    except UnreachableTargetError as exc:
        res.reason = f"standoff unreachable: {exc}"
        return res
    res.positions_B.append(mv.outcome.pose.position)
    res.commands_B.append(cmd)
    res.leaves_hit += mv.leaves_hit
    t_sim = tm.zeroth_iteration_s(mv.dq)
    res.t0_sim_s = t_sim
    collided = mv.leaves_hit > 0
    recent_swallow: list[bool] = []
    k = 0
    while True:
        obs = world.eih_observe(det.truth_id)
        tries = 0
        while (obs.m_px is None or obs.chosen_id != det.truth_id) and tries < lost_retries:
            tries += 1
            t_sim += tm.eih_settle_s
            obs = world.eih_observe(det.truth_id)
        step = ctrl.step(obs.m_px)
        k = step.k
        t_sim += tm.eih_settle_s + tm.sway_wait_s(collided)
        collided = False
        if step.error_px is not None:
            res.errors_px.append(step.error_px)
        occ = obs.target.occluder if obs.target is not None else None
        if step.status is IbvsStatus.TARGET_LOST or obs.chosen_id != det.truth_id:
            res.iterations = k
            res.cause = _lost_cause(occ, any(lf.hit for lf in world.scene.leaves))
            what = "lost" if obs.m_px is None else f"swapped for fruit {obs.chosen_id}"
            conf = obs.target.confidence if obs.target is not None else float("nan")
            res.reason = f"EIH target {what} at k={k} (target confidence {conf:.2f}, occluder " \
                         f"{occ.value if occ else 'out of view'})"
            if res.cause is FailureCause.OTHER and occ is OccluderKind.LEAF:
                res.reason = f"leaf occlusion without contact at k={k}"
            break
        if step.status is IbvsStatus.CONVERGED:
            res.converged = True
            res.iterations = k
            break
        if step.status is IbvsStatus.UNREACHABLE:
            res.iterations = k
            res.reason = f"correction leaves the workspace at k={k}"
            break
        if k >= max_iterations:
            res.iterations = k
            if any(recent_swallow[-3:]):
                res.cause = FailureCause.HARDWARE
                res.reason = f"no convergence in {k} iterations; servo commands below the dead band"
            else:
                res.reason = f"no convergence in {k} iterations (gain / divergence)"
            break
        mv = world.move_gripper(step.command_B)
        res.positions_B.append(mv.outcome.pose.position)
        res.commands_B.append(step.command_B)
        res.leaves_hit += mv.leaves_hit
        collided = mv.leaves_hit > 0
        sw = bool(mv.outcome.swallowed.any())
        res.swallowed_moves += int(sw)
        recent_swallow.append(sw)
        t_sim += tm.move_time_s(mv.dq)
    res.time_sim_s = t_sim
    res.time_eq11_s = harvest_time_s(res.iterations, PAPER_T0_S, PAPER_TK_S)
    if not res.converged:
        return res
    res.dislocation_px = ctrl.dislocation_px
    compensation.record_event(ctrl.dislocation_px)
    if not do_grasp:
        res.status, res.cause, res.reason = EventStatus.HARVESTED, FailureCause.NONE, "converged (no grasp)"
        return res
    diameter_m = det.diameter_px * det.depth_m / rig.eth.fx
    try:
        outcome, mv = world.grasp(det.truth_id, world.gripper.opening_for(diameter_m), ctrl.command_B)
    except UnreachableTargetError as exc:
        res.reason = f"stage B unreachable: {exc}"
        return res
    res.positions_B.append(mv.outcome.pose.position)
    try:
        world.retrieve(home_B)
    except UnreachableTargetError:
        pass
    if outcome is GraspOutcome.GRASPED:
        res.status, res.cause, res.reason = EventStatus.HARVESTED, FailureCause.NONE, "harvested"
    elif outcome in (GraspOutcome.STEM_GRIPPED, GraspOutcome.LEAF_GRIPPED):
        res.cause, res.reason = FailureCause.FOREIGN_OBJECT, outcome.value
    else:
        res.cause, res.reason = FailureCause.OTHER, "fruit not between the jaws at stage B"
    return res
