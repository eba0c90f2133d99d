"""Typed records that flow along the loop (perception -> estimation -> control -> supervisor -> robot)."""

from __future__ import annotations

from enum import IntEnum
from typing import NamedTuple

import numpy as np


class Phase(IntEnum):
    """Stage of a pick approach (Mehta 2016 Sect. 4: rotation control, then translation control)."""

    ROTATE = 0
    TRANSLATE = 1
    REACHED = 2


class Status(IntEnum):
    """Why the supervisor emitted the command it did."""

    OK = 0
    TARGET_LOST = 1  # no valid CIH measurement during translation: zero (hold) command
    SATURATED = 2  # a velocity limit scaled the command (direction preserved)
    HALTED = 3  # the IR proximity switch fired: the robot stops
    INVALID_ESTIMATE = 4  # the fixed-camera estimate is NaN/zero: zero command


class CihDetection(NamedTuple):
    """Camera-in-hand measurement: fruit centroid ``p_px`` (px), silhouette area (px^2), detector validity."""

    p_px: np.ndarray
    area_px2: float
    valid: bool


class ServoCommand(NamedTuple):
    """Camera twist (camera frame) with the phase and status that produced it."""

    v_c: np.ndarray  # m/s
    w_c: np.ndarray  # rad/s
    phase: Phase
    status: Status
    e_w: np.ndarray  # rad, (9)
    e_v1: np.ndarray  # px, (17)
    e_v2: float  # m, (18)
