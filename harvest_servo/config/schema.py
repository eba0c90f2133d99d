"""The schema of one run's configuration: pydantic v2 models, frozen, ``extra="forbid"``, finite bounds everywhere.

Units. The file speaks the seeds' units where the seeds print them (fruit axes, stem length, positions and the
translational gains in mm, the sway amplitude and orientations in degrees, rates in Hz, latency in ms); every field
name carries its unit when it is not SI. :mod:`harvest_servo.config.presets` converts a validated model into the
library's own frozen SI types (:class:`~harvest_servo.control.gains.RobustGains` through
:meth:`~harvest_servo.control.gains.RobustGains.from_seed_units`,
:class:`~harvest_servo.cameras.pinhole.PinholeCamera`,
:class:`~harvest_servo.control.rotate_then_translate.SwitchingConfig`,
:class:`~harvest_servo.safety.limits.TwistLimits`).

Every number is checked here against a finite interval (no NaN, no inf, no 1e308), so that an error names the key
path (``controller.gains.k_omega``) rather than a library field; the library types check again on construction.
"""

from __future__ import annotations

from typing import Annotated, Any, ClassVar, Literal, get_args

from pydantic import BaseModel, ConfigDict, Field, Strict, field_validator, model_validator

WorldKind = Literal["citrus_kinematic", "tomato_kinematic", "visp_free_camera"]
RobotKind = Literal["free_flyer", "panda", "scara"]
ControllerKind = Literal["robust_citrus", "nonrobust_citrus", "dual_camera_ibvs", "classic_ibvs", "pbvs",
                         "predictive_robust", "fruit_ibvs", "fruit_pbvs", "dual_camera_citrus"]
FixedCameraSource = Literal["seed_bias", "fixed_camera"]
PoseFrame = Literal["base", "end_effector"]
Interaction = Literal["current", "desired", "mean"]

#: Bounds shared by many fields (finite on purpose: an unbounded float admits 1e308).
POS_MM = 1e5  # |position| <= 100 m, in mm
Coord = Annotated[float, Field(ge=-POS_MM, le=POS_MM)]
Vec3mm = tuple[Coord, Coord, Coord]
Unit = Annotated[float, Field(ge=-1.0, le=1.0)]
Row3 = tuple[Unit, Unit, Unit]
Angle = Annotated[float, Field(ge=-360.0, le=360.0)]
Int = Annotated[int, Strict()]  # no True for 1, no "3" for 3

IDENTITY: tuple[Row3, Row3, Row3] = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


class Section(BaseModel):
    """Base of every section: frozen, unknown keys rejected, no NaN or inf, no silent string-to-bool."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False, validate_default=True)


class PoseSection(Section):
    """A pose ``x_parent = R x_child + t``: ``rotation`` are the rows of ``R`` (must be orthonormal to 1e-3 with
    det +1; projected onto SO(3) on conversion), ``translation_mm`` is ``t`` in mm."""

    rotation: tuple[Row3, Row3, Row3] = IDENTITY
    translation_mm: Vec3mm = (0.0, 0.0, 0.0)

    @field_validator("rotation")
    @classmethod
    def _orthonormal(cls, v: tuple[Row3, Row3, Row3]) -> tuple[Row3, Row3, Row3]:
        for i in range(3):
            for j in range(3):
                dot = sum(v[i][k] * v[j][k] for k in range(3))
                if abs(dot - (1.0 if i == j else 0.0)) > 1e-3:
                    raise ValueError("rotation must be an orthonormal 3x3 matrix (rows), to 1e-3")
        det = (v[0][0] * (v[1][1] * v[2][2] - v[1][2] * v[2][1]) - v[0][1] * (v[1][0] * v[2][2] - v[1][2] * v[2][0])
               + v[0][2] * (v[1][0] * v[2][1] - v[1][1] * v[2][0]))
        if det < 0:
            raise ValueError("rotation must be a proper rotation (det = +1), not a reflection")
        return v


# --- world ---------------------------------------------------------------------------------------------------------
class FruitSection(Section):
    """Mean fruit axes (mm, as the seeds print them; ``d_ox >= d_oy``) and an optional explicit eccentricity."""

    d_ox_mm: float = Field(76.0, gt=0.0, le=1000.0)
    d_oy_mm: float = Field(72.0, gt=0.0, le=1000.0)
    eccentricity: float | None = Field(None, ge=0.0, lt=1.0)

    @model_validator(mode="after")
    def _major_first(self) -> FruitSection:
        if self.d_oy_mm > self.d_ox_mm:
            raise ValueError(f"d_oy_mm = {self.d_oy_mm:g} must not exceed d_ox_mm = {self.d_ox_mm:g} (major first)")
        return self


class MotionSection(Section):
    """Pendulum sway of the fruit, Mehta 2016 (53)-(54): stem length ``r`` (mm), amplitude (deg), omega (rad/s)."""

    r_mm: float = Field(400.0, ge=0.0, le=10_000.0)
    amplitude_deg: float = Field(10.0, ge=0.0, le=90.0)
    omega_rad_s: float = Field(7.0, ge=0.0, le=1000.0)
    phase_rad: float = Field(0.0, ge=-10.0, le=10.0)


class VispSceneSection(Section):
    """ViSP's tutorial-ibvs-4pts scene: a square of ``square_side_mm`` in the object plane, the start pose ``cMo``
    (translation mm, theta-u deg) and the desired pose ``cdMo`` (translation mm, no rotation)."""

    square_side_mm: float = Field(200.0, gt=0.0, le=10_000.0)
    start_translation_mm: Vec3mm = (150.0, -100.0, 1000.0)
    start_thetau_deg: tuple[Angle, Angle, Angle] = (10.0, -10.0, 50.0)
    desired_translation_mm: Vec3mm = (0.0, 0.0, 750.0)


class ObstacleSection(Section):
    """A static branch of the scene as a capsule in the base frame: the segment ``from_mm`` -> ``to_mm`` (mm) and
    its radius ``radius_mm`` (mm; ``from_mm == to_mm`` is a sphere). Monitored by the collision rule
    (``safety.collision_decelerate_m``) in the kinematic citrus world."""

    from_mm: Vec3mm
    to_mm: Vec3mm
    radius_mm: float = Field(gt=0.0, le=10_000.0)


class CollisionGeometrySection(Section):
    """The capsule model the kinematic citrus world's collision provider measures (only read when
    ``safety.collision_decelerate_m`` is set): the fruit's stem radius (mm; the stem runs from the pendulum's pivot to
    the fruit centre), the robot's sphere at the hand camera (mm), the Panda's link capsules (mm) and the distance
    beyond which an obstacle reads as none (mm)."""

    stem_radius_mm: float = Field(3.0, ge=0.0, le=1000.0)
    camera_radius_mm: float = Field(40.0, ge=0.0, le=1000.0)
    link_radius_mm: float = Field(60.0, ge=0.0, le=1000.0)
    cutoff_mm: float = Field(1000.0, gt=0.0, le=POS_MM)


class WorldSection(Section):
    """What is true: the world kind, the fruit (geometry, rest position and motion) and the scene seed.

    ``fruit_position_mm`` is the fruit centre at rest in the base frame (seed (52): 500, 400, 2500 mm);
    ``estimate_position_mm`` the fixed camera's estimate of it, used when ``estimator.fixed_camera_source`` is
    ``seed_bias`` (seed (52): 510, 392, 2650 mm). ``xi`` is the hand camera's partial-detection depth ratio.
    ``obstacles``: static branch capsules (at most 256) and ``collision_geometry`` the capsule model, both for the
    collision rule (``safety.collision_decelerate_m``; unused otherwise)."""

    kind: WorldKind = "citrus_kinematic"
    fruit: FruitSection = FruitSection()
    motion: MotionSection = MotionSection()
    fruit_position_mm: Vec3mm = (500.0, 400.0, 2500.0)
    estimate_position_mm: Vec3mm = (510.0, 392.0, 2650.0)
    xi: float = Field(1.0, gt=0.0, le=10.0)
    visp: VispSceneSection = VispSceneSection()
    scene_seed: Int = Field(0, ge=0, le=2**63 - 1)
    obstacles: tuple[ObstacleSection, ...] = Field((), max_length=256)
    collision_geometry: CollisionGeometrySection = CollisionGeometrySection()


# --- robot ---------------------------------------------------------------------------------------------------------
class RobotSection(Section):
    """The robot kind and its limits: ``joint_margin_rad`` kept from each joint's position limits and
    ``joint_speed_scale`` applied to the model's joint speed limits (1 = the model's own), both in the robot's
    own model (the true arm keeps its limits); ``start_camera``: the camera pose in the base frame an arm is placed
    at by inverse kinematics before the run (the default is the arm comparison's start, 45 deg off the fruit)."""

    kind: RobotKind = "free_flyer"
    joint_margin_rad: float = Field(0.0, ge=0.0, le=3.14)
    joint_speed_scale: float = Field(1.0, gt=0.0, le=1.0)
    start_camera: PoseSection = PoseSection(
        rotation=((0.0, -0.117, 0.9931), (1.0, 0.0, 0.0), (0.0, 0.9931, 0.117)), translation_mm=(300.0, -150.0, 450.0))


# --- cameras -------------------------------------------------------------------------------------------------------
class IntrinsicsSection(Section):
    """Pinhole intrinsics (px) and image size (px); ``cx, cy`` are the seed's ``u0, v0``."""

    fx: float = Field(382.23, gt=0.0, le=1e6)
    fy: float = Field(383.80, gt=0.0, le=1e6)
    cx: float = Field(162.11, ge=0.0, le=1e6)
    cy: float = Field(114.83, ge=0.0, le=1e6)
    width: Int = Field(320, ge=1, le=100_000)
    height: Int = Field(240, ge=1, le=100_000)

    @model_validator(mode="after")
    def _principal_point_inside(self) -> IntrinsicsSection:
        if self.cx > self.width or self.cy > self.height:
            raise ValueError(f"principal point ({self.cx:g}, {self.cy:g}) px must lie inside the "
                             f"{self.width}x{self.height} image")
        return self


class DistortionSection(Section):
    """OpenCV plumb-bob coefficients ``(k1, k2, p1, p2, k3)`` (dimensionless), each in [-1000, 1000]."""

    k1: float = Field(0.0, ge=-1e3, le=1e3)
    k2: float = Field(0.0, ge=-1e3, le=1e3)
    p1: float = Field(0.0, ge=-1e3, le=1e3)
    p2: float = Field(0.0, ge=-1e3, le=1e3)
    k3: float = Field(0.0, ge=-1e3, le=1e3)


class ExtrinsicsSection(PoseSection):
    """Camera pose ``x_parent = R x_camera + t`` (:class:`PoseSection`): ``frame`` is ``base`` (a fixed camera, or
    a free-flying camera's start pose) or ``end_effector`` (an eye-in-hand camera on an arm: the hand-eye
    transform)."""

    frame: PoseFrame = "base"


class CameraSection(Section):
    """One camera: intrinsics, distortion, extrinsics, frame rate (Hz), latency (ms), pixel noise (px, std)."""

    intrinsics: IntrinsicsSection = IntrinsicsSection()
    distortion: DistortionSection = DistortionSection()
    extrinsics: ExtrinsicsSection = ExtrinsicsSection()
    rate_hz: float = Field(1000.0, gt=0.0, le=1e5)
    latency_ms: float = Field(0.0, ge=0.0, le=10_000.0)
    pixel_noise_px: float = Field(0.0, ge=0.0, le=1000.0)


# --- perception, estimator -----------------------------------------------------------------------------------------
class PerceptionSection(Section):
    """The detector: only the ideal projector for now."""

    kind: Literal["ideal"] = "ideal"


class EstimatorSection(Section):
    """Where the fixed-camera estimate comes from (``seed_bias``: the seed's constant-bias estimate of (52);
    ``fixed_camera``: the fixed camera observes the fruit and (4)-(6) localise it) and the size-based depth's
    working range ``[min, max]`` (m)."""

    fixed_camera_source: FixedCameraSource = "seed_bias"
    depth_range_m: tuple[Annotated[float, Field(gt=0.0, le=1000.0)], Annotated[float, Field(gt=0.0, le=1000.0)]] = (
        0.02, 10.0)

    @field_validator("depth_range_m")
    @classmethod
    def _ordered(cls, v: tuple[float, float]) -> tuple[float, float]:
        if not v[0] < v[1]:
            raise ValueError(f"must satisfy min < max, got {list(v)}")
        return v


# --- controller ----------------------------------------------------------------------------------------------------
class RobustGainsSection(Section):
    """Gains of the citrus laws (12), (20), (23) in the units the seed prints them (Mehta 2016 (55)-(57)); converted
    to SI by :meth:`RobustGains.from_seed_units` (``gamma_d``, ``eps_z``, ``w`` from mm to m). Defaults: (55)-(57)."""

    k_omega: float = Field(0.5, gt=0.0, le=1e4)  # 1/s
    gamma_omega: float = Field(2.0, ge=0.0, le=1e4)  # rad/s
    eps_omega: float = Field(0.1, gt=0.0, le=1e4)  # rad^2/s
    k_p: float = Field(2.0, gt=0.0, le=1e4)  # 1/s
    k_z: float = Field(4.0, gt=0.0, le=1e4)  # 1/s
    eps_p: float = Field(5.0, gt=0.0, le=1e6)  # px^2/s
    eps_z_mm2_s: float = Field(10.0, gt=0.0, le=1e8)  # mm^2/s
    gamma_p_px_s: float = Field(25.0, ge=0.0, le=1e6)  # px/s
    gamma_d_mm_s: float = Field(10.0, ge=0.0, le=1e6)  # mm/s
    alpha: float = Field(1.1, ge=1.0, le=100.0)  # 1
    w_mm_per_s_px2: float = Field(0.5, ge=0.0, le=1e4)  # mm/(s px^2)
    k_z1_fraction: float = Field(0.5, gt=0.0, lt=1.0)  # 1


class SwitchingSection(Section):
    """Rotate-then-translate switching (:class:`SwitchingConfig`): desired depth ``z_d`` (mm, seed (7)), rotation
    tolerance (rad), field-of-view margin (px), loss timeout (s), halt on the IR proximity switch."""

    z_d_mm: float = Field(150.0, gt=0.0, le=10_000.0)
    rotation_tolerance_rad: float = Field(0.10, gt=0.0, le=3.14159)
    fov_margin_px: float = Field(10.0, ge=0.0, le=1e4)
    lost_timeout_s: float = Field(0.5, ge=0.0, le=1e6)
    halt_on_proximity: bool = True


class IbvsSection(Section):
    """Image-based laws: the constant gain ``lambda_`` (1/s) or ViSP's adaptive gain ``(l0, linf, l0')``, the
    interaction matrix, continuous sequencing with ``mu``, the stop test ``||e||^2 < threshold`` and the
    iteration cap (classic IBVS / PBVS); ``dual_camera_gain`` is Wang's gain (dimensionless per event)."""

    lambda_: float = Field(0.5, gt=0.0, le=1e4)
    adaptive: tuple[Annotated[float, Field(gt=0.0, le=1e4)], Annotated[float, Field(gt=0.0, le=1e4)],
                    Annotated[float, Field(gt=0.0, le=1e6)]] | None = None
    interaction: Interaction = "current"
    continuous: bool = False
    mu: float = Field(4.0, ge=0.0, le=1e4)
    threshold: float = Field(1e-4, gt=0.0, le=1e6)
    max_iterations: Int = Field(1000, ge=0, le=1_000_000)
    dual_camera_gain: float = Field(0.2, gt=0.0, le=2.0)
    dual_camera_max_iterations: Int = Field(10, ge=1, le=10_000)


class PredictiveSection(Section):
    """Our sway-predictive continuous robust controller (:mod:`harvest_servo.control.predictive_robust`; SI units,
    as :class:`~harvest_servo.control.predictive_robust.PredictiveRobustGains`); ``alpha``, ``w`` and the switching
    are those of ``controller.gains`` / ``controller.switching``. ``omega0_rad_s`` and ``omega_bounds_rad_s`` set
    the sway predictor's prior frequency and the band it identifies the frequency in
    (:class:`~harvest_servo.estimation.sway_predictor.SwayModel`)."""

    k_w: float = Field(12.0, gt=0.0, le=1e4)  # 1/s
    gamma_w: float = Field(0.5, ge=0.0, le=1e4)  # rad/s
    k_lateral: float = Field(12.0, gt=0.0, le=1e4)  # 1/s
    k_depth: float = Field(6.0, gt=0.0, le=1e4)  # 1/s
    gamma_lateral_m_s: float = Field(0.05, ge=0.0, le=1e3)
    gamma_depth_m_s: float = Field(0.05, ge=0.0, le=1e3)
    robust_fraction: float = Field(0.2, gt=0.0, lt=1.0)
    max_loop_gain: float = Field(0.7, gt=0.0, lt=1.0)
    v_approach_max_m_s: float = Field(3.0, gt=0.0, le=100.0)
    actuation_delay_ms: float = Field(0.0, ge=0.0, le=10_000.0)
    offset_gain: float = Field(0.1, ge=0.0, le=1.0)
    fixed_sigma_mm: float = Field(10.0, gt=0.0, le=1e4)
    handover_s: float = Field(0.3, ge=0.0, le=1e3)
    coast_s: float = Field(0.3, ge=0.0, le=1e3)
    omega0_rad_s: float = Field(5.0, gt=0.0, le=1e4)
    omega_bounds_rad_s: tuple[Annotated[float, Field(gt=0.0, le=1e4)], Annotated[float, Field(gt=0.0, le=1e4)]] = (
        0.5, 40.0)

    @model_validator(mode="after")
    def _consistent(self) -> PredictiveSection:
        lo, hi = self.omega_bounds_rad_s
        if not lo < hi:
            raise ValueError(f"omega_bounds_rad_s must satisfy min < max, got {[lo, hi]}")
        if not lo <= self.omega0_rad_s <= hi:
            raise ValueError(f"omega0_rad_s = {self.omega0_rad_s:g} must lie in omega_bounds_rad_s {[lo, hi]}")
        if not self.robust_fraction < self.max_loop_gain:
            raise ValueError(f"robust_fraction = {self.robust_fraction:g} must be < max_loop_gain = "
                             f"{self.max_loop_gain:g}")
        return self


class ControllerSection(Section):
    """The law and its parameters; ``gains``/``switching`` serve the citrus laws (and ``predictive`` ours, with
    ``gains.alpha``, ``gains.w_mm_per_s_px2`` and ``switching``), ``ibvs`` the image-based ones."""

    kind: ControllerKind = "robust_citrus"
    rate_hz: float = Field(1000.0, gt=0.0, le=1e5)
    gains: RobustGainsSection = RobustGainsSection()
    switching: SwitchingSection = SwitchingSection()
    ibvs: IbvsSection = IbvsSection()
    predictive: PredictiveSection = PredictiveSection()


# --- safety, faults, run -------------------------------------------------------------------------------------------
class SafetySection(Section):
    """Twist limits (:class:`TwistLimits`, SI): speed (m/s), angular rate (rad/s), halt decelerations, staleness.

    The completed safety (:mod:`harvest_servo.safety.servo_safety`; each part off, ``None``, by default so the
    presets' numbers are unchanged): twist acceleration limits (m/s^2, rad/s^2); a joint acceleration limit
    (``joint_accel_max_rad_s2``, rad/s^2, every joint, on the arm's joint-rate commands); the singularity rule on
    the arm Jacobian's condition number (decelerate above ``singularity_lower``, halt at ``singularity_hard_stop``;
    ``singularity_leaving_multiplier`` ``None`` lets a twist that moves away go unscaled, MoveIt uses 2); the
    collision rule (decelerate below ``collision_decelerate_m``, halt at ``collision_halt_m``, m); feature loss
    (hold ``feature_hold_s``, then back off at ``feature_backoff_speed_m_s`` for up to
    ``feature_backoff_distance_m`` and search, abort after ``feature_abort_s`` s or ``feature_abort_frames``)."""

    v_max_m_s: float = Field(0.5, gt=0.0, le=100.0)
    w_max_rad_s: float = Field(1.0, gt=0.0, le=100.0)
    v_decel_m_s2: float = Field(2.0, gt=0.0, le=1e4)
    w_decel_rad_s2: float = Field(4.0, gt=0.0, le=1e4)
    timeout_s: float = Field(0.5, gt=0.0, le=3600.0)
    v_accel_max_m_s2: float | None = Field(None, gt=0.0, le=1e4)
    w_accel_max_rad_s2: float | None = Field(None, gt=0.0, le=1e4)
    joint_accel_max_rad_s2: float | None = Field(None, gt=0.0, le=1e4)
    singularity_lower: float | None = Field(None, ge=1.0, le=1e12)
    singularity_hard_stop: float = Field(30.0, ge=1.0, le=1e12)
    singularity_leaving_multiplier: float | None = Field(None, ge=1.0, le=1e12)
    collision_decelerate_m: float | None = Field(None, gt=0.0, le=10.0)
    collision_halt_m: float = Field(0.02, ge=0.0, le=10.0)
    feature_hold_s: float | None = Field(None, ge=0.0, le=3600.0)
    feature_abort_s: float = Field(5.0, gt=0.0, le=86_400.0)
    feature_abort_frames: Int | None = Field(None, ge=1, le=10**9)
    feature_backoff_speed_m_s: float = Field(0.05, ge=0.0, le=1.0)
    feature_backoff_distance_m: float = Field(0.15, ge=0.0, le=2.0)

    @model_validator(mode="after")
    def _ordered(self) -> SafetySection:
        if self.singularity_lower is not None and not self.singularity_hard_stop > self.singularity_lower:
            raise ValueError(f"singularity_hard_stop = {self.singularity_hard_stop:g} must exceed "
                             f"singularity_lower = {self.singularity_lower:g}")
        if self.collision_decelerate_m is not None and not self.collision_halt_m < self.collision_decelerate_m:
            raise ValueError(f"collision_halt_m = {self.collision_halt_m:g} must be below "
                             f"collision_decelerate_m = {self.collision_decelerate_m:g}")
        if self.feature_hold_s is not None and not self.feature_abort_s > self.feature_hold_s:
            raise ValueError(f"feature_abort_s = {self.feature_abort_s:g} must exceed "
                             f"feature_hold_s = {self.feature_hold_s:g}")
        return self


# --- faults (issue 10) ---------------------------------------------------------------------------------------------
CITRUS, TOMATO = "citrus_kinematic", "tomato_kinematic"
CameraName = Annotated[str, Field(pattern=r"^[A-Za-z_][A-Za-z0-9_\-]*$", max_length=64)]
Probability = Annotated[float, Field(ge=0.0, le=1.0)]
#: gravity (m/s^2) of the pendulum frequency sqrt(g / r) a gust swings the fruit at by default
GRAVITY_M_S2 = 9.81


class FaultSection(Section):
    """Base of the fault sections (``faults:`` is a list of them, picked by ``kind``). ``worlds``: the world kinds
    the fault applies to; ``cameras``: the cameras it may name per world (empty: it names none);
    ``default_camera``: the camera it acts on when ``camera`` is not given."""

    worlds: ClassVar[tuple[str, ...]] = (CITRUS,)
    cameras: ClassVar[dict[str, tuple[str, ...]]] = {}
    default_camera: ClassVar[dict[str, str]] = {}

    def to_fault(self, cfg: RunConfig, camera: str | None) -> Any:
        """The fault model (:mod:`harvest_servo.faults`, SI) of this section; ``camera`` is the stage camera."""
        raise NotImplementedError


class CameraFaultSection(FaultSection):
    """A fault of one camera's frames or detections; ``camera`` is a key of ``cameras`` (default: the servoing
    camera, ``hand`` in the citrus world, ``eih`` in the tomato world)."""

    camera: CameraName | None = None
    cameras: ClassVar[dict[str, tuple[str, ...]]] = {CITRUS: ("hand", "fixed"), TOMATO: ("eth", "eih")}
    default_camera: ClassVar[dict[str, str]] = {CITRUS: "hand", TOMATO: "eih"}


class DetectionDropoutSection(CameraFaultSection):
    """Every detection of a frame missing with ``probability`` (per frame)."""

    kind: Literal["detection_dropout"]
    probability: Probability
    worlds: ClassVar[tuple[str, ...]] = (CITRUS, TOMATO)

    def to_fault(self, cfg: RunConfig, camera: str | None) -> Any:
        from harvest_servo.faults import DetectionDropout

        return DetectionDropout(self.probability, camera=str(camera))


class DropoutBurstsSection(CameraFaultSection):
    """Bursts of missing frames starting at ``rate_hz`` (Poisson), ``mean_length_frames`` long (geometric)."""

    kind: Literal["dropout_bursts"]
    rate_hz: float = Field(ge=0.0, le=1e4)
    mean_length_frames: float = Field(ge=1.0, le=1e6)

    def to_fault(self, cfg: RunConfig, camera: str | None) -> Any:
        from harvest_servo.faults import DropoutBursts

        return DropoutBursts(self.rate_hz, self.mean_length_frames, camera=str(camera))


class PixelOutliersSection(CameraFaultSection):
    """A detection's centroid moved by ``magnitude_px`` with ``probability``."""

    kind: Literal["pixel_outliers"]
    probability: Probability
    magnitude_px: float = Field(50.0, gt=0.0, le=1e5)
    worlds: ClassVar[tuple[str, ...]] = (CITRUS, TOMATO)

    def to_fault(self, cfg: RunConfig, camera: str | None) -> Any:
        from harvest_servo.faults import PixelOutliers

        return PixelOutliers(self.probability, self.magnitude_px, camera=str(camera))


class WrongTargetSection(CameraFaultSection):
    """With ``probability``, the detection of another fruit or a distractor ``offset_px`` away."""

    kind: Literal["wrong_target"]
    probability: Probability
    offset_px: float = Field(60.0, gt=0.0, le=1e5)
    worlds: ClassVar[tuple[str, ...]] = (CITRUS, TOMATO)

    def to_fault(self, cfg: RunConfig, camera: str | None) -> Any:
        from harvest_servo.faults import WrongTarget

        return WrongTarget(self.probability, self.offset_px, camera=str(camera))


class DepthErrorSection(CameraFaultSection):
    """Depth inputs (a depth read-out, the silhouette area) wrong by ``1 + bias_fraction + noise_fraction n``."""

    kind: Literal["depth_error"]
    bias_fraction: float = Field(0.0, ge=-0.9, le=10.0)
    noise_fraction: float = Field(0.0, ge=0.0, le=10.0)
    worlds: ClassVar[tuple[str, ...]] = (CITRUS, TOMATO)
    default_camera: ClassVar[dict[str, str]] = {CITRUS: "hand", TOMATO: "eth"}

    def to_fault(self, cfg: RunConfig, camera: str | None) -> Any:
        from harvest_servo.faults import DepthError

        return DepthError(self.bias_fraction, self.noise_fraction, camera=str(camera))


class CameraLatencySection(CameraFaultSection):
    """Extra latency (ms) plus jitter ``jitter_ms u``, ``u ~ U(0, 1)``; ``drop_older`` out-of-order frames."""

    kind: Literal["camera_latency"]
    latency_ms: float = Field(ge=0.0, le=10_000.0)
    jitter_ms: float = Field(0.0, ge=0.0, le=10_000.0)
    drop_older: bool = True

    def to_fault(self, cfg: RunConfig, camera: str | None) -> Any:
        from harvest_servo.faults import CameraLatency

        return CameraLatency(self.latency_ms / 1000.0, self.jitter_ms / 1000.0, self.drop_older, camera=str(camera))


class FrozenFramesSection(CameraFaultSection):
    """Freezes start with ``probability`` per frame and repeat the previous frame ``length_frames`` times, with its
    old stamp or (``restamp``) a new one."""

    kind: Literal["frozen_frames"]
    probability: Probability
    length_frames: Int = Field(1, ge=1, le=1_000_000)
    restamp: bool = False
    worlds: ClassVar[tuple[str, ...]] = (CITRUS, TOMATO)

    def to_fault(self, cfg: RunConfig, camera: str | None) -> Any:
        from harvest_servo.faults import FrozenFrames

        return FrozenFrames(self.probability, self.length_frames, self.restamp, camera=str(camera))


class CalibrationOffsetSection(CameraFaultSection):
    """The fixed (citrus) / ETH (tomato) camera's true pose differs from the believed one (the Wang dislocation):
    ``R_true = exp(rotation_deg) R``, ``t_true = t + translation_mm`` (rotation vector in degrees, base frame)."""

    kind: Literal["calibration_offset"]
    rotation_deg: tuple[Annotated[float, Field(ge=-180.0, le=180.0)], Annotated[float, Field(ge=-180.0, le=180.0)],
                        Annotated[float, Field(ge=-180.0, le=180.0)]] = (0.0, 0.0, 0.0)
    translation_mm: Vec3mm = (0.0, 0.0, 0.0)
    worlds: ClassVar[tuple[str, ...]] = (CITRUS, TOMATO)
    cameras: ClassVar[dict[str, tuple[str, ...]]] = {CITRUS: ("fixed",), TOMATO: ("eth",)}
    default_camera: ClassVar[dict[str, str]] = {CITRUS: "fixed", TOMATO: "eth"}

    def to_fault(self, cfg: RunConfig, camera: str | None) -> Any:
        import numpy as np

        from harvest_servo.faults import CalibrationOffset
        from harvest_servo.geometry.se3 import SE3

        believed = None
        sec = cfg.cameras.get("fixed")
        if sec is not None:
            believed = SE3(np.array(sec.extrinsics.rotation, float),
                           np.array(sec.extrinsics.translation_mm, float) / 1000.0)
        r = tuple(float(x) for x in np.deg2rad(self.rotation_deg))
        t = tuple(x / 1000.0 for x in self.translation_mm)
        return CalibrationOffset(r, t, camera=str(camera), believed_pose=believed)  # type: ignore[arg-type]


class FruitLeavesViewSection(CameraFaultSection):
    """The fruit is out of the camera's image from ``start_s`` for ``duration_s`` (s): no detection."""

    kind: Literal["fruit_leaves_view"]
    start_s: float = Field(ge=0.0, le=86_400.0)
    duration_s: float = Field(gt=0.0, le=86_400.0)

    def to_fault(self, cfg: RunConfig, camera: str | None) -> Any:
        from harvest_servo.faults import FruitLeavesView

        return FruitLeavesView(self.start_s, self.duration_s, camera=str(camera))


class ActuatorDeadbandSection(FaultSection):
    """Joint commands below ``threshold`` (the joint's units: rad/s, m/s; free flyer: the twist's) not realised."""

    kind: Literal["actuator_deadband"]
    threshold: float = Field(ge=0.0, le=1000.0)

    def to_fault(self, cfg: RunConfig, camera: str | None) -> Any:
        from harvest_servo.faults import ActuatorDeadband

        return ActuatorDeadband(self.threshold)


class ActuatorSaturationSection(FaultSection):
    """Each joint velocity clipped to ``[-limit, limit]`` (the joint's units)."""

    kind: Literal["actuator_saturation"]
    limit: float = Field(gt=0.0, le=1000.0)

    def to_fault(self, cfg: RunConfig, camera: str | None) -> Any:
        from harvest_servo.faults import ActuatorSaturation

        return ActuatorSaturation(self.limit)


class EncoderNoiseSection(FaultSection):
    """Noise (std) on what the robot reads of itself: ``sigma_rad`` (revolute joints, camera orientation),
    ``sigma_mm`` (prismatic joints, camera position)."""

    kind: Literal["encoder_noise"]
    sigma_rad: float = Field(0.0, ge=0.0, le=1.0)
    sigma_mm: float = Field(0.0, ge=0.0, le=1000.0)

    def to_fault(self, cfg: RunConfig, camera: str | None) -> Any:
        from harvest_servo.faults import EncoderNoise

        return EncoderNoise(self.sigma_rad, self.sigma_mm / 1000.0)


class GustSection(FaultSection):
    """A gust at ``time_s`` giving the fruit ``impulse_mm_s`` (base frame); it swings at ``omega_rad_s`` (default:
    the stem's pendulum frequency ``sqrt(g / r)``, ``world.motion.r_mm``; 5 rad/s without a stem) with
    ``damping_ratio``."""

    kind: Literal["gust"]
    time_s: float = Field(ge=0.0, le=86_400.0)
    impulse_mm_s: tuple[Annotated[float, Field(ge=-1e5, le=1e5)], Annotated[float, Field(ge=-1e5, le=1e5)],
                        Annotated[float, Field(ge=-1e5, le=1e5)]]
    omega_rad_s: float | None = Field(None, gt=0.0, le=1000.0)
    damping_ratio: float = Field(0.1, ge=0.0, lt=1.0)

    def to_fault(self, cfg: RunConfig, camera: str | None) -> Any:
        from harvest_servo.faults import Gust

        omega = self.omega_rad_s
        if omega is None:
            r = cfg.world.motion.r_mm / 1000.0
            omega = (GRAVITY_M_S2 / r) ** 0.5 if r > 0 else 5.0
        return Gust(self.time_s, tuple(x / 1000.0 for x in self.impulse_mm_s), min(omega, 1000.0),  # type: ignore[arg-type]
                    self.damping_ratio)


FaultSpec = Annotated[
    DetectionDropoutSection | DropoutBurstsSection | PixelOutliersSection | WrongTargetSection | DepthErrorSection
    | CameraLatencySection | FrozenFramesSection | CalibrationOffsetSection | FruitLeavesViewSection
    | ActuatorDeadbandSection | ActuatorSaturationSection | EncoderNoiseSection | GustSection,
    Field(discriminator="kind")]
#: fault kind -> its section
FAULT_SECTIONS: dict[str, type[FaultSection]] = {
    get_args(c.model_fields["kind"].annotation)[0]: c for c in get_args(get_args(FaultSpec)[0])}
MAX_FAULTS = 64


def fault_camera(section: FaultSection, world: str) -> str | None:
    """The config camera (a key of ``cameras``) a fault acts on in ``world`` (None: it acts on no camera)."""
    if not section.cameras:
        return None
    return getattr(section, "camera", None) or section.default_camera.get(world)


def fault_models(cfg: RunConfig, camera_stages: dict[str, str]) -> tuple[Any, ...]:
    """The fault models of ``cfg.faults`` (SI), each naming its stage camera through ``camera_stages`` (config
    camera name -> the run's camera stage name)."""
    out = []
    for sec in cfg.faults:
        cam = fault_camera(sec, cfg.world.kind)
        out.append(sec.to_fault(cfg, None if cam is None else camera_stages.get(cam, cam)))
    return tuple(out)


class RunConfig(Section):
    """One run: the sections above, the faults to inject (a list of fault sections, at most 64), the
    run's random seed, its duration (s) and the physics rate (Hz; the physics step is ``1 / physics_rate_hz``)."""

    name: str = Field("custom", min_length=1, max_length=200)
    world: WorldSection = WorldSection()
    robot: RobotSection = RobotSection()
    cameras: dict[Annotated[str, Field(pattern=r"^[A-Za-z_][A-Za-z0-9_\-]*$", max_length=64)], CameraSection] = Field(
        default_factory=lambda: {"hand": CameraSection()})
    perception: PerceptionSection = PerceptionSection()
    estimator: EstimatorSection = EstimatorSection()
    controller: ControllerSection = ControllerSection()
    safety: SafetySection = SafetySection()
    faults: tuple[FaultSpec, ...] = Field((), max_length=MAX_FAULTS)
    seed: Int = Field(0, ge=0, le=2**63 - 1)
    duration_s: float = Field(8.0, gt=0.0, le=86_400.0)
    physics_rate_hz: float = Field(3000.0, gt=0.0, le=1e6)

    def __hash__(self) -> int:  # the camera dict is not hashable; equality is field-wise
        return hash(self.model_dump_json())


__all__ = [
    "CameraSection",
    "ControllerSection",
    "DistortionSection",
    "EstimatorSection",
    "ExtrinsicsSection",
    "FruitSection",
    "IbvsSection",
    "IntrinsicsSection",
    "MotionSection",
    "PerceptionSection",
    "PoseSection",
    "PredictiveSection",
    "RobotSection",
    "RobustGainsSection",
    "RunConfig",
    "SafetySection",
    "Section",
    "SwitchingSection",
    "VispSceneSection",
    "WorldSection",
]
