"""Configuration of the Mehta 2016 reproduction: the seed's scenario constants (Sect. 7, (52)-(57)) converted from
mm to m at this edge, and the frozen :class:`Mehta2016Config` (every value the seed leaves open is a field)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from harvest_servo.analysis.depth_from_size import CITRUS, FruitGeometry
from harvest_servo.cameras.pinhole import MEHTA_CIH, MEHTA_FIXED, PinholeCamera
from harvest_servo.control.gains import MEHTA_SIMULATION, RobustGains
from harvest_servo.control.rotate_then_translate import SwitchingConfig
from harvest_servo.geometry.so3 import project_to_so3
from harvest_servo.safety.limits import TwistLimits

# Seed (52), converted from mm to m at this edge.
SEED_R = project_to_so3(np.array([[0.4698, -0.1955, 0.8608], [0.1710, 0.9769, 0.1285], [-0.8660, 0.0868, 0.4924]]))
SEED_EE_T = np.array([20.0, 60.0, 500.0]) * 1e-3
SEED_CAM_T = np.array([20.0, 60.0, 650.0]) * 1e-3
SEED_FRUIT = np.array([500.0, 400.0, 2500.0]) * 1e-3
SEED_ESTIMATE = np.array([510.0, 392.0, 2650.0]) * 1e-3
SEED_STEMS_M = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6)
SEED_D_C_MM = (35, 70, 105, 140, 175, 210)


@dataclass(frozen=True)
class Mehta2016Config:
    """Everything the reproduction uses; the defaults are the seed's values or our stated choices."""

    cam: PinholeCamera = MEHTA_CIH
    cam_fixed: PinholeCamera = MEHTA_FIXED
    gains: RobustGains = MEHTA_SIMULATION
    # the robot keeps servoing after the IR switch fired, so that steady behaviour is measurable
    switching: SwitchingConfig = field(default_factory=lambda: SwitchingConfig(halt_on_proximity=False))
    # the seed's simulation has no speed limit; these finite limits are above anything the laws command here
    # (peak 16 m/s, the non-robust law), so they never bind and the reproduction is the seed's
    limits: TwistLimits = field(default_factory=lambda: TwistLimits(v_max=50.0, w_max=50.0, timeout_s=1.0))
    fruit: FruitGeometry = CITRUS
    stems_m: tuple[float, ...] = SEED_STEMS_M
    camera_hz: tuple[float, ...] = (1000.0, 100.0, 30.0)
    duration_s: float = 8.0
    dt: float = 1.0 / 3000.0
    steady_window_s: float = 2.0
    pixel_noise_px: float = 1.0
    depth_ball_m: float = 0.01  # r_b of B_b: allowable depth deviation for the cycle-time bound
    gamma_margin: float = 1.0
    seed: int = 0
    quick: bool = False  # reduced Appendix B grids, one gain-design case, a shorter arm run
    with_arm: bool = True  # run the 7-DOF arm comparison

    @staticmethod
    def quick_config() -> Mehta2016Config:
        return Mehta2016Config(stems_m=(0.2, 0.4), camera_hz=(1000.0, 30.0), duration_s=6.0, quick=True)

    @property
    def z_d(self) -> float:
        return self.switching.z_d


