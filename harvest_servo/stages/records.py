"""Typed, frozen records that flow between the stages, and the status enums (which print by name).

Units are SI (m, s, rad) unless a field name says otherwise (``_px`` pixels, ``_px2`` square pixels). Records are
*batched where the batch simulator needs it*: every array field may carry a leading trial dimension ``B`` (the
batch runner over kinematic worlds); a single robot uses scalars / unbatched arrays.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum, IntEnum
from typing import Any

import numpy as np

from harvest_servo.cameras.pinhole import PinholeCamera
from harvest_servo.geometry.se3 import SE3
from harvest_servo.geometry.twist import Twist


class ByName:
    """Mix-in: ``str(status)`` is the member's name (``IntEnum`` would print the integer)."""

    name: str

    def __str__(self) -> str:
        return self.name


class Phase(ByName, IntEnum):
    """Stage of a pick approach (Mehta 2016 Sect. 4: rotation control, then translation control)."""

    ROTATE = 0
    TRANSLATE = 1
    REACHED = 2


class Status(ByName, IntEnum):
    """Why a command is what it is (controller and safety stage). Integer-valued so that batched runs can carry
    one per trial in an array; every member prints by name."""

    OK = 0
    TARGET_LOST = 1  # no valid hand-camera measurement: zero (hold) command
    SATURATED = 2  # a speed limit scaled the command (direction preserved)
    HALTED = 3  # the proximity switch fired (or the approach ended): the robot stops
    INVALID_ESTIMATE = 4  # the estimate is unusable (NaN, zero, depth outside the working range): zero command
    STALE = 5  # the newest measurement is older than the timeout: smooth halt
    NON_FINITE = 6  # a non-finite command or state was caught: zero command
    JOINT_LIMIT = 7  # a joint position or velocity bound scaled or stopped the motion
    UNREACHABLE = 8  # a setpoint outside the workspace: the previous setpoint is held
    # the completed safety stage (harvest_servo.safety: acceleration, singularity, collision, feature_loss);
    # MoveIt Servo's StatusCode has the singularity / collision / joint-bound counterparts
    ACCELERATION_LIMIT = 9  # an acceleration limit bounded the change of the command (per tick, direction kept)
    DECELERATE_SINGULARITY = 10  # approaching a singularity: scaled down with the Jacobian's condition number
    HALT_SINGULARITY = 11  # at the hard-stop condition number and approaching it: zero command
    LEAVING_SINGULARITY = 12  # moving away from a singularity, scaled by the (gentler) leaving rule
    DECELERATE_COLLISION = 13  # an obstacle within the decelerate distance and approached: scaled down
    HALT_COLLISION = 14  # an obstacle within the halt distance and approached: zero command
    FEATURE_HOLD = 15  # the tracked feature was lost: zero command while waiting for it (hold_s)
    FEATURE_SEARCH = 16  # the feature stayed lost: backing off along the camera's -z to find it again
    ABORTED = 17  # the feature stayed lost past abort_s / abort_frames: zero command until reset


class EstimateStatus(ByName, IntEnum):
    """Quality of a fruit estimate."""

    VALID = 0
    NO_MEASUREMENT = 1  # nothing detected (yet)
    OUT_OF_RANGE = 2  # a size-based depth outside the configured working range
    NON_FINITE = 3  # NaN / inf in the measurement
    STALE = 4  # older than the timeout


class FruitClass(ByName, IntEnum):
    """Detector class / ripeness."""

    FRUIT = 0  # any fruit (ideal projector, no ripeness information)
    RIPE = 1
    UNRIPE = 2


class CommandKind(Enum):
    """What a controller commands: a camera twist (velocity interface) or a position setpoint (SCARA IK)."""

    TWIST = "twist"
    SETPOINT = "setpoint"
    NONE = "none"

    def __str__(self) -> str:
        return self.name


@dataclass(frozen=True, eq=False)
class Detection:
    """One detected fruit in one camera image.

    ``centroid_px`` (..., 2); ``area_px2`` silhouette area (...); ``axes_px`` full major/minor axes (..., 2);
    ``confidence`` in [0, 1]; ``label``; ``visible_fraction`` of the fruit's silhouette; ``valid`` (...) bool;
    ``fruit_id`` ground-truth identity where the simulator knows it (-1 otherwise, never used by controllers);
    ``depth_m`` a measured depth (depth camera) where available (NaN otherwise)."""

    centroid_px: np.ndarray
    area_px2: np.ndarray | float
    valid: np.ndarray | bool
    axes_px: np.ndarray | None = None
    confidence: np.ndarray | float = 1.0
    label: FruitClass = FruitClass.FRUIT
    visible_fraction: np.ndarray | float = 1.0
    fruit_id: int = -1
    depth_m: np.ndarray | float = float("nan")
    extra: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class Frame:
    """What a camera delivers: its name, capture time ``stamp_s`` (s), the nominal camera model, and its content:
    an image (later issues), a depth image, or the ideal projections of the fruits it sees (``projections``,
    one :class:`Detection` per fruit, before detector noise). ``arrival_s`` = stamp + latency."""

    camera: str
    stamp_s: float
    model: PinholeCamera | None
    projections: tuple[Detection, ...] = ()
    image: np.ndarray | None = None
    depth: np.ndarray | None = None
    arrival_s: float | None = None


@dataclass(frozen=True, eq=False)
class FruitEstimate:
    """What the robot believes about its target fruit.

    ``position_m`` (..., 3) in ``frame`` (e.g. the fixed camera's estimate expressed in the hand-camera frame,
    the input of Mehta (9)); ``image_px`` (..., 2) the hand-camera centroid (px) and ``depth_m`` the hand-camera
    depth (size-based, (5)-(6)), valid where ``image_valid``; ``status`` per trial (EstimateStatus values);
    ``stamp_s`` the capture time of the hand-camera measurement used (s)."""

    position_m: np.ndarray
    frame: str
    image_px: np.ndarray
    depth_m: np.ndarray
    image_valid: np.ndarray
    status: np.ndarray
    stamp_s: np.ndarray | float
    area_px2: np.ndarray | float = float("nan")


@dataclass(frozen=True, eq=False)
class RobotState:
    """What the robot reports: the hand-camera pose in the base frame from its (nominal) kinematics, joint
    positions and rates where it has joints, and its binary sensors (the infrared proximity switch)."""

    camera_pose: SE3
    q: np.ndarray | None = None
    qdot: np.ndarray | None = None
    proximity: np.ndarray | bool = False
    time_s: float = 0.0


@dataclass(frozen=True, eq=False)
class Command:
    """A controller's output (before or after the safety stage).

    ``twist``: the camera twist (velocity interface) or ``setpoint_m``: a position setpoint (base frame);
    ``status`` per trial (:class:`Status` values), ``phase`` per trial (:class:`Phase` values) where the
    controller sequences phases; ``errors`` are the law's error signals for logs and reports (e.g. ``e_w``,
    ``e_v1``, ``e_v2`` of Mehta (9), (17), (18))."""

    kind: CommandKind
    status: np.ndarray
    twist: Twist | None = None
    setpoint_m: np.ndarray | None = None
    phase: np.ndarray | None = None
    errors: dict[str, np.ndarray] = field(default_factory=dict)
    capture: tuple[str, ...] = ()  # cameras the controller asks to trigger (discrete, event-driven laws)


@dataclass(frozen=True, eq=False)
class JointCommand:
    """What a robot stage sends to the world: joint velocities (rad/s, m/s) or joint positions (rad, m);
    for a free-flying camera the "joints" are the six camera-twist coordinates ``[v, w]``."""

    velocity: np.ndarray | None = None
    position: np.ndarray | None = None
    info: dict[str, Any] = field(default_factory=dict)
