"""The calibration's typed error: too few usable images or poses (it says how many were found and needed)."""

from __future__ import annotations

from harvest_servo.errors import InvalidMeasurementError


class CalibrationDataError(InvalidMeasurementError):
    """Too little usable data: ``found`` usable items (images with the board, valid pose pairs) of ``total``, where
    ``needed`` are required; ``what`` names the data (``"images"``, ``"poses"``)."""

    def __init__(self, what: str, found: int, total: int, needed: int, hint: str = "") -> None:
        self.what, self.found, self.total, self.needed = what, int(found), int(total), int(needed)
        msg = f"{what}: {found} of {total} usable, at least {needed} needed"
        super().__init__(f"{msg}; {hint}" if hint else msg)


__all__ = ["CalibrationDataError"]
