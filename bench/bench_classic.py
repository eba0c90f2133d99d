"""Benchmark of the classic IBVS baseline against the Machine Vision Toolbox's ``IBVS.step``.

Run: ``.venv/bin/python -m bench.bench_classic`` (prints JSON). Both sides run ViSP's tutorial-ibvs-4pts scene
(4 points, start pose (0.15, -0.1, 1.0) m / theta-u (10, -10, 50) deg, lambda = 0.5 1/s with dt = 0.04 s, i.e. the
toolbox's per-step ``lmbda = 0.02``). Times are the minimum over ``timeit`` repeats of the mean per call (us).

* ``classic_ibvs_step_us``: :meth:`ClassicIbvs.step` on the 4 camera-frame points: features, interaction matrix,
  pseudo-inverse (normal equations / Cholesky), law, typed result.
* ``classic_ibvs_loop_step_us``: one full simulated iteration, the work ``IBVS.step`` does: world points into the
  camera frame (``wMc^-1 P_w``), :meth:`ClassicIbvs.step`, :meth:`SimulatorCamera.set_velocity` (saturation + SE(3)
  exponential).
* ``mvtb_ibvs_step_us``: ``machinevisiontoolbox.IBVS.step`` (pixel features via ``CentralCamera.project_point``,
  ``visjac_p``, ``np.linalg.pinv``, ``SE3.Delta`` pose update, and its history bookkeeping, which includes
  ``np.linalg.cond(J)``), graphics off, true depths.
* ``classic_ibvs_speedup_vs_mvtb = mvtb_ibvs_step_us / classic_ibvs_step_us`` and the like-for-like
  ``classic_ibvs_loop_speedup_vs_mvtb = mvtb_ibvs_step_us / classic_ibvs_loop_step_us``.

When the toolbox (``pip install machinevision-toolbox-python``, the ``peers`` extra) cannot be imported the JSON
holds ``mvtb_unavailable`` with the reason instead.
"""

from __future__ import annotations

import json
import platform
import timeit
from typing import Any

import numpy as np

from harvest_servo.control.classic_ibvs import ClassicIbvs
from harvest_servo.scenarios.visp_4pts import POINTS_O, SAMPLING_TIME_S, desired_pose, start_pose
from harvest_servo.worlds.simulator_camera import SimulatorCamera

LAMBDA = 0.5
TARGET_SPEEDUP = 10.0


def _best_us(fn: Any, number: int, repeat: int) -> float:
    return min(timeit.repeat(fn, number=number, repeat=repeat)) / number * 1e6


def bench_classic_step(number: int = 2000, repeat: int = 40) -> float:
    """us per :meth:`ClassicIbvs.step` at the scenario's start (4 points, CURRENT L, constant gain)."""
    ctrl = ClassicIbvs.from_desired_points(desired_pose().apply(POINTS_O), gain=LAMBDA)
    P = start_pose().apply(POINTS_O)
    return _best_us(lambda: ctrl.step(P), number, repeat)


def bench_classic_loop_step(number: int = 500, repeat: int = 20) -> float:
    """us per simulated iteration (pose -> points -> step -> simulator), from the start pose each repeat."""
    ctrl = ClassicIbvs.from_desired_points(desired_pose().apply(POINTS_O), gain=LAMBDA)
    best = float("inf")
    for _ in range(repeat):
        robot = SimulatorCamera(dt=SAMPLING_TIME_S)
        P_w = (robot.get_position() @ start_pose()).apply(POINTS_O)  # static world points

        def it(robot: SimulatorCamera = robot, P_w: np.ndarray = P_w) -> None:
            r = ctrl.step(robot.wMc.apply_inverse(P_w))  # camera-frame points: wMc^-1 P_w
            robot.set_velocity(r.v)

        best = min(best, _best_us(it, number, 1))
    return best


def bench_mvtb_step(number: int = 100, repeat: int = 15) -> dict[str, Any]:
    """us per ``machinevisiontoolbox.IBVS.step`` on the same scene, and a check that it computes our command."""
    try:
        import machinevisiontoolbox as mvtb
        from machinevisiontoolbox import IBVS, CentralCamera
        from spatialmath import SE3 as SmSE3  # noqa: N811
    except Exception as exc:  # any import failure is reported, not raised
        return {"mvtb_unavailable": f"{type(exc).__name__}: {exc}"}
    cam = CentralCamera.Default()
    wMo = start_pose()  # the camera starts at the world origin (vpSimulatorCamera), so wMo = cMo
    P_w = wMo.apply(POINTS_O).T  # (3, N), the toolbox's layout
    wMcd = wMo @ desired_pose().inverse()
    p_d = cam.project_point(P_w, pose=SmSE3(wMcd.matrix()))
    lmbda = LAMBDA * SAMPLING_TIME_S  # the toolbox's gain is per step: v = -lmbda J^+ e is a displacement
    ibvs = IBVS(cam, P=P_w, p_d=p_d, pose_0=SmSE3(), lmbda=lmbda, graphics=False)
    # same command: -lmbda J^+ e (pixels) == dt * (-lambda L^+ e) (normalized) for square pixels
    ibvs.init()
    uv = cam.project_point(P_w)
    depth = (cam.pose.inv() * P_w)[2, :]
    v_mvtb = -lmbda * np.linalg.pinv(cam.visjac_p(uv, depth)) @ (uv - p_d).flatten(order="F")
    ours = ClassicIbvs.from_desired_points(desired_pose().apply(POINTS_O), gain=LAMBDA).step(wMo.apply(POINTS_O))
    diff = float(np.max(np.abs(v_mvtb - ours.v * SAMPLING_TIME_S)))
    best = float("inf")
    for _ in range(repeat):
        ibvs.init()  # back to the start pose, empty history
        best = min(best, _best_us(lambda: ibvs.step(0.0), number, 1))
    return {"mvtb_ibvs_step_us": round(best, 3), "mvtb_version": getattr(mvtb, "__version__", "unknown"),
            "mvtb_command_max_abs_diff_vs_ours": diff}


def run() -> dict[str, Any]:
    step = bench_classic_step()
    loop = bench_classic_loop_step()
    out: dict[str, Any] = {"classic_ibvs_step_us": round(step, 3), "classic_ibvs_loop_step_us": round(loop, 3),
                           "machine": platform.processor() or platform.machine(), "numpy": np.__version__}
    m = bench_mvtb_step()
    out.update(m)
    if "mvtb_ibvs_step_us" in m:
        out["classic_ibvs_speedup_vs_mvtb"] = round(m["mvtb_ibvs_step_us"] / step, 2)
        out["classic_ibvs_loop_speedup_vs_mvtb"] = round(m["mvtb_ibvs_step_us"] / loop, 2)
        out["classic_ibvs_speedup_target"] = TARGET_SPEEDUP
        out["classic_ibvs_within_target"] = out["classic_ibvs_speedup_vs_mvtb"] >= TARGET_SPEEDUP
    return out


if __name__ == "__main__":
    print(json.dumps(run(), indent=1))
