"""The ideal projector: the perception stage for cameras that deliver ideal projections (no image). A projection
is a detection when the fruit is in front of the camera and its centroid inside the image; nothing else is
changed (the camera already added its pixel noise)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from harvest_servo.stages.records import Detection, Frame


class IdealProjector:
    """``detect(frame) -> detections``: validity = in front and inside the image (batched)."""

    def detect(self, frame: Frame, rng: np.random.Generator) -> tuple[Detection, ...]:
        if frame.model is None:
            return frame.projections
        out = []
        for d in frame.projections:
            with np.errstate(invalid="ignore"):
                valid = np.asarray(d.valid, bool) & frame.model.in_image(d.centroid_px)
            out.append(replace(d, valid=valid))
        return tuple(out)
