"""The tomato simulator on the other end of the wire, ROS-free (issue 11): the kinematic tomato world of Wang, Chu,
Huang, Lian (:class:`~harvest_servo.worlds.tomato_world.TomatoWorld`: the true SCARA with its dislocation sources,
the true ETH pose, one plant scene) seen by the ETH depth camera and the EIH camera, rendered synthetically (each
tomato a disc of its projected radius, ripe red or unripe green, leaves dark-green discs, painted far to near on a
grey background; the ETH camera's depth image is the sphere's front surface, m), and the SCARA joint setpoints it
receives applied to the true arm (:meth:`TomatoWorld.apply`: the true actuators, the leaves it drags).

The arm moves as a joint-space ramp at ``joint_speed`` (m/s for the lift ``d``, rad/s for ``q1..q3``) towards the
newest setpoint, which the true drives realise at the ramp's end (one command, as the kinematic world's moves; the
cameras see the arm where it was until then); :meth:`joint_state` is what ``/joint_states`` reports. Sign convention:
joints ``[d, q1, q2, q3]`` as :mod:`~harvest_servo.robots.scara`; poses ``x_B = R x_C + t``. Truth (for tests,
never for the node): :meth:`SyntheticTomatoSim.truth`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from harvest_servo.control.scara_setpoint import ScaraJointCommand
from harvest_servo.errors import InvalidParameterError
from harvest_servo.geometry.se3 import SE3
from harvest_servo.scenarios.tomato import TomatoPlacement
from harvest_servo.worlds.tomato_scene import PlantScene, make_tomato
from harvest_servo.worlds.tomato_scene import Stem as PlantStem
from harvest_servo.worlds.tomato_world import TomatoWorld

JOINT_NAMES = ("scara_lift", "scara_q1", "scara_q2", "scara_q3")  # [d (m), q1, q2, q3 (rad)]
BACKGROUND_RGB = (96, 96, 96)
RIPE_RGB = (200, 30, 20)  # TOMATO_RIPE (H 170-7)
UNRIPE_RGB = (110, 200, 60)  # TOMATO_UNRIPE (H 45-52)
LEAF_RGB = (30, 110, 40)  # FOLIAGE (H 53-90)


def clear_scene(target_m: tuple[float, float, float] = (-0.18, 0.36, 0.55), radius_m: float = 0.03) -> PlantScene:
    """One ripe tomato at ``target_m`` (base frame, m), an unripe one beside it, no leaves: a scene the loop must
    converge on (the default of the sim)."""
    t = np.asarray(target_m, float)
    up = np.array([0.0, 0.0, 1.0])
    return PlantScene([make_tomato(0, t, radius_m, True, 0.95, up, 0.03),
                       make_tomato(1, t + np.array([0.10, 0.05, 0.02]), radius_m, False, 0.95, up, 0.03)], [],
                      PlantStem(float(t[0]) + 0.06, float(t[1]) + 0.08, 0.006))


@dataclass(frozen=True)
class TomatoSimTruth:
    """The true target in the EIH image (px) and its error to the EIH principal point (px), the true gripper
    position (m) and its distance to the target's standoff line (m), the number of setpoints applied."""

    t_s: float
    eih_target_px: tuple[float, float]
    eih_error_px: float
    gripper_m: tuple[float, float, float]
    setpoints: int


class SyntheticTomatoSim:
    """Kinematic tomato world with synthetic ETH (RGB + depth) and EIH (RGB) cameras (one SCARA)."""

    CAMERAS = ("eth", "eih")

    def __init__(self, placement: TomatoPlacement | None = None, scene: PlantScene | None = None, *,
                 joint_speed: tuple[float, float, float, float] = (0.2, 1.5, 1.5, 1.5)) -> None:
        self.placement = placement or TomatoPlacement()
        self.scene = scene or clear_scene()
        self.world: TomatoWorld = self.placement.world(self.scene)
        rig_models = {c.name: c.model for c in self.placement.cameras}
        self.models = {"eth": rig_models["eth"], "eih": rig_models["eih"]}
        self.joint_speed = np.asarray(joint_speed, float)
        if self.joint_speed.shape != (4,) or not np.all(self.joint_speed > 0):
            raise InvalidParameterError(f"joint_speed = {joint_speed!r} must be 4 positive speeds (m/s, rad/s)")
        self.t = 0.0
        self._target_q: np.ndarray | None = None
        self._jaw: float | None = None
        self._ramp_q: np.ndarray | None = None
        self.setpoints = 0

    # --- the arm -----------------------------------------------------------------------------------------------------
    @property
    def q(self) -> np.ndarray:
        """The true joint outputs (where the arm is; during a move the ramp's joints)."""
        if self._ramp_q is not None:
            return self._ramp_q.copy()
        return np.asarray(self.world.arm.q_output, float).copy()

    def command(self, position: np.ndarray, jaw_opening_m: float | None = None) -> None:
        """A joint setpoint ``[d, q1, q2, q3]``; non-finite ones are ignored."""
        p = np.asarray(position, float).reshape(-1)
        if p.shape == (4,) and np.all(np.isfinite(p)):
            self._target_q, self._jaw = p.copy(), jaw_opening_m
            self.setpoints += 1

    def step(self, dt: float) -> None:
        """Advance ``dt`` s: the arm ramps towards the setpoint (the last step applies it through the true arm)."""
        self.t += dt
        if self._target_q is None:
            return
        q = self.q
        delta = self._target_q - q
        lim = self.joint_speed * dt
        self.world.step(dt)
        if np.all(np.abs(delta) <= lim):  # the move ends: one command to the true drives (dead band, backlash)
            self.world.apply(ScaraJointCommand(position=self._target_q, jaw_opening_m=self._jaw))
            self._target_q, self._jaw, self._ramp_q = None, None, None
        else:
            self._ramp_q = q + np.clip(delta, -lim, lim)

    @property
    def moving(self) -> bool:
        return self._target_q is not None

    def joint_state(self) -> np.ndarray:
        return self.q

    # --- the cameras -------------------------------------------------------------------------------------------------
    def camera_pose(self, name: str) -> SE3:
        return self.world.eth_pose if name == "eth" else self.world.eih_pose_true()

    def render(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """RGB (H, W, 3) uint8 and depth (H, W) float32 (m, NaN where nothing) of camera ``name``."""
        if name not in self.models:
            raise InvalidParameterError(f"camera = {name!r} is not one of {list(self.models)}")
        cam, pose = self.models[name], self.camera_pose(name)
        H, W = cam.height, cam.width
        rgb = np.empty((H, W, 3), np.uint8)
        rgb[...] = BACKGROUND_RGB
        depth = np.full((H, W), np.nan, np.float32)
        items = [(t.centre, t.radius, RIPE_RGB if t.ripe else UNRIPE_RGB, True) for t in self.scene.tomatoes]
        items += [(lf.centre, lf.radius, LEAF_RGB, False) for lf in self.scene.leaves]
        drawn = []
        for c, r, colour, sphere in items:
            x = pose.apply_inverse(np.asarray(c, float))
            if float(x[2]) > r:
                drawn.append((float(x[2]), x, r, colour, sphere))
        vv, uu = np.mgrid[0:H, 0:W]
        for z, x, r, colour, sphere in sorted(drawn, key=lambda d: -d[0]):  # far to near
            u = cam.u0 + cam.fx * x[0] / z
            v = cam.v0 + cam.fy * x[1] / z
            R = cam.fx * r / z
            u0, u1 = max(0, int(np.floor(u - R))), min(W, int(np.ceil(u + R)) + 1)
            v0, v1 = max(0, int(np.floor(v - R))), min(H, int(np.ceil(v + R)) + 1)
            if u0 >= u1 or v0 >= v1:
                continue
            rho2 = ((uu[v0:v1, u0:u1] - u) ** 2 + (vv[v0:v1, u0:u1] - v) ** 2) / (R * R)
            inside = rho2 <= 1.0
            rgb[v0:v1, u0:u1][inside] = colour
            zz = z - r * np.sqrt(np.clip(1.0 - rho2, 0.0, 1.0)) if sphere else np.full(rho2.shape, z)
            depth[v0:v1, u0:u1][inside] = zz[inside].astype(np.float32)
        return rgb, depth

    def truth(self) -> TomatoSimTruth:
        cam = self.models["eih"]
        tgt = self.scene.by_id(self.scene.intended_target)
        x = self.camera_pose("eih").apply_inverse(np.asarray(tgt.centre, float))
        z = float(x[2])
        p = (float(cam.u0 + cam.fx * x[0] / z), float(cam.v0 + cam.fy * x[1] / z)) if z > 0 else (np.nan, np.nan)
        err = float(np.hypot(p[0] - cam.u0, p[1] - cam.v0)) if z > 0 else float("inf")
        g = np.asarray(self.world.arm.pose().position, float)
        return TomatoSimTruth(self.t, p, err, (float(g[0]), float(g[1]), float(g[2])), self.setpoints)


__all__ = ["BACKGROUND_RGB", "JOINT_NAMES", "LEAF_RGB", "RIPE_RGB", "UNRIPE_RGB", "SyntheticTomatoSim",
           "TomatoSimTruth", "clear_scene"]
