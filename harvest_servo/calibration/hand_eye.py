"""Hand-eye calibration: the camera's pose on the arm (eye-in-hand) or in the arm's base (eye-to-hand) from
recorded flange poses and the calibration board's pose in each image, by OpenCV's solvers of ``A X = X B``.

The Wang seed's dislocation comes from the error of exactly this transform (its ETH camera to the SCARA base, its
EIH camera to the gripper; Section 4); Mehta 2016 assumes the hand camera's pose in the end-effector frame known
(``R_e, t_e`` of its eq. (8)). This module measures it.

**Inputs.** ``flange_in_base[i] = base_T_flange`` (the arm's forward kinematics: ``x_base = R x_flange + t``, m;
OpenCV's ``gripper2base``) and ``target_in_camera[i] = camera_T_target`` (from :func:`target_poses`:
``solvePnP`` of the board corners, for a ChArUco board of the detected ids' corners; OpenCV's ``target2cam``), one
pair per image.

**Modes** (:class:`HandEyeMode`):

* ``EYE_IN_HAND``: the camera rides on the flange, the board is fixed. Unknown ``X = flange_T_camera``; with
  ``G_i = base_T_flange_i`` the board's pose ``base_T_target = G_i X C_i`` is the same for every ``i``.
* ``EYE_TO_HAND``: the camera is fixed, the board rides on the flange. Unknown ``X = base_T_camera``; with
  ``G_i = (base_T_flange_i)^-1`` (OpenCV's ``base2gripper``) ``flange_T_target = G_i X C_i`` is constant.

Both are solved by ``cv2.calibrateHandEye(G, C)`` (methods TSAI, PARK, HORAUD, ANDREFF, DANIILIDIS;
:class:`HandEyeMethod`) or by ``cv2.calibrateRobotWorldHandEye`` (SHAH, LI), which estimates ``X`` and the
constant target pose together.

**Residuals** (consistency of ``A X = X B`` over every pair ``i < j``, ``A = G_j^-1 G_i``, ``B = C_j C_i^-1``):
the error transform ``E = (A X)^-1 (X B)``; its rotation angle (deg) and translation (mm), RMS and max over the
pairs. Also the spread of the per-image target poses ``G_i X C_i`` about their mean (rotation deg, translation mm,
RMS): what a wrong ``X`` moves a fruit by, the seed's dislocation.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from enum import Enum
from typing import Any

import cv2
import numpy as np

from harvest_servo.calibration.board import CharucoBoard, Chessboard
from harvest_servo.calibration.errors import CalibrationDataError
from harvest_servo.calibration.intrinsics import pose_from_rt, view_points
from harvest_servo.cameras.pinhole import PinholeCamera
from harvest_servo.errors import InvalidParameterError
from harvest_servo.geometry.se3 import SE3
from harvest_servo.geometry.so3 import log_so3, project_to_so3

#: ``A X = X B`` needs two motions with non-parallel rotation axes: three poses; a few more average the noise.
MIN_HAND_EYE_POSES = 3


class HandEyeMode(Enum):
    """Where the camera is: on the flange (``EYE_IN_HAND``) or fixed in the base frame (``EYE_TO_HAND``)."""

    EYE_IN_HAND = "eye-in-hand"
    EYE_TO_HAND = "eye-to-hand"


class HandEyeMethod(Enum):
    """OpenCV's hand-eye solvers (``calibrateHandEye``: the first five; ``calibrateRobotWorldHandEye``: SHAH, LI)."""

    TSAI = "tsai"
    PARK = "park"
    HORAUD = "horaud"
    ANDREFF = "andreff"
    DANIILIDIS = "daniilidis"
    SHAH = "shah"
    LI = "li"

    @property
    def robot_world(self) -> bool:
        return self in (HandEyeMethod.SHAH, HandEyeMethod.LI)

    @property
    def opencv_flag(self) -> int:
        return int({
            HandEyeMethod.TSAI: cv2.CALIB_HAND_EYE_TSAI, HandEyeMethod.PARK: cv2.CALIB_HAND_EYE_PARK,
            HandEyeMethod.HORAUD: cv2.CALIB_HAND_EYE_HORAUD, HandEyeMethod.ANDREFF: cv2.CALIB_HAND_EYE_ANDREFF,
            HandEyeMethod.DANIILIDIS: cv2.CALIB_HAND_EYE_DANIILIDIS,
            HandEyeMethod.SHAH: cv2.CALIB_ROBOT_WORLD_HAND_EYE_SHAH,
            HandEyeMethod.LI: cv2.CALIB_ROBOT_WORLD_HAND_EYE_LI,
        }[self])


@dataclass(frozen=True)
class HandEyeResult:
    """``transform``: ``flange_T_camera`` (eye-in-hand) or ``base_T_camera`` (eye-to-hand); ``target``: the board's
    constant pose, ``base_T_target`` or ``flange_T_target``; residuals of ``A X = X B`` over ``n_pairs`` pairs
    (deg, mm; RMS and max) and the spread of the per-image target poses (deg, mm, RMS)."""

    mode: HandEyeMode
    method: HandEyeMethod
    transform: SE3
    target: SE3
    n_poses: int
    n_pairs: int
    rotation_rms_deg: float
    rotation_max_deg: float
    translation_rms_mm: float
    translation_max_mm: float
    target_spread_deg: float
    target_spread_mm: float


def target_poses(corners: Sequence[Any], board: Chessboard | CharucoBoard,
                 camera: PinholeCamera) -> list[SE3 | None]:
    """``camera_T_target`` per image by ``solvePnP`` (IPPE for the plane, then Levenberg-Marquardt refinement) of
    the detected corners (``None`` where the board was not found): a chessboard's ``(n_corners, 2)`` arrays or a
    ChArUco board's :class:`~harvest_servo.calibration.charuco.CharucoDetection` (the object points of its ids;
    ``None`` for a view with fewer than 4 corners or all on one line)."""
    K, dist, _ = camera.to_opencv()
    out: list[SE3 | None] = []
    for k, c in enumerate(corners):
        v = view_points(c, board, k)
        if v is None:
            out.append(None)
            continue
        obj, img = np.asarray(v[0], float), np.asarray(v[1], float).reshape(-1, 1, 2)
        ok, rvec, tvec = cv2.solvePnP(obj, img, K, dist, flags=cv2.SOLVEPNP_IPPE)
        if not ok:
            out.append(None)
            continue
        rvec, tvec = cv2.solvePnPRefineLM(obj, img, K, dist, rvec, tvec)
        pose = pose_from_rt(rvec, tvec)
        out.append(pose if float(pose.t[2]) > 0 else None)
    return out


def _angle_deg(R: np.ndarray) -> float:
    return float(np.degrees(np.linalg.norm(log_so3(R))))


def mean_pose(poses: Sequence[SE3]) -> SE3:
    """Chordal mean: the mean rotation matrix projected onto SO(3), the mean translation."""
    R = project_to_so3(np.mean([p.R for p in poses], axis=0))
    return SE3(np.asarray(R, float), np.mean([p.t for p in poses], axis=0))


def _checked_pairs(flange_in_base: Sequence[SE3 | None], target_in_camera: Sequence[SE3 | None]
                   ) -> tuple[list[SE3], list[SE3]]:
    if len(flange_in_base) != len(target_in_camera):
        raise InvalidParameterError(f"flange_in_base has {len(flange_in_base)} poses and target_in_camera "
                                    f"{len(target_in_camera)}: give one flange pose per image")
    F, C = [], []
    for i, (f, c) in enumerate(zip(flange_in_base, target_in_camera, strict=True)):
        if f is None or c is None:
            continue
        F.append(SE3.checked(f.R, f.t, f"flange_in_base[{i}]"))
        C.append(SE3.checked(c.R, c.t, f"target_in_camera[{i}]"))
    if len(F) < MIN_HAND_EYE_POSES:
        raise CalibrationDataError("poses", len(F), len(flange_in_base), MIN_HAND_EYE_POSES,
                                   "hand-eye calibration needs the board seen from at least 3 flange poses with "
                                   "different orientations")
    return F, C


def hand_eye_residuals(G: Sequence[SE3], X: SE3, C: Sequence[SE3]) -> tuple[int, float, float, float, float]:
    """``(n_pairs, rot RMS deg, rot max deg, trans RMS mm, trans max mm)`` of ``A X = X B`` over all pairs."""
    rot, tr = [], []
    n = len(G)
    for i in range(n):
        for j in range(i + 1, n):
            A = G[j].inverse() @ G[i]
            B = C[j] @ C[i].inverse()
            E = (A @ X).inverse() @ (X @ B)
            rot.append(_angle_deg(E.R))
            tr.append(1000.0 * float(np.linalg.norm(E.t)))
    r, t = np.asarray(rot), np.asarray(tr)
    return len(rot), float(np.sqrt(np.mean(r**2))), float(r.max()), float(np.sqrt(np.mean(t**2))), float(t.max())


def solve_hand_eye(flange_in_base: Sequence[SE3 | None], target_in_camera: Sequence[SE3 | None],
                   mode: HandEyeMode = HandEyeMode.EYE_IN_HAND,
                   method: HandEyeMethod = HandEyeMethod.PARK) -> HandEyeResult:
    """Solve ``A X = X B`` (see the module docstring); pairs where either pose is ``None`` are skipped. Raises
    :class:`CalibrationDataError` with fewer than 3 usable pairs."""
    if not isinstance(mode, HandEyeMode):
        raise InvalidParameterError(f"mode = {mode!r} must be a HandEyeMode "
                                    f"({', '.join(m.value for m in HandEyeMode)})")
    if not isinstance(method, HandEyeMethod):
        raise InvalidParameterError(f"method = {method!r} must be a HandEyeMethod "
                                    f"({', '.join(m.value for m in HandEyeMethod)})")
    F, C = _checked_pairs(flange_in_base, target_in_camera)
    G = F if mode is HandEyeMode.EYE_IN_HAND else [f.inverse() for f in F]
    if method.robot_world:
        # OpenCV's "world" is the target: world2cam = C_i, base2gripper = G_i^-1; it returns gripper2cam = X^-1
        Gi = [g.inverse() for g in G]
        _, _, R_g2c, t_g2c = cv2.calibrateRobotWorldHandEye(
            [c.R for c in C], [c.t.reshape(3, 1) for c in C], [g.R for g in Gi], [g.t.reshape(3, 1) for g in Gi],
            method=method.opencv_flag)
        X = SE3(np.asarray(R_g2c, float), np.asarray(t_g2c, float).reshape(3)).inverse()
    else:
        R, t = cv2.calibrateHandEye([g.R for g in G], [g.t.reshape(3, 1) for g in G],
                                    [c.R for c in C], [c.t.reshape(3, 1) for c in C], method=method.opencv_flag)
        X = SE3(np.asarray(R, float), np.asarray(t, float).reshape(3))
    if not (np.all(np.isfinite(X.R)) and np.all(np.isfinite(X.t))):
        raise CalibrationDataError("poses", 0, len(F), MIN_HAND_EYE_POSES,
                                   f"the {method.value} solver found no finite solution; give poses with more "
                                   "varied orientations")
    X = SE3(np.asarray(project_to_so3(X.R), float), X.t)
    targets = [g @ X @ c for g, c in zip(G, C, strict=True)]
    T = mean_pose(targets)
    spread_deg = float(np.sqrt(np.mean([_angle_deg(T.R.T @ p.R) ** 2 for p in targets])))
    spread_mm = 1000.0 * float(np.sqrt(np.mean([np.sum((p.t - T.t) ** 2) for p in targets])))
    n_pairs, r_rms, r_max, t_rms, t_max = hand_eye_residuals(G, X, C)
    return HandEyeResult(mode, method, X, T, len(F), n_pairs, r_rms, r_max, t_rms, t_max, spread_deg, spread_mm)


__all__ = ["MIN_HAND_EYE_POSES", "HandEyeMethod", "HandEyeMode", "HandEyeResult", "hand_eye_residuals",
           "mean_pose", "solve_hand_eye", "target_poses"]
