"""harvest-servo: vision-guided fruit-harvesting robots.

Layers (a lower layer never imports a higher one):

1. ``harvest_servo.maths``     pure functions on arrays (SI units; image quantities in pixels).
2. ``harvest_servo.control``   control laws, supervisor, gain presets (state, one concept per file).
   ``harvest_servo.robots``    robot models and their inverse kinematics.
3. ``harvest_servo.sim``       kinematic simulators (vectorised over trials).
4. ``harvest_servo.experiments`` reproductions of the seed papers.
5. ``harvest_servo.report`` / ``harvest_servo.cli``  figures, Markdown reports, command line.
"""

from harvest_servo.errors import (
    ConfigurationError,
    HarvestServoError,
    InvalidGainError,
    InvalidMeasurementError,
    InvalidParameterError,
    UnreachableTargetError,
)

__all__ = [
    "ConfigurationError",
    "HarvestServoError",
    "InvalidGainError",
    "InvalidMeasurementError",
    "InvalidParameterError",
    "UnreachableTargetError",
]
__version__ = "0.1.0"
