"""Records of the node core (ROS-free): what arrives from the wire and what goes out to it.

Times are seconds on the node's clock (ROS time: wall or simulated); images are numpy arrays (RGB ``uint8`` H x W x 3
for colour, ``float32`` metres H x W for depth); twists are camera twists (m/s, rad/s) in the frame ``frame_id``
(the camera's optical frame, x right, y down, z forward, as the seed's laws (12), (20), (23)).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

from harvest_servo.cameras.pinhole import PinholeCamera
from harvest_servo.geometry.se3 import SE3
from harvest_servo.stages.records import ByName, Detection, Phase, Status


class NodeStatus(ByName, IntEnum):
    """The node's own state (the watchdog's verdict), on top of the command's :class:`Status`."""

    WAITING = 0  # no camera model / image / camera pose yet: nothing is published
    RUNNING = 1  # commands computed from fresh images
    HALTING = 2  # the camera stream stopped (or a time jump): the last command is decelerated to zero
    HALTED = 3  # the halt is complete: nothing more is published until fresh images arrive
    TIME_JUMP = 4  # the clock jumped (backwards, or forward by more than the timeout): state reset, halting
    DONE = 5  # a setpoint-driven event's state machine ended (the tomato node): nothing more until a restart


@dataclass(frozen=True, eq=False)
class ImageRecord:
    """One image of camera ``camera`` captured at ``stamp_s``; ``rgb`` (H, W, 3) uint8 and/or ``depth`` (H, W) m."""

    camera: str
    stamp_s: float
    rgb: np.ndarray | None = None
    depth: np.ndarray | None = None
    frame_id: str = ""


@dataclass(frozen=True, eq=False)
class CameraInfoRecord:
    """The camera model of ``camera`` (intrinsics and plumb_bob distortion) and its optical frame id."""

    camera: str
    model: PinholeCamera
    frame_id: str = ""


@dataclass(frozen=True, eq=False)
class JointStateRecord:
    """Joint names, positions (rad, m) and velocities at ``stamp_s``."""

    stamp_s: float
    names: tuple[str, ...]
    position: np.ndarray
    velocity: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class NodeOutput:
    """What one node step produced. ``publish``: whether a command goes on the wire (False while waiting and after
    a completed halt: never a stale command); ``v``/``w`` the camera twist (m/s, rad/s) in ``frame_id`` or
    ``setpoint_m`` (base frame) for a setpoint-driven arm; ``status`` the command's status after safety;
    ``latency_s`` image stamp -> command stamp (NaN when no image drove this step); ``detections`` per camera of
    this step; ``target_m`` the estimated fruit in ``frame_id`` (NaN if unknown); ``joint_names`` /
    ``joint_positions`` the joint setpoint (m, rad) of a setpoint-driven arm (the tomato SCARA), else empty / None."""

    stamp_s: float
    publish: bool
    node_status: NodeStatus
    status: Status
    frame_id: str
    v: np.ndarray = field(default_factory=lambda: np.zeros(3))
    w: np.ndarray = field(default_factory=lambda: np.zeros(3))
    setpoint_m: np.ndarray | None = None
    phase: Phase | None = None
    latency_s: float = float("nan")
    image_stamp_s: float = float("nan")
    detections: dict[str, tuple[Detection, ...]] = field(default_factory=dict)
    target_m: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    errors: dict[str, float] = field(default_factory=dict)
    joint_names: tuple[str, ...] = ()
    joint_positions: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class CameraPose:
    """The hand camera's pose in the base frame at ``stamp_s`` (from tf, or the arm's kinematics and joints)."""

    stamp_s: float
    pose: SE3
    proximity: bool = False
