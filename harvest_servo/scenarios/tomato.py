"""The tomato harvester of Wang, Chu, Huang, Lian assembled from stages on one ``Runner`` (one event per run):

``EthDepthCamera`` + ``EihCamera`` (triggered) -> ``EthTomatoDetector`` / ``EihTomatoDetector`` ->
``TomatoTargetEstimator`` (Sect. IV-A selection, the EIH measurement) -> ``TomatoEventController`` (the event state
machine around ``DualCameraIbvs`` (1)-(8), holding the compensation (9)-(10)) -> ``SafetyStage`` ->
``ScaraSetpointRobot`` (nominal IK) -> ``TomatoWorld`` (the true arm, the plant, the jaws).

A :class:`TomatoPlacement` is one placement of the vehicle: the true arm, the robot's belief and the controller with
its compensation memory persist over its events, each event on a fresh plant scene (:meth:`TomatoPlacement.run`).
What the robot believes (nominal geometry, camera calibration, the compensation) is built from the nominal records;
what is true (the arm's geometry, offsets and actuators, the ETH pose) from the nominal records plus
``DislocationSources``, once, in the world's objects. Any stage can be replaced through the constructor.

The runner's clock is a tick counter here (1 s per controller tick, moves are instantaneous): the event's duration
in the seed's sense is the world's simulated time of (11) (``TomatoWorld.servo_time``). Random draws, in order:
per event the ETH detector's (depth, then pixel noise per reported box), then per EIH observation two pixel-noise
draws when a box is output.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from harvest_servo.analysis.harvest_time import SimulatedTimeModel
from harvest_servo.control.dual_camera_ibvs import DualCameraIbvs, DualCameraIbvsConfig
from harvest_servo.control.error_compensation import CumulativeErrorCompensation
from harvest_servo.control.scara_setpoint import HOME_POSITION, GripperParameters, ScaraSetpointRobot
from harvest_servo.control.tomato_event import EventConfig, EventOutcome, TomatoEventController
from harvest_servo.errors import HarvestServoError
from harvest_servo.estimation.tomato_target import TomatoTargetEstimator
from harvest_servo.perception.target_selection import ReachableImageRegion
from harvest_servo.perception.tomato_detector import DetectorParameters, EihTomatoDetector, EthTomatoDetector
from harvest_servo.robots.scara import DislocationSources, ScaraGeometry, inverse_kinematics
from harvest_servo.runner import Runner, RunSummary, Timing
from harvest_servo.safety.stage import SafetyStage
from harvest_servo.stages.camera import Camera
from harvest_servo.stages.perception import Perception
from harvest_servo.stages.recorder import Recorder
from harvest_servo.worlds.tomato_arm import Actuators, TrueScaraArm
from harvest_servo.worlds.tomato_cameras import EihCamera, EthDepthCamera
from harvest_servo.worlds.tomato_log import LogEntry, ServoTime
from harvest_servo.worlds.tomato_rig import CameraRig
from harvest_servo.worlds.tomato_scene import PlantScene
from harvest_servo.worlds.tomato_world import TomatoWorld


class EventDidNotFinishError(HarvestServoError, RuntimeError):
    """The runner's tick budget ended before the event controller reached ``DONE`` (a replaced stage never
    delivered a measurement)."""


@dataclass(frozen=True, eq=False)
class TomatoEventRun:
    """One event's result: the controller's conclusion, the world's log (ground truth), the simulated time of (11)
    and the runner's summary."""

    outcome: EventOutcome
    log: tuple[LogEntry, ...]
    time: ServoTime
    summary: RunSummary


class TomatoPlacement:
    """One vehicle placement of the Wang et al. harvester: persistent stages, one runner per event."""

    def __init__(self, *, geometry: ScaraGeometry | None = None, dislocation: DislocationSources | None = None,
                 rig: CameraRig | None = None, ibvs: DualCameraIbvsConfig | None = None,
                 event: EventConfig | None = None, gripper: GripperParameters | None = None,
                 detector: DetectorParameters | None = None, time_model: SimulatedTimeModel | None = None,
                 compensation: CumulativeErrorCompensation | None = None, actuators: Actuators | None = None,
                 home_m: np.ndarray | None = None, n_samples: int = 64,
                 perception: Mapping[str, Perception] | None = None, cameras: list[Camera] | None = None) -> None:
        geometry = geometry or ScaraGeometry()
        dz = dislocation or DislocationSources()
        rig = rig or CameraRig()
        ibvs = ibvs or DualCameraIbvsConfig(eih_rotation_rad=rig.eih_rotation_rad)
        self.gripper = gripper or GripperParameters()
        self.detector = detector or DetectorParameters()
        self.time_model = time_model or SimulatedTimeModel()
        home = np.asarray(HOME_POSITION if home_m is None else home_m, float)
        event = event or EventConfig(home_m=(float(home[0]), float(home[1]), float(home[2])))
        q0 = inverse_kinematics(geometry, home)
        # what is true: built once from the nominal records and the dislocation sources
        self.arm = TrueScaraArm.build(geometry, dz, q0, eih_setback_m=rig.eih_setback_m, actuators=actuators)
        self.eth_pose_true = rig.eth_pose_true(np.array(dz.eth_rotation_error_rad),
                                               np.array(dz.eth_translation_error_m))
        # what the robot believes
        self.robot = ScaraSetpointRobot(geometry, q0, lift_step_m=dz.lift_step_m, eih_setback_m=rig.eih_setback_m)
        approach = np.array([0.0, self.gripper.approach_m, 0.0])
        robot = self.robot
        law = DualCameraIbvs(ibvs, rig.eth, rig.eth_pose_nominal,
                             reachable=lambda x: robot.reachable(x) and robot.reachable(x + approach))
        self.compensation = compensation if compensation is not None else CumulativeErrorCompensation()
        self.controller = TomatoEventController(law, self.compensation, self.robot, self.gripper, event)
        region = ReachableImageRegion(rig.eth, rig.eth_pose_nominal, geometry, ibvs.standoff_m,
                                      self.gripper.approach_m)
        self.estimator = TomatoTargetEstimator(region, self.detector.confidence_threshold,
                                               eth_camera=event.eth_camera, eih_camera=event.eih_camera)
        self.cameras: list[Camera] = cameras if cameras is not None else [
            EthDepthCamera(rig.eth, n_samples, name=event.eth_camera),
            EihCamera(rig.eih, n_samples, name=event.eih_camera)]
        default_perception: dict[str, Perception] = {
            event.eth_camera: EthTomatoDetector(self.detector, dz.eth_pixel_noise_px, dz.depth_noise_base_m,
                                                dz.depth_noise_quad_per_m),
            event.eih_camera: EihTomatoDetector(self.detector, dz.eih_pixel_noise_px)}
        self.perception = {**default_perception, **(perception or {})}
        self.safety = SafetyStage()
        self.timing = Timing(1.0, 1.0, float(event.max_ticks))

    def world(self, scene: PlantScene) -> TomatoWorld:
        """The world of one event: ``scene`` in front of this placement's true arm."""
        return TomatoWorld(scene, self.arm, self.eth_pose_true, gripper=self.gripper, time_model=self.time_model)

    def runner(self, scene: PlantScene, recorder: Recorder | None = None) -> Runner:
        """A runner of one event on ``scene`` (the stages are this placement's)."""
        return Runner(self.world(scene), self.robot, self.cameras, self.perception, self.estimator, self.controller,
                      self.safety, self.timing, recorder)

    def run(self, scene: PlantScene, rng: np.random.Generator, recorder: Recorder | None = None) -> TomatoEventRun:
        """Run one event on ``scene`` (mutated: leaves move); the detectors draw from ``rng``."""
        runner = self.runner(scene, recorder)
        summary = runner.run(rng)
        outcome = self.controller.outcome
        if outcome is None:
            raise EventDidNotFinishError(f"the event did not finish in {self.timing.duration_s:g} controller ticks "
                                         f"(phase {self.controller.phase})")
        world = runner.world
        assert isinstance(world, TomatoWorld)
        return TomatoEventRun(outcome, world.truth().log, world.servo_time(), summary)


__all__ = ["EventDidNotFinishError", "TomatoEventRun", "TomatoPlacement"]
