"""harvest-servo: vision-guided fruit-harvesting robots.

Layers (a lower layer never imports a higher one):

1. ``geometry``, ``cameras``, ``analysis``  pure functions and value types on arrays (SI; image quantities in px);
   ``stages``  the stage protocols and the typed records that flow between them.
2. ``perception``, ``estimation``, ``control``, ``safety``, ``robots``  stages with state, one concept per file.
3. ``worlds``, ``runner``  kinematic worlds and the loop that owns time.
4. ``experiments``  reproductions of the seed papers (a registry), ``scenarios``.
5. ``report``, ``cli``  figures, Markdown reports, command line.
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
