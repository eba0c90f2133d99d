"""The safety stage, applied to every controller's output: finite limits, staleness, non-finite guards.

:mod:`~harvest_servo.safety.limits` (limits with finite defaults, overflow-safe saturation),
:mod:`~harvest_servo.safety.stage` (the batched stage of the runner: twist, setpoint and joint commands) and
:mod:`~harvest_servo.safety.scalar` (the same twist rules on plain floats, for one robot).
"""
