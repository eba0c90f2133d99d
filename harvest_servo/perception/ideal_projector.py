"""The ideal projector: the perception stage for cameras that deliver ideal projections (no image). A projection
is a detection when the fruit is in front of the camera and its centroid inside the image (``0 <= u <= width``,
``0 <= v <= height``, px; NaN is outside); nothing else is changed (the camera already added its pixel noise)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from harvest_servo.stages.records import Detection, Frame


class IdealProjector:
    """``detect(frame) -> detections``: validity = in front and inside the image (batched)."""

    def detect(self, frame: Frame, rng: np.random.Generator) -> tuple[Detection, ...]:
        model = frame.model
        if model is None:
            return frame.projections
        out = []
        for d in frame.projections:
            p = np.asarray(d.centroid_px, float)
            u, v = p[..., 0], p[..., 1]
            # PinholeCamera.in_image with no margin, column-wise (ordered comparisons with NaN are False)
            inside = (u >= 0.0) & (u <= model.width) & (v >= 0.0) & (v <= model.height)
            out.append(replace(d, valid=np.asarray(d.valid, bool) & inside))
        return tuple(out)
