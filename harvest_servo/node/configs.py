"""The node's configuration: the same validated :class:`~harvest_servo.config.schema.RunConfig` as in simulation
(``load_config(CONFIG)``), plus :data:`ROS_CITRUS_OVERRIDES`, the settings of the ``mehta2016`` preset that a real
loop over the wire needs (30 Hz cameras and controller, a 0.5 m/s / 1 rad/s arm, a 0.3 s staleness timeout, the fixed
camera localising the fruit by (4)-(6) instead of the seed's biased truth, which no real robot has)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from harvest_servo.config.load import load_config
from harvest_servo.config.schema import RunConfig

ROS_CITRUS_OVERRIDES: dict[str, Any] = {
    "cameras.hand.rate_hz": 30.0,
    "cameras.fixed.rate_hz": 30.0,
    "controller.rate_hz": 30.0,
    "safety.v_max_m_s": 0.5,
    "safety.w_max_rad_s": 1.0,
    "safety.timeout_s": 0.3,
    "estimator.fixed_camera_source": "fixed_camera",
    "world.motion.amplitude_deg": 0.0,
}


def vga_overrides(camera: str) -> dict[str, Any]:
    """``cameras.<camera>`` intrinsics scaled from the preset's 320 x 240 to 640 x 480 (the bench's size)."""
    cfg = load_config("mehta2016")
    i = cfg.cameras[camera].intrinsics
    return {f"cameras.{camera}.intrinsics.fx": 2 * i.fx, f"cameras.{camera}.intrinsics.fy": 2 * i.fy,
            f"cameras.{camera}.intrinsics.cx": 2 * i.cx, f"cameras.{camera}.intrinsics.cy": 2 * i.cy,
            f"cameras.{camera}.intrinsics.width": 640, f"cameras.{camera}.intrinsics.height": 480}


def ros_citrus_config(overrides: Sequence[str] | Mapping[str, Any] = (), *, vga: bool = False) -> RunConfig:
    """The ``mehta2016`` preset with :data:`ROS_CITRUS_OVERRIDES` (and 640 x 480 cameras when ``vga``), then
    ``overrides`` (``key.path=value`` strings or a mapping)."""
    merged: dict[str, Any] = dict(ROS_CITRUS_OVERRIDES)
    if vga:
        merged.update(vga_overrides("hand"))
        merged.update(vga_overrides("fixed"))
    if isinstance(overrides, Mapping):
        merged.update(overrides)
        return load_config("mehta2016", merged)
    return load_config("mehta2016", [f"{k}={v}" for k, v in merged.items()] + list(overrides))


def node_config(source: str | Path, overrides: Sequence[str] = ()) -> RunConfig:
    """``CONFIG`` of ``harvest-servo ros run|sim``: a YAML file or a preset name; the name ``ros_citrus`` (and
    ``ros_citrus_vga``) is :func:`ros_citrus_config`."""
    if str(source) in ("ros_citrus", "ros_citrus_vga"):
        return ros_citrus_config(overrides, vga=str(source).endswith("_vga"))
    return load_config(source, list(overrides))


__all__ = ["ROS_CITRUS_OVERRIDES", "node_config", "ros_citrus_config", "vga_overrides"]
