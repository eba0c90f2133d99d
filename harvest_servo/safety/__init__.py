"""The safety stage, applied to every controller's output: finite limits, staleness, non-finite guards.

:mod:`~harvest_servo.safety.limits` (limits with finite defaults, overflow-safe saturation),
:mod:`~harvest_servo.safety.stage` (the batched stage of the runner: twist, setpoint and joint commands) and
:mod:`~harvest_servo.safety.scalar` (the same twist rules on plain floats, for one robot). The completed safety
(issue 10, MoveIt Servo's behaviour as the reference), each part optional and composed by the stage:
:mod:`~harvest_servo.safety.acceleration`, :mod:`~harvest_servo.safety.singularity`,
:mod:`~harvest_servo.safety.collision`, :mod:`~harvest_servo.safety.feature_loss`,
:mod:`~harvest_servo.safety.latency`; :mod:`~harvest_servo.safety.servo_safety` builds it from a configuration.
"""
