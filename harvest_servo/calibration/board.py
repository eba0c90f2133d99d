"""The calibration boards: a chessboard of ``cols x rows`` *inner* corners (OpenCV's ``patternSize``), squares of
``square_size_m``, its 3-D object points and its orientation rule; and a ChArUco board (:class:`CharucoBoard`).

**Board frame** (OpenCV's): origin at the first inner corner, ``x`` along a row of corners (``cols`` of them),
``y`` along a column (``rows``), ``z = x cross y`` pointing *into* the board, away from a camera that sees its
printed face; corner ``k = r * cols + c`` is at ``(c s, r s, 0)`` (m). The printed board has ``(cols + 1) x
(rows + 1)`` squares; the outer square at board coordinates ``(-s/2, -s/2)`` (beside corner 0) is *black*, square
``(i, j)`` (``i, j = -1 .. cols-1 / rows-1``) black when ``i + j`` is even.

**Orientation.** A detector returns the corners in one of four orders (a rectangle's grid looks the same turned by
180 deg or mirrored). :func:`~harvest_servo.calibration.intrinsics.detect_chessboard` fixes the handedness (``x``
right of ``y`` in the image, as a camera in front of the board sees it) and the 180 deg turn by the colour of the
square beside corner 0, which is unique when ``cols + rows`` is odd (e.g. 9 x 6): use such a board for hand-eye
calibration (for intrinsics any non-square board works). Square patterns (``cols == rows``) are refused.

**ChArUco** (:class:`CharucoBoard`, OpenCV's ``cv2.aruco.CharucoBoard``): a chessboard of ``squares_x x
squares_y`` *squares* (not inner corners) with an ArUco marker of side ``marker_size_m`` in every white square.
Each detected corner carries its id, so a partly occluded or cropped board still gives usable corners and the
orientation is never ambiguous (square boards are fine). Board frame (OpenCV's, 4.6 and later): origin at the
*outer* corner of the first (black) square, ``x`` along the ``squares_x`` squares, ``y`` along the ``squares_y``
ones, ``z`` into the board; inner corner ``id = r * (squares_x - 1) + c`` at ``((c + 1) s, (r + 1) s, 0)``.
OpenCV's current (non-legacy) pattern is used: boards printed by older tools with an even ``squares_y`` differ.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from enum import Enum

import numpy as np

from harvest_servo.errors import InvalidParameterError, require_positive, require_range

#: OpenCV needs at least 3 x 3 inner corners; 100 x 100 is far beyond any printed board.
MIN_CORNERS, MAX_CORNERS = 3, 100


@dataclass(frozen=True)
class Chessboard:
    """A chessboard of ``cols x rows`` inner corners and ``square_size_m`` squares (m)."""

    cols: int
    rows: int
    square_size_m: float

    def __post_init__(self) -> None:
        for name in ("cols", "rows"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | np.integer):
                raise InvalidParameterError(f"board.{name} = {v!r} must be an integer in [{MIN_CORNERS}, "
                                            f"{MAX_CORNERS}] (inner corners)")
            require_range(f"board.{name}", v, MIN_CORNERS, MAX_CORNERS)
        if self.cols == self.rows:
            raise InvalidParameterError(f"board {self.cols}x{self.rows}: a square pattern is ambiguous under a "
                                        "90 deg turn; use cols != rows (e.g. 9x6)")
        require_positive("board.square_size_m", self.square_size_m)
        require_range("board.square_size_m", self.square_size_m, 0.0, 1.0, lo_open=True)

    @property
    def pattern_size(self) -> tuple[int, int]:
        """OpenCV's ``patternSize`` ``(cols, rows)``."""
        return int(self.cols), int(self.rows)

    @property
    def n_corners(self) -> int:
        return int(self.cols * self.rows)

    @property
    def orientation_unique(self) -> bool:
        """Whether the corner colour rule fixes the 180 deg turn (``cols + rows`` odd)."""
        return (self.cols + self.rows) % 2 == 1

    def object_points(self) -> np.ndarray:
        """``(rows * cols, 3)`` float64 corner positions in the board frame (m), corner ``r * cols + c`` at
        ``(c s, r s, 0)``."""
        r, c = np.mgrid[0:self.rows, 0:self.cols]
        s = float(self.square_size_m)
        return np.stack([c.ravel() * s, r.ravel() * s, np.zeros(r.size)], -1).astype(np.float64)

    def outline(self, margin_m: float = 0.0) -> np.ndarray:
        """``(4, 3)`` corners of the printed squares (plus ``margin_m``) in the board frame (m)."""
        s = float(self.square_size_m)
        x0, y0 = -s - margin_m, -s - margin_m
        x1, y1 = self.cols * s + margin_m, self.rows * s + margin_m
        return np.array([[x0, y0, 0.0], [x1, y0, 0.0], [x1, y1, 0.0], [x0, y1, 0.0]])

    @property
    def centre(self) -> np.ndarray:
        """The centre of the corner grid in the board frame (m)."""
        s = float(self.square_size_m)
        return np.array([(self.cols - 1) * s / 2, (self.rows - 1) * s / 2, 0.0])

    @property
    def label(self) -> str:
        return f"{self.cols}x{self.rows} chessboard (inner corners), {self.square_size_m * 1000:g} mm squares"

    def black_squares(self) -> np.ndarray:
        """``(n, 2)`` centres (m, board frame) of the black squares (square ``(i, j)`` black when ``i + j`` is
        even, ``i = -1 .. cols - 1``, ``j = -1 .. rows - 1``)."""
        s = float(self.square_size_m)
        out = [((i + 0.5) * s, (j + 0.5) * s) for j in range(-1, self.rows) for i in range(-1, self.cols)
               if (i + j) % 2 == 0]
        return np.array(out)


class ArucoDictionary(Enum):
    """OpenCV's predefined ArUco dictionaries (``cv2.aruco.DICT_<value upper-cased>``): marker bits and size."""

    DICT_4X4_50 = "4x4_50"
    DICT_4X4_100 = "4x4_100"
    DICT_4X4_250 = "4x4_250"
    DICT_4X4_1000 = "4x4_1000"
    DICT_5X5_50 = "5x5_50"
    DICT_5X5_100 = "5x5_100"
    DICT_5X5_250 = "5x5_250"
    DICT_5X5_1000 = "5x5_1000"
    DICT_6X6_50 = "6x6_50"
    DICT_6X6_100 = "6x6_100"
    DICT_6X6_250 = "6x6_250"
    DICT_6X6_1000 = "6x6_1000"
    DICT_7X7_50 = "7x7_50"
    DICT_7X7_100 = "7x7_100"
    DICT_7X7_250 = "7x7_250"
    DICT_7X7_1000 = "7x7_1000"

    @property
    def n_markers(self) -> int:
        return int(self.value.split("_")[1])

    def to_opencv(self) -> object:
        import cv2

        return cv2.aruco.getPredefinedDictionary(int(getattr(cv2.aruco, self.name)))

    @classmethod
    def parse(cls, text: str) -> ArucoDictionary:
        """``"4x4_50"``, ``"DICT_4X4_50"`` (any case) -> the member."""
        t = str(text).strip().lower().removeprefix("dict_")
        for d in cls:
            if d.value == t:
                return d
        raise InvalidParameterError(f"dictionary = {text!r} must be one of {', '.join(d.value for d in cls)}")


#: OpenCV needs at least 2 x 2 squares; 3 x 3 gives 4 inner corners, the least a pose needs.
MIN_SQUARES = 3


@dataclass(frozen=True)
class CharucoBoard:
    """A ChArUco board of ``squares_x x squares_y`` squares of ``square_size_m`` with markers of ``marker_size_m``
    (m) from ``dictionary`` (see the module docstring for its frame)."""

    squares_x: int
    squares_y: int
    square_size_m: float
    marker_size_m: float
    dictionary: ArucoDictionary = ArucoDictionary.DICT_4X4_50

    def __post_init__(self) -> None:
        for name in ("squares_x", "squares_y"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | np.integer):
                raise InvalidParameterError(f"board.{name} = {v!r} must be an integer in [{MIN_SQUARES}, "
                                            f"{MAX_CORNERS}] (squares)")
            require_range(f"board.{name}", v, MIN_SQUARES, MAX_CORNERS)
        require_range("board.square_size_m", self.square_size_m, 0.0, 1.0, lo_open=True)
        require_range("board.marker_size_m", self.marker_size_m, 0.0, float(self.square_size_m), lo_open=True,
                      hi_open=True)
        if not isinstance(self.dictionary, ArucoDictionary):
            raise InvalidParameterError(f"board.dictionary = {self.dictionary!r} must be an ArucoDictionary")
        if self.n_markers > self.dictionary.n_markers:
            raise InvalidParameterError(
                f"board.dictionary = {self.dictionary.value} has {self.dictionary.n_markers} markers; the "
                f"{self.squares_x}x{self.squares_y} board needs {self.n_markers}: use a larger dictionary")

    @property
    def cols(self) -> int:
        """Inner corners along ``x``."""
        return int(self.squares_x) - 1

    @property
    def rows(self) -> int:
        """Inner corners along ``y``."""
        return int(self.squares_y) - 1

    @property
    def n_corners(self) -> int:
        return self.cols * self.rows

    @property
    def n_markers(self) -> int:
        return int(self.squares_x) * int(self.squares_y) // 2

    @property
    def orientation_unique(self) -> bool:
        """Always: every corner is identified by the markers beside it."""
        return True

    @property
    def centre(self) -> np.ndarray:
        return np.array([self.squares_x * self.square_size_m / 2, self.squares_y * self.square_size_m / 2, 0.0])

    @property
    def label(self) -> str:
        return (f"charuco:{self.squares_x}x{self.squares_y} board (squares), {self.square_size_m * 1000:g} mm squares, "
                f"{self.marker_size_m * 1000:g} mm markers, dictionary {self.dictionary.value}")

    def object_points(self) -> np.ndarray:
        """``(n_corners, 3)`` float64 inner-corner positions (m) in id order (``id = r * cols + c`` at
        ``((c + 1) s, (r + 1) s, 0)``), OpenCV's ``getChessboardCorners``."""
        r, c = np.mgrid[0:self.rows, 0:self.cols]
        s = float(self.square_size_m)
        return np.stack([(c.ravel() + 1) * s, (r.ravel() + 1) * s, np.zeros(r.size)], -1).astype(np.float64)

    def object_points_for(self, ids: np.ndarray) -> np.ndarray:
        """``(n, 3)`` object points of the corner ``ids`` (m); ids outside ``[0, n_corners)`` are refused."""
        i = np.asarray(ids).astype(np.int64).ravel()
        if i.size and (i.min() < 0 or i.max() >= self.n_corners):
            raise InvalidParameterError(f"charuco corner ids must be in [0, {self.n_corners}); got "
                                        f"{int(i.min())}..{int(i.max())}")
        return self.object_points()[i]

    def outline(self, margin_m: float = 0.0) -> np.ndarray:
        """``(4, 3)`` corners of the printed squares (plus ``margin_m``) in the board frame (m)."""
        x1, y1 = self.squares_x * self.square_size_m, self.squares_y * self.square_size_m
        a, b, c, d = -margin_m, -margin_m, x1 + margin_m, y1 + margin_m
        return np.array([[a, b, 0.0], [c, b, 0.0], [c, d, 0.0], [a, d, 0.0]])

    def to_opencv(self) -> object:
        """The ``cv2.aruco.CharucoBoard``."""
        import cv2

        return cv2.aruco.CharucoBoard((int(self.squares_x), int(self.squares_y)), float(self.square_size_m),
                                      float(self.marker_size_m), self.dictionary.to_opencv())

    def generate_image(self, px_per_square: int = 64, margin_px: int = 0) -> np.ndarray:
        """``(H, W)`` uint8 printable image: ``px_per_square`` per square and a white margin of ``margin_px``."""
        require_range("px_per_square", px_per_square, 8, 2000)
        require_range("margin_px", margin_px, 0, 100_000)
        w = int(self.squares_x) * int(px_per_square) + 2 * int(margin_px)
        h = int(self.squares_y) * int(px_per_square) + 2 * int(margin_px)
        return np.asarray(self.to_opencv().generateImage((w, h), marginSize=int(margin_px)), np.uint8)  # type: ignore[attr-defined]


Board = Chessboard | CharucoBoard

_BOARD = re.compile(r"^\s*(\d+)\s*[xX]\s*(\d+)\s*$")


def parse_board(text: str, square_mm: float, marker_mm: float | None = None,
                dictionary: str | ArucoDictionary = ArucoDictionary.DICT_4X4_50) -> Board:
    """``"9x6"`` (a chessboard's inner corners, cols x rows) or ``"charuco:7x5"`` (a ChArUco board's *squares*,
    with ``marker_mm`` and ``dictionary``) and the square size in mm -> :class:`Chessboard` / :class:`CharucoBoard`
    (SI)."""
    t = str(text).strip()
    charuco = t.lower().startswith("charuco:")
    m = _BOARD.match(t[len("charuco:"):] if charuco else t)
    if m is None:
        raise InvalidParameterError(f"board = {text!r} must be COLSxROWS inner corners (e.g. 9x6) or "
                                    "charuco:SQUARESxSQUARES (e.g. charuco:7x5)")
    require_range("square_mm", square_mm, 0.0, 1000.0, lo_open=True)
    if not charuco:
        return Chessboard(int(m.group(1)), int(m.group(2)), float(square_mm) / 1000.0)
    if marker_mm is None:
        raise InvalidParameterError(f"marker_mm is required for the ChArUco board {text!r} (the marker side, "
                                    f"less than square_mm = {square_mm:g})")
    require_range("marker_mm", marker_mm, 0.0, float(square_mm), lo_open=True, hi_open=True)
    d = dictionary if isinstance(dictionary, ArucoDictionary) else ArucoDictionary.parse(dictionary)
    return CharucoBoard(int(m.group(1)), int(m.group(2)), float(square_mm) / 1000.0, float(marker_mm) / 1000.0, d)


__all__ = ["MAX_CORNERS", "MIN_CORNERS", "MIN_SQUARES", "ArucoDictionary", "Board", "CharucoBoard", "Chessboard",
           "parse_board"]
