"""Benchmarks of the 7-DOF arm tick: the chain loop (FK + geometric Jacobian of the Panda), one damped-least-squares
resolved-rate solve with joint position and velocity limits, and one step of the eye-in-hand arm world.

Run: ``.venv/bin/python -m bench.bench_arm`` (prints JSON). Target: one arm tick <= 50 us. Each number is the
minimum over repeats of the mean time of ``number`` calls (``timeit``), in microseconds.
"""

from __future__ import annotations

import json
import timeit
from collections.abc import Callable
from typing import Any

import numpy as np

from harvest_servo.geometry.se3 import SE3
from harvest_servo.geometry.so3 import exp_so3
from harvest_servo.robots.chain import forward_kinematics, geometric_jacobian
from harvest_servo.robots.panda import PANDA_Q_HOME, panda
from harvest_servo.robots.resolved_rate import ResolvedRateConfig, ResolvedRateSolver
from harvest_servo.robots.scara import ScaraGeometry, scara_chain
from harvest_servo.robots.scara import forward_kinematics as scara_fk
from harvest_servo.worlds.arm_world import ArmCameraWorld

ARM_TICK_TARGET_US = 50.0
#: Generic posture near the Panda's ready pose, and a base-frame tool twist [v; w] (m/s, rad/s) the arm realises
#: without saturating (the common case of a closed loop).
Q = PANDA_Q_HOME + np.array([0.1, -0.1, 0.2, 0.1, -0.2, 0.1, 0.3])
TWIST = np.array([0.05, -0.02, 0.03, 0.1, -0.2, 0.15])
DT = 1e-3
CAM_IN_FLANGE = SE3(exp_so3(np.array([0.0, 0.0, np.pi / 2])), np.array([0.05, 0.0, 0.04]))


def _us(fn: Callable[[], object], number: int, repeat: int) -> float:
    """Minimum over ``repeat`` runs of the mean time (us) of ``number`` calls of ``fn``."""
    return min(timeit.repeat(fn, number=number, repeat=repeat)) / number * 1e6


def run(number: int = 2000, repeat: int = 25) -> dict[str, Any]:
    """Timings in us:

    * ``arm_tick_us``: ``ResolvedRateSolver.solve`` on the Panda (chain loop, Jacobian, one SVD, adaptive DLS,
      null-space posture, position and velocity limits), no joint saturated;
    * ``arm_tick_saturating_us``: the same with joint 1 at its upper limit (the saturation path: a reduced
      Jacobian is decomposed again);
    * ``arm_jacobian_us`` / ``arm_fk_us``: ``geometric_jacobian`` / ``forward_kinematics`` (validation included);
    * ``arm_world_step_us``: ``ArmCameraWorld.apply_camera_twist`` (eq. (8) twist transforms, the tick, the joint
      update); ``arm_world_camera_pose_us``: its camera pose once the chain frames of the step are cached;
    * ``scara_fk_closed_form_us`` / ``scara_fk_chain_us``: the SCARA's closed-form FK and its chain FK.
    """
    chain = panda()
    solver = ResolvedRateSolver(chain)
    # joint 1 one step from its upper limit and a twist that needs it: the saturation path (two more SVDs)
    q_sat = Q.copy()
    q_sat[0] = chain.q_max[0] - 1e-4
    twist_sat = geometric_jacobian(chain, q_sat)[:, 0] * 0.3
    limited = ResolvedRateSolver(chain, config=ResolvedRateConfig(posture_gain=0.0))
    world = ArmCameraWorld(chain, Q, CAM_IN_FLANGE, DT)
    v_c, w_c = np.array([0.01, -0.02, 0.015]), np.array([0.05, 0.02, -0.03])
    geom = ScaraGeometry()
    q_scara = np.array([0.5, 0.3, 1.1, 0.2])
    sc = scara_chain(geom)

    def world_steps() -> None:  # two steps, there and back: the arm stays near Q over the whole measurement
        world.apply_camera_twist(v_c, w_c)
        world.apply_camera_twist(-v_c, -w_c)

    res = {
        "arm_tick_us": _us(lambda: solver.solve(Q, TWIST, DT), number, repeat),
        "arm_tick_saturating_us": _us(lambda: limited.solve(q_sat, twist_sat, DT), number, repeat),
        "arm_jacobian_us": _us(lambda: geometric_jacobian(chain, Q), number, repeat),
        "arm_fk_us": _us(lambda: forward_kinematics(chain, Q), number, repeat),
        "arm_world_step_us": _us(world_steps, number // 2, repeat) / 2,
        "arm_world_camera_pose_us": _us(world.camera_pose, number, repeat),
        "scara_fk_closed_form_us": _us(lambda: scara_fk(geom, q_scara), 5 * number, repeat),
        "scara_fk_chain_us": _us(lambda: forward_kinematics(sc, q_scara), number, repeat),
    }
    out: dict[str, Any] = {k: round(v, 2) for k, v in res.items()}
    out["arm_tick_target_us"] = ARM_TICK_TARGET_US
    out["arm_tick_within_target"] = res["arm_tick_us"] <= ARM_TICK_TARGET_US
    return out


if __name__ == "__main__":
    print(json.dumps(run(), indent=1))
