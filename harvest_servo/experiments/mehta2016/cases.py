"""One run case of the Mehta 2016 reproduction and its scalar metrics (from a recorded trace)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from harvest_servo.analysis.disturbance_bounds import GammaBounds
from harvest_servo.experiments.mehta2016.config import Mehta2016Config
from harvest_servo.stages.records import Phase
from harvest_servo.worlds.citrus_recorder import Trace
from harvest_servo.worlds.fruit_motion import PendulumSway


@dataclass(frozen=True)
class RunCase:
    controller: str  # "robust" | "nonrobust"
    gamma_set: str  # "paper" | "bounding"
    stem_m: float
    camera_hz: float
    gammas: GammaBounds




def run_metrics(trace: Trace, b: int, cfg: Mehta2016Config, case: RunCase, xi: float = 1.0) -> dict[str, Any]:
    """Scalar metrics of trial ``b``. Image errors use the noise-free true image position of the fruit."""
    t = trace.t
    cam = cfg.cam
    p = trace.p_true[:, b]
    n = np.linalg.norm(p - cam.principal_point, axis=-1)
    steady = t >= t[-1] - cfg.steady_window_s
    z = trace.z_true[:, b]
    lat = trace.lateral_true[:, b]
    phase = trace.phase[:, b]
    in_view = (z > 0) & cam.in_image(p)
    prox = (z > 0) & (z <= cfg.z_d) & (lat <= cfg.fruit.radius)
    translating = phase >= int(Phase.TRANSLATE)
    e_v2 = trace.e_v2[:, b]
    with np.errstate(invalid="ignore"):
        in_ball = translating & (np.abs(e_v2) <= cfg.depth_ball_m)
    v = trace.v_c[:, b]
    dv = np.linalg.norm(np.diff(v, axis=0), axis=-1)
    dp = np.linalg.norm(trace.d_p[:, b], axis=-1)
    dz = cfg.gains.alpha * xi * np.abs(trace.v_fz[:, b])

    def first(mask: np.ndarray) -> float | None:
        return float(t[np.argmax(mask)]) if mask.any() else None

    with np.errstate(invalid="ignore"):
        max_dp = float(np.nanmax(np.where(translating, dp, np.nan))) if translating.any() else 0.0
        max_dz = float(np.nanmax(np.where(translating, dz, np.nan))) if translating.any() else 0.0
    motion = PendulumSway(case.stem_m)
    # share of the approach (depth decrease during translation) made while the fruit was within 20 px of p_d
    approach = np.clip(-np.diff(z), 0.0, None) * translating[1:]
    centred = n[1:] <= 20.0
    total = float(np.sum(approach))
    return {
        "controller": case.controller,
        "gamma_set": case.gamma_set,
        "camera_hz": case.camera_hz,
        "stem_mm": case.stem_m * 1e3,
        "d_c_mm": round(float(motion.sweep()) * 1e3, 1),
        "gamma_omega": case.gammas.gamma_w,
        "gamma_p_px_s": case.gammas.gamma_p,
        "gamma_d_mm_s": case.gammas.gamma_d * 1e3,
        "steady_rms_px": float(np.sqrt(np.mean(n[steady] ** 2))),
        "steady_peak_px": float(np.max(n[steady])),
        "steady_depth_rms_mm": float(np.sqrt(np.mean((z[steady] - cfg.z_d / cfg.gains.alpha) ** 2)) * 1e3),
        "final_depth_error_mm": float((z[-1] - cfg.z_d) * 1e3),
        "t_fov_s": first(in_view),
        "t_switch_s": first(translating),
        "t_depth_s": first(prox),
        "t_cycle_s": first(in_ball),
        "reached": bool(prox.any()),
        "max_speed_m_s": float(np.max(np.linalg.norm(v, axis=-1))),
        "steady_command_jump_m_s": float(np.mean(dv[steady[1:]])),
        "max_dp_px_s": max_dp,
        "max_dz_mm_s": max_dz * 1e3,
        "gamma_p_holds": bool(max_dp <= case.gammas.gamma_p) if case.controller == "robust" else None,
        "gamma_d_holds": bool(max_dz <= case.gammas.gamma_d) if case.controller == "robust" else None,
        "lost_fraction": float(np.mean(trace.status[:, b] == 1)),
        "approach_centred_fraction": float(np.sum(approach * centred) / total) if total > 0 else None,
        "e_omega_at_switch_rad": (float(np.linalg.norm(trace.e_w[np.argmax(translating), b]))
                                  if translating.any() else None),
    }


