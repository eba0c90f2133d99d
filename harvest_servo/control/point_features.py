"""Normalized image-point features and their interaction matrix, with ViSP's conventions.

ViSP (``vpFeaturePoint``, ``vpFeatureBuilder::create(vpFeaturePoint&, const vpPoint&)``, tutorial-ibvs): a 3-D
point ``(X, Y, Z)`` expressed in the camera frame projects to the *normalized* (metric, not pixel) image coordinates

    x = X / Z,    y = Y / Z,

and, for the camera spatial velocity ``v_c = (v, w)`` (linear first, both in the camera frame, the body twist of
the camera), ``d/dt (x, y) = L_x v_c`` with

    L_x = [[-1/Z,    0, x/Z,   x y, -(1 + x^2),  y],
           [   0, -1/Z, y/Z, 1 + y^2,     -x y, -x]]

(``vpFeaturePoint::interaction``; Chaumette & Hutchinson 2006, eq. (11)). For ``N`` points the features are stacked
point by point, ``s = (x_1, y_1, x_2, y_2, ...)``, and ``L`` is the ``(2N, 6)`` stack of the ``L_x`` blocks, the
order ViSP's ``vpServo`` builds with one ``addFeature`` per point.

Sign convention (here and in :mod:`harvest_servo.control.classic_ibvs`): the error is ``e = s - s*`` and the point
moves in the image as ``ds/dt = L v_c`` when the camera moves with ``v_c``; a point in front of the camera has
``Z > 0``. Pixel coordinates ``(u, v) = (u0 + p_x x, v0 + p_y y)`` are *not* used: with square pixels the control law
is the same (the scale cancels in ``L^+ e``), which is what the Machine Vision Toolbox's pixel-based ``IBVS`` relies
on.

Pure array functions, vectorised over points and over any leading batch dimensions; no validation beyond shapes
(the controllers check depths and finiteness and report it as a status).
"""

from __future__ import annotations

import numpy as np

from harvest_servo.errors import InvalidParameterError

#: ViSP rejects a point feature with ``|Z| < 1e-6`` m ("Point Z coordinates is null", vpFeaturePoint::interaction).
VISP_MIN_DEPTH_M = 1e-6


def _points(points_cam: object) -> np.ndarray:
    P = np.asarray(points_cam, dtype=float)
    if P.ndim < 2 or P.shape[-1] != 3:
        raise InvalidParameterError(f"points_cam must have shape (..., N, 3) (camera-frame X, Y, Z in m); "
                                    f"got {P.shape}")
    return P


def project_points(points_cam: object) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Normalized coordinates ``x = X/Z``, ``y = Y/Z`` and depth ``Z`` of camera-frame points ``(..., N, 3)``.

    Equals ViSP's ``vpPoint::projection()`` followed by ``vpFeatureBuilder::create(p, point)`` (which sets ``x``,
    ``y`` and ``Z = cP[2]``). Returns three ``(..., N)`` arrays; ``Z <= 0`` is not rejected here.
    """
    P = _points(points_cam)
    Z = P[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        return P[..., 0] / Z, P[..., 1] / Z, Z


def feature_vector(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Stack ``(..., N)`` coordinates into ViSP's feature order ``s = (x_1, y_1, ..., x_N, y_N)``: ``(..., 2N)``."""
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    return np.stack([x, y], axis=-1).reshape(*x.shape[:-1], 2 * x.shape[-1])


def point_features(points_cam: object) -> np.ndarray:
    """``s = (x_1, y_1, ..., x_N, y_N)`` (``(..., 2N)``) of camera-frame points ``(..., N, 3)``."""
    x, y, _ = project_points(points_cam)
    return feature_vector(x, y)


def interaction_matrix(x: object, y: object, Z: object) -> np.ndarray:
    """Stacked point interaction matrix ``L`` (``(..., 2N, 6)``) at normalized coordinates ``x, y`` and depth ``Z``.

    Rows ``2i`` and ``2i + 1`` are ViSP's ``vpFeaturePoint::interaction()`` for point ``i`` (see the module
    docstring); the columns act on the camera twist ``[v_x, v_y, v_z, w_x, w_y, w_z]``. ``Z`` may be a scalar
    (one depth for every point, as in a "constant depth" IBVS) or one depth per point.
    """
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    x, y, Z = np.broadcast_arrays(x, y, np.asarray(Z, float))
    iz = 1.0 / Z
    zero = np.zeros_like(x)
    xy = x * y
    Lx = np.stack([-iz, zero, x * iz, xy, -(1.0 + x * x), y], axis=-1)
    Ly = np.stack([zero, -iz, y * iz, 1.0 + y * y, -xy, -x], axis=-1)
    L = np.stack([Lx, Ly], axis=-2)  # (..., N, 2, 6)
    return L.reshape(*x.shape[:-1], 2 * x.shape[-1], 6)


def interaction_matrix_from_points(points_cam: object) -> np.ndarray:
    """``L`` (``(..., 2N, 6)``) of camera-frame points, with the true depths (ViSP's CURRENT matrix)."""
    x, y, Z = project_points(points_cam)
    return interaction_matrix(x, y, Z)


__all__ = [
    "VISP_MIN_DEPTH_M",
    "feature_vector",
    "interaction_matrix",
    "interaction_matrix_from_points",
    "point_features",
    "project_points",
]
