"""The one loop: a ``Runner`` owns time and runs any combination of stages (see ``../shared/ARCHITECTURE.md``).

Time is an integer step counter ``k`` with the physics step ``dt``; ``t = k dt``. The controller runs every
``controller_period`` (an integer multiple of ``dt``); each periodic camera captures every ``period_s`` (a multiple
of the controller period, so captures fall on controller ticks) and its frame arrives ``latency_s`` later (a
multiple of ``dt``); a camera with ``period_s = None`` is triggered by the controller (``Command.capture``) and
captures at the next tick. All of these are checked when the runner is built.

One controller tick, in order: robot state -> captures due (in camera order; noise is drawn then) -> frames whose
arrival time has come go through perception -> estimator -> controller -> safety -> robot -> joint safety ->
``world.apply`` -> recorder. The world then steps ``controller_period / dt`` times with the command held. The
same runner runs a single robot and a batch of trials (kinematic worlds, records with a leading trial dimension).
The last tick is the last multiple of the controller period not after ``duration_s``.
"""

from __future__ import annotations

import heapq
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from tqdm import tqdm

from harvest_servo.errors import InvalidParameterError, require_multiple, require_positive, require_range
from harvest_servo.stages.camera import Camera
from harvest_servo.stages.controller import Controller
from harvest_servo.stages.estimator import Estimator
from harvest_servo.stages.perception import Perception
from harvest_servo.stages.recorder import NullRecorder, Recorder
from harvest_servo.stages.records import Detection, Frame
from harvest_servo.stages.robot import Robot
from harvest_servo.stages.safety import Safety
from harvest_servo.stages.world import World


@dataclass(frozen=True)
class Timing:
    """Physics step and controller period (s) and the run's duration (s)."""

    dt: float = 1.0 / 3000.0
    controller_period: float = 1e-3
    duration_s: float = 8.0

    def __post_init__(self) -> None:
        require_range("dt", self.dt, 0.0, 10.0, lo_open=True)
        require_range("duration_s", self.duration_s, 0.0, 1e6, lo_open=True)
        require_range("controller_period", self.controller_period, 0.0, 3600.0, lo_open=True)
        require_multiple("controller_period", self.controller_period, "dt", self.dt)

    @property
    def steps(self) -> int:
        return round(self.duration_s / self.dt)

    @property
    def steps_per_tick(self) -> int:
        return round(self.controller_period / self.dt)


@dataclass(frozen=True)
class RunSummary:
    """What a run did: ticks executed, simulated time (s), and the recorder's result."""

    ticks: int
    time_s: float
    stopped_early: bool
    record: Any


class Runner:
    """Runs ``world`` with the stages; every stage can be swapped without touching the runner."""

    def __init__(self, world: World, robot: Robot, cameras: Sequence[Camera],
                 perception: Perception | Mapping[str, Perception], estimator: Estimator, controller: Controller,
                 safety: Safety, timing: Timing, recorder: Recorder | None = None) -> None:
        self.world, self.robot, self.estimator = world, robot, estimator
        self.controller, self.safety, self.timing = controller, safety, timing
        self.cameras = list(cameras)
        self.recorder: Recorder = recorder if recorder is not None else NullRecorder()
        names = [c.name for c in self.cameras]
        if len(set(names)) != len(names):
            raise InvalidParameterError(f"camera names must be unique; got {names}")
        if isinstance(perception, Mapping):
            missing = [n for n in names if n not in perception]
            if missing:
                raise InvalidParameterError(f"no perception stage for cameras {missing}")
            self.perception = dict(perception)
        else:
            self.perception = {n: perception for n in names}
        n_ctrl = timing.steps_per_tick
        self._n_cam: dict[str, int | None] = {}
        self._n_lat: dict[str, int] = {}
        for c in self.cameras:
            if c.period_s is None:
                self._n_cam[c.name] = None
            else:
                require_positive(f"{c.name}.period_s", c.period_s)
                self._n_cam[c.name] = n_ctrl * require_multiple(f"{c.name}.period_s", c.period_s,
                                                                "controller_period", timing.controller_period)
            lat = require_range(f"{c.name}.latency_s", c.latency_s, 0.0, 60.0)
            self._n_lat[c.name] = 0 if lat == 0 else require_multiple(f"{c.name}.latency_s", lat, "dt", timing.dt)

    def run(self, rng: np.random.Generator, *, progress: bool = False, reset: bool = True) -> RunSummary:
        """Run ``timing.duration_s`` (or until the controller reports ``done``); the world, the cameras' noise
        and every other random process draw from ``rng``."""
        tm = self.timing
        world, robot, est, ctrl, safety = self.world, self.robot, self.estimator, self.controller, self.safety
        if reset:
            world.reset(rng)
            est.reset()
            ctrl.reset()
            safety.reset()
        n_ctrl, steps = tm.steps_per_tick, tm.steps
        dt, period = tm.dt, tm.controller_period
        # frames in flight, a heap on (arrival step, capture order): they go through perception in that order
        pending: list[tuple[int, int, str, Frame]] = []
        order = 0
        requested: tuple[str, ...] | set[str] = ()
        set_time = getattr(world, "set_time", None)
        filter_joints = getattr(safety, "filter_joints", None)
        recorder, perception = self.recorder, self.perception
        cams = [(c, c.name, self._n_cam[c.name], self._n_lat[c.name]) for c in self.cameras]
        show = progress and sys.stderr.isatty()
        bar = tqdm(total=steps + 1, disable=not show, desc="run", unit="step", leave=False)
        ticks, stopped = 0, False
        k = 0
        while k <= steps:
            t = k * dt
            if set_time is not None:
                set_time(t)
            state = robot.state(world, t)
            for cam, name, n_cam, n_lat in cams:
                if (k % n_cam == 0) if n_cam is not None else (name in requested):
                    heapq.heappush(pending, (k + n_lat, order, name, cam.capture(world, t, rng)))
                    order += 1
            arrived: dict[str, tuple[Frame, tuple[Detection, ...]]] = {}
            while pending and pending[0][0] <= k:
                _, _, name, frame = heapq.heappop(pending)
                arrived[name] = (frame, perception[name].detect(frame, rng))
            estimate = est.update(arrived, state, t)
            cmd = ctrl.step(estimate, state, t, period)
            safe = safety.filter(cmd, estimate, state, t, period)
            jc = robot.command(safe, state, period)
            if filter_joints is not None:
                jc = filter_joints(jc, state.q, period)
            world.apply(jc)
            recorder.record(t, world, state, estimate, safe, jc)
            requested = set(safe.capture) if safe.capture else ()
            ticks += 1
            if getattr(ctrl, "done", False):
                stopped = True
                break
            if k + n_ctrl > steps:
                break
            for _ in range(n_ctrl):
                world.step(dt)
            if show:
                bar.update(n_ctrl)
            k += n_ctrl
        bar.close()
        return RunSummary(ticks, k * dt, stopped, recorder.result())


__all__ = ["RunSummary", "Runner", "Timing"]
