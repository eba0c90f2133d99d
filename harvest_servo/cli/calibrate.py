"""``harvest-servo calibrate intrinsics | hand-eye | render-demo``: calibrate a real robot's cameras.

* ``calibrate intrinsics --images DIR_OR_GLOB --board 9x6 --square-mm 25 --out camera.yaml [--rate-hz 30]
  [--free-k3]``, or with a ChArUco board ``--board charuco:7x5 --square-mm 30 --marker-mm 18 [--dictionary
  4x4_50]`` (squares, not inner corners; a partly occluded or cropped board is used with the corners it shows):
  the board's corners in every image, ``cv2.calibrateCamera``
  (:mod:`harvest_servo.calibration.intrinsics`); writes the configuration's camera section (``cameras.<name>`` of
  a run configuration: intrinsics, distortion, identity extrinsics) with the residuals as comments, and
  ``camera.residuals.json`` (overall and per-image RMS reprojection error, px).
* ``calibrate hand-eye --images DIR_OR_GLOB --poses poses.yaml|poses.csv --intrinsics camera.yaml --board 9x6
  --square-mm 25 --mode eye-in-hand|eye-to-hand [--method park] --out extrinsics.yaml``: the board's pose in each
  image (``solvePnP``), then ``A X = X B`` (:mod:`harvest_servo.calibration.hand_eye`); writes the camera section
  with its extrinsics (``frame: end_effector`` for eye-in-hand, ``base`` for eye-to-hand; rotation rows and
  translation in mm) and ``extrinsics.residuals.json`` (the residuals of every method, the chosen one first).
* ``calibrate render-demo --out DIR [--images 15] [--seed 0] [--board charuco:7x5 --square-mm 30 --marker-mm 18]``:
  a seeded set (the 9x6 chessboard of 20 mm squares by default) rendered in MuJoCo with a known
  ground truth (``DIR/intrinsics/``, ``DIR/eye_in_hand/``, ``DIR/eye_to_hand/``: images + ``poses.yaml``;
  ``DIR/ground_truth.json``; ``DIR/README.md`` with the commands that calibrate it).

The recording format (a directory of images + a poses file) is described in ``docs/calibration.md`` and
:mod:`harvest_servo.calibration.pose_file`. Bad input (no image, the board found in too few images, a malformed
poses file) exits 2 with one line naming the flag.
"""

from __future__ import annotations

import argparse
import glob
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from harvest_servo.cli.inputs import CliInputError, add_number, add_out, add_seed, staged_output
from harvest_servo.errors import HarvestServoError, InvalidParameterError

_IMAGE = {".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff"}


# --- inputs ----------------------------------------------------------------------------------------------------------
def image_files(spec: str, flag: str = "--images") -> list[Path]:
    """A directory (its images, sorted by name) or a glob pattern; none found is bad input naming ``flag``."""
    p = Path(spec).expanduser()
    if p.is_dir():
        files = sorted(q for q in p.iterdir() if q.is_file() and q.suffix.lower() in _IMAGE)
    elif p.is_file():
        files = [p]
    else:
        files = sorted(Path(f) for f in glob.glob(str(p)) if Path(f).suffix.lower() in _IMAGE)
    if not files:
        raise CliInputError(f"argument {flag}: {spec!r} matches no image ({', '.join(sorted(_IMAGE))}); give a "
                            "directory of images or a glob such as 'calib/*.png'")
    return files


def _read_image(path: Path, flag: str) -> np.ndarray:
    import cv2

    img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise CliInputError(f"argument {flag}: {path} cannot be read as an image")
    return img


def _board(ns: argparse.Namespace) -> Any:
    from harvest_servo.calibration.board import parse_board

    charuco = str(ns.board).strip().lower().startswith("charuco:")
    if charuco and getattr(ns, "marker_mm", None) is None:
        raise CliInputError(f"argument --marker-mm: required with --board {ns.board} (the ArUco marker's side, "
                            f"less than --square-mm {ns.square_mm:g})")
    if charuco and ns.marker_mm >= ns.square_mm:
        raise CliInputError(f"argument --marker-mm: {ns.marker_mm:g} must be less than --square-mm {ns.square_mm:g}")
    try:
        return parse_board(ns.board, ns.square_mm, getattr(ns, "marker_mm", None), getattr(ns, "dictionary", "4x4_50"))
    except InvalidParameterError as exc:
        raise CliInputError(f"argument --board: {exc}") from None


def _board_json(board: Any) -> dict[str, Any]:
    from harvest_servo.calibration.board import CharucoBoard

    if isinstance(board, CharucoBoard):
        return {"type": "charuco", "squares_x": board.squares_x, "squares_y": board.squares_y,
                "square_mm": _r(board.square_size_m * 1000, 4), "marker_mm": _r(board.marker_size_m * 1000, 4),
                "dictionary": board.dictionary.value}
    return {"type": "chessboard", "cols": board.cols, "rows": board.rows,
            "square_mm": _r(board.square_size_m * 1000, 4)}


def _board_flags(board: Any) -> str:
    from harvest_servo.calibration.board import CharucoBoard

    if isinstance(board, CharucoBoard):
        return (f"--board charuco:{board.squares_x}x{board.squares_y} --square-mm {board.square_size_m * 1000:g} "
                f"--marker-mm {board.marker_size_m * 1000:g} --dictionary {board.dictionary.value}")
    return f"--board {board.cols}x{board.rows} --square-mm {board.square_size_m * 1000:g}"


def _out_file(text: str) -> Path:
    """argparse ``type=`` of ``--out FILE.yaml``: a file whose directory exists and is writable."""
    p = Path(text).expanduser()
    if not text.strip() or p.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r} must be a file path such as camera.yaml, not a directory")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise argparse.ArgumentTypeError(f"{text}: the directory {parent} does not exist")
    return p


def camera_from_file(path: str, flag: str = "--intrinsics") -> Any:
    """A :class:`PinholeCamera` from a camera section (what ``calibrate intrinsics`` writes), a ROS
    ``sensor_msgs/CameraInfo`` dump (``K``, ``D``, ``width``, ``height``) or a ROS ``camera_calibration`` YAML
    (``camera_matrix``, ``distortion_coefficients``, ``image_width``, ``image_height``)."""
    from harvest_servo.cameras.pinhole import PinholeCamera
    from harvest_servo.config.schema import CameraSection

    p = Path(path)
    if not p.is_file():
        raise CliInputError(f"argument {flag}: {path!r} is not a readable file")
    try:
        data = yaml.safe_load(p.read_text())
    except yaml.YAMLError:
        raise CliInputError(f"argument {flag}: {path} is not valid YAML") from None
    if not isinstance(data, dict):
        raise CliInputError(f"argument {flag}: {path} must hold a mapping (a camera section)")
    try:
        if "camera_matrix" in data:
            K = np.asarray(data["camera_matrix"]["data"], float).reshape(3, 3)
            D = np.asarray(data.get("distortion_coefficients", {}).get("data", []), float)
            return PinholeCamera.from_opencv(K, D if D.size else None,
                                             (int(data["image_width"]), int(data["image_height"])))
        if "K" in data or "k" in data:
            return PinholeCamera.from_camera_info(data)
        sec = CameraSection.model_validate(data)
    except (HarvestServoError, KeyError, TypeError, ValueError) as exc:
        raise CliInputError(f"argument {flag}: {path} is not a camera section ({' '.join(str(exc).split())[:300]})"
                            ) from None
    i, d = sec.intrinsics, sec.distortion
    return PinholeCamera(i.fx, i.fy, i.cx, i.cy, i.width, i.height, (d.k1, d.k2, d.p1, d.p2, d.k3))


# --- outputs ---------------------------------------------------------------------------------------------------------
def _r(x: float, nd: int = 6) -> float:
    return round(float(x), nd)


def camera_section_dict(camera: Any, *, extrinsics: Any = None, frame: str = "base", rate_hz: float = 30.0,
                        latency_ms: float = 0.0) -> dict[str, Any]:
    """The camera section (validated by :class:`~harvest_servo.config.schema.CameraSection`) as plain data; the
    extrinsics ``x_parent = R x_camera + t`` with ``t`` in mm."""
    from harvest_servo.config.schema import CameraSection

    R = np.eye(3) if extrinsics is None else np.asarray(extrinsics.R, float)
    t = np.zeros(3) if extrinsics is None else np.asarray(extrinsics.t, float)
    k1, k2, p1, p2, k3 = camera.distortion
    data = {"intrinsics": {"fx": _r(camera.fx), "fy": _r(camera.fy), "cx": _r(camera.u0), "cy": _r(camera.v0),
                           "width": int(camera.width), "height": int(camera.height)},
            "distortion": {"k1": _r(k1, 9), "k2": _r(k2, 9), "p1": _r(p1, 9), "p2": _r(p2, 9), "k3": _r(k3, 9)},
            "extrinsics": {"rotation": [[_r(x, 9) for x in row] for row in R],
                           "translation_mm": [_r(1000.0 * x, 4) for x in t], "frame": frame},
            "rate_hz": float(rate_hz), "latency_ms": float(latency_ms), "pixel_noise_px": 0.0}
    return CameraSection.model_validate(data).model_dump(mode="json")


def section_yaml(section: dict[str, Any], comments: list[str]) -> str:
    body = yaml.safe_dump(section, sort_keys=False, default_flow_style=None, width=120)
    return "".join(f"# {c}\n" for c in comments) + body


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(float(x)) else None


def _sidecar(out: Path) -> Path:
    return out.with_name(out.stem + ".residuals.json")


def _write(out: Path, text: str, residuals: dict[str, Any]) -> None:
    try:
        out.write_text(text)
        _sidecar(out).write_text(json.dumps(residuals, indent=2, allow_nan=False) + "\n")
    except OSError as exc:
        raise CliInputError(f"argument --out: {out} cannot be written ({exc.strerror or exc})") from None


# --- commands --------------------------------------------------------------------------------------------------------
def require(ns: argparse.Namespace, *flags: str) -> None:
    """Options this command needs (checked after parsing, so that each refusal names its flag): exit 2 naming the
    first one missing."""
    for flag in flags:
        if getattr(ns, flag.lstrip("-").replace("-", "_"), None) is None:
            raise CliInputError(f"argument {flag}: this option is required (see --help)")


def _detect_all(files: list[Path], board: Any) -> tuple[list[Any], tuple[int, int]]:
    from harvest_servo.calibration.charuco import detect_board

    corners, size = [], None
    for f in files:
        img = _read_image(f, "--images")
        s = (int(img.shape[1]), int(img.shape[0]))
        if size is None:
            size = s
        elif s != size:
            raise CliInputError(f"argument --images: {f.name} is {s[0]}x{s[1]} px, the first image "
                                f"{size[0]}x{size[1]} px; every image must come from one camera at one size")
        corners.append(detect_board(img, board))
    assert size is not None
    return corners, size


def _board_error(exc: Exception, board: Any) -> CliInputError:
    return CliInputError(f"argument --board: {exc} (the board is a {board.label})")


def _intrinsics(ns: argparse.Namespace) -> int:
    from harvest_servo.calibration.errors import CalibrationDataError
    from harvest_servo.calibration.intrinsics import calibrate_intrinsics

    require(ns, "--images", "--out")
    board = _board(ns)
    files = image_files(ns.images)
    corners, size = _detect_all(files, board)
    try:
        res = calibrate_intrinsics(corners, board, size, fix_k3=not ns.free_k3)
    except CalibrationDataError as exc:
        raise _board_error(exc, board) from None
    cam = res.camera
    per = {files[i].name: _r(e, 4) for i, e in zip(res.used, res.per_image_rms_px, strict=True)}
    missing = [files[i].name for i in range(len(files)) if i not in res.used]
    npts = {files[i].name: n for i, n in zip(res.used, res.points_per_image, strict=True)}
    residuals = {"kind": "intrinsics", "board": _board_json(board), "images": len(files), "used": len(res.used),
                 "board_not_found": missing,
                 "rms_px": _finite(res.rms_px), "per_image_rms_px": per, "corners_per_image": npts,
                 "std_px": dict(zip(("fx", "fy", "cx", "cy"), (_finite(s) for s in res.std_px), strict=True)),
                 "fix_k3": not ns.free_k3}
    section = camera_section_dict(cam, rate_hz=ns.rate_hz)
    worst = max(per.items(), key=lambda kv: kv[1])
    comments = [f"harvest-servo calibrate intrinsics: {board.label}, found in {len(res.used)} of {len(files)} "
                f"images ({sum(res.points_per_image)} corners)",
                f"RMS reprojection error {res.rms_px:.4f} px (worst image {worst[0]}: {worst[1]:.4f} px); "
                f"std fx {res.std_px[0]:.3f} fy {res.std_px[1]:.3f} cx {res.std_px[2]:.3f} cy {res.std_px[3]:.3f} px",
                f"residuals per image: {_sidecar(ns.out).name}; use as cameras.<name> of a run configuration"]
    _write(ns.out, section_yaml(section, comments), residuals)
    print(f"fx {cam.fx:.3f} fy {cam.fy:.3f} cx {cam.u0:.3f} cy {cam.v0:.3f} px, distortion "
          f"{' '.join(f'{x:.5f}' for x in cam.distortion)}; RMS {res.rms_px:.4f} px over {len(res.used)} of "
          f"{len(files)} images; wrote {ns.out} and {_sidecar(ns.out).name}")
    return 0


def _match_poses(ns: argparse.Namespace) -> tuple[list[Path], list[Any]]:
    from harvest_servo.calibration.pose_file import read_poses

    pp = Path(ns.poses)
    if not pp.is_file():
        raise CliInputError(f"argument --poses: {ns.poses!r} is not a readable file")
    try:
        entries = read_poses(pp)
    except (InvalidParameterError, OSError, UnicodeDecodeError) as exc:
        raise CliInputError(f"argument --poses: {exc}") from None
    files = image_files(ns.images)
    by_name = {f.name: f for f in files}
    paired, poses, missing = [], [], []
    for name, pose in entries:
        f = by_name.get(Path(name).name)
        if f is None:
            missing.append(name)
        else:
            paired.append(f)
            poses.append(pose)
    if missing:
        raise CliInputError(f"argument --poses: {len(missing)} of {len(entries)} poses name images not in "
                            f"--images ({', '.join(missing[:3])}{', ...' if len(missing) > 3 else ''})")
    return paired, poses


def _hand_eye(ns: argparse.Namespace) -> int:
    from harvest_servo.calibration.errors import CalibrationDataError
    from harvest_servo.calibration.hand_eye import HandEyeMethod, HandEyeMode, solve_hand_eye, target_poses

    require(ns, "--images", "--poses", "--intrinsics", "--mode", "--out")
    board = _board(ns)
    camera = camera_from_file(ns.intrinsics)
    if not board.orientation_unique:
        raise CliInputError(f"argument --board: {board.cols}x{board.rows} looks the same turned by 180 deg "
                            "(cols + rows even), so its pose is ambiguous; use a board with cols + rows odd (9x6)")
    files, flanges = _match_poses(ns)
    first = _read_image(files[0], "--images")
    if (first.shape[1], first.shape[0]) != (camera.width, camera.height):
        raise CliInputError(f"argument --intrinsics: the camera is {camera.width}x{camera.height} px, the images "
                            f"{first.shape[1]}x{first.shape[0]} px")
    corners, _ = _detect_all(files, board)
    C = target_poses(corners, board, camera)
    mode = HandEyeMode(ns.mode)
    chosen = HandEyeMethod(ns.method)
    results = {}
    for m in [chosen, *[m for m in HandEyeMethod if m is not chosen]]:
        try:
            results[m] = solve_hand_eye(flanges, C, mode, m)
        except CalibrationDataError as exc:
            if m is chosen:
                raise _board_error(exc, board) from None
        except Exception:  # another method failing on this data must not stop the chosen one
            if m is chosen:
                raise
    res = results[chosen]
    frame = "end_effector" if mode is HandEyeMode.EYE_IN_HAND else "base"
    section = camera_section_dict(camera, extrinsics=res.transform, frame=frame, rate_hz=ns.rate_hz)
    what = "flange_T_camera" if mode is HandEyeMode.EYE_IN_HAND else "base_T_camera"
    target = "base_T_target" if mode is HandEyeMode.EYE_IN_HAND else "flange_T_target"

    def rec(r: Any) -> dict[str, Any]:
        return {"rotation_rms_deg": _finite(r.rotation_rms_deg), "rotation_max_deg": _finite(r.rotation_max_deg),
                "translation_rms_mm": _finite(r.translation_rms_mm),
                "translation_max_mm": _finite(r.translation_max_mm),
                "target_spread_deg": _finite(r.target_spread_deg), "target_spread_mm": _finite(r.target_spread_mm),
                what: {"rotation": [[_r(x, 9) for x in row] for row in r.transform.R],
                       "translation_mm": [_r(1000 * x, 4) for x in r.transform.t]},
                target: {"rotation": [[_r(x, 9) for x in row] for row in r.target.R],
                         "translation_mm": [_r(1000 * x, 4) for x in r.target.t]}}

    residuals = {"kind": "hand-eye", "mode": mode.value, "method": chosen.value, "board": _board_json(board),
                 "images": len(files),
                 "used": res.n_poses, "pairs": res.n_pairs,
                 "board_not_found": [f.name for f, c in zip(files, C, strict=True) if c is None],
                 "methods": {m.value: rec(r) for m, r in results.items()}}
    comments = [f"harvest-servo calibrate hand-eye --mode {mode.value} --method {chosen.value}: {res.n_poses} of "
                f"{len(files)} poses, {res.n_pairs} pairs; extrinsics = {what}",
                f"A X = X B residuals: rotation RMS {res.rotation_rms_deg:.4f} deg (max {res.rotation_max_deg:.4f}), "
                f"translation RMS {res.translation_rms_mm:.3f} mm (max {res.translation_max_mm:.3f}); "
                f"{target} spread {res.target_spread_deg:.4f} deg, {res.target_spread_mm:.3f} mm",
                f"every method's residuals: {_sidecar(ns.out).name}"]
    _write(ns.out, section_yaml(section, comments), residuals)
    t = res.transform.t * 1000
    print(f"{what}: translation [{t[0]:.2f}, {t[1]:.2f}, {t[2]:.2f}] mm; residuals rotation RMS "
          f"{res.rotation_rms_deg:.4f} deg, translation RMS {res.translation_rms_mm:.3f} mm over {res.n_pairs} pairs "
          f"({res.n_poses} of {len(files)} poses); wrote {ns.out} and {_sidecar(ns.out).name}")
    return 0


def _pose_json(p: Any) -> dict[str, Any]:
    return {"rotation": [[_r(x, 12) for x in row] for row in p.R], "translation_m": [_r(x, 12) for x in p.t]}


def _render_demo(ns: argparse.Namespace) -> int:
    import cv2

    from harvest_servo.calibration.hand_eye import HandEyeMode
    from harvest_servo.calibration.pose_file import poses_yaml
    from harvest_servo.worlds.mj.calibration_scene import (
        DEMO_BOARD,
        DEMO_CHARUCO,
        render_hand_eye_set,
        render_intrinsics_set,
    )

    if ns.board is None:
        board = DEMO_BOARD
    else:
        charuco = str(ns.board).strip().lower().startswith("charuco:")
        demo = DEMO_CHARUCO if charuco else DEMO_BOARD
        if ns.square_mm is None:
            ns.square_mm = demo.square_size_m * 1000
        if charuco and ns.marker_mm is None:
            ns.marker_mm = 0.6 * ns.square_mm
        board = _board(ns)
    n, seed = int(ns.images), int(ns.seed)
    with staged_output("--out", ns.out) as tmp:
        rng = np.random.default_rng(seed)
        try:
            sets = {"intrinsics": render_intrinsics_set(n, rng, board=board),
                    "eye_in_hand": render_hand_eye_set(HandEyeMode.EYE_IN_HAND, n, rng, board=board),
                    "eye_to_hand": render_hand_eye_set(HandEyeMode.EYE_TO_HAND, n, rng, board=board)}
        except InvalidParameterError as exc:  # the board does not fit the demo camera's image
            raise CliInputError(f"argument --board: {exc}") from None
        truth: dict[str, Any] = {"seed": seed, "images_per_set": n}
        for key, s in sets.items():
            d = tmp / key
            d.mkdir()
            names = [f"img_{i:03d}.png" for i in range(len(s.images))]
            for name, img in zip(names, s.images, strict=True):
                cv2.imwrite(str(d / name), np.ascontiguousarray(img[..., ::-1]))
            if s.mode is not None:
                (d / "poses.yaml").write_text(poses_yaml(names, s.flange_in_base))
                truth[key] = {"hand_eye": _pose_json(s.hand_eye), "target": _pose_json(s.target),
                              "hand_eye_is": "flange_T_camera" if s.mode is HandEyeMode.EYE_IN_HAND
                              else "base_T_camera",
                              "target_is": "base_T_board" if s.mode is HandEyeMode.EYE_IN_HAND else "flange_T_board"}
        s0 = sets["intrinsics"]
        cam, b = s0.camera, s0.board
        truth["camera"] = {"fx": cam.fx, "fy": cam.fy, "cx": cam.u0, "cy": cam.v0, "width": cam.width,
                           "height": cam.height}
        truth["board"] = _board_json(b)
        (tmp / "camera_truth.yaml").write_text(section_yaml(camera_section_dict(cam), ["the rendering camera (truth)"]))
        text = json.dumps(truth, indent=2, allow_nan=False) + "\n"
        (tmp / "ground_truth.json").write_text(text)
        (tmp / "metrics.json").write_text(text)
        bd = _board_flags(b)
        (tmp / "README.md").write_text(
            f"# Rendered calibration set (seed {seed}, {n} images per set)\n\n"
            "Ground truth in `ground_truth.json` (poses `x_parent = R x_child + t`, m). Try:\n\n```sh\n"
            f"harvest-servo calibrate intrinsics --images intrinsics {bd} --out camera.yaml\n"
            f"harvest-servo calibrate hand-eye --images eye_in_hand --poses eye_in_hand/poses.yaml "
            f"--intrinsics camera.yaml {bd} --mode eye-in-hand --out eye_in_hand.yaml\n"
            f"harvest-servo calibrate hand-eye --images eye_to_hand --poses eye_to_hand/poses.yaml "
            f"--intrinsics camera.yaml {bd} --mode eye-to-hand --out eye_to_hand.yaml\n```\n")
    print(f"rendered {n} images per set (intrinsics, eye_in_hand, eye_to_hand) to {ns.out}/; see its README.md")
    return 0


def _common(p: argparse.ArgumentParser, out_help: str) -> None:
    p.add_argument("--images", metavar="DIR_OR_GLOB",
                   help="required: a directory of images (PNG, JPEG, ...) or a glob pattern such as 'calib/*.png'")
    _board_args(p, default_board="9x6", default_square_mm=25.0)
    p.add_argument("--out", type=_out_file, metavar="FILE.yaml", help=f"required: {out_help}")
    add_number(p, "--rate-hz", lo=0.0, hi=1e5, lo_open=True, default=30.0, unit="Hz",
               help="the camera's frame rate written into the section")


#: ``ArucoDictionary`` values (tests/test_charuco.py checks them against the enum)
DICTIONARIES = tuple(f"{b}x{b}_{n}" for b in (4, 5, 6, 7) for n in (50, 100, 250, 1000))


def _board_args(p: argparse.ArgumentParser, *, default_board: str | None, default_square_mm: float | None) -> None:
    p.add_argument("--board", default=default_board, metavar="COLSxROWS|charuco:SXxSY",
                   help="a chessboard's inner corners (not squares), e.g. 9x6 for a board of 10 x 7 squares; or a "
                        "ChArUco board's squares, e.g. charuco:7x5 (needs --marker-mm)")
    add_number(p, "--square-mm", lo=0.0, hi=1000.0, lo_open=True, default=default_square_mm, unit="mm",
               help="the side of one square")
    add_number(p, "--marker-mm", lo=0.0, hi=1000.0, lo_open=True, default=None, unit="mm",
               help="ChArUco only: the side of one ArUco marker (less than --square-mm)")
    p.add_argument("--dictionary", default="4x4_50", choices=DICTIONARIES,
                   help="ChArUco only: the ArUco dictionary the markers come from (OpenCV's DICT_4X4_50, ...)")


#: ``HandEyeMode`` / ``HandEyeMethod`` values (spelled out so that building the parser does not import OpenCV;
#: tests/test_calibration.py checks them against the enums)
MODES = ("eye-in-hand", "eye-to-hand")
METHODS = ("tsai", "park", "horaud", "andreff", "daniilidis", "shah", "li")


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser("calibrate", help="camera intrinsics and hand-eye extrinsics from board images",
                       description=__doc__)
    ps = p.add_subparsers(dest="calibrate_command", metavar="{intrinsics,hand-eye,render-demo}", required=True)
    i = ps.add_parser("intrinsics", help="intrinsics and distortion from chessboard images", description=__doc__)
    _common(i, "the camera section (YAML); the residuals go to FILE.residuals.json beside it")
    i.add_argument("--free-k3", action="store_true", help="also estimate k3 (held at 0 by default)")
    i.set_defaults(func=_intrinsics)
    h = ps.add_parser("hand-eye", help="the camera's pose on the arm or in the base from arm poses and images",
                      description=__doc__)
    _common(h, "the camera section with its extrinsics (YAML); residuals to FILE.residuals.json")
    h.add_argument("--poses", metavar="FILE",
                   help="required: the flange pose in the base frame per image (YAML or .csv; see docs/calibration.md)")
    h.add_argument("--intrinsics", metavar="FILE",
                   help="required: the camera's intrinsics: a camera section (calibrate intrinsics) or a ROS "
                        "CameraInfo YAML")
    h.add_argument("--mode", choices=MODES,
                   help="required: eye-in-hand: the camera on the flange, the board fixed; eye-to-hand: the reverse")
    h.add_argument("--method", default="park", choices=METHODS,
                   help="OpenCV's solver (the others are reported in the residuals file)")
    h.set_defaults(func=_hand_eye)
    d = ps.add_parser("render-demo", help="render a seeded calibration set with ground truth in MuJoCo",
                      description=__doc__)
    add_out(d, what="rendered images, poses files and ground truth")
    add_number(d, "--images", lo=4, hi=200, integer=True, default=15, help="images per set")
    add_seed(d)
    _board_args(d, default_board=None, default_square_mm=None)
    d.set_defaults(func=_render_demo)
    return p


__all__ = ["DICTIONARIES", "METHODS", "MODES", "add_parser", "camera_from_file", "camera_section_dict", "image_files",
           "require", "section_yaml"]
