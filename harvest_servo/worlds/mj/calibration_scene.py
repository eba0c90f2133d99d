"""Rendered calibration data with a known ground truth: a chessboard or a ChArUco board and a camera in MuJoCo.

The board (:class:`~harvest_servo.calibration.board.Chessboard`) is built from geometry, not a texture, so that its
corners are exact: a white plate (``+z`` side, 0.1 mm behind the printed face, with a white margin of one square)
and one thin black box per black square whose visible faces lie in the board plane ``z = 0`` (the board frame of
:mod:`harvest_servo.calibration.board`: the printed face looks along ``-z``). Lighting is a bright headlight with
strong ambient light, so that the squares are near-uniform whatever the board's tilt.

A :class:`~harvest_servo.calibration.board.CharucoBoard` is a texture (``board.generate_image``, 64 px per square
and a white margin of half a square, set as the ``MjsTexture``'s ``data``) on a thin box whose front face
is the board plane ``z = 0``; the texture's rows are stored bottom-up (OpenGL's order) so that the printed image is
seen unmirrored. Measured: rendered corners within 0.4 px of the projection (320 x 240 and 640 x 480 px).

Three sets (each a :class:`CalibrationSet`; images are ``(H, W, 3) uint8`` RGB, rendered ideal pinhole images
with 4x multisampling, see :mod:`harvest_servo.worlds.mj.render`):

* :func:`render_intrinsics_set`: a fixed camera with known intrinsics; the board at ``n`` seeded poses in front
  of it (distance, tilts of up to ``max_tilt_deg`` about both board axes, a turn about its normal; every printed
  square inside the image with a margin). Truth: the camera and each ``camera_T_board``.
* :func:`render_hand_eye_set` with ``EYE_IN_HAND``: a "flange" (a mocap body standing for the arm's last link)
  carries the camera at ``camera_in_flange``; the board is fixed at ``board_in_base``; the flange is moved to ``n``
  poses from which the camera sees the whole board. Truth: ``X = flange_T_camera`` and ``base_T_board``.
* the same with ``EYE_TO_HAND``: the camera fixed at ``camera_in_base``, the board on the flange at
  ``board_in_flange``. Truth: ``X = base_T_camera`` and ``flange_T_board``.

``flange_in_base[i]`` is the flange pose of image ``i`` (what a real arm's forward kinematics reports). Every
random draw comes from the ``numpy.random.Generator`` given. Units: m, rad (degrees where suffixed ``_deg``), px.
"""

from __future__ import annotations

# camera_model first: it sets MUJOCO_GL (default_mujoco_gl) before its `import mujoco`
from harvest_servo.worlds.mj.camera_model import add_camera, set_clip_planes

# isort: split
from dataclasses import dataclass

import mujoco
import numpy as np

from harvest_servo.calibration.board import ArucoDictionary, CharucoBoard, Chessboard
from harvest_servo.calibration.hand_eye import HandEyeMode
from harvest_servo.cameras.pinhole import PinholeCamera
from harvest_servo.errors import InvalidParameterError, require_range
from harvest_servo.geometry.se3 import SE3
from harvest_servo.geometry.so3 import rot_x, rot_y, rot_z
from harvest_servo.worlds.mj.render import CameraRenderer

#: A small camera for the rendered sets (fx != fy, principal point off the centre), 320 x 240 px.
DEMO_CAMERA = PinholeCamera(320.0, 318.0, 161.3, 118.6, 320, 240)
#: 9 x 6 inner corners (cols + rows odd: the orientation is unique), 20 mm squares.
DEMO_BOARD = Chessboard(9, 6, 0.020)
#: 7 x 5 squares of 30 mm, 18 mm markers of DICT_4X4_50 (24 inner corners, 17 markers; markers of 0.6 of the
#: square leave the corner refinement room: 22 mm markers doubled the corner error at 320 x 240 px).
DEMO_CHARUCO = CharucoBoard(7, 5, 0.030, 0.018, ArucoDictionary.DICT_4X4_50)
#: Eye-in-hand truth: the camera 60 mm ahead of the flange and off its axis, turned 90 deg about it and tilted 5 deg.
DEMO_CAMERA_IN_FLANGE = SE3(rot_z(np.pi / 2) @ rot_x(np.radians(5.0)), np.array([0.045, -0.020, 0.060]))
#: Eye-in-hand: the board flat on a table 0.5 m in front of the base, printed face up (its z points down).
DEMO_BOARD_IN_BASE = SE3(rot_x(np.pi) @ rot_z(0.3), np.array([0.50, 0.05, 0.02]))
#: Eye-to-hand truth: a fixed camera 1 m up, looking down and back towards the base at 30 deg from vertical.
DEMO_CAMERA_IN_BASE = SE3(rot_z(-np.pi / 2) @ rot_x(np.pi) @ rot_x(np.radians(-30.0)), np.array([0.45, 0.0, 0.85]))
#: Eye-to-hand: the board on the flange, 30 mm ahead of it and off-centre, its printed face looking along the flange
#: z (so the board's own z points back at the flange), turned 15 deg about it.
DEMO_BOARD_IN_FLANGE = SE3(rot_x(np.pi) @ rot_z(np.radians(15.0)), np.array([-0.08, -0.05, 0.030]))

_BLACK = (0.04, 0.04, 0.04, 1.0)
_WHITE = (0.96, 0.96, 0.96, 1.0)
_FACE_GAP_M = 1e-4  # the plate's face sits this far behind the black squares' faces
_PLATE_M = 3e-3
_TEX_PX_PER_SQUARE = 64


@dataclass(frozen=True)
class CalibrationSet:
    """Rendered images and their ground truth (see the module docstring for the frames)."""

    images: tuple[np.ndarray, ...]
    camera: PinholeCamera
    board: Chessboard | CharucoBoard
    board_in_camera: tuple[SE3, ...]
    mode: HandEyeMode | None = None
    flange_in_base: tuple[SE3, ...] = ()
    hand_eye: SE3 | None = None  # flange_T_camera (eye-in-hand) or base_T_camera (eye-to-hand)
    target: SE3 | None = None  # base_T_board (eye-in-hand) or flange_T_board (eye-to-hand)


def _quat(R: np.ndarray) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, float).ravel())
    return q


def _add_charuco(spec: mujoco.MjSpec, body: mujoco.MjsBody, board: CharucoBoard, name: str) -> None:
    px = _TEX_PX_PER_SQUARE
    img = board.generate_image(px, px // 2)
    h, w = img.shape
    rgb = np.ascontiguousarray(np.repeat(img[::-1, :, None], 3, axis=2))  # bottom-up rows (OpenGL's)
    tex = spec.add_texture(name=f"{name}_tex", type=mujoco.mjtTexture.mjTEXTURE_2D, width=w, height=h, nchannel=3)
    tex.data = rgb.tobytes()
    mat = spec.add_material(name=f"{name}_mat", specular=0.0, shininess=0.0, reflectance=0.0)
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = f"{name}_tex"
    s = float(board.square_size_m)
    half = [w / px * s / 2, h / px * s / 2, _PLATE_M / 2]
    body.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=half, material=f"{name}_mat", rgba=[1.0, 1.0, 1.0, 1.0],
                  pos=[board.squares_x * s / 2, board.squares_y * s / 2, _PLATE_M / 2])


def _add_board(spec: mujoco.MjSpec, parent: mujoco.MjsBody, board: Chessboard | CharucoBoard, pose: SE3,
               name: str = "board") -> mujoco.MjsBody:
    body = parent.add_body(name=name, pos=pose.t, quat=_quat(pose.R))
    if isinstance(board, CharucoBoard):
        _add_charuco(spec, body, board, name)
        return body
    s = float(board.square_size_m)
    x0, y0, x1, y1 = -2 * s, -2 * s, (board.cols + 1) * s, (board.rows + 1) * s  # one white square of margin
    body.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[(x1 - x0) / 2, (y1 - y0) / 2, _PLATE_M / 2],
                  pos=[(x0 + x1) / 2, (y0 + y1) / 2, _FACE_GAP_M + _PLATE_M / 2], rgba=_WHITE)
    for cx, cy in board.black_squares():
        body.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[s / 2, s / 2, _FACE_GAP_M / 2],
                      pos=[cx, cy, _FACE_GAP_M / 2], rgba=_BLACK)
    return body


def _spec(camera: PinholeCamera) -> mujoco.MjSpec:
    spec = mujoco.MjSpec()
    hl = spec.visual.headlight
    hl.ambient = [0.65, 0.65, 0.65]
    hl.diffuse = [0.35, 0.35, 0.35]
    hl.specular = [0.0, 0.0, 0.0]
    g = spec.visual.global_
    g.offwidth = max(int(g.offwidth), camera.width)
    g.offheight = max(int(g.offheight), camera.height)
    return spec


def _in_view(camera: PinholeCamera, board: Chessboard | CharucoBoard, cam_T_board: SE3, margin_px: float) -> bool:
    s = float(board.square_size_m)
    pts = cam_T_board.apply(board.outline(margin_m=0.5 * s))
    if np.any(pts[:, 2] <= 0.05):
        return False
    u = camera.fx * pts[:, 0] / pts[:, 2] + camera.u0
    v = camera.fy * pts[:, 1] / pts[:, 2] + camera.v0
    return bool(np.all((u >= margin_px) & (u <= camera.width - 1 - margin_px) & (v >= margin_px)
                       & (v <= camera.height - 1 - margin_px)))


def sample_board_poses(camera: PinholeCamera, board: Chessboard | CharucoBoard, n: int, rng: np.random.Generator, *,
                       distance_m: tuple[float, float] = (0.22, 0.40), max_tilt_deg: float = 45.0,
                       max_turn_deg: float = 25.0, margin_px: float = 6.0) -> list[SE3]:
    """``n`` poses ``camera_T_board`` with the printed face towards the camera (board ``z`` away from it), tilted
    by up to ``max_tilt_deg`` about the board's x and y axes and turned by up to ``max_turn_deg`` about its normal,
    the board's centre at ``distance_m`` along the optical axis and every square (plus half a square) inside the
    image by ``margin_px``. Rejection sampling from ``rng``."""
    if not isinstance(rng, np.random.Generator):
        raise InvalidParameterError("rng must be a numpy.random.Generator (numpy.random.default_rng(seed))")
    require_range("n", n, 1, 10_000)
    lo, hi = (float(x) for x in distance_m)
    require_range("distance_m[0]", lo, 0.05, 100.0)
    require_range("distance_m[1]", hi, lo, 100.0)
    require_range("max_tilt_deg", max_tilt_deg, 0.0, 70.0)
    centre = board.centre
    out: list[SE3] = []
    tries = 0
    while len(out) < int(n):
        tries += 1
        if tries > 2000 * int(n):
            raise InvalidParameterError(f"the {board.label} does not fit the {camera.width}x{camera.height} image at "
                                        f"distance_m = {distance_m}; use a farther distance or a smaller board")
        a, b = np.radians(rng.uniform(-max_tilt_deg, max_tilt_deg, 2))
        c = np.radians(rng.uniform(-max_turn_deg, max_turn_deg))
        R = rot_x(a) @ rot_y(b) @ rot_z(c)
        z = rng.uniform(lo, hi)
        uv = rng.uniform([0.3, 0.3], [0.7, 0.7]) * [camera.width, camera.height]
        p = np.array([(uv[0] - camera.u0) / camera.fx * z, (uv[1] - camera.v0) / camera.fy * z, z])
        pose = SE3(R, p - R @ centre)
        if _in_view(camera, board, pose, margin_px):
            out.append(pose)
    return out


def _render(model: mujoco.MjModel, data: mujoco.MjData, set_pose, poses: list[SE3]) -> tuple[np.ndarray, ...]:
    set_clip_planes(model, 0.02, 10.0)
    images = []
    with CameraRenderer(model, "calib_camera", antialias=True) as r:
        for pose in poses:
            set_pose(pose)
            mujoco.mj_forward(model, data)
            images.append(r.rgb(data).copy())
    return tuple(images)


def render_intrinsics_set(n: int, rng: np.random.Generator, camera: PinholeCamera = DEMO_CAMERA,
                          board: Chessboard | CharucoBoard = DEMO_BOARD, **pose_kwargs: object) -> CalibrationSet:
    """The board at ``n`` seeded poses in front of a fixed camera (the world frame is the optical frame)."""
    spec = _spec(camera)
    add_camera(spec, "calib_camera", camera, SE3.identity())
    mocap = spec.worldbody.add_body(name="board_mocap", mocap=True)
    _add_board(spec, mocap, board, SE3.identity())
    model = spec.compile()
    data = mujoco.MjData(model)
    poses = sample_board_poses(camera, board, n, rng, **pose_kwargs)  # type: ignore[arg-type]

    def set_pose(p: SE3) -> None:
        data.mocap_pos[0] = p.t
        data.mocap_quat[0] = _quat(p.R)

    return CalibrationSet(_render(model, data, set_pose, poses), camera, board, tuple(poses))


def render_hand_eye_set(mode: HandEyeMode, n: int, rng: np.random.Generator, camera: PinholeCamera = DEMO_CAMERA,
                        board: Chessboard | CharucoBoard = DEMO_BOARD, *, camera_in_flange: SE3 = DEMO_CAMERA_IN_FLANGE,
                        board_in_base: SE3 = DEMO_BOARD_IN_BASE, camera_in_base: SE3 = DEMO_CAMERA_IN_BASE,
                        board_in_flange: SE3 = DEMO_BOARD_IN_FLANGE, **pose_kwargs: object) -> CalibrationSet:
    """Eye-in-hand or eye-to-hand images with the flange poses and the true transforms (module docstring)."""
    if not isinstance(mode, HandEyeMode):
        raise InvalidParameterError(f"mode = {mode!r} must be a HandEyeMode")
    spec = _spec(camera)
    flange = spec.worldbody.add_body(name="flange", mocap=True)
    flange.add_geom(type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[0.03, 0.005], rgba=[0.5, 0.5, 0.55, 1.0],
                    contype=0, conaffinity=0)  # the flange itself (seen by nobody: behind the camera / board)
    if mode is HandEyeMode.EYE_IN_HAND:
        X, T = camera_in_flange, board_in_base
        add_camera(flange, "calib_camera", camera, X)
        _add_board(spec, spec.worldbody, board, T)
    else:
        X, T = camera_in_base, board_in_flange
        add_camera(spec.worldbody, "calib_camera", camera, X)
        _add_board(spec, flange, board, T)
    model = spec.compile()
    data = mujoco.MjData(model)
    cam_T_board = sample_board_poses(camera, board, n, rng, **pose_kwargs)  # type: ignore[arg-type]
    if mode is HandEyeMode.EYE_IN_HAND:  # base_T_board = F X C  ->  F = T C^-1 X^-1
        flanges = [T @ c.inverse() @ X.inverse() for c in cam_T_board]
    else:  # flange_T_board = F^-1 X C  ->  F = X C T^-1
        flanges = [X @ c @ T.inverse() for c in cam_T_board]

    def set_pose(f: SE3) -> None:
        data.mocap_pos[0] = f.t
        data.mocap_quat[0] = _quat(f.R)

    images = _render(model, data, set_pose, flanges)
    return CalibrationSet(images, camera, board, tuple(cam_T_board), mode, tuple(flanges), X, T)


__all__ = ["DEMO_BOARD", "DEMO_BOARD_IN_BASE", "DEMO_BOARD_IN_FLANGE", "DEMO_CAMERA", "DEMO_CAMERA_IN_BASE",
           "DEMO_CAMERA_IN_FLANGE", "DEMO_CHARUCO", "CalibrationSet", "render_hand_eye_set", "render_intrinsics_set",
           "sample_board_poses"]
