"""The node's configuration: the same validated :class:`~harvest_servo.config.schema.RunConfig` as in simulation
(``load_config(CONFIG)``), plus :data:`ROS_CITRUS_OVERRIDES`, the settings of the ``mehta2016`` preset that a real
loop over the wire needs (30 Hz cameras and controller, a 0.5 m/s / 1 rad/s arm, a 0.3 s staleness timeout, the fixed
camera localising the fruit by (4)-(6) instead of the seed's biased truth, which no real robot has).

The tomato SCARA (Wang et al.): a configuration whose ``world.kind`` is ``tomato_kinematic`` (the ``wang`` preset, or
``ros_tomato``: the ``wang`` preset with :data:`ROS_TOMATO_OVERRIDES`) runs the tomato node; :func:`tomato_placement`
builds its belief side (the config's rig and law, the event ending at convergence) and :func:`tomato_sim_placement`
the simulator's (the same, with the seed's dislocation sources on the true side)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from harvest_servo.config.load import load_config
from harvest_servo.config.presets import to_camera_rig
from harvest_servo.config.schema import RunConfig
from harvest_servo.control.dual_camera_ibvs import DualCameraIbvsConfig
from harvest_servo.control.tomato_event import EventConfig
from harvest_servo.scenarios.tomato import TomatoPlacement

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


#: ``ros_tomato``: the ``wang`` preset with 15 Hz cameras (two 640 x 480 streams rendered and parsed in Python on a
#: small machine) and a 0.5 s staleness timeout.
ROS_TOMATO_OVERRIDES: dict[str, Any] = {
    "cameras.eth.rate_hz": 15.0,
    "cameras.eih.rate_hz": 15.0,
    "safety.timeout_s": 0.5,
}
TOMATO_WORLDS = ("tomato_kinematic",)
NODE_PRESETS = ("ros_citrus", "ros_citrus_vga", "ros_tomato")


def is_tomato_config(cfg: RunConfig) -> bool:
    """Whether ``cfg`` is the tomato SCARA (``world.kind`` ``tomato_kinematic``): the tomato node and sim."""
    return str(cfg.world.kind) in TOMATO_WORLDS


def _tomato_law(cfg: RunConfig, *, do_grasp: bool) -> dict[str, Any]:
    rig = to_camera_rig(cfg)
    b = cfg.controller.ibvs
    return {"rig": rig, "ibvs": DualCameraIbvsConfig(gain=b.dual_camera_gain, eih_rotation_rad=rig.eih_rotation_rad),
            "event": EventConfig(max_iterations=b.dual_camera_max_iterations, do_grasp=do_grasp)}


def tomato_placement(cfg: RunConfig) -> TomatoPlacement:
    """The tomato node's belief side from ``cfg``: its rig (``cameras.eth|eih``), gain and iteration limit
    (``controller.ibvs.dual_camera_*``); the event ends at convergence (the wire has no jaw sensor)."""
    return TomatoPlacement(cameras=[], **_tomato_law(cfg, do_grasp=False))


def tomato_sim_placement(cfg: RunConfig) -> TomatoPlacement:
    """The tomato simulator's world from ``cfg`` (the same rig; the true side with the seed's dislocations)."""
    return TomatoPlacement(**_tomato_law(cfg, do_grasp=False))


def ros_tomato_config(overrides: Sequence[str] | Mapping[str, Any] = ()) -> RunConfig:
    """The ``wang`` preset with :data:`ROS_TOMATO_OVERRIDES`, then ``overrides``."""
    merged: dict[str, Any] = dict(ROS_TOMATO_OVERRIDES)
    if isinstance(overrides, Mapping):
        merged.update(overrides)
        return load_config("wang", merged)
    return load_config("wang", [f"{k}={v}" for k, v in merged.items()] + list(overrides))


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
    ``ros_citrus_vga``) is :func:`ros_citrus_config`, ``ros_tomato`` :func:`ros_tomato_config`."""
    if str(source) == "ros_tomato":
        return ros_tomato_config(overrides)
    if str(source) in ("ros_citrus", "ros_citrus_vga"):
        return ros_citrus_config(overrides, vga=str(source).endswith("_vga"))
    return load_config(source, list(overrides))


__all__ = ["NODE_PRESETS", "ROS_CITRUS_OVERRIDES", "ROS_TOMATO_OVERRIDES", "TOMATO_WORLDS", "is_tomato_config",
           "node_config", "ros_citrus_config", "ros_tomato_config", "tomato_placement", "tomato_sim_placement",
           "vga_overrides"]
