"""The completed safety stage from a configuration's ``safety`` section (MoveIt Servo's behaviour as the reference).

:func:`build_safety_stage` reads the section's fields by name (any object with them, normally
:class:`harvest_servo.config.schema.SafetySection`; no import of the config layer) and composes
:class:`~harvest_servo.safety.stage.SafetyStage` with the parts that are configured (``None`` = off):

========================================  ==========================================================================
``v_accel_max_m_s2``, ``w_accel_max_rad_s2``  :class:`~harvest_servo.safety.acceleration.TwistAccelerationLimits` (a
                                          missing one of the pair is 1e4, i.e. unbounded but finite)
``singularity_lower`` (+ ``_hard_stop``,  :class:`~harvest_servo.safety.singularity.SingularityLimits` (MoveIt's Panda
``_leaving_multiplier``)                  example: 17, 30, 2); needs the arm's ``jacobian``
``collision_decelerate_m`` (+ ``_halt_m``)  :class:`~harvest_servo.safety.collision.CollisionLimits`; needs a
                                          ``distance`` provider
``feature_hold_s`` (+ ``feature_abort_s``,  :class:`~harvest_servo.safety.feature_loss.FeatureLossLimits`
``_abort_frames``, ``_backoff_*``)
========================================  ==========================================================================

With none configured the stage is exactly ``SafetyStage(limits, joints)`` (the seed presets' numbers unchanged).
A part configured without what it needs (a singularity rule without an arm, a collision rule without a scene)
raises :class:`~harvest_servo.errors.ConfigurationError` naming the field.
"""

from __future__ import annotations

from typing import Any

from harvest_servo.errors import ConfigurationError
from harvest_servo.safety.acceleration import JointAccelerationLimits, TwistAccelerationLimits
from harvest_servo.safety.collision import CollisionLimits, CollisionMonitor, DistanceProvider
from harvest_servo.safety.feature_loss import FeatureLossLimits
from harvest_servo.safety.limits import JointLimits, TwistLimits
from harvest_servo.safety.singularity import JacobianFn, SingularityLimits, SingularityMonitor
from harvest_servo.safety.stage import SafetyStage

_UNBOUNDED_ACCEL = 1e4


def _get(section: Any, name: str) -> Any:
    return getattr(section, name, None)


def completed_safety_configured(section: Any) -> bool:
    """Whether any part beyond the twist limits is configured."""
    return any(_get(section, k) is not None for k in ("v_accel_max_m_s2", "w_accel_max_rad_s2", "singularity_lower",
                                                      "collision_decelerate_m", "feature_hold_s"))


def build_safety_stage(limits: TwistLimits, section: Any, *, jacobian: JacobianFn | None = None,
                       distance: DistanceProvider | None = None, joints: JointLimits | None = None,
                       joint_acceleration: JointAccelerationLimits | None = None) -> SafetyStage:
    """The safety stage of ``limits`` plus the parts of ``section`` that are configured (module docstring) and
    ``joint_acceleration`` (the arm's joint-acceleration bounds, where the caller has an arm)."""
    va, wa = _get(section, "v_accel_max_m_s2"), _get(section, "w_accel_max_rad_s2")
    acceleration = None
    if va is not None or wa is not None:
        acceleration = TwistAccelerationLimits(_UNBOUNDED_ACCEL if va is None else float(va),
                                               _UNBOUNDED_ACCEL if wa is None else float(wa))
    singularity = None
    lower = _get(section, "singularity_lower")
    if lower is not None:
        if jacobian is None:
            raise ConfigurationError("safety.singularity_lower is set but this robot has no arm Jacobian (a free "
                                     "flyer has no singularity); unset it or run on an arm")
        hard = _get(section, "singularity_hard_stop")
        singularity = SingularityMonitor(jacobian, SingularityLimits(
            float(lower), 30.0 if hard is None else float(hard), _get(section, "singularity_leaving_multiplier")))
    collision = None
    dec = _get(section, "collision_decelerate_m")
    if dec is not None:
        if distance is None:
            raise ConfigurationError("safety.collision_decelerate_m is set but this world gives no distance provider "
                                     "(no scene geometry to monitor); unset it or use a world with one")
        halt = _get(section, "collision_halt_m")
        collision = CollisionMonitor(distance, CollisionLimits(float(dec), 0.02 if halt is None else float(halt)))
    feature = None
    hold = _get(section, "feature_hold_s")
    if hold is not None:
        kw = {k: _get(section, f"feature_{k}") for k in ("abort_s", "abort_frames", "backoff_speed_m_s",
                                                          "backoff_distance_m")}
        feature = FeatureLossLimits(float(hold), **{k: v for k, v in kw.items() if v is not None})
    return SafetyStage(limits, joints, acceleration=acceleration, joint_acceleration=joint_acceleration,
                       singularity=singularity, collision=collision, feature_loss=feature)
