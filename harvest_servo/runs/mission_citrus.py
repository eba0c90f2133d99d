"""The citrus harvest mission on the MuJoCo grove: survey -> map -> order -> per fruit approach, grip, detach,
retrieve, drop, on ONE persistent world (the arm keeps its state from fruit to fruit).

:class:`CitrusSkills` implements :class:`~harvest_servo.mission.mission.Skills` for
:class:`~harvest_servo.mission.mission.Mission`:

* ``survey()``: one frame of the fixed camera; fruit detected from its pixels (:class:`ColorDetector`, citrus preset:
  the full-fruit area of the boundary fit) or from the rendered segmentation (``perception="segmentation"``, the
  ground-truth stage: the *unoccluded* pixel count as the area); the depth from the size (5)-(6)
  (:func:`depth_from_area`, the nominal :data:`CITRUS`), :func:`observe` at the fixed camera's pose. Colour
  detections are labelled ripe by the preset; segmentation ones are of unknown class (counted ripe). Duration: one
  frame period.
* ``ALIGN``: nothing beyond the approach (ok, 0 s): the rotate-then-translate episode does its own rotation phase.
* ``APPROACH``: the episode of :mod:`~harvest_servo.runs.simulate_citrus` continued on the persistent world
  (``Runner.run(reset=False)``, fresh estimator / controller / safety stages): the fixed camera's
  :class:`TargetTracker` acquires near the projection of the MAP's mean (not of the truth); the hand camera's
  detections feed the citrus estimator (it associates them by the fixed-camera estimate). Both cameras use the
  mission's ``perception``: colour (:class:`ColorDetector`, :data:`CITRUS_RIPE`, on the RGB the approach cameras
  then render) or the rendered segmentation silhouette. Ends at the IR switch (ok) or at ``approach_timeout_s``
  (``TARGET_LOST`` when the hand camera did not see the target on the last tick, else ``TIMEOUT``). The world
  decides which physical fruit was reached; the truth (the fruit nearest to the optical axis ahead of the camera)
  is recorded in :attr:`CitrusSkills.events` for scoring only. The world's ``target`` (the IR switch's half depth,
  the cameras' order) is the grove fruit nearest to the map's mean.
* ``GRIP``: the jaws open to ``grip_opening_m`` (default the gripper's full 90 mm: the grove's oranges are 68-84 mm
  across, the former 80 mm left ~1 mm per side and the jaw tips pushed the fruit off on its stem, issue 9); the
  camera (and the TCP, on the same axis 53.4 mm ahead of it) moves along the optical axis at
  ``grip_speed_m_s`` (resolved rates from the arm's own model, :class:`ArmCameraWorld`) until the IR range says the
  fruit's centre (the surface plus the nominal half depth) is ``grip_depth_m`` behind the TCP, between the jaws
  (odometry between readings); then the jaws
  close (position servos) and both jaws must touch the same fruit (contacts) -> ok, else ``GRIP_MISSED``.
  Optional (``grip_servo``, off by default: on seeds 0-3 it harvested less than the wide opening alone, a fruit
  swinging +-5 cm at ~1.4 Hz is not caught by a 30 Hz lateral servo and the waits cost time): while the fruit's
  centre is over ``grip_vision_min_depth_m`` away, the hand camera's detections (the approach's detector) feed an
  alpha-beta tracker (:class:`_SwingTracker`, base frame, the arm's own kinematics) and the camera moves
  laterally at ``grip_servo_gain_per_s`` x the offset (at most ``grip_lateral_speed_m_s``); it holds its depth
  while the fruit is off the axis by more than ``grip_align_tol_m`` or moves faster than ``grip_swing_speed_m_s``,
  for at most ``grip_wait_s`` in all. ``grip_log`` records per grip the frames, fixes, wait and travel.
* ``DETACH``: pull back along the -optical axis at ``pull_speed_m_s`` while the grove's
  :class:`DetachmentMonitor` reads the stem's weld force; detached -> ok; the fruit out of both jaws for
  ``LOST_S`` first, or ``detach_timeout_s`` -> ``DETACH_FAILED``.
* ``RETRIEVE``: a joint-velocity servo to the start configuration ``q0`` (rates at most ``rate_fraction`` of the
  joint limits) holding the fruit; the fruit out of the jaws for ``LOST_S`` -> ``DROPPED``.
* ``DROP``: open the jaws; ok once the fruit is out of them for ``LOST_S``.
* ``recover(f)``: open the jaws, back to ``q0``.

Damage: one event per skill in which the robot touched a branch or a stem (the world's contact counters). Every skill
returns its simulated duration and stops at its own timeout. Rates: cameras and approach controller at 30 Hz,
the other skills' servos at ``CONTROL_HZ``, physics at ``physics_hz``. Units SI.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import mujoco
import numpy as np

from harvest_servo.analysis.depth_from_size import CITRUS, depth_from_area
from harvest_servo.config.load import load_config
from harvest_servo.config.schema import RunConfig
from harvest_servo.errors import InvalidParameterError, require_option, require_range
from harvest_servo.experiments.mehta2016.arm import ArmTwistRobot
from harvest_servo.geometry.se3 import SE3
from harvest_servo.logs.runlog import (
    DetectionSeries,
    FruitSeries,
    ImageSeries,
    RunLog,
    StatusSeries,
    TransformSeries,
    camera_frame,
)
from harvest_servo.mission.fruit_map import FruitMap, MappedFruit, Observation, observe
from harvest_servo.mission.mission import Mission, MissionFailure, MissionReport, MissionStep, SkillResult
from harvest_servo.perception.color_detector import CITRUS_RIPE, FOLIAGE, ColorDetector, ColorThresholds
from harvest_servo.perception.segmentation import SegmentationPerception
from harvest_servo.report.video import Overlay, draw_overlay, encode_jpeg, side_by_side
from harvest_servo.robots.panda import panda
from harvest_servo.runner import Runner, Timing
from harvest_servo.runs.simulate_citrus import FIXED, HAND, START_CAMERA, approach_perception, approach_stages
from harvest_servo.stages.records import Command, FruitClass, JointCommand, Phase, RobotState, Status
from harvest_servo.worlds.arm_world import ArmCameraWorld, place_arm_for_camera
from harvest_servo.worlds.mj.arm import FRANKA_HAND_TCP, PANDA_CAM_IN_FLANGE
from harvest_servo.worlds.mj.camera_stage import MjCamera
from harvest_servo.worlds.mj.citrus_world import MjCitrusSetup, MjCitrusWorld
from harvest_servo.worlds.mj.grove import GroveParams

#: Servo rate of the grip / detach / retrieve / drop skills (Hz; the physics rate must be a multiple).
CONTROL_HZ = 60.0
#: The map's position floor per observation (m, :func:`observe`'s ``sigma_m``): the fruit swings on its stem between
#: views (the stems start 10 deg out and the wind keeps them moving: 1-3 cm at the fruit), and the size-based depth
#: carries the fruit's own size spread.
SWAY_SIGMA_M = 0.02
#: Relative depth error of the depth from size (:func:`observe`'s ``sigma_z_rel``): the grove's fruit scale spread
#: (5 % std) and the boundary fit under partial occlusion.
DEPTH_SIGMA_REL = 0.08
#: A fruit the hand camera sees on the way joins the map only this far (m) from every mapped fruit (1.5 diameters of
#: the nominal orange): nearer, it is ambiguous (:class:`FruitMap`).
NEW_FRUIT_SEPARATION_M = 0.12
#: The mission maps fruit within this margin (m) of the grove's reach box (``GroveParams.fruit_box``: where the arm
#: can pick): what the cameras see beyond it (fruit out of reach, harvested fruit on the ground) is not a target.
REACH_MARGIN_M = 0.1
#: The grip's servo takes the hand camera's detection nearest to where the tracked fruit should be, within this
#: distance (px); farther ones are other fruit.
GRIP_GATE_PX = 80.0
#: The grip's servo counts the fruit as lost after this many camera frames without a fix (then acquires it anew).
GRIP_LOST_FRAMES = 3
#: Sampling rate of the mission's run log and video (Hz of simulated time).
LOG_HZ = 10.0
#: The fruit counts as out of the jaws after this long without a jaw contact (s).
LOST_S = 0.1
#: The TCP's distance ahead of the hand camera along the optical axis (m).
TCP_AHEAD_M = float(FRANKA_HAND_TCP.t[2] - PANDA_CAM_IN_FLANGE.t[2])
#: The nominal fruit's half depth along the optical axis (m).
HALF_DEPTH_M = 0.5 * CITRUS.d_ox
#: Bark and ground as occluders of the survey's boundary fit (besides the leaves): the grove's tan ground renders at
#: ``H`` 18, ``S`` 124, ``V`` 105 and the bark at ``H`` 14, ``S`` 152, ``V`` 82, below :data:`CITRUS_RIPE`'s ``S``.
BARK = ColorThresholds("bark", 8, 30, 90, CITRUS_RIPE.s_lo - 1, 20, 119, FruitClass.FRUIT)


class MissionCitrusWorld(MjCitrusWorld):
    """:class:`MjCitrusWorld` whose target can change between episodes (:meth:`set_target`), with firmer jaw
    contacts: the jaw geoms' ``solref`` time constant is ``jaw_solref_s`` (default 5 ms instead of MuJoCo's 20 ms)
    and their ``solmix`` dominates the pair, so a 20 N grasp squeezes a 0.2 kg orange by millimetres rather than
    the ~17 mm the default soft contact of such a light body gives; and MuJoCo's no-slip solver
    (``noslip_iterations``): without it the soft friction constraint lets a gripped fruit creep out of the jaws under
    a steady pull of a few newtons, below any realistic detachment force."""

    def __init__(self, setup: MjCitrusSetup, target: int, q0: np.ndarray, *, wind: bool = True,
                 initial_swing_deg: float = 10.0, jaw_solref_s: float = 0.005,
                 noslip_iterations: int = 10) -> None:
        super().__init__(setup, target, q0, wind=wind, initial_swing_deg=initial_swing_deg)
        require_range("jaw_solref_s", jaw_solref_s, 2.0 * setup.physics_dt, 0.1)
        for g in self.arm_info.jaw_geom_names:
            i = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, g)
            self.model.geom_solref[i] = (jaw_solref_s, 1.0)
            self.model.geom_solmix[i] = 1e3
        self.model.opt.noslip_iterations = int(noslip_iterations)

    def set_target(self, i: int) -> None:
        """Make grove fruit ``i`` the target: listed first in ``fruit_geom_ids`` / ``fruit_ids``."""
        n = self.grove.n_fruit
        if not 0 <= i < n:
            raise InvalidParameterError(f"target = {i} is outside the valid range [0, {n - 1}]")
        self.target = int(i)
        order = [self.target, *(k for k in range(n) if k != self.target)]
        self.order = order
        self.fruit_ids = order
        self.fruit_geom_ids = [mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, self.grove.fruit[k].geom)
                               for k in order]


class _DetectionTap:
    """A perception stage that remembers what it reported last (for the mission log's detections)."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.last: list[tuple[float, float, float, str]] = []
        self.last_detections: tuple[Any, ...] = ()

    def detect(self, frame: Any, rng: np.random.Generator) -> tuple[Any, ...]:
        dets = tuple(self.inner.detect(frame, rng))
        self.last_detections = dets
        self.last = [(float(np.asarray(d.centroid_px).reshape(-1)[0]), float(np.asarray(d.centroid_px).reshape(-1)[1]),
                      float(np.sqrt(max(float(np.asarray(d.area_px2).reshape(-1)[0]), 0.0) / np.pi)), str(d.label))
                     for d in dets if bool(np.asarray(d.valid).reshape(-1)[0])]
        return dets


@dataclass
class MissionTrace:
    """The mission's run log, sampled at :data:`LOG_HZ` of simulated time (every skill, the approach included): the
    hand camera's and the TCP's poses, every grove fruit, the mission step and the approach's command status, the
    detections each camera's perception reported last, and (with video) both cameras' images as JPEG."""

    t: list[float] = field(default_factory=list)
    cam_rot: list[np.ndarray] = field(default_factory=list)
    cam_pos: list[np.ndarray] = field(default_factory=list)
    tcp_rot: list[np.ndarray] = field(default_factory=list)
    tcp_pos: list[np.ndarray] = field(default_factory=list)
    fruits: list[np.ndarray] = field(default_factory=list)
    step: list[MissionStep] = field(default_factory=list)
    status: list[Status] = field(default_factory=list)
    detections: dict[str, list[list[tuple[float, float, float, str]]]] = field(
        default_factory=lambda: {HAND: [], FIXED: []})
    images: dict[str, tuple[list[float], list[bytes]]] = field(default_factory=dict)

    def run_log(self, world: MjCitrusWorld, setup: MjCitrusSetup, perception: str) -> RunLog | None:
        """The :class:`RunLog` (None before the first sample)."""
        if not self.t:
            return None
        t = np.array(self.t)
        grove = world.grove
        tf = [TransformSeries("base", camera_frame(HAND), t, SE3(np.array(self.cam_rot), np.array(self.cam_pos))),
              TransformSeries("base", "gripper", t, SE3(np.array(self.tcp_rot), np.array(self.tcp_pos))),
              TransformSeries("base", camera_frame(FIXED), t[:1], SE3(setup.fixed_pose.R[None],
                                                                      setup.fixed_pose.t[None]), static=True)]
        fr = FruitSeries("base", t, np.array(self.fruits), 2.0 * np.array([f.semi_axes_m for f in grove.fruit]),
                         list(range(grove.n_fruit)), np.array([[1.0, 0.55, 0.0, 1.0]] * grove.n_fruit))
        st = [StatusSeries("/mission/status", t, {"step": (MissionStep, self.step), "status": (Status, self.status)},
                           "the mission step and the approach command's status (OK outside the approach)")]
        dets = [DetectionSeries(name, t, d) for name, d in self.detections.items()]
        ims = [ImageSeries(name, np.array(ts), data, "jpeg") for name, (ts, data) in self.images.items() if ts]
        return RunLog("mission-citrus", tf, {HAND: setup.hand_camera, FIXED: setup.fixed_camera}, (), st, fr, dets,
                      {"world": "citrus", "controller": "robust_citrus", "perception": perception}, ims)


class _SwingTracker:
    """An alpha-beta filter of the fruit's centre in the base frame from the hand camera's fixes (the grip's lateral
    servo): ``gains = (alpha, beta)``; :meth:`predict` extrapolates at constant velocity."""

    def __init__(self, gains: tuple[float, float]) -> None:
        self.alpha, self.beta = (float(g) for g in gains)
        self.reset()

    def reset(self) -> None:
        self.position = np.zeros(3)
        self.velocity = np.zeros(3)
        self.t: float | None = None

    @property
    def ready(self) -> bool:
        return self.t is not None

    def fresh(self, t: float, max_age_s: float) -> bool:
        return self.t is not None and t - self.t <= max_age_s + 1e-9

    def predict(self, t: float) -> np.ndarray:
        return self.position if self.t is None else self.position + self.velocity * (t - self.t)

    def update(self, t: float, p: np.ndarray) -> None:
        p = np.asarray(p, float).reshape(3)
        if self.t is None or t <= self.t:
            self.position, self.t = p, float(t)
            return
        dt = t - self.t
        pred = self.position + self.velocity * dt
        r = p - pred
        self.position = pred + self.alpha * r
        self.velocity = self.velocity + self.beta / dt * r
        self.t = float(t)


class _StatusRecorder:
    """Per approach tick: the command's status and whether the hand camera saw the target; every ``every``-th tick
    ``sample(text, status)`` (the mission log and video)."""

    def __init__(self, sample: Callable[[str, Status], None], every: int = 3) -> None:
        self.status: list[Status] = []
        self.valid: list[bool] = []
        self.sample, self.every = sample, max(1, int(every))

    def record(self, t: float, world: Any, robot: RobotState, estimate: Any, command: Command,
               joint_command: JointCommand) -> None:
        self.status.append(Status(int(np.asarray(command.status).reshape(-1)[0])))
        self.valid.append(bool(np.asarray(estimate.image_valid).reshape(-1)[0]))
        if (len(self.status) - 1) % self.every == 0:
            phase = Phase(int(np.asarray(command.phase).reshape(-1)[0])) if command.phase is not None else None
            self.sample(f"approach {phase.name if phase is not None else ''} {self.status[-1].name}", self.status[-1])

    def result(self) -> None:
        return None


@dataclass
class CitrusSkills:
    """The skills of the module docstring on ``world`` (a :class:`MissionCitrusWorld` already reset, the arm at
    ``world.q0``). ``events`` records what each skill did (with the truth, for scoring); ``frames`` the fixed
    hand and fixed cameras side by side at 10 Hz (approach included) when ``video``."""

    world: MissionCitrusWorld
    config: RunConfig
    perception: str = "color"
    seed: int = 0
    camera_hz: float = 30.0
    approach_timeout_s: float = 6.0
    grip_timeout_s: float = 4.0
    detach_timeout_s: float = 3.0
    retrieve_timeout_s: float = 8.0
    drop_timeout_s: float = 1.5
    grip_speed_m_s: float = 0.05
    pull_speed_m_s: float = 0.08
    rate_fraction: float = 0.5
    close_opening_m: float = 0.0
    grip_depth_m: float = 0.01
    open_opening_m: float = 0.08
    grip_opening_m: float | None = None
    grip_servo: bool = False
    grip_servo_gain_per_s: float = 3.0
    grip_lateral_speed_m_s: float = 0.1
    grip_align_tol_m: float = 0.006
    grip_wait_s: float = 2.0
    grip_swing_speed_m_s: float = 0.05
    grip_vision_min_depth_m: float = 0.09
    grip_track_gains: tuple[float, float] = (0.6, 0.3)
    video: bool = False
    events: list[dict[str, Any]] = field(default_factory=list)
    grip_log: list[dict[str, Any]] = field(default_factory=list)
    frames: list[np.ndarray] = field(default_factory=list)
    trace: MissionTrace = field(default_factory=MissionTrace)

    def __post_init__(self) -> None:
        require_option("perception", self.perception, ("color", "segmentation"))
        require_range("rate_fraction", self.rate_fraction, 0.0, 1.0, lo_open=True)
        w = self.world
        self.setup: MjCitrusSetup = w.setup
        self.dt = float(w.model.opt.timestep)
        self.period = 1.0 / self.camera_hz
        self.n_servo = max(1, round(1.0 / (CONTROL_HZ * self.dt)))
        self.servo_dt = self.n_servo * self.dt
        self.chain = w.arm_info.chain
        self.model_arm = ArmCameraWorld(panda(), w.q0, PANDA_CAM_IN_FLANGE, self.servo_dt)
        rgb = self.perception == "color"  # the approach's detector reads the pixels
        self.hand = MjCamera(self.setup.hand_camera, "panda_hand_camera", period_s=self.period, name=HAND,
                             rgb=rgb, depth=False, visible_fraction=False)
        self.fixed = MjCamera(self.setup.fixed_camera, "fixed_camera", period_s=self.period, name=FIXED,
                              rgb=rgb, depth=False, visible_fraction=False)
        self.survey_cam = MjCamera(self.setup.fixed_camera, "fixed_camera", period_s=None, name=FIXED, rgb=True,
                                   depth=False, visible_fraction=self.perception == "segmentation")
        self.video_hand = MjCamera(self.setup.hand_camera, "panda_hand_camera", period_s=None, name=HAND, rgb=True,
                                   depth=False, visible_fraction=False)
        self._skill = ""
        self._step = MissionStep.SURVEY
        self._taps: dict[str, _DetectionTap] = {}
        self._hand_views: list[tuple[float, SE3, tuple[Any, ...]]] = []
        m = w.model
        self._jaws = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, g) for g in w.arm_info.jaw_geom_names]
        self._fruit_geom = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f.geom) for f in w.grove.fruit])
        self._approach_k = 0
        self.held: int | None = None  # the grove fruit between the jaws (truth: scoring and contact checks)
        self.reached: int | None = None
        max_open = float(w.arm_info.max_opening_m)
        self.grip_opening_m = require_range("grip_opening_m", max_open if self.grip_opening_m is None
                                            else self.grip_opening_m, 0.0, max_open, lo_open=True)
        require_range("grip_servo_gain_per_s", self.grip_servo_gain_per_s, 0.0, 0.5 * self.camera_hz)
        require_range("grip_lateral_speed_m_s", self.grip_lateral_speed_m_s, 0.0, 0.5)
        require_range("grip_align_tol_m", self.grip_align_tol_m, 0.0, 0.05)
        require_range("grip_wait_s", self.grip_wait_s, 0.0, self.grip_timeout_s)
        require_range("grip_swing_speed_m_s", self.grip_swing_speed_m_s, 0.0, 1.0)
        require_range("grip_vision_min_depth_m", self.grip_vision_min_depth_m, 0.0, 1.0)
        for name, g in zip(("alpha", "beta"), self.grip_track_gains, strict=True):
            require_range(f"grip_track_gains {name}", g, 0.0, 1.0, lo_open=True)

    # --- helpers ----------------------------------------------------------------------------------------------
    def close(self) -> None:
        """Free the cameras' renderers."""
        for c in (self.hand, self.fixed, self.survey_cam, self.video_hand):
            c.close()

    def _jaw_contacts(self) -> tuple[set[int], set[int]]:
        """The grove fruit each jaw (left, right) touches now."""
        d = self.world.data
        out: tuple[set[int], set[int]] = (set(), set())
        if d.ncon == 0:
            return out
        g1 = np.asarray(d.contact.geom1[:d.ncon])
        g2 = np.asarray(d.contact.geom2[:d.ncon])
        for a, b in zip(g1.tolist(), g2.tolist(), strict=True):
            for side, jaw in enumerate(self._jaws):
                other = b if a == jaw else (a if b == jaw else -1)
                if other >= 0:
                    hit = np.nonzero(self._fruit_geom == other)[0]
                    if hit.size:
                        out[side].add(int(hit[0]))
        return out

    def _holding(self, i: int | None) -> bool:
        if i is None:
            return False
        left, right = self._jaw_contacts()
        return i in left or i in right

    def _branch_hits(self) -> int:
        c = self.world.contacts
        return int(c.get("gripper-branch", 0) + c.get("arm-branch", 0))

    def _camera_twist_rates(self, v_c: np.ndarray) -> np.ndarray:
        """Joint rates for the camera twist ``(v_c, 0)`` (camera frame) from the arm's own model at the encoders."""
        self.model_arm.set_q(self.world.body.q)
        res, _, _ = self.model_arm.resolve_camera_twist(v_c, np.zeros(3), self.servo_dt)
        return np.asarray(res.qdot, float)

    def _to_q0_rates(self) -> tuple[np.ndarray, float]:
        q = self.world.body.q
        e = self.world.q0 - q
        lim = self.rate_fraction * np.asarray(self.chain.qdot_max, float)
        qd = 2.0 * e
        s = float(np.max(np.abs(qd) / lim))
        if s > 1.0:
            qd = qd / s  # keep the direction: a straight line in joint space
        return qd, float(np.max(np.abs(e)))

    def _servo(self, rates: Callable[[], np.ndarray | None], done: Callable[[], bool | None], timeout_s: float
               ) -> tuple[bool | None, float]:
        """Servo ticks at ``CONTROL_HZ``: ``rates()`` (None: hold still) then ``done()`` (True: ok, False: failed,
        None: go on), until ``timeout_s``. Returns (the outcome or None at the timeout, the elapsed time)."""
        w = self.world
        t0 = w.time_s
        n = self.chain.n
        k = 0
        outcome: bool | None = None
        while w.time_s - t0 < timeout_s - 1e-9:
            qd = rates()
            w.apply(JointCommand(velocity=np.zeros(n) if qd is None else qd))
            w.step(self.servo_dt)
            k += 1
            if k % max(1, round(CONTROL_HZ / LOG_HZ)) == 0:
                self._tick()
            outcome = done()
            if outcome is not None:
                break
        w.apply(JointCommand(velocity=np.zeros(n)))
        return outcome, w.time_s - t0

    def _tick(self, text: str = "", status: Status = Status.OK,
              detections: dict[str, list[tuple[float, float, float, str]]] | None = None) -> None:
        """One sample of the mission log (:class:`MissionTrace`) and, with video, one frame: the hand and the fixed
        camera side by side with the time, the skill and the detections drawn."""
        w, tr = self.world, self.trace
        t = w.time_s
        truth = w.truth()
        tcp = w.arm.tcp_pose(w.data)
        tr.t.append(t)
        tr.cam_rot.append(np.asarray(truth.camera_pose.R, float).reshape(3, 3))
        tr.cam_pos.append(np.asarray(truth.camera_pose.t, float).reshape(3))
        tr.tcp_rot.append(np.asarray(tcp.R, float).reshape(3, 3))
        tr.tcp_pos.append(np.asarray(tcp.t, float).reshape(3))
        tr.fruits.append(np.asarray(truth.fruits_b, float).copy())
        tr.step.append(self._step)
        tr.status.append(status)
        dets = detections if detections is not None else {n: list(tap.last) for n, tap in self._taps.items()}
        if self._step is MissionStep.APPROACH and HAND in self._taps and self._taps[HAND].last_detections:
            self.model_arm.set_q(w.body.q)  # the robot's own kinematics at the encoders, not the truth
            self._hand_views.append((t, self.model_arm.camera_pose(), self._taps[HAND].last_detections))
        for name in (HAND, FIXED):
            tr.detections[name].append(dets.get(name, []))
        if not self.video:
            return
        rng = np.random.default_rng(0)
        tiles = []
        for cam, name, label in ((self.video_hand, HAND, "hand camera"), (self.survey_cam, FIXED, "fixed camera")):
            f = cam.capture(w, t, rng)
            if f.image is None:
                continue
            ts, data = tr.images.setdefault(name, ([], []))
            ts.append(t)
            data.append(encode_jpeg(f.image))
            lines = (f"t = {t:5.2f} s  {text or self._skill}", label) if cam is self.video_hand else (label,)
            target = None
            if cam is self.video_hand and self._step is MissionStep.APPROACH:
                x = np.asarray(truth.fruit_in_camera, float).reshape(1, 3)
                if x[0, 2] > 0:
                    uv = self.setup.hand_camera.project(x)[0][0]
                    target = (float(uv[0]), float(uv[1]))
            tiles.append(draw_overlay(f.image, Overlay(target, tuple(dets.get(name, [])), lines)))
        if tiles:
            self.frames.append(side_by_side(tiles))

    def _gripper(self, opening_m: float) -> None:
        self.world.arm.gripper(self.world.data, opening_m)

    def _lost_counter(self, i: int | None) -> Callable[[], bool]:
        """A callable that is True once fruit ``i`` has been out of both jaws for ``LOST_S``."""
        state = {"since": None}

        def lost() -> bool:
            if self._holding(i):
                state["since"] = None
                return False
            if state["since"] is None:
                state["since"] = self.world.time_s
            return self.world.time_s - state["since"] >= LOST_S - 1e-9

        return lost

    # --- Skills -----------------------------------------------------------------------------------------------
    def _in_reach(self, o: Observation) -> bool:
        """Whether the fruit may be in reach: a point within 3 sigma along the observation's longest axis (the
        viewing ray: the depth from size is the weak direction) lies in the reach box grown by ``REACH_MARGIN_M``."""
        lo, hi = (np.asarray(c, float) - m for c, m in zip(self.world.grove.params.fruit_box,
                                                             (REACH_MARGIN_M, -REACH_MARGIN_M), strict=True))
        val, vec = np.linalg.eigh(o.cov)
        axis = vec[:, -1] * np.sqrt(max(float(val[-1]), 0.0))
        pts = o.mean[None] + np.linspace(-3.0, 3.0, 25)[:, None] * axis[None]
        return bool(np.any(np.all((pts >= lo) & (pts <= hi), axis=1)))

    def survey(self) -> SkillResult:
        w = self.world
        rng = np.random.default_rng([self.seed, 7])
        frame = self.survey_cam.capture(w, w.time_s, rng)
        cam, pose = self.setup.fixed_camera, self.setup.fixed_pose
        obs: list[Observation] = []
        seen: list[tuple[float, float, float, str]] = []  # the survey's detections (u, v, radius, label), for the log
        if self.perception == "color":
            for d in ColorDetector((CITRUS_RIPE,), (FOLIAGE, BARK)).detect(frame, rng):
                if not bool(np.asarray(d.valid).reshape(-1)[0]):
                    continue
                area = float(np.asarray(d.area_px2).reshape(-1)[0])
                z = float(depth_from_area(area, cam, CITRUS))
                uv = np.asarray(d.centroid_px, float).reshape(2)
                obs.append(observe(cam, pose, uv, z, sigma_z_rel=DEPTH_SIGMA_REL, sigma_m=SWAY_SIGMA_M, label=d.label,
                                   camera_name=FIXED, stamp_s=w.time_s))
                seen.append((float(uv[0]), float(uv[1]), float(np.sqrt(area / np.pi)), str(d.label)))
        else:
            for d in SegmentationPerception(min_pixels=20.0).detect(frame, rng):
                if not bool(np.asarray(d.valid).reshape(-1)[0]):
                    continue
                area = float(np.asarray(d.extra.get("unoccluded_px2", d.area_px2)).reshape(-1)[0])
                if not area > 0:
                    continue
                z = float(depth_from_area(area, cam, CITRUS))
                uv = np.asarray(d.centroid_px, float).reshape(2)
                obs.append(observe(cam, pose, uv, z, sigma_z_rel=DEPTH_SIGMA_REL, sigma_m=SWAY_SIGMA_M,
                                   label=FruitClass.FRUIT, camera_name=FIXED, stamp_s=w.time_s))
                seen.append((float(uv[0]), float(uv[1]), float(np.sqrt(area / np.pi)), str(FruitClass.FRUIT)))
        self._skill = "survey"
        self._tick("survey", detections={FIXED: seen})
        # one frame period: the arm holds still meanwhile
        w.apply(JointCommand(velocity=np.zeros(self.chain.n)))
        w.step(self.period)
        obs = [o for o in obs if self._in_reach(o)]
        self.events.append({"skill": "survey", "detected": len(obs), "t": w.time_s,
                            "means": [o.mean.tolist() for o in obs], "truth": w.truth().fruits_b.copy()})
        return SkillResult(True, self.period, observations=tuple(obs))

    def step(self, step: MissionStep, fruit: MappedFruit) -> SkillResult:
        w = self.world
        b0 = self._branch_hits()
        t0 = w.time_s
        self._skill = f"{step.value} fruit {fruit.id}"
        self._step = step
        if step is MissionStep.ALIGN:
            r = SkillResult(True, 0.0)
        elif step is MissionStep.APPROACH:
            r = self._approach(fruit)
        elif step is MissionStep.GRIP:
            r = self._grip()
        elif step is MissionStep.DETACH:
            r = self._detach()
        elif step is MissionStep.RETRIEVE:
            r = self._retrieve()
        elif step is MissionStep.DROP:
            r = self._drop()
        else:
            raise InvalidParameterError(f"step {step} is not a harvest step")
        dmg = int(self._branch_hits() > b0)
        self.events.append({"skill": step.value, "fruit_id": fruit.id, "ok": r.ok,
                            "cause": None if r.cause is None else r.cause.value, "t0": t0,
                            "duration_s": r.duration_s, "damage": dmg, "reached": self.reached, "held": self.held,
                            "detached": [int(i) for i in np.nonzero(w.truth().detached)[0]]})
        return replace(r, damage=r.damage + dmg)

    def recover(self, fruit: MappedFruit) -> SkillResult:
        b0 = self._branch_hits()
        self._skill = f"recover fruit {fruit.id}"
        self._step = MissionStep.RECOVER
        self._gripper(self.open_opening_m)
        _, t1 = self._servo(lambda: None, lambda: None, 0.3)

        def rates() -> np.ndarray:
            return self._to_q0_rates()[0]

        ok, t2 = self._servo(rates, lambda: True if self._to_q0_rates()[1] < 0.01 else None,
                             self.retrieve_timeout_s)
        self.held = None
        dmg = int(self._branch_hits() > b0)
        self.events.append({"skill": "recover", "fruit_id": fruit.id, "ok": bool(ok), "duration_s": t1 + t2})
        return SkillResult(bool(ok), t1 + t2, None if ok else MissionFailure.TIMEOUT, damage=dmg)

    # --- the steps --------------------------------------------------------------------------------------------
    def _approach(self, fruit: MappedFruit) -> SkillResult:
        w, setup, cfg = self.world, self.setup, self.config
        rest = np.array([f.rest_position_m for f in w.grove.fruit], float)
        w.set_target(int(np.argmin(np.linalg.norm(rest - np.asarray(fruit.mean, float), axis=1))))
        x = setup.fixed_pose.apply_inverse(np.asarray(fruit.mean, float)[None])
        u = setup.fixed_camera.project(x)[0][0]
        self._taps = {name: _DetectionTap(stage) for name, stage in
                      approach_perception(self.perception, (float(u[0]), float(u[1]))).items()}
        estimator, controller, safety = approach_stages(setup, cfg)
        robot = ArmTwistRobot(ArmCameraWorld(panda(), w.body.q, PANDA_CAM_IN_FLANGE, self.period))
        rec = _StatusRecorder(self._tick, max(1, round(self.camera_hz / LOG_HZ)))
        runner = Runner(w, robot, [self.hand, self.fixed], dict(self._taps), estimator, controller, safety,
                        Timing(self.dt, self.period, self.approach_timeout_s), rec)
        estimator.reset()
        controller.reset()
        safety.reset()
        self._approach_k += 1
        self._hand_views = []
        summary = runner.run(np.random.default_rng([self.seed, 11, self._approach_k]), reset=False)
        self._taps = {}
        seen = self._hand_observations()
        w.apply(JointCommand(velocity=np.zeros(self.chain.n)))
        duration = summary.time_s + self.period
        w.step(self.period)  # the last tick's command held for one period
        # scoring only: the fruit nearest to the optical axis ahead of the camera
        tr = w.truth()
        xc = tr.camera_pose.apply_inverse(tr.fruits_b)
        off = np.where(xc[:, 2] > 0, np.hypot(xc[:, 0], xc[:, 1]), np.inf)
        self.reached = int(np.argmin(off)) if np.isfinite(off).any() else None
        if summary.stopped_early:
            return SkillResult(True, duration, observations=seen)
        lost = bool(rec.valid) and not rec.valid[-1]
        return SkillResult(False, duration, MissionFailure.TARGET_LOST if lost else MissionFailure.TIMEOUT,
                           observations=seen)

    def _hand_observations(self) -> tuple[Observation, ...]:
        """What the hand camera saw on the way, for the map: the fruit of the approach's middle logged frame
        with a detection (half-way in: closer than the survey, the target not yet filling the image), each whole
        in the image (not touching its border), at the depth from its size (5)-(6) and the camera pose of the
        arm's own kinematics."""
        if not self._hand_views:
            return ()
        t, pose, dets = self._hand_views[len(self._hand_views) // 2]
        cam = self.setup.hand_camera
        out = []
        for d in dets:
            border = np.asarray(d.extra.get("touches_border", False)).reshape(-1)
            area = float(np.asarray(d.area_px2).reshape(-1)[0])
            if not bool(np.asarray(d.valid).reshape(-1)[0]) or bool(border[0]) or not area > 0:
                continue
            z = float(depth_from_area(area, cam, CITRUS))
            if not np.isfinite(z) or z <= 0:
                continue
            o = observe(cam, pose, np.asarray(d.centroid_px, float).reshape(2), z, sigma_z_rel=DEPTH_SIGMA_REL,
                        sigma_m=SWAY_SIGMA_M, label=d.label, camera_name=HAND, stamp_s=t)
            if self._in_reach(o):
                out.append(o)
        return tuple(out)

    def _grip(self) -> SkillResult:
        w = self.world
        cam = self.setup.hand_camera
        self._gripper(self.grip_opening_m)
        ahead = TCP_AHEAD_M - self.grip_depth_m  # where the fruit's centre should end up, camera frame z
        ir = w.arm.ir_range(w.data)
        st: dict[str, Any] = {"depth": ir + HALF_DEPTH_M if np.isfinite(ir) else self.setup.z_prox,
                              "travel": 0.0, "waited": 0.0, "k": 0, "v_c": np.zeros(3), "frames": 0,
                              "tracked": 0, "aligned": 0}
        tap = _DetectionTap(approach_perception(self.perception, (cam.u0, cam.v0))[HAND])
        if self.grip_servo:
            self._taps = {HAND: tap}  # the mission log shows what the grip's servo sees
        tracker = _SwingTracker(self.grip_track_gains)
        rng = np.random.default_rng([self.seed, 13, self._approach_k])
        every = max(1, round(self.period / self.servo_dt))

        def look() -> None:
            """One hand-camera frame: the fruit nearest to where it should be, into the tracker (base frame)."""
            self.model_arm.set_q(w.body.q)
            pose = self.model_arm.camera_pose()
            frame = self.hand.capture(w, w.time_s, rng)
            st["frames"] += 1
            z = st["depth"]
            if tracker.ready and not tracker.fresh(w.time_s, GRIP_LOST_FRAMES * self.period):
                tracker.reset()  # lost: acquire again near the optical axis
            if tracker.ready:
                xp = pose.apply_inverse(tracker.predict(w.time_s)[None])[0]
                ref = np.array([cam.fx * xp[0] / xp[2] + cam.u0, cam.fy * xp[1] / xp[2] + cam.v0])
            else:
                ref = np.array([cam.u0, cam.v0])
            best, best_d = None, GRIP_GATE_PX
            for d in tap.detect(frame, rng):
                if not bool(np.asarray(d.valid).reshape(-1)[0]):
                    continue
                uv = np.asarray(d.centroid_px, float).reshape(2)
                dist = float(np.hypot(*(uv - ref)))
                if np.isfinite(dist) and dist < best_d:
                    best, best_d = uv, dist
            if best is None:
                return
            x_c = np.array([(best[0] - cam.u0) / cam.fx * z, (best[1] - cam.v0) / cam.fy * z, z])
            tracker.update(w.time_s, pose.apply(x_c[None])[0])
            st["tracked"] += 1

        def rates() -> np.ndarray:
            vision = self.grip_servo and st["depth"] > self.grip_vision_min_depth_m
            if vision and st["k"] % every == 0:
                look()
            st["k"] += 1
            v_c = np.array([0.0, 0.0, self.grip_speed_m_s])
            if vision and tracker.fresh(w.time_s, GRIP_LOST_FRAMES * self.period):
                # keep the fruit on the optical axis: its own velocity plus a proportional pull (camera frame)
                self.model_arm.set_q(w.body.q)
                pose = self.model_arm.camera_pose()
                R = np.asarray(pose.R, float).reshape(3, 3)
                e = pose.apply_inverse(tracker.predict(w.time_s)[None])[0]
                v_f = R.T @ tracker.velocity
                lat = self.grip_servo_gain_per_s * e[:2]
                n = float(np.hypot(*lat))
                if n > self.grip_lateral_speed_m_s:
                    lat *= self.grip_lateral_speed_m_s / n
                v_c[:2] = lat
                calm = (float(np.hypot(*e[:2])) <= self.grip_align_tol_m
                        and float(np.hypot(*v_f[:2])) <= self.grip_swing_speed_m_s)
                if not calm and st["waited"] < self.grip_wait_s:
                    v_c[2] = 0.0  # off the axis (a swinging fruit): hold the depth until the servo caught it
                    st["waited"] += self.servo_dt
                else:
                    st["aligned"] += 1
            st["v_c"] = v_c
            return self._camera_twist_rates(v_c)

        def done() -> bool | None:
            r = w.arm.ir_range(w.data)
            vz = float(st["v_c"][2])
            st["travel"] += vz * self.servo_dt
            if np.isfinite(r) and r < 0.2:
                st["depth"] = r + HALF_DEPTH_M
            else:
                st["depth"] -= vz * self.servo_dt
            if st["depth"] - ahead <= 0.0 or st["travel"] > 0.25:
                return True
            return None

        _, t1 = self._servo(rates, done, self.grip_timeout_s)
        self._taps = {}
        self.grip_log.append({"t": w.time_s, "frames": st["frames"], "tracked": st["tracked"],
                              "waited_s": st["waited"], "travel_m": st["travel"]})
        self._gripper(self.close_opening_m)
        seen: dict[str, int | None] = {"fruit": None}
        stable = {"n": 0, "last": w.arm.gripper_opening(w.data)}

        def closed() -> bool | None:
            o = w.arm.gripper_opening(w.data)
            stable["n"] = stable["n"] + 1 if abs(o - stable["last"]) < 2e-4 else 0
            stable["last"] = o
            if stable["n"] >= 3:
                left, right = self._jaw_contacts()
                both = sorted(left & right)
                seen["fruit"] = both[0] if both else None
                return seen["fruit"] is not None
            return None

        ok, t2 = self._servo(lambda: None, closed, 1.0)
        if ok:
            self.held = seen["fruit"]
            return SkillResult(True, t1 + t2)
        self.held = None
        return SkillResult(False, t1 + t2, MissionFailure.GRIP_MISSED)

    def _detach(self) -> SkillResult:
        w = self.world
        i = self.held
        mon = w.monitor
        v = np.array([0.0, 0.0, -self.pull_speed_m_s])
        lost = self._lost_counter(i)

        def done() -> bool | None:
            if i is not None and mon is not None and bool(mon.detached[i]):
                return True
            if lost():
                return False
            return None

        ok, t = self._servo(lambda: self._camera_twist_rates(v), done, self.detach_timeout_s)
        if ok:
            return SkillResult(True, t)
        return SkillResult(False, t, MissionFailure.DETACH_FAILED)

    def _retrieve(self) -> SkillResult:
        lost = self._lost_counter(self.held)

        def done() -> bool | None:
            if lost():
                return False
            return True if self._to_q0_rates()[1] < 0.01 else None

        ok, t = self._servo(lambda: self._to_q0_rates()[0], done, self.retrieve_timeout_s)
        if ok:
            return SkillResult(True, t)
        if ok is False:
            self.held = None
            return SkillResult(False, t, MissionFailure.DROPPED)
        return SkillResult(False, t, MissionFailure.TIMEOUT)

    def _drop(self) -> SkillResult:
        self._gripper(self.open_opening_m)
        lost = self._lost_counter(self.held)
        ok, t = self._servo(lambda: None, lambda: True if lost() else None, self.drop_timeout_s)
        if ok:
            self.events.append({"skill": "dropped", "fruit": self.held, "t": self.world.time_s})
            self.held = None
            return SkillResult(True, t)
        return SkillResult(False, t, MissionFailure.OTHER)


def run_citrus_mission(grove: GroveParams, *, seed: int = 0, perception: str = "color", max_attempts: int = 2,
                       video: bool = False, wind: bool = True, physics_hz: float = 600.0,
                       config: RunConfig | None = None, **skill_options: Any) -> tuple[MissionReport, dict[str, Any]]:
    """Build the grove world (the arm at the start pose of :mod:`~harvest_servo.runs.simulate_citrus`), run one
    :class:`Mission` with :class:`CitrusSkills` (``skill_options`` go to it) and return the report (``present`` =
    the grove's fruit count) and extras: ``events`` (per skill, with the truth), ``harvested_truth`` (grove fruit
    detached and dropped), ``log``, ``sim_s``, ``wall_s``, ``real_time_factor`` (sim / wall), ``frames`` (video)."""
    cfg = config or load_config("mehta2016-panda")
    setup = MjCitrusSetup(grove=grove, physics_dt=1.0 / physics_hz, z_prox=cfg.controller.switching.z_d_mm / 1000.0)
    q0 = place_arm_for_camera(panda(), PANDA_CAM_IN_FLANGE, START_CAMERA)
    world = MissionCitrusWorld(setup, 0, q0, wind=wind)
    world.reset(np.random.default_rng([seed, 1]))
    skills = CitrusSkills(world, cfg, perception=perception, seed=seed, video=video, **skill_options)
    start = world.arm.tcp_pose(world.data).t.copy()
    mission = Mission(skills, start_m=tuple(start), max_attempts=max_attempts,
                      map=FruitMap(new_fruit_separation_m=NEW_FRUIT_SEPARATION_M))
    t0 = time.perf_counter()
    try:
        report = mission.run(present=grove.n_fruit)
    finally:
        skills.close()
    wall = time.perf_counter() - t0
    dropped = [e["fruit"] for e in skills.events if e.get("skill") == "dropped" and e.get("fruit") is not None]
    detached = [int(i) for i in np.nonzero(world.truth().detached)[0]]
    extra: dict[str, Any] = {"events": skills.events, "harvested_truth": [i for i in dropped if i in detached],
                             "detached": detached, "log": mission.log, "sim_s": world.time_s, "wall_s": wall,
                             "run_log": skills.trace.run_log(world, setup, perception),
                             "real_time_factor": world.time_s / wall if wall > 0 else None,
                             "fruit_truth": world.truth().fruits_b, "map": [f.mean.copy() for f in mission.map.fruit],
                             "frames": skills.frames}
    return report, extra


__all__ = ["CONTROL_HZ", "CitrusSkills", "MissionCitrusWorld", "run_citrus_mission"]
