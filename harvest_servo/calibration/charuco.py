"""ChArUco detection: the board's inner corners with their ids, from a full, partly occluded or cropped view.

:func:`detect_charuco` runs ``cv2.aruco.CharucoDetector.detectBoard`` (ArUco markers, then the chessboard corners
between them interpolated and refined to sub-pixel by ``cornerSubPix``; ``tryRefineMarkers`` recovers markers the
first pass missed). A corner is reported when at least ``min_markers`` (OpenCV's ``minMarkers``, default 2) of the
markers beside it were found, so an occluded or cropped board gives the corners that are still seen. A view is
usable when it has at least ``min_corners`` corners (default :data:`MIN_CHARUCO_CORNERS`) that are not on one
line (a pose and Zhang's homography need a non-degenerate plane); otherwise the result is ``None``.

The ids index :meth:`~harvest_servo.calibration.board.CharucoBoard.object_points`; :func:`correspondences` turns a
detection into object / image point pairs for ``calibrateCamera`` and ``solvePnP``.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from harvest_servo.calibration.board import CharucoBoard, Chessboard
from harvest_servo.calibration.intrinsics import detect_chessboard, to_gray
from harvest_servo.errors import InvalidMeasurementError, InvalidParameterError, require_range

#: At least 6 corners per view: 4 fix a homography, 2 more spare against one bad corner.
MIN_CHARUCO_CORNERS = 6


@dataclass(frozen=True)
class CharucoDetection:
    """Detected ChArUco corners: ``ids`` ``(n,)`` int64 (sorted) and ``corners`` ``(n, 2)`` float64 sub-pixel
    positions (px, OpenCV's pixel convention); ``n_markers``: ArUco markers found."""

    ids: np.ndarray
    corners: np.ndarray
    n_markers: int

    def __post_init__(self) -> None:
        ids = np.asarray(self.ids)
        c = np.asarray(self.corners, float)
        if ids.ndim != 1 or c.shape != (ids.size, 2):
            raise InvalidMeasurementError(f"charuco detection: ids {ids.shape} and corners {c.shape} must be (n,) "
                                          "and (n, 2)")

    @property
    def n_corners(self) -> int:
        return int(np.asarray(self.ids).size)


def non_degenerate(object_points: np.ndarray, tol_m: float = 1e-9) -> bool:
    """Whether planar board points span a plane (not all on one line or at one point)."""
    p = np.asarray(object_points, float)[:, :2]
    if p.shape[0] < 3:
        return False
    sv = np.linalg.svd(p - p.mean(0), compute_uv=False)
    return bool(sv.size >= 2 and sv[1] > tol_m)


def detect_charuco(image: np.ndarray, board: CharucoBoard, *, min_corners: int = MIN_CHARUCO_CORNERS,
                   min_markers: int = 2) -> CharucoDetection | None:
    """The board's corners seen in ``image`` (grey / RGB / RGBA), or ``None`` with fewer than ``min_corners``
    usable (non-collinear) corners."""
    if not isinstance(board, CharucoBoard):
        raise InvalidParameterError(f"board = {board!r} must be a CharucoBoard")
    require_range("min_corners", min_corners, 4, 1_000_000)
    require_range("min_markers", min_markers, 1, 2)
    gray = to_gray(image)
    cp = cv2.aruco.CharucoParameters()
    cp.minMarkers = int(min_markers)
    cp.tryRefineMarkers = True
    detector = cv2.aruco.CharucoDetector(board.to_opencv(), cp)
    corners, ids, _, marker_ids = detector.detectBoard(gray)
    if corners is None or ids is None or len(ids) < int(min_corners):
        return None
    i = np.asarray(ids, np.int64).ravel()
    c = np.asarray(corners, float).reshape(-1, 2)
    keep = np.isfinite(c).all(1) & (i >= 0) & (i < board.n_corners)
    i, c = i[keep], c[keep]
    order = np.argsort(i, kind="stable")
    i, c = i[order], c[order]
    if i.size < int(min_corners) or not non_degenerate(board.object_points_for(i)):
        return None
    return CharucoDetection(i, np.ascontiguousarray(c), 0 if marker_ids is None else len(marker_ids))


def detect_board(image: np.ndarray, board: Chessboard | CharucoBoard) -> np.ndarray | CharucoDetection | None:
    """:func:`~harvest_servo.calibration.intrinsics.detect_chessboard` or :func:`detect_charuco` by board type."""
    if isinstance(board, CharucoBoard):
        return detect_charuco(image, board)
    return detect_chessboard(image, board)


def correspondences(board: CharucoBoard, detection: CharucoDetection) -> tuple[np.ndarray, np.ndarray]:
    """``(object (n, 3) m, image (n, 2) px)`` point pairs of a detection."""
    return board.object_points_for(detection.ids), np.asarray(detection.corners, float).reshape(-1, 2)


__all__ = ["MIN_CHARUCO_CORNERS", "CharucoDetection", "correspondences", "detect_board", "detect_charuco",
           "non_degenerate"]
