"""Camera intrinsics from chessboard or ChArUco images: corner detection and Zhang's method (``calibrateCamera``).

The model is the project's one camera model, :class:`~harvest_servo.cameras.pinhole.PinholeCamera`: pinhole
``K`` (Mehta 2016 eq. (4), the matrix ``A``; Wang et al.'s camera model of their eq. (1)) and OpenCV plumb-bob
distortion ``(k1, k2, p1, p2, k3)``. Pixel convention: OpenCV's, pixel centres at integer coordinates (the
renderer's and :class:`PinholeCamera`'s too), ``u`` right, ``v`` down.

* :func:`detect_chessboard`: ``cv2.findChessboardCornersSB`` with ``CALIB_CB_ACCURACY`` (the sector-based
  detector: sub-pixel corners without ``cornerSubPix``), else the classic ``cv2.findChessboardCorners`` +
  ``cv2.cornerSubPix``; the corners are put into the board's canonical order
  (:mod:`harvest_servo.calibration.board`, *Orientation*).
* ChArUco boards: :func:`~harvest_servo.calibration.charuco.detect_charuco` (corners with ids; a partial view is
  used with the corners it has).
* :func:`calibrate_intrinsics`: ``cv2.calibrateCameraExtended`` on the images where the board was found; returns
  the camera, the overall RMS reprojection error (px, over all corners), the per-image RMS (px), OpenCV's standard
  deviations of ``fx, fy, cx, cy`` (px) and each board pose ``camera_T_board`` (``x_camera = R x_board + t``, m).

Too few usable images raise :class:`~harvest_servo.calibration.errors.CalibrationDataError` naming how many were
found. ``k3`` is held at 0 by default (``fix_k3``): a dozen images of a small board do not determine it, and a
free ``k3`` trades against ``k1, k2`` at the image corners.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import cv2
import numpy as np

from harvest_servo.calibration.board import CharucoBoard, Chessboard
from harvest_servo.calibration.errors import CalibrationDataError
from harvest_servo.cameras.pinhole import PinholeCamera
from harvest_servo.errors import InvalidMeasurementError, InvalidParameterError
from harvest_servo.geometry.se3 import SE3

if TYPE_CHECKING:
    from harvest_servo.calibration.charuco import CharucoDetection

#: Zhang's method needs at least 3 views of a plane; 4 leaves one to spare against a bad detection.
MIN_INTRINSICS_IMAGES = 4


def to_gray(image: np.ndarray) -> np.ndarray:
    """``(H, W)`` uint8 grey image from a grey, RGB or RGBA array (uint8, or float in [0, 1])."""
    img = np.asarray(image)
    if img.ndim == 3 and img.shape[2] in (3, 4):
        img = cv2.cvtColor(np.ascontiguousarray(img[..., :3]), cv2.COLOR_RGB2GRAY) if img.dtype == np.uint8 else \
            img[..., :3].mean(-1)
    if img.ndim != 2:
        raise InvalidMeasurementError(f"image must be (H, W), (H, W, 3) or (H, W, 4); got shape {img.shape}")
    if img.dtype != np.uint8:
        img = np.clip(np.asarray(img, float) * (255.0 if float(np.nanmax(img)) <= 1.0 else 1.0), 0, 255)
        img = img.astype(np.uint8)
    return np.ascontiguousarray(img)


def _patch_mean(gray: np.ndarray, p: np.ndarray, r: int) -> float | None:
    u, v = round(float(p[0])), round(float(p[1]))
    h, w = gray.shape
    if not (r <= u < w - r and r <= v < h - r):
        return None
    return float(gray[v - r:v + r + 1, u - r:u + r + 1].mean())


def canonical_order(gray: np.ndarray, corners: np.ndarray, board: Chessboard) -> np.ndarray:
    """The detected ``corners`` (``(rows * cols, 2)``) in the board's canonical order: right-handed in the image
    (corner 1 - corner 0 is ``x``, corner ``cols`` - corner 0 is ``y``, ``x cross y > 0`` with ``v`` down), and the
    square beside corner 0 darker than its neighbour along ``y`` (see :mod:`.board`)."""
    g = np.asarray(corners, float).reshape(board.rows, board.cols, 2)
    dx, dy = g[0, 1] - g[0, 0], g[1, 0] - g[0, 0]
    if dx[0] * dy[1] - dx[1] * dy[0] < 0:  # mirrored order: flip the rows (keeps x, reverses y)
        g = g[::-1]
        dx, dy = g[0, 1] - g[0, 0], g[1, 0] - g[0, 0]
    r = max(1, int(0.15 * min(np.hypot(*dx), np.hypot(*dy))))
    black = _patch_mean(gray, g[0, 0] - 0.5 * dx - 0.5 * dy, r)  # square (-1, -1): black
    white = _patch_mean(gray, g[0, 0] + 0.5 * dx - 0.5 * dy, r)  # square (0, -1): white
    if black is not None and white is not None and black > white:
        g = g[::-1, ::-1]  # turned by 180 deg
    return np.ascontiguousarray(g.reshape(-1, 2))


def detect_chessboard(image: np.ndarray, board: Chessboard) -> np.ndarray | None:
    """``(rows * cols, 2)`` float64 sub-pixel corners (px) in the canonical order, or ``None`` when the whole
    board is not found."""
    gray = to_gray(image)
    ok, corners = cv2.findChessboardCornersSB(gray, board.pattern_size, flags=cv2.CALIB_CB_ACCURACY)
    if not ok or corners is None:
        ok, corners = cv2.findChessboardCorners(
            gray, board.pattern_size,
            flags=cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_FAST_CHECK)
        if not ok or corners is None:
            return None
        crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-4)
        corners = cv2.cornerSubPix(gray, corners.astype(np.float32), (5, 5), (-1, -1), crit)
    c = np.asarray(corners, float).reshape(-1, 2)
    if c.shape[0] != board.n_corners or not np.all(np.isfinite(c)):
        return None
    return canonical_order(gray, c, board)


@dataclass(frozen=True)
class IntrinsicsResult:
    """Calibrated camera and residuals.

    ``rms_px``: overall RMS reprojection error over all corners (px); ``per_image_rms_px``: per used image;
    ``used``: indices (into the inputs) of the images used; ``n_images``: inputs given; ``std_px``: OpenCV's
    standard deviations of ``(fx, fy, cx, cy)`` (px); ``board_in_camera``: ``camera_T_board`` per used image;
    ``points_per_image``: corners used per used image (a ChArUco view may have fewer than the board's)."""

    camera: PinholeCamera
    rms_px: float
    per_image_rms_px: tuple[float, ...]
    used: tuple[int, ...]
    n_images: int
    std_px: tuple[float, float, float, float]
    board_in_camera: tuple[SE3, ...]
    points_per_image: tuple[int, ...] = ()


def pose_from_rt(rvec: np.ndarray, tvec: np.ndarray) -> SE3:
    """OpenCV's ``(rvec, tvec)`` (``x_camera = R(rvec) x_object + tvec``) -> ``camera_T_object``."""
    R, _ = cv2.Rodrigues(np.asarray(rvec, float).reshape(3, 1))
    return SE3(np.asarray(R, float), np.asarray(tvec, float).reshape(3))


def reprojection_rms_px(object_points: np.ndarray, image_points: np.ndarray, pose: SE3,
                        camera: PinholeCamera) -> float:
    """RMS distance (px) between ``image_points`` and the projection of ``object_points`` at ``pose``."""
    K, dist, _ = camera.to_opencv()
    rvec, _ = cv2.Rodrigues(pose.R)
    proj, _ = cv2.projectPoints(np.asarray(object_points, float), rvec, pose.t.reshape(3, 1), K, dist)
    d = proj.reshape(-1, 2) - np.asarray(image_points, float).reshape(-1, 2)
    return float(np.sqrt(np.mean(np.sum(d * d, -1))))


def view_points(c: np.ndarray | CharucoDetection | None, board: Chessboard | CharucoBoard, index: int = 0
                ) -> tuple[np.ndarray, np.ndarray] | None:
    """``(object (n, 3) m, image (n, 2) px)`` of one view, or ``None`` when it is unusable (not found; a ChArUco
    view with fewer than 4 corners or all on one line). A chessboard view must have every corner."""
    if c is None:
        return None
    if isinstance(board, CharucoBoard):
        from harvest_servo.calibration.charuco import CharucoDetection, correspondences, non_degenerate

        if not isinstance(c, CharucoDetection):
            raise InvalidMeasurementError(f"corners[{index}] must be a CharucoDetection (detect_charuco) for a "
                                          f"ChArUco board; got {type(c).__name__}")
        obj, img = correspondences(board, c)
        if obj.shape[0] < 4 or not non_degenerate(obj):
            return None
        return obj, img
    a = np.asarray(c)
    if a.shape != (board.n_corners, 2):
        raise InvalidMeasurementError(f"corners[{index}] has shape {a.shape}; expected ({board.n_corners}, 2)")
    return board.object_points(), np.asarray(a, float)


def calibrate_intrinsics(corners: Sequence[np.ndarray | CharucoDetection | None], board: Chessboard | CharucoBoard,
                         image_size: tuple[int, int], *, fix_k3: bool = True,
                         min_images: int = MIN_INTRINSICS_IMAGES) -> IntrinsicsResult:
    """Zhang's calibration from per-image corners (``None``: the board was not found in that image) of ``board``
    in images of ``image_size = (width, height)`` px: ``(n_corners, 2)`` arrays for a :class:`Chessboard`,
    :class:`~harvest_servo.calibration.charuco.CharucoDetection` for a :class:`CharucoBoard` (each view with the
    corners it has). Raises :class:`CalibrationDataError` with fewer than ``min_images`` usable images."""
    w, h = (int(x) for x in image_size)
    if w < 2 or h < 2:
        raise InvalidParameterError(f"image_size = {image_size} must be at least 2 x 2 px")
    views = [view_points(c, board, i) for i, c in enumerate(corners)]
    used = [i for i, v in enumerate(views) if v is not None]
    if len(used) < max(3, int(min_images)):
        what = (f"the {board.cols}x{board.rows} chessboard (inner corners)" if isinstance(board, Chessboard)
                else f"the {board.label}")
        raise CalibrationDataError(
            "images", len(used), len(corners), max(3, int(min_images)),
            f"{what} was found in {len(used)} of {len(corners)} images; check the board size and give more "
            "images that show the board")
    objs = [np.asarray(views[i][0], np.float32) for i in used]  # type: ignore[index]
    imgs = [np.asarray(views[i][1], np.float32).reshape(-1, 1, 2) for i in used]  # type: ignore[index]
    flags = cv2.CALIB_FIX_K3 if fix_k3 else 0
    crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-12)
    rms, K, dist, rvecs, tvecs, std_in, _, _ = cv2.calibrateCameraExtended(objs, imgs, (w, h), None, None,
                                                                          flags=flags, criteria=crit)
    camera = PinholeCamera.from_opencv(K, np.asarray(dist).ravel()[:5], (w, h))
    poses = tuple(pose_from_rt(r, t) for r, t in zip(rvecs, tvecs, strict=True))
    per = tuple(reprojection_rms_px(o, im, p, camera) for o, im, p in zip(objs, imgs, poses, strict=True))
    s = np.asarray(std_in, float).ravel()
    std = (float(s[0]), float(s[1]), float(s[2]), float(s[3])) if s.size >= 4 else (0.0, 0.0, 0.0, 0.0)
    return IntrinsicsResult(camera, float(rms), per, tuple(used), len(corners), std, poses,
                            tuple(int(o.shape[0]) for o in objs))


__all__ = ["MIN_INTRINSICS_IMAGES", "IntrinsicsResult", "calibrate_intrinsics", "canonical_order",
           "detect_chessboard", "pose_from_rt", "reprojection_rms_px", "to_gray", "view_points"]
