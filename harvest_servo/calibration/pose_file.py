"""The neutral pose-file format of a calibration recording: one flange pose per image.

A recording is a directory of images (PNG / JPEG) and a poses file naming them (what ``harvest-servo calibrate
hand-eye`` reads and ``calibrate render-demo`` writes; a ROS bag exporter writes the same). Each pose is
``base_T_flange``: the arm's flange (or any frame fixed to the last link: the tool frame ROS calls ``tool0`` /
``panda_link8``) in the robot's base frame, ``x_base = R x_flange + t``, at the image's timestamp — exactly ROS's
``tf`` lookup of ``base -> flange``. Units: metres; quaternions ``(x, y, z, w)``, ROS's order, normalised to 1e-3.

YAML::

    frame: base_T_flange
    poses:
      - {image: img_000.png, translation_m: [0.41, -0.02, 0.37], quaternion_xyzw: [0.0, 1.0, 0.0, 0.0]}

CSV (header required)::

    image,tx_m,ty_m,tz_m,qx,qy,qz,qw
    img_000.png,0.41,-0.02,0.37,0.0,1.0,0.0,0.0

Errors name the file, the entry and the field (:class:`~harvest_servo.errors.InvalidParameterError`).
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import yaml

from harvest_servo.errors import InvalidParameterError
from harvest_servo.geometry.se3 import SE3
from harvest_servo.geometry.so3 import project_to_so3

CSV_COLUMNS = ("image", "tx_m", "ty_m", "tz_m", "qx", "qy", "qz", "qw")
FRAME = "base_T_flange"


def quat_xyzw_to_matrix(q: Sequence[float], name: str = "quaternion_xyzw") -> np.ndarray:
    """Rotation matrix of a unit quaternion ``(x, y, z, w)`` (norm within 1e-3 of 1; then normalised)."""
    v = np.asarray([float(x) for x in q], float)
    if v.shape != (4,) or not np.all(np.isfinite(v)):
        raise InvalidParameterError(f"{name} must be 4 finite numbers (x, y, z, w); got {list(q)!r}")
    n = float(np.linalg.norm(v))
    if abs(n - 1.0) > 1e-3:
        raise InvalidParameterError(f"{name} has norm {n:.6g}; a rotation quaternion must have norm 1 (to 1e-3)")
    x, y, z, w = v / n
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def matrix_to_quat_xyzw(R: np.ndarray) -> tuple[float, float, float, float]:
    """Unit quaternion ``(x, y, z, w)`` with ``w >= 0`` of a rotation matrix (Shepperd's method)."""
    R = np.asarray(project_to_so3(np.asarray(R, float)), float)
    tr = float(np.trace(R))
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = [(R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, 0.25 * s]
    else:
        i = int(np.argmax(np.diag(R)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(1.0 + R[i, i] - R[j, j] - R[k, k])
        q = [0.0, 0.0, 0.0, (R[k, j] - R[j, k]) / s]
        q[i] = 0.25 * s
        q[j] = (R[j, i] + R[i, j]) / s
        q[k] = (R[k, i] + R[i, k]) / s
    qa = np.asarray(q) / np.linalg.norm(q)
    if qa[3] < 0:
        qa = -qa
    return (float(qa[0]), float(qa[1]), float(qa[2]), float(qa[3]))


def _vec3(value: object, name: str) -> np.ndarray:
    try:
        v = np.asarray([float(x) for x in value], float)  # type: ignore[union-attr]
    except (TypeError, ValueError):
        raise InvalidParameterError(f"{name} must be 3 numbers (m); got {value!r}") from None
    if v.shape != (3,) or not np.all(np.isfinite(v)) or np.any(np.abs(v) > 1e3):
        raise InvalidParameterError(f"{name} must be 3 finite numbers in [-1000, 1000] m; got {value!r}")
    return v


def _pose(t: object, q: object, where: str) -> SE3:
    return SE3(quat_xyzw_to_matrix(q, f"{where}.quaternion_xyzw"), _vec3(t, f"{where}.translation_m"))  # type: ignore[arg-type]


def parse_poses_yaml(text: str, origin: str = "poses") -> list[tuple[str, SE3]]:
    """``[(image name, base_T_flange)]`` from the YAML format."""
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise InvalidParameterError(f"{origin} is not valid YAML: {' '.join(str(exc).split())}") from None
    if not isinstance(data, dict) or not isinstance(data.get("poses"), list):
        raise InvalidParameterError(f"{origin} must be a mapping with a list 'poses' of "
                                    "{image, translation_m, quaternion_xyzw}")
    frame = data.get("frame", FRAME)
    if frame != FRAME:
        raise InvalidParameterError(f"{origin}: frame = {frame!r}; only {FRAME!r} (the flange in the base frame) is "
                                    "supported")
    out = []
    for k, e in enumerate(data["poses"]):
        where = f"{origin}: poses[{k}]"
        if not isinstance(e, dict) or "image" not in e:
            raise InvalidParameterError(f"{where} must be a mapping with image, translation_m, quaternion_xyzw")
        for key in ("translation_m", "quaternion_xyzw"):
            if key not in e:
                raise InvalidParameterError(f"{where} lacks {key}")
        out.append((str(e["image"]), _pose(e["translation_m"], e["quaternion_xyzw"], where)))
    return out


def parse_poses_csv(text: str, origin: str = "poses") -> list[tuple[str, SE3]]:
    """``[(image name, base_T_flange)]`` from the CSV format (columns :data:`CSV_COLUMNS`, any order)."""
    reader = csv.DictReader(io.StringIO(text))
    missing = [c for c in CSV_COLUMNS if c not in (reader.fieldnames or [])]
    if missing:
        raise InvalidParameterError(f"{origin}: the CSV header lacks {', '.join(missing)}; the columns are "
                                    f"{','.join(CSV_COLUMNS)}")
    out = []
    for k, row in enumerate(reader):
        where = f"{origin}: row {k + 2}"
        try:
            t = [float(row[c]) for c in ("tx_m", "ty_m", "tz_m")]
            q = [float(row[c]) for c in ("qx", "qy", "qz", "qw")]
        except (TypeError, ValueError):
            raise InvalidParameterError(f"{where} holds a value that is not a number") from None
        out.append((str(row["image"]), _pose(t, q, where)))
    return out


def read_poses(path: str | Path) -> list[tuple[str, SE3]]:
    """A poses file (``.csv``: CSV, anything else: YAML); at least one pose; image names unique."""
    p = Path(path)
    text = p.read_text()
    out = parse_poses_csv(text, str(p)) if p.suffix.lower() == ".csv" else parse_poses_yaml(text, str(p))
    if not out:
        raise InvalidParameterError(f"{p} holds no pose")
    names = [n for n, _ in out]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise InvalidParameterError(f"{p}: image names must be unique; repeated: {', '.join(dup)}")
    return out


def poses_yaml(names: Sequence[str], poses: Sequence[SE3]) -> str:
    """The YAML text of ``[(name, base_T_flange)]`` (inverse of :func:`parse_poses_yaml`, to 1e-9 m)."""
    entries = [{"image": str(n), "translation_m": [round(float(x), 9) for x in p.t],
                "quaternion_xyzw": [round(x, 12) for x in matrix_to_quat_xyzw(p.R)]}
               for n, p in zip(names, poses, strict=True)]
    return yaml.safe_dump({"frame": FRAME, "poses": entries}, sort_keys=False, default_flow_style=None, width=200)


def poses_csv(names: Sequence[str], poses: Sequence[SE3]) -> str:
    """The CSV text of ``[(name, base_T_flange)]``."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    for n, p in zip(names, poses, strict=True):
        w.writerow([n, *(f"{float(x):.9f}" for x in p.t), *(f"{x:.12f}" for x in matrix_to_quat_xyzw(p.R))])
    return buf.getvalue()


__all__ = ["CSV_COLUMNS", "FRAME", "matrix_to_quat_xyzw", "parse_poses_csv", "parse_poses_yaml", "poses_csv",
           "poses_yaml", "quat_xyzw_to_matrix", "read_poses"]
