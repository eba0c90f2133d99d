"""Camera calibration for a real robot: the calibration boards (:mod:`.board`: chessboard, ChArUco), intrinsics from
chessboard or ChArUco images (:mod:`.intrinsics`, :mod:`.charuco`),
eye-in-hand / eye-to-hand extrinsics from recorded arm poses (:mod:`.hand_eye`) and the
neutral pose-file format (:mod:`.pose_file`). The Wang seed's dislocation (its Section 4 error analysis) comes from
calibration error between the cameras and the arm; these tools measure that error as residuals.

Pure OpenCV / numpy (layer 2); the rendered ground truth is in :mod:`harvest_servo.worlds.mj.calibration_scene`,
the command line in :mod:`harvest_servo.cli.calibrate`.
"""

from harvest_servo.calibration.board import ArucoDictionary, CharucoBoard, Chessboard, parse_board
from harvest_servo.calibration.charuco import CharucoDetection, detect_board, detect_charuco
from harvest_servo.calibration.errors import CalibrationDataError
from harvest_servo.calibration.hand_eye import (
    HandEyeMethod,
    HandEyeMode,
    HandEyeResult,
    solve_hand_eye,
    target_poses,
)
from harvest_servo.calibration.intrinsics import IntrinsicsResult, calibrate_intrinsics, detect_chessboard

__all__ = ["ArucoDictionary", "CalibrationDataError", "CharucoBoard", "CharucoDetection", "Chessboard", "HandEyeMethod",
           "HandEyeMode", "HandEyeResult", "IntrinsicsResult", "calibrate_intrinsics", "detect_board", "detect_charuco",
           "detect_chessboard", "parse_board", "solve_hand_eye", "target_poses"]
