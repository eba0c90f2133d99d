"""SCARA-style 4-DOF arm of Wang, Chu, Huang, Lian (Sect. III, Fig. 2): a prismatic lift plus three revolute
joints in the horizontal plane, with the gripper's heading held fixed so that the gripper y-axis stays parallel
to the base x-axis (the seed's simplification that gives a closed-form inverse kinematics).

Frames and conventions
----------------------
Base {B}: the bottom of the lift, z up, +y towards the plant row (the approach direction of (3)), x along the
row. Joint vector ``q = [d (m), q1, q2, q3 (rad)]``. Standard DH rows ``(theta, d, a, alpha)``::

    1: (0,  d + tool_height,  0,  0)      prismatic lift (d_row = tool_height_m, the joint adds d)
    2: (q1, 0,  l1, 0)                    shoulder
    3: (q2, 0,  l2, 0)                    elbow
    4: (q3, 0,  l3, 0)                    wrist; frame-4 x-axis = gripper approach

followed by a fixed tool rotation (the chain's flange) giving the gripper frame {X}: ``x_X = z_4`` (up),
``y_X = -y_4``, ``z_X = x_4`` (approach). At the nominal heading ``phi = q1 + q2 + q3 = pi/2`` this is
``y_X = x_B`` and ``z_X = y_B``. The FK position is the gripper reference point (the grasp centre between the
jaws) at height ``d + tool_height_m``.

:func:`scara_chain` is this table as a :class:`~harvest_servo.robots.chain.KinematicChain` (one prismatic and
three revolute joints): it DEFINES the forward kinematics and the Jacobian. :func:`forward_kinematics` is its
closed form (an optimisation for the tomato world's hot path, tested equal to the chain) and
:func:`inverse_kinematics` the closed-form inverse.

Dislocation sources (the seed's Sect. I/V "low hardware precision") are one record,
:class:`DislocationSources`: servo dead band (commands smaller than the resolution do not move a joint),
gear backlash, joint zero offsets, link-length errors, lift offset and step, ETH extrinsic calibration error,
EIH mount yaw error, depth and pixel noise. :class:`ScaraActuators` applies the joint-level ones.
SI units throughout (m, rad).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from functools import lru_cache
from typing import NamedTuple

import numpy as np

from harvest_servo.errors import (
    InvalidParameterError,
    UnreachableTargetError,
    require_finite_array,
    require_positive,
    require_range,
)
from harvest_servo.geometry.se3 import SE3
from harvest_servo.robots.chain import JointType, KinematicChain

_DEG = math.pi / 180.0


class SingularConfigurationError(UnreachableTargetError):
    """The target needs the elbow (q2) within the singularity margin of fully stretched or folded."""


@dataclass(frozen=True)
class ScaraGeometry:
    """Nominal (or true) kinematic parameters. Lengths in m, angles in rad."""

    link_lengths_m: tuple[float, float, float] = (0.28, 0.22, 0.08)
    lift_range_m: tuple[float, float] = (0.25, 0.85)
    joint_limits_rad: tuple[tuple[float, float], ...] = (
        (-170 * _DEG, 170 * _DEG), (-150 * _DEG, 150 * _DEG), (-170 * _DEG, 170 * _DEG))
    heading_rad: float = math.pi / 2
    tool_height_m: float = 0.0
    elbow: int = 1
    singular_margin_rad: float = 3 * _DEG

    def __post_init__(self) -> None:
        for i, li in enumerate(self.link_lengths_m):
            require_positive(f"link_lengths_m[{i}]", li)
        lo, hi = self.lift_range_m
        require_range("lift_range_m[1]", hi, lo, math.inf, lo_open=True)
        if len(self.joint_limits_rad) != 3:
            raise InvalidParameterError("joint_limits_rad must hold 3 (lo, hi) pairs (rad)")
        for i, (a, b) in enumerate(self.joint_limits_rad):
            require_range(f"joint_limits_rad[{i}][1]", b, a, math.pi, lo_open=True)
            require_range(f"joint_limits_rad[{i}][0]", a, -math.pi, b)
        if self.elbow not in (-1, 1):
            raise InvalidParameterError(f"elbow = {self.elbow!r} is not valid; choose -1 or +1")
        require_range("singular_margin_rad", self.singular_margin_rad, 0.0, math.pi / 4)

    @property
    def lower(self) -> np.ndarray:
        return np.array([self.lift_range_m[0]] + [a for a, _ in self.joint_limits_rad])

    @property
    def upper(self) -> np.ndarray:
        return np.array([self.lift_range_m[1]] + [b for _, b in self.joint_limits_rad])


class GripperPose(NamedTuple):
    """Gripper reference point (m, base frame), its heading ``q1+q2+q3`` (rad) and the frame {X} (R: X -> B)."""

    position: np.ndarray
    heading_rad: float
    R: np.ndarray


#: Gripper frame {X} in frame 4 (columns: x_X = z_4, y_X = -y_4, z_X = x_4).
_R_TOOL = np.array([[0.0, 0.0, 1.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0]])


@lru_cache(maxsize=64)
def scara_chain(geom: ScaraGeometry) -> KinematicChain:
    """The Fig. 2 arm as a kinematic chain (standard DH, module doc): base {B} = link frame 0, flange = {X}.

    Joint limits are the geometry's (``lower``/``upper``); joint speeds are not modelled (``qdot_max = inf``).
    Cached per geometry (``ScaraGeometry`` is frozen).
    """
    l1, l2, l3 = geom.link_lengths_m
    return KinematicChain(
        a=np.array([0.0, l1, l2, l3]),
        d=np.array([geom.tool_height_m, 0.0, 0.0, 0.0]),
        alpha=np.zeros(4),
        q_min=geom.lower,
        q_max=geom.upper,
        qdot_max=np.full(4, math.inf),
        convention="standard",
        flange=SE3(_R_TOOL.copy(), np.zeros(3)),
        name="wang_scara",
        joint_types=(JointType.PRISMATIC, JointType.REVOLUTE, JointType.REVOLUTE, JointType.REVOLUTE),
        joint_names=("lift", "shoulder", "elbow", "wrist"),
    )


def forward_kinematics(geom: ScaraGeometry, q: np.ndarray) -> GripperPose:
    """Gripper pose at ``q``: the closed form of ``scara_chain(geom)``'s forward kinematics (equal to it to
    rounding, tested; the chain is the definition, this is the fast path of the tomato world).

    ``position = (sum_k l_k cos(a_k), sum_k l_k sin(a_k), d + tool_height)`` with ``a_1 = q1``, ``a_2 = q1 + q2``,
    ``a_3 = q1 + q2 + q3`` (the heading); ``R = RotZ(a_3) R_tool`` written out.
    """
    d, q1, q2, q3 = (float(x) for x in q)
    l1, l2, l3 = geom.link_lengths_m
    a1, a2, a3 = q1, q1 + q2, q1 + q2 + q3
    x = l1 * math.cos(a1) + l2 * math.cos(a2) + l3 * math.cos(a3)
    y = l1 * math.sin(a1) + l2 * math.sin(a2) + l3 * math.sin(a3)
    c, s = math.cos(a3), math.sin(a3)
    # RotZ(a3) @ _R_TOOL; "s + 0.0" gives the +0 the matrix product gives at a3 = -0
    R = np.array([[0.0, s + 0.0, c], [0.0, -c, s + 0.0], [1.0, 0.0, 0.0]])
    return GripperPose(np.array([x, y, d + geom.tool_height_m]), a3, R)


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def inverse_kinematics(geom: ScaraGeometry, position: np.ndarray, elbow: int | None = None) -> np.ndarray:
    """Closed-form IK keeping the heading at ``geom.heading_rad`` (gripper y-axis parallel to base x-axis).

    Tries the preferred elbow (``elbow`` or ``geom.elbow``) first and the other one if the first violates the
    joint limits. Raises :class:`UnreachableTargetError` (naming the violated quantity and its valid range) or
    :class:`SingularConfigurationError` near the stretched/folded elbow."""
    p = require_finite_array("position", position, (3,))
    l1, l2, l3 = geom.link_lengths_m
    phi = geom.heading_rad
    d = float(p[2]) - geom.tool_height_m
    lo, hi = geom.lift_range_m
    if not lo <= d <= hi:
        raise UnreachableTargetError(
            f"position z = {p[2]:.4f} m needs lift d = {d:.4f} m, outside the valid range [{lo:g}, {hi:g}] m")
    wx, wy = float(p[0]) - l3 * math.cos(phi), float(p[1]) - l3 * math.sin(phi)
    r2 = wx * wx + wy * wy
    r = math.sqrt(r2)
    rmin, rmax = abs(l1 - l2), l1 + l2
    if not rmin <= r <= rmax:
        raise UnreachableTargetError(
            f"wrist radius |w| = {r:.4f} m for position ({p[0]:.4f}, {p[1]:.4f}) m is outside the valid range "
            f"[{rmin:g}, {rmax:g}] m")
    c2 = max(-1.0, min(1.0, (r2 - l1 * l1 - l2 * l2) / (2 * l1 * l2)))
    if math.sqrt(max(0.0, 1.0 - c2 * c2)) < math.sin(geom.singular_margin_rad):
        raise SingularConfigurationError(
            f"elbow angle |q2| = {math.degrees(math.acos(c2)):.2f} deg is within the singularity margin "
            f"{math.degrees(geom.singular_margin_rad):g} deg of 0 or 180 deg; valid range "
            f"[{math.degrees(geom.singular_margin_rad):g}, {180 - math.degrees(geom.singular_margin_rad):g}] deg")
    first = geom.elbow if elbow is None else elbow
    errors = []
    for el in (first, -first):
        q2 = el * math.acos(c2)
        q1 = math.atan2(wy, wx) - math.atan2(l2 * math.sin(q2), l1 + l2 * math.cos(q2))
        q1 = _wrap(q1)
        q3 = _wrap(phi - q1 - q2)
        q = np.array([d, q1, q2, q3])
        bad = [i for i in range(1, 4) if not geom.lower[i] <= q[i] <= geom.upper[i]]
        if not bad:
            return q
        i = bad[0]
        errors.append(f"q{i} = {math.degrees(q[i]):.1f} deg outside the valid range "
                      f"[{math.degrees(geom.lower[i]):.0f}, {math.degrees(geom.upper[i]):.0f}] deg (elbow {el:+d})")
    raise UnreachableTargetError("joint limits: " + "; ".join(errors))


def is_reachable(geom: ScaraGeometry, position: np.ndarray) -> bool:
    """True when :func:`inverse_kinematics` succeeds (within limits and away from singularities)."""
    try:
        inverse_kinematics(geom, position)
    except UnreachableTargetError:
        return False
    return True


def jacobian(geom: ScaraGeometry, q: np.ndarray) -> np.ndarray:
    """4x4 Jacobian of ``[x, y, z, heading]`` (base frame; m or rad per unit joint rate) with respect to ``q``.

    Rows 0, 1, 2 and 5 (linear velocity and yaw rate) of the geometric Jacobian of :func:`scara_chain`: the
    prismatic lift column is ``[0, 0, 1, 0]``, every revolute axis is the base z axis.
    """
    J = scara_chain(geom).geometric_jacobian(require_finite_array("q", q, (4,)))
    return J[[0, 1, 2, 5]]


@dataclass(frozen=True)
class DislocationSources:
    """Every dislocation source the seed names, with defaults for a self-built hobby-servo arm.

    servo_resolution_rad: dead band of each revolute servo; a command closer than this to the current shaft
        angle does not move it (1.2 deg: Arduino ``Servo.write`` takes whole degrees and an MG996R-class servo
        adds a ~5 us = 0.9 deg dead band).
    backlash_rad: gear play of each revolute joint (0.3 deg).
    joint_offset_rad: zero-position errors of q1..q3 (servo-horn spline and homing, 2-3 deg).
    link_length_error_m: true minus nominal l1..l3 (3D-printed / aluminium links, a few mm).
    lift_offset_m, lift_step_m: lift homing error and stepper/lead-screw resolution.
    eth_rotation_error_rad: rotation vector of the ETH extrinsic error (IMU-based pose calibration, 1.5-3 deg).
    eth_translation_error_m: ETH extrinsic translation error.
    eih_yaw_error_rad: error of the EIH mount angle ``^F R_E`` about the shared optical axis.
    depth_noise_*: ETH depth noise ``sigma_z = base + quad z^2`` (stereo error grows with range squared).
    eth_pixel_noise_px / eih_pixel_noise_px: centroid noise of the two detectors.
    """

    servo_resolution_rad: float = 1.2 * _DEG
    backlash_rad: float = 0.3 * _DEG
    joint_offset_rad: tuple[float, float, float] = (2.5 * _DEG, -3.0 * _DEG, 2.0 * _DEG)
    link_length_error_m: tuple[float, float, float] = (0.003, -0.004, 0.002)
    lift_offset_m: float = 0.012
    lift_step_m: float = 0.0002
    eth_rotation_error_rad: tuple[float, float, float] = (3.0 * _DEG, -1.5 * _DEG, 2.0 * _DEG)
    eth_translation_error_m: tuple[float, float, float] = (0.012, -0.008, 0.015)
    eih_yaw_error_rad: float = 1.5 * _DEG
    depth_noise_base_m: float = 0.002
    depth_noise_quad_per_m: float = 0.008
    eth_pixel_noise_px: float = 1.0
    eih_pixel_noise_px: float = 1.5

    def __post_init__(self) -> None:
        require_range("servo_resolution_rad", self.servo_resolution_rad, 0.0, 10 * _DEG)
        require_range("backlash_rad", self.backlash_rad, 0.0, 10 * _DEG)
        require_range("lift_step_m", self.lift_step_m, 0.0, 0.05)
        require_range("lift_offset_m", self.lift_offset_m, -0.2, 0.2)
        require_range("eih_yaw_error_rad", self.eih_yaw_error_rad, -math.pi / 4, math.pi / 4)
        require_range("depth_noise_base_m", self.depth_noise_base_m, 0.0, 0.5)
        require_range("depth_noise_quad_per_m", self.depth_noise_quad_per_m, 0.0, 1.0)
        require_range("eth_pixel_noise_px", self.eth_pixel_noise_px, 0.0, 100.0)
        require_range("eih_pixel_noise_px", self.eih_pixel_noise_px, 0.0, 100.0)
        for name in ("joint_offset_rad", "link_length_error_m", "eth_rotation_error_rad",
                     "eth_translation_error_m"):
            require_finite_array(name, getattr(self, name), (3,))

    @staticmethod
    def ideal() -> DislocationSources:
        """A perfect robot: no dislocation source at all."""
        return DislocationSources(0.0, 0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, 0.0, (0.0, 0.0, 0.0),
                                  (0.0, 0.0, 0.0), 0.0, 0.0, 0.0, 0.0, 0.0)

    def depth_sigma_m(self, z_m: float) -> float:
        return self.depth_noise_base_m + self.depth_noise_quad_per_m * z_m * z_m

    def true_geometry(self, nominal: ScaraGeometry) -> ScaraGeometry:
        """The real arm: nominal links plus their errors (limits unchanged)."""
        links = tuple(float(a + b) for a, b in zip(nominal.link_lengths_m, self.link_length_error_m, strict=True))
        return replace(nominal, link_lengths_m=links)  # type: ignore[arg-type]


class ActuationResult(NamedTuple):
    """Outcome of one joint command: output positions (without zero offsets), which joints moved, and which
    were asked to move but stayed inside the dead band ("swallowed" commands, the seed's Fig. 8d)."""

    q_output: np.ndarray
    moved: np.ndarray
    swallowed: np.ndarray


@dataclass
class ScaraActuators:
    """Servo/stepper model with state: dead band, backlash (play between motor and link), lift steps."""

    dislocation: DislocationSources
    motor: np.ndarray = field(default_factory=lambda: np.zeros(4))
    output: np.ndarray = field(default_factory=lambda: np.zeros(4))

    def reset(self, q: np.ndarray) -> None:
        self.motor = np.array(q, float)
        self.output = np.array(q, float)

    def command(self, q_cmd: np.ndarray) -> ActuationResult:
        q_cmd = require_finite_array("q_cmd", q_cmd, (4,))
        dz = self.dislocation
        before = self.output.copy()
        swallowed = np.zeros(4, bool)
        step = dz.lift_step_m
        self.motor[0] = round(q_cmd[0] / step) * step if step > 0 else q_cmd[0]
        for i in range(1, 4):
            diff = q_cmd[i] - self.motor[i]
            if abs(diff) < dz.servo_resolution_rad:
                swallowed[i] = abs(diff) > 1e-9
                continue
            self.motor[i] = q_cmd[i]
        half = 0.5 * dz.backlash_rad
        out = self.output.copy()
        out[0] = self.motor[0]
        out[1:] = np.clip(out[1:], self.motor[1:] - half, self.motor[1:] + half)
        self.output = out
        return ActuationResult(out.copy(), np.abs(out - before) > 1e-12, swallowed)


class MoveOutcome(NamedTuple):
    """A commanded move of the real arm: commanded joints, joint outputs before/after, the true gripper pose."""

    q_cmd: np.ndarray
    q_before: np.ndarray
    q_after: np.ndarray
    pose: GripperPose
    swallowed: np.ndarray


class ScaraRobot:
    """The real arm: nominal model (what the controller believes), true geometry, offsets and actuators."""

    def __init__(self, nominal: ScaraGeometry | None = None, dislocation: DislocationSources | None = None,
                 q0: np.ndarray | None = None) -> None:
        self.nominal = nominal or ScaraGeometry()
        self.dislocation = dislocation or DislocationSources()
        self.true = self.dislocation.true_geometry(self.nominal)
        self.offsets = np.array([self.dislocation.lift_offset_m, *self.dislocation.joint_offset_rad])
        self.actuators = ScaraActuators(self.dislocation)
        self.actuators.reset(np.zeros(4) if q0 is None else q0)

    def reset_joints(self, q: np.ndarray) -> None:
        self.actuators.reset(q)

    @property
    def q_output(self) -> np.ndarray:
        return self.actuators.output.copy()

    def true_pose(self) -> GripperPose:
        return forward_kinematics(self.true, self.actuators.output + self.offsets)

    def move_to(self, position: np.ndarray) -> MoveOutcome:
        """Command the gripper (nominal IK) to ``position`` (m, base frame); raises if unreachable."""
        q_cmd = inverse_kinematics(self.nominal, position)
        before = self.actuators.output.copy()
        res = self.actuators.command(q_cmd)
        return MoveOutcome(q_cmd, before, res.q_output, self.true_pose(), res.swallowed)
