"""Fault injection (issue 10): fault models that wrap a run's stages (same protocols), seeded, in plain SI.

* detections of one camera (:mod:`~harvest_servo.faults.detection`): :class:`DetectionDropout`,
  :class:`DropoutBursts`, :class:`PixelOutliers`, :class:`WrongTarget`, :class:`DepthError`,
  :class:`FruitLeavesView`;
* frames of one camera (:mod:`~harvest_servo.faults.camera`): :class:`FrozenFrames`, :class:`CameraLatency`,
  :class:`CalibrationOffset`;
* robot (:mod:`~harvest_servo.faults.actuator`): :class:`ActuatorDeadband`, :class:`ActuatorSaturation`,
  :class:`EncoderNoise`;
* world (:mod:`~harvest_servo.faults.gust`): :class:`Gust`.

:func:`~harvest_servo.faults.compose.apply_faults` wraps a :class:`~harvest_servo.faults.base.Stages` with a list
of faults, each drawing from its own generator spawned from the run seed;
:func:`~harvest_servo.faults.compose.with_faults` does it for a :class:`~harvest_servo.runner.Runner`. The
configuration's sections (``faults:`` in :mod:`harvest_servo.config.schema`) convert to these models.
"""

from harvest_servo.faults.actuator import ActuatorDeadband, ActuatorSaturation, EncoderNoise
from harvest_servo.faults.base import Fault, FaultNotApplicableError, FaultStage, Stages
from harvest_servo.faults.camera import CalibrationOffset, CameraLatency, FrozenFrames
from harvest_servo.faults.compose import apply_faults, fault_generators, with_faults
from harvest_servo.faults.detection import (
    DepthError,
    DetectionDropout,
    DropoutBursts,
    FruitLeavesView,
    PixelOutliers,
    WrongTarget,
)
from harvest_servo.faults.gust import Gust

__all__ = ["ActuatorDeadband", "ActuatorSaturation", "CalibrationOffset", "CameraLatency", "DepthError",
           "DetectionDropout", "DropoutBursts", "EncoderNoise", "Fault", "FaultNotApplicableError", "FaultStage",
           "FrozenFrames", "FruitLeavesView", "Gust", "PixelOutliers", "Stages", "WrongTarget", "apply_faults",
           "fault_generators", "with_faults"]
