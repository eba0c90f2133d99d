"""Calibration tools (issue 11, part 2): chessboard intrinsics and hand-eye extrinsics.

Pure synthetic tests (projected corners + noise, exact poses) of the solvers; rendered MuJoCo sets with a known
ground truth (skipped when no GL backend exists); the ``calibrate`` command line and its error paths.

Measured (seeds 0-4, 14 rendered 320x240 images, 9x6 board of 20 mm squares): fx, fy within 0.19 %, cx, cy within
0.74 px, RMS reprojection <= 0.10 px; hand-eye (12 poses, true intrinsics): Park / Tsai / Horaud / Daniilidis within
0.71 mm and 0.08 deg, every method within 2.7 mm (Andreff; Li 2.1 mm). The asserted
tolerances are the issue's (1 %, 2 px, 0.5 px, 1 deg, 5 mm) or tighter where stated.
"""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
import yaml

from harvest_servo.calibration import (
    CalibrationDataError,
    Chessboard,
    HandEyeMethod,
    HandEyeMode,
    calibrate_intrinsics,
    detect_chessboard,
    parse_board,
    solve_hand_eye,
    target_poses,
)
from harvest_servo.calibration.intrinsics import canonical_order
from harvest_servo.calibration.pose_file import (
    matrix_to_quat_xyzw,
    parse_poses_csv,
    parse_poses_yaml,
    poses_csv,
    poses_yaml,
    quat_xyzw_to_matrix,
)
from harvest_servo.cameras.pinhole import PinholeCamera
from harvest_servo.cli import calibrate as cli_calibrate
from harvest_servo.cli import main
from harvest_servo.errors import InvalidMeasurementError, InvalidParameterError
from harvest_servo.geometry.se3 import SE3
from harvest_servo.geometry.so3 import exp_so3, rot_x, rot_y, rot_z

BOARD = Chessboard(9, 6, 0.02)
CAM = PinholeCamera(320.0, 318.0, 161.3, 118.6, 320, 240)
DISTORTED = PinholeCamera(320.0, 318.0, 161.3, 118.6, 320, 240, (-0.12, 0.05, 0.001, -0.0015, 0.0))


def _board_poses(n: int, rng: np.random.Generator) -> list[SE3]:
    """Board poses in front of CAM (all corners inside the image)."""
    centre = np.array([4 * 0.02, 2.5 * 0.02, 0.0])
    out = []
    while len(out) < n:
        R = rot_x(np.radians(rng.uniform(-45, 45))) @ rot_y(np.radians(rng.uniform(-45, 45))) @ rot_z(
            np.radians(rng.uniform(-25, 25)))
        z = rng.uniform(0.22, 0.4)
        p = np.array([rng.uniform(-0.05, 0.05), rng.uniform(-0.04, 0.04), z])
        pose = SE3(R, p - R @ centre)
        uv = CAM.project(pose.apply(BOARD.object_points()))[0]
        if np.all((uv >= 5) & (uv <= [CAM.width - 6, CAM.height - 6])):
            out.append(pose)
    return out


def _project(camera: PinholeCamera, pose: SE3, rng: np.random.Generator | None = None,
             noise_px: float = 0.0) -> np.ndarray:
    K, dist, _ = camera.to_opencv()
    rvec, _ = cv2.Rodrigues(pose.R)
    uv, _ = cv2.projectPoints(BOARD.object_points(), rvec, pose.t, K, dist)
    uv = uv.reshape(-1, 2)
    return uv + (rng.normal(0.0, noise_px, uv.shape) if rng is not None else 0.0)


# --- board -----------------------------------------------------------------------------------------------------------
def test_board_geometry_and_parsing():
    obj = BOARD.object_points()
    assert obj.shape == (54, 3) and np.allclose(obj[1], [0.02, 0, 0]) and np.allclose(obj[9], [0, 0.02, 0])
    assert BOARD.orientation_unique and not Chessboard(8, 6, 0.02).orientation_unique
    assert len(BOARD.black_squares()) == 35  # 10 x 7 squares
    b = parse_board("9x6", 25)
    assert (b.cols, b.rows, b.square_size_m) == (9, 6, 0.025)
    for bad in ("9", "9x", "ax6", "9x6x2"):
        with pytest.raises(InvalidParameterError, match="COLSxROWS"):
            parse_board(bad, 25)
    with pytest.raises(InvalidParameterError, match="square"):
        Chessboard(6, 6, 0.02)
    with pytest.raises(InvalidParameterError, match=r"board\.cols"):
        Chessboard(2, 6, 0.02)
    with pytest.raises(InvalidParameterError, match="square_mm"):
        parse_board("9x6", 0)


def test_canonical_order_fixes_turns_and_mirrors():
    """A drawn board: every reordering of its true corners (180 deg turn, two mirrors) is put back in order."""
    img = np.full((240, 320), 245, np.uint8)
    s, x0, y0 = 24, 40, 30
    for j in range(-1, BOARD.rows):
        for i in range(-1, BOARD.cols):
            if (i + j) % 2 == 0:
                img[y0 + j * s:y0 + (j + 1) * s, x0 + i * s:x0 + (i + 1) * s] = 10
    r, c = np.mgrid[0:BOARD.rows, 0:BOARD.cols]
    truth = np.stack([x0 + c * s - 0.5, y0 + r * s - 0.5], -1).astype(float)
    for g in (truth, truth[::-1, ::-1], truth[::-1], truth[:, ::-1]):
        assert np.allclose(canonical_order(img, g.reshape(-1, 2), BOARD), truth.reshape(-1, 2))
    det = detect_chessboard(img, BOARD)
    assert det is not None and np.abs(det - truth.reshape(-1, 2)).max() < 0.3
    assert detect_chessboard(img, Chessboard(7, 4, 0.02)) is None  # a wrong board size is not found
    assert detect_chessboard(np.full((240, 320), 128, np.uint8), BOARD) is None  # nor a blank image


# --- intrinsics, synthetic -------------------------------------------------------------------------------------------
def test_intrinsics_from_projected_corners_with_distortion():
    rng = np.random.default_rng(3)
    poses = _board_poses(15, rng)
    corners = [_project(DISTORTED, p, rng, 0.1) for p in poses]
    res = calibrate_intrinsics([*corners, None], BOARD, (320, 240))
    c = res.camera
    assert abs(c.fx / DISTORTED.fx - 1) < 0.005 and abs(c.fy / DISTORTED.fy - 1) < 0.005
    assert abs(c.u0 - DISTORTED.u0) < 1.0 and abs(c.v0 - DISTORTED.v0) < 1.0
    assert abs(c.distortion[0] - DISTORTED.distortion[0]) < 0.02
    assert 0.05 < res.rms_px < 0.2  # the corner noise is 0.1 px per axis
    assert res.used == tuple(range(15)) and res.n_images == 16 and len(res.per_image_rms_px) == 15
    assert all(s > 0 for s in res.std_px)
    for p_true, p_est in zip(poses, res.board_in_camera, strict=True):
        d, a = p_true.distance_to(p_est)
        assert d < 2e-3 and np.degrees(a) < 0.5


def test_intrinsics_too_few_images_says_how_many():
    rng = np.random.default_rng(0)
    corners = [_project(CAM, p) for p in _board_poses(2, rng)] + [None] * 5
    with pytest.raises(CalibrationDataError, match="2 of 7 usable, at least 4 needed") as info:
        calibrate_intrinsics(corners, BOARD, (320, 240))
    assert (info.value.found, info.value.total, info.value.needed) == (2, 7, 4)
    assert isinstance(info.value, InvalidMeasurementError)
    with pytest.raises(InvalidMeasurementError, match="corners"):
        calibrate_intrinsics([np.zeros((10, 2))] * 5, BOARD, (320, 240))


# --- hand-eye, synthetic ---------------------------------------------------------------------------------------------
X_TRUE = SE3(exp_so3(np.array([0.1, -0.2, 1.5])), np.array([0.04, -0.02, 0.06]))
T_TRUE = SE3(exp_so3(np.array([3.0, 0.1, 0.0])), np.array([0.5, 0.1, 0.0]))


def _hand_eye_data(mode: HandEyeMode, n: int, rng: np.random.Generator, rot_noise: float = 0.0,
                   t_noise: float = 0.0) -> tuple[list[SE3], list[SE3]]:
    F, C = [], []
    for _ in range(n):
        c = SE3(exp_so3(rng.normal(0, 0.4, 3)), np.array([0.0, 0.0, 0.5]) + rng.normal(0, 0.05, 3))
        in_hand = mode is HandEyeMode.EYE_IN_HAND
        f = T_TRUE @ c.inverse() @ X_TRUE.inverse() if in_hand else X_TRUE @ c @ T_TRUE.inverse()
        C.append(SE3(exp_so3(rng.normal(0, rot_noise, 3)) @ c.R, c.t + rng.normal(0, t_noise, 3)))
        F.append(f)
    return F, C


@pytest.mark.parametrize("mode", list(HandEyeMode))
def test_hand_eye_exact_for_every_method(mode):
    F, C = _hand_eye_data(mode, 8, np.random.default_rng(1))
    for m in HandEyeMethod:
        r = solve_hand_eye(F, C, mode, m)
        d, a = r.transform.distance_to(X_TRUE)
        d2, a2 = r.target.distance_to(T_TRUE)
        assert d < 1e-6 and a < 1e-6 and d2 < 1e-6 and a2 < 1e-6, m
        assert r.rotation_rms_deg < 1e-6 and r.translation_rms_mm < 1e-4 and r.n_pairs == 28 and r.n_poses == 8


@pytest.mark.parametrize("mode", list(HandEyeMode))
def test_hand_eye_with_noise_and_residuals_measure_it(mode):
    F, C = _hand_eye_data(mode, 15, np.random.default_rng(2), rot_noise=np.radians(0.05), t_noise=0.0005)
    for m in (HandEyeMethod.TSAI, HandEyeMethod.PARK, HandEyeMethod.DANIILIDIS, HandEyeMethod.SHAH):
        r = solve_hand_eye(F, C, mode, m)
        d, a = r.transform.distance_to(X_TRUE)
        assert d < 3e-3 and np.degrees(a) < 0.3, m
        assert 0.02 < r.rotation_rms_deg < 0.5 and 0.3 < r.translation_rms_mm < 5.0
    # a wrong transform shows in the residuals
    from harvest_servo.calibration.hand_eye import hand_eye_residuals

    G = F if mode is HandEyeMode.EYE_IN_HAND else [f.inverse() for f in F]
    wrong = SE3(exp_so3(np.array([0.0, 0.0, np.radians(3.0)])) @ X_TRUE.R, X_TRUE.t + np.array([0.01, 0, 0]))
    assert hand_eye_residuals(G, wrong, C)[1] > 1.0 and hand_eye_residuals(G, wrong, C)[3] > 5.0


def test_hand_eye_input_errors():
    F, C = _hand_eye_data(HandEyeMode.EYE_IN_HAND, 5, np.random.default_rng(0))
    with pytest.raises(InvalidParameterError, match="one flange pose per image"):
        solve_hand_eye(F, C[:4])
    with pytest.raises(CalibrationDataError, match="poses: 2 of 5 usable, at least 3 needed"):
        solve_hand_eye(F, [C[0], None, C[2], None, None])
    with pytest.raises(InvalidParameterError, match="HandEyeMode"):
        solve_hand_eye(F, C, "eye-in-hand")  # type: ignore[arg-type]
    with pytest.raises(InvalidParameterError, match=r"flange_in_base\[1\]\.R"):
        solve_hand_eye([F[0], SE3(2 * np.eye(3), np.zeros(3)), *F[2:]], C)


def test_target_poses_by_pnp_with_distortion():
    rng = np.random.default_rng(5)
    poses = _board_poses(4, rng)
    est = target_poses([_project(DISTORTED, p) for p in poses] + [None], BOARD, DISTORTED)
    assert est[-1] is None
    for p, e in zip(poses, est[:-1], strict=True):
        d, a = p.distance_to(e)
        assert d < 1e-6 and a < 1e-6


# --- pose files ------------------------------------------------------------------------------------------------------
def test_pose_file_round_trips_and_errors():
    rng = np.random.default_rng(4)
    poses = [SE3(exp_so3(rng.normal(0, 2, 3)), rng.normal(0, 0.5, 3)) for _ in range(20)]
    names = [f"img_{i:03d}.png" for i in range(20)]
    for text, parse in ((poses_yaml(names, poses), parse_poses_yaml), (poses_csv(names, poses), parse_poses_csv)):
        back = parse(text)
        assert [n for n, _ in back] == names
        for p, (_, q) in zip(poses, back, strict=True):
            d, a = p.distance_to(q)
            assert d < 1e-8 and a < 1e-8
    R = exp_so3(np.array([0.0, 0.0, 0.5]))
    assert np.allclose(quat_xyzw_to_matrix(matrix_to_quat_xyzw(R)), R)
    assert np.allclose(matrix_to_quat_xyzw(R), [0, 0, np.sin(0.25), np.cos(0.25)])  # ROS order (x, y, z, w)
    with pytest.raises(InvalidParameterError, match="norm"):
        parse_poses_yaml("poses: [{image: a.png, translation_m: [0, 0, 0], quaternion_xyzw: [0, 0, 0, 2]}]")
    with pytest.raises(InvalidParameterError, match="poses\\[0\\] lacks translation_m"):
        parse_poses_yaml("poses: [{image: a.png, quaternion_xyzw: [0, 0, 0, 1]}]")
    with pytest.raises(InvalidParameterError, match="header lacks qw"):
        parse_poses_csv("image,tx_m,ty_m,tz_m,qx,qy,qz\n")
    with pytest.raises(InvalidParameterError, match="only 'base_T_flange'"):
        parse_poses_yaml("frame: flange_T_base\nposes: []")


# --- rendered ground truth -------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def gl() -> str:
    from harvest_servo.worlds.mj.render import RenderingUnavailableError, gl_backend

    try:
        return gl_backend()
    except RenderingUnavailableError as exc:
        pytest.skip(str(exc))


@pytest.fixture(scope="module")
def rendered_intrinsics(gl):
    from harvest_servo.worlds.mj.calibration_scene import render_intrinsics_set

    s = render_intrinsics_set(14, np.random.default_rng(0))
    return s, [detect_chessboard(im, s.board) for im in s.images]


def test_rendered_corners_match_the_projection(rendered_intrinsics):
    s, corners = rendered_intrinsics
    assert s.images[0].shape == (240, 320, 3) and s.images[0].dtype == np.uint8
    assert all(c is not None for c in corners)
    for c, pose in zip(corners, s.board_in_camera, strict=True):
        assert np.abs(c - s.camera.project(pose.apply(s.board.object_points()))[0]).max() < 0.6  # px, measured 0.42


def test_rendered_intrinsics_recovered(rendered_intrinsics):
    s, corners = rendered_intrinsics
    res = calibrate_intrinsics(corners, s.board, (s.camera.width, s.camera.height))
    c, t = res.camera, s.camera
    assert abs(c.fx / t.fx - 1) < 0.01 and abs(c.fy / t.fy - 1) < 0.01  # measured 0.05 %
    assert abs(c.u0 - t.u0) < 2.0 and abs(c.v0 - t.v0) < 2.0  # measured 0.3, 0.5 px
    assert res.rms_px < 0.5  # measured 0.07 px
    assert max(res.per_image_rms_px) < 0.5


@pytest.mark.parametrize("mode", list(HandEyeMode))
def test_rendered_hand_eye_recovered(gl, mode):
    from harvest_servo.worlds.mj.calibration_scene import render_hand_eye_set

    s = render_hand_eye_set(mode, 12, np.random.default_rng(1))
    C = target_poses([detect_chessboard(im, s.board) for im in s.images], s.board, s.camera)
    assert all(c is not None for c in C)
    for m in HandEyeMethod:
        r = solve_hand_eye(s.flange_in_base, C, mode, m)
        d, a = r.transform.distance_to(s.hand_eye)
        d2, _ = r.target.distance_to(s.target)
        # the 1 deg / 5 mm for every method (measured over seeds 0-4: <= 2.7 mm, Andreff; <= 0.08 deg)
        assert d < 5e-3 and np.degrees(a) < 1.0 and d2 < 5e-3, (m, d, a)
        assert r.rotation_rms_deg < 0.5 and r.translation_rms_mm < 4.0
        if m in (HandEyeMethod.PARK, HandEyeMethod.TSAI, HandEyeMethod.HORAUD, HandEyeMethod.DANIILIDIS):
            assert d < 1.5e-3 and np.degrees(a) < 0.3, (m, d, a)  # measured <= 0.71 mm, 0.08 deg


# --- command line ----------------------------------------------------------------------------------------------------
def test_cli_choices_match_the_enums():
    assert cli_calibrate.MODES == tuple(m.value for m in HandEyeMode)
    assert cli_calibrate.METHODS == tuple(m.value for m in HandEyeMethod)


@pytest.fixture(scope="module")
def demo_dir(gl, tmp_path_factory):
    out = tmp_path_factory.mktemp("calib") / "demo"
    assert main(["calibrate", "render-demo", "--out", str(out), "--images", "12", "--seed", "3"]) == 0
    return out


def _load_into_run_config(path):
    from harvest_servo.config.load import load_config, to_dict, validate

    data = to_dict(load_config("mehta2016"))
    name = next(iter(data["cameras"]))
    data["cameras"][name] = yaml.safe_load(path.read_text())
    return validate(data).cameras[name]


def test_cli_intrinsics_and_hand_eye_on_the_rendered_demo(demo_dir, tmp_path, capsys):
    truth = json.loads((demo_dir / "ground_truth.json").read_text())
    assert {p.name for p in demo_dir.iterdir()} >= {"intrinsics", "eye_in_hand", "eye_to_hand", "README.md",
                                                    "ground_truth.json", "camera_truth.yaml"}
    cam_yaml = tmp_path / "camera.yaml"
    board = ["--board", "9x6", "--square-mm", "20"]
    assert main(["calibrate", "intrinsics", "--images", str(demo_dir / "intrinsics"), *board,
                 "--out", str(cam_yaml)]) == 0
    sec = _load_into_run_config(cam_yaml)
    assert abs(sec.intrinsics.fx / truth["camera"]["fx"] - 1) < 0.01
    assert abs(sec.intrinsics.cx - truth["camera"]["cx"]) < 2
    res = json.loads((tmp_path / "camera.residuals.json").read_text())
    assert res["used"] == 12 and res["rms_px"] < 0.5 and len(res["per_image_rms_px"]) == 12
    assert cam_yaml.read_text().startswith("# harvest-servo calibrate intrinsics")
    for mode, key, frame in (("eye-in-hand", "eye_in_hand", "end_effector"), ("eye-to-hand", "eye_to_hand", "base")):
        out = tmp_path / f"{key}.yaml"
        assert main(["calibrate", "hand-eye", "--images", str(demo_dir / key), "--poses",
                     str(demo_dir / key / "poses.yaml"), "--intrinsics", str(cam_yaml), *board, "--mode", mode,
                     "--out", str(out)]) == 0
        sec = _load_into_run_config(out)
        assert sec.extrinsics.frame == frame
        t_true = np.array(truth[key]["hand_eye"]["translation_m"]) * 1000
        R_true = np.array(truth[key]["hand_eye"]["rotation"])
        assert np.linalg.norm(np.array(sec.extrinsics.translation_mm) - t_true) < 5.0  # measured ~1 mm
        ang = np.degrees(np.arccos(np.clip((np.trace(R_true.T @ np.array(sec.extrinsics.rotation)) - 1) / 2, -1, 1)))
        assert ang < 1.0
        side = json.loads((tmp_path / f"{key}.residuals.json").read_text())
        assert side["method"] == "park" and set(side["methods"]) == set(cli_calibrate.METHODS)
    capsys.readouterr()


def test_cli_csv_poses_and_ros_camera_info(demo_dir, tmp_path):
    from harvest_servo.calibration.pose_file import read_poses

    entries = read_poses(demo_dir / "eye_in_hand" / "poses.yaml")
    csv_path = tmp_path / "poses.csv"
    csv_path.write_text(poses_csv([n for n, _ in entries], [p for _, p in entries]))
    info = tmp_path / "camera_info.yaml"
    info.write_text(yaml.safe_dump(CAM.to_camera_info()))
    out = tmp_path / "x.yaml"
    assert main(["calibrate", "hand-eye", "--images", str(demo_dir / "eye_in_hand"), "--poses", str(csv_path),
                 "--intrinsics", str(info), "--square-mm", "20", "--mode", "eye-in-hand", "--method", "tsai",
                 "--out", str(out)]) == 0
    assert _load_into_run_config(out).extrinsics.frame == "end_effector"


def _fails(argv, flag, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and flag in err, err
    return err


def test_cli_bad_input_names_the_flag(demo_dir, tmp_path, capsys):
    imgs = str(demo_dir / "intrinsics")
    out = str(tmp_path / "c.yaml")
    err = _fails(["calibrate", "intrinsics", "--images", imgs, "--board", "11x8", "--out", out], "--board", capsys)
    assert "0 of 12" in err
    _fails(["calibrate", "intrinsics", "--images", str(tmp_path / "none*.png"), "--out", out], "--images", capsys)
    _fails(["calibrate", "intrinsics", "--images", imgs, "--board", "9by6", "--out", out], "--board", capsys)
    _fails(["calibrate", "intrinsics", "--images", imgs, "--square-mm", "-3", "--out", out], "--square-mm", capsys)
    _fails(["calibrate", "intrinsics", "--images", imgs, "--out", str(tmp_path / "no" / "c.yaml")], "--out", capsys)
    cam = tmp_path / "cam.yaml"
    cam.write_text(yaml.safe_dump(cli_calibrate.camera_section_dict(CAM)))
    he = ["calibrate", "hand-eye", "--images", str(demo_dir / "eye_in_hand"), "--intrinsics", str(cam),
          "--square-mm", "20", "--mode", "eye-in-hand", "--out", out]
    bad = tmp_path / "bad.yaml"
    bad.write_text("poses: [{image: img_000.png, translation_m: [0, 0], quaternion_xyzw: [0, 0, 0, 1]}]")
    _fails([*he, "--poses", str(bad)], "--poses", capsys)
    bad.write_text("poses: [{image: other.png, translation_m: [0, 0, 0], quaternion_xyzw: [0, 0, 0, 1]}]")
    _fails([*he, "--poses", str(bad)], "--poses", capsys)
    _fails([*he, "--poses", str(tmp_path / "missing.yaml")], "--poses", capsys)
    poses = str(demo_dir / "eye_in_hand" / "poses.yaml")
    cam.write_text("intrinsics: {fx: -1}")
    _fails([*he, "--poses", poses], "--intrinsics", capsys)
    cam.write_text(yaml.safe_dump(cli_calibrate.camera_section_dict(PinholeCamera(300, 300, 100, 100, 200, 200))))
    _fails([*he, "--poses", poses], "--intrinsics", capsys)
    cam.write_text(yaml.safe_dump(cli_calibrate.camera_section_dict(CAM)))
    _fails([*he, "--poses", poses, "--board", "8x6"], "--board", capsys)
    _fails([*he, "--poses", poses, "--mode", "eye-on-hand"], "--mode", capsys)
    _fails([a for a in he if a not in ("--mode", "eye-in-hand")] + ["--poses", poses], "--mode", capsys)
    _fails(["calibrate", "intrinsics", "--images", imgs], "--out", capsys)
