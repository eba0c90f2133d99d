"""The calibration board: a chessboard of ``cols x rows`` *inner* corners (OpenCV's ``patternSize``), squares of
``square_size_m``; its 3-D object points and its orientation rule.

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
"""

from __future__ import annotations

import re
from dataclasses import dataclass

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

    def black_squares(self) -> np.ndarray:
        """``(n, 2)`` centres (m, board frame) of the black squares (square ``(i, j)`` black when ``i + j`` is
        even, ``i = -1 .. cols - 1``, ``j = -1 .. rows - 1``)."""
        s = float(self.square_size_m)
        out = [((i + 0.5) * s, (j + 0.5) * s) for j in range(-1, self.rows) for i in range(-1, self.cols)
               if (i + j) % 2 == 0]
        return np.array(out)


_BOARD = re.compile(r"^\s*(\d+)\s*[xX]\s*(\d+)\s*$")


def parse_board(text: str, square_mm: float) -> Chessboard:
    """``"9x6"`` (inner corners, cols x rows) and the square size in mm -> :class:`Chessboard` (SI)."""
    m = _BOARD.match(str(text))
    if m is None:
        raise InvalidParameterError(f"board = {text!r} must be COLSxROWS inner corners, e.g. 9x6")
    require_range("square_mm", square_mm, 0.0, 1000.0, lo_open=True)
    return Chessboard(int(m.group(1)), int(m.group(2)), float(square_mm) / 1000.0)


__all__ = ["MAX_CORNERS", "MIN_CORNERS", "Chessboard", "parse_board"]
