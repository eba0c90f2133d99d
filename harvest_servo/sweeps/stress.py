"""The stress run (issue 10, ``harvest-servo stress``): N randomized closed-loop trials across worlds, controllers,
faults and safety settings, streamed to disk and resumable, counting what must never happen.

Trial ``i`` of a stress run with seed ``S`` is drawn from ``numpy.random.default_rng([S, i])`` alone
(:func:`draw_config`), so it is the same whatever N, the worker count, the order trials finish in, or a resume:

* a world: ``citrus`` (the Mehta 2016 free-flying hand camera, preset ``mehta2016``, the default), ``citrus_panda``
  (preset ``mehta2016-panda``) or ``tomato`` (Wang et al.'s SCARA, preset ``wang``);
* a controller valid for it, read from :data:`harvest_servo.runs.execute.COMPATIBLE` (kinds the schema does not know
  yet are left out);
* a camera rate in 30-1000 Hz (biased to the low rates, so that 10 000 trials take minutes), the controller at the
  camera rate or twice it, physics at 1-3 controller steps, a duration in ``duration_s`` (1-3 s by default), pixel
  noise 0-2 px, the fruit's rest position moved by a few cm and its sway amplitude and frequency drawn;
* 0-3 faults of distinct kinds the world supports (:data:`harvest_servo.config.schema.FAULT_SECTIONS`) with
  parameters inside the schema's ranges, drawn at realistic severities (one fault in ten severe: the probability
  1, the range's extreme);
* on ``safety_fraction`` of the citrus trials, random safety settings (speed limits, halt decelerations, staleness,
  acceleration limits, feature-loss hold / search / abort, on the arm the singularity rule).

What is counted, per controller tick, from the command after the safety stage and the robot stage's joint command
(:class:`CommandCounter`, a recorder teed in beside the run's own): NaN commands (any non-finite twist, setpoint,
joint velocity or joint position) and over-limit commands (``||v|| > v_max`` or ``||w|| > w_max`` of
``cfg.safety`` beyond :data:`TOLERANCE`, a joint rate beyond the arm model's ``qdot_max * joint_speed_scale``, a
SCARA joint position outside its limits). A trial's :class:`StressOutcome`, first that applies: ``CRASHED`` (any
exception: its type, message and raising line are recorded and the stress run goes on), ``ABORTED`` (a command with
status ABORTED), ``SUCCEEDED`` (citrus: the IR proximity condition was met, ``reached``; tomato: the fruit was
harvested), ``HALTED`` (a command with status HALTED, STALE, HALT_SINGULARITY or HALT_COLLISION), ``TIMED_OUT``.

The directory is a sweep directory (:class:`~harvest_servo.sweeps.store.TrialStore`): ``sweep.json`` (the stress
specification and its fingerprint), ``trials.jsonl`` (one line per finished trial, flushed as it finishes), then
``metrics.json`` (:func:`summarize_trials`, read back from ``trials.jsonl`` one line at a time, plus the wall time,
the throughput and the peak RSS), ``report.md``, ``plot_success_by_fault.png`` and ``crash_<i>.yaml`` (the
configuration of each crashed trial, for ``harvest-servo run``). A killed run keeps every finished trial;
``resume=True`` runs the rest. The driver keeps 9 bytes per trial (the store's index), never the trials.
"""

from __future__ import annotations

import copy
import itertools
import math
import os
import resource
import sys
import time
import traceback
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from enum import Enum
from functools import cache
from pathlib import Path
from typing import Any, get_args

import numpy as np
import yaml

from harvest_servo.config.load import ConfigKeyError, to_yaml, validate
from harvest_servo.config.presets import PRESETS
from harvest_servo.config.schema import FAULT_SECTIONS, ControllerKind, RunConfig
from harvest_servo.errors import HarvestServoError
from harvest_servo.report.markdown import cell, format_value
from harvest_servo.runs.execute import COMPATIBLE, execute
from harvest_servo.stages.records import Command, JointCommand, RobotState, Status
from harvest_servo.sweeps.backends import Backend, LocalBackend, Trial
from harvest_servo.sweeps.engine import peak_rss_mb, run_rows
from harvest_servo.sweeps.grid import SweepGrid
from harvest_servo.sweeps.plan import Row, SweepPlan
from harvest_servo.sweeps.store import MANIFEST, REPORT_MD, TRIALS, SweepDirError, TrialStore, dumps, write_atomic

#: stress world name -> preset
WORLDS: dict[str, str] = {"citrus": "mehta2016", "citrus_panda": "mehta2016-panda", "tomato": "wang"}
DEFAULT_WORLDS = ("citrus",)
GENERATOR_VERSION = 1
#: a command beyond its limit by more than this (m/s, rad/s, rad, m) is over the limit
TOLERANCE = 1e-9
#: camera rates (Hz) and their weights: biased to the low rates (the cost of a trial is its number of ticks)
CAMERA_RATES_HZ = (30.0, 50.0, 60.0, 100.0, 125.0, 200.0, 250.0, 500.0, 1000.0)
CAMERA_RATE_WEIGHTS = (4.0, 3.0, 3.0, 3.0, 2.0, 2.0, 1.0, 1.0, 0.5)
N_FAULTS_P = (0.25, 0.35, 0.25, 0.15)  # 0, 1, 2, 3 faults
SEVERE_P = 0.1
MAX_CRASHES_LISTED = 50
MAX_CRASH_FILES = 20
METRICS_JSON, PLOT_PNG = "metrics.json", "plot_success_by_fault.png"
HALT_STATUSES = (Status.HALTED, Status.STALE, Status.HALT_SINGULARITY, Status.HALT_COLLISION)
#: metrics.json keys that are not a function of the trials (they differ between two runs of the same stress)
RUN_KEYS = ("wall_s", "trials_per_s", "peak_rss_mb", "peak_rss_workers_mb", "trials_run", "trials_resumed",
            "workers", "backend")
RUN_SEED_MAX = 2**62


class StressSpecError(HarvestServoError, ValueError):
    """A stress specification cannot be used (an unknown world, a bad duration range or seed)."""


class StressDirError(SweepDirError):
    """The output directory does not fit the request (it holds a stress run without ``resume``, or none with it)."""


class StressOutcome(Enum):
    """How one stress trial ended (the first that applies, in this order)."""

    CRASHED = "crashed"
    ABORTED = "aborted"
    SUCCEEDED = "succeeded"
    HALTED = "halted"
    TIMED_OUT = "timed_out"

    def __str__(self) -> str:
        return self.name


# --- the specification and the trials' configurations -----------------------------------------------------------------
@dataclass(frozen=True)
class StressSpec:
    """What defines a stress run besides its length: the seed, the worlds, the duration range (s) of the citrus
    trials and the fraction of citrus trials with random safety settings."""

    seed: int = 0
    worlds: tuple[str, ...] = DEFAULT_WORLDS
    duration_s: tuple[float, float] = (1.0, 3.0)
    safety_fraction: float = 0.4

    def __post_init__(self) -> None:
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or not 0 <= self.seed <= 2**63 - 1:
            raise StressSpecError(f"--seed = {self.seed!r} must be an integer in [0, 2**63 - 1]")
        worlds = tuple(self.worlds)
        bad = [w for w in worlds if w not in WORLDS]
        if not worlds or bad or len(set(worlds)) != len(worlds):
            raise StressSpecError(f"--worlds = {','.join(worlds)!r} must be distinct names from {list(WORLDS)}")
        object.__setattr__(self, "worlds", worlds)
        lo, hi = (float(x) for x in self.duration_s)
        if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 < lo <= hi <= 3600.0):
            raise StressSpecError(f"--duration = {lo:g} {hi:g} must be MIN MAX with 0 < MIN <= MAX <= 3600 s")
        object.__setattr__(self, "duration_s", (lo, hi))
        if not 0.0 <= float(self.safety_fraction) <= 1.0:
            raise StressSpecError(f"safety_fraction = {self.safety_fraction!r} must be in [0, 1]")

    def to_json(self) -> dict[str, Any]:
        return {"seed": self.seed, "worlds": list(self.worlds), "duration_s": list(self.duration_s),
                "safety_fraction": float(self.safety_fraction), "generator": GENERATOR_VERSION,
                "controllers": {w: list(controllers_for(w)) for w in self.worlds},
                "fault_kinds": {w: list(fault_kinds_for(w)) for w in self.worlds}}


@cache
def _preset_data(preset: str) -> dict[str, Any]:
    data = yaml.safe_load(PRESETS[preset])
    assert isinstance(data, dict)
    return data


@cache
def _preset_config(world: str) -> RunConfig:
    return validate(_preset_data(WORLDS[world]))


def world_kind(world: str) -> str:
    return str(_preset_data(WORLDS[world])["world"]["kind"])


def controllers_for(world: str) -> tuple[str, ...]:
    """The controller kinds :data:`COMPATIBLE` lists for the world that the schema accepts."""
    known = set(get_args(ControllerKind))
    return tuple(c for c in COMPATIBLE[world_kind(world)][1] if c in known)


def fault_kinds_for(world: str) -> tuple[str, ...]:
    kind = world_kind(world)
    return tuple(sorted(k for k, sec in FAULT_SECTIONS.items() if kind in sec.worlds))


def world_label(cfg: RunConfig) -> str:
    """The stress world name of a configuration (``citrus``, ``citrus_panda``, ``tomato``; else its world kind)."""
    if cfg.world.kind == "citrus_kinematic":
        return "citrus_panda" if cfg.robot.kind == "panda" else "citrus"
    return "tomato" if cfg.world.kind == "tomato_kinematic" else cfg.world.kind


def run_seed(spec: StressSpec, index: int) -> int:
    """The run seed (``RunConfig.seed``) of trial ``index``: the first draw of its generator."""
    return int(np.random.default_rng([spec.seed, int(index)]).integers(0, RUN_SEED_MAX))


def _log_uniform(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(np.exp(rng.uniform(np.log(lo), np.log(hi))))


def _r(x: float, digits: int = 4) -> float:
    """Rounded (readable YAML); every range below keeps its ends after rounding."""
    return float(round(float(x), digits))


def _fault(kind: str, rng: np.random.Generator, duration: float, severe: bool) -> dict[str, Any]:
    """Random parameters of one fault of ``kind`` (SI-ish config units, within the schema's ranges)."""
    u = rng.uniform
    if kind == "detection_dropout":
        return {"probability": 1.0 if severe else _r(u(0.02, 0.5))}
    if kind == "dropout_bursts":
        return {"rate_hz": _r(u(5.0, 20.0) if severe else u(0.2, 5.0)),
                "mean_length_frames": _r(u(50.0, 500.0) if severe else u(1.0, 30.0))}
    if kind == "pixel_outliers":
        return {"probability": _r(u(0.5, 1.0) if severe else u(0.01, 0.3)),
                "magnitude_px": _r(_log_uniform(rng, 200.0, 5000.0) if severe else _log_uniform(rng, 5.0, 200.0))}
    if kind == "wrong_target":
        return {"probability": _r(u(0.5, 1.0) if severe else u(0.01, 0.2)), "offset_px": _r(u(10.0, 150.0))}
    if kind == "depth_error":
        return {"bias_fraction": _r(u(-0.9, 3.0) if severe else u(-0.3, 0.3)),
                "noise_fraction": _r(u(0.5, 2.0) if severe else u(0.0, 0.2))}
    if kind == "camera_latency":
        return {"latency_ms": _r(u(200.0, 2000.0) if severe else u(0.0, 100.0), 2), "jitter_ms": _r(u(0.0, 30.0), 2),
                "drop_older": bool(rng.random() < 0.5)}
    if kind == "frozen_frames":
        return {"probability": _r(u(0.3, 1.0) if severe else u(0.01, 0.2)),
                "length_frames": int(rng.integers(10, 200) if severe else rng.integers(1, 11)),
                "restamp": bool(rng.random() < 0.5)}
    if kind == "calibration_offset":
        s_deg, s_mm = (10.0, 100.0) if severe else (2.0, 20.0)
        return {"rotation_deg": [_r(np.clip(rng.normal(0.0, s_deg), -180.0, 180.0)) for _ in range(3)],
                "translation_mm": [_r(rng.normal(0.0, s_mm), 2) for _ in range(3)]}
    if kind == "fruit_leaves_view":
        return {"start_s": _r(u(0.0, duration)), "duration_s": _r(u(1.0, 10.0) if severe else u(0.05, 1.0))}
    if kind == "actuator_deadband":
        return {"threshold": _r(u(0.1, 1.0) if severe else _log_uniform(rng, 1e-3, 0.05), 6)}
    if kind == "actuator_saturation":
        return {"limit": _r(_log_uniform(rng, 1e-3, 0.05) if severe else _log_uniform(rng, 0.05, 2.0), 6)}
    if kind == "encoder_noise":
        return {"sigma_rad": _r(u(0.05, 0.3) if severe else _log_uniform(rng, 1e-4, 1e-2), 6),
                "sigma_mm": _r(u(20.0, 200.0) if severe else _log_uniform(rng, 0.01, 5.0), 4)}
    if kind == "gust":
        s = 1500.0 if severe else 150.0
        out: dict[str, Any] = {"time_s": _r(u(0.0, duration)),
                               "impulse_mm_s": [_r(np.clip(rng.normal(0.0, s), -1e5, 1e5), 2) for _ in range(3)],
                               "damping_ratio": _r(u(0.0, 0.05) if severe else u(0.02, 0.5))}
        if rng.random() < 0.5:
            out["omega_rad_s"] = _r(u(2.0, 10.0))
        return out
    raise StressSpecError(f"the stress generator has no parameters for fault kind {kind!r}; add them in "
                          f"{__name__}._fault")


def _safety(rng: np.random.Generator, arm: bool) -> dict[str, Any]:
    u = rng.uniform
    s: dict[str, Any] = {"v_max_m_s": _r(_log_uniform(rng, 0.05, 1.0)), "w_max_rad_s": _r(_log_uniform(rng, 0.2, 2.0)),
                         "v_decel_m_s2": _r(u(0.5, 5.0)), "w_decel_rad_s2": _r(u(1.0, 10.0)),
                         "timeout_s": _r(u(0.05, 1.0))}
    if rng.random() < 0.5:
        s["v_accel_max_m_s2"] = _r(u(0.5, 10.0))
        s["w_accel_max_rad_s2"] = _r(u(1.0, 20.0))
    if rng.random() < 0.5:
        hold = _r(u(0.0, 0.3))
        s["feature_hold_s"] = hold
        s["feature_abort_s"] = _r(hold + u(0.05, 1.0))
        s["feature_backoff_speed_m_s"] = _r(u(0.0, 0.1))
        s["feature_backoff_distance_m"] = _r(u(0.0, 0.2))
        if rng.random() < 0.3:
            s["feature_abort_frames"] = int(rng.integers(1, 61))
    if arm and rng.random() < 0.5:
        lower = _r(u(10.0, 25.0))
        s["singularity_lower"] = lower
        s["singularity_hard_stop"] = _r(lower + u(5.0, 20.0))
        if rng.random() < 0.5:
            s["singularity_leaving_multiplier"] = _r(u(1.0, 3.0))
    return s


def _citrus(data: dict[str, Any], rng: np.random.Generator, spec: StressSpec, arm: bool) -> float:
    """Rates, duration, noise, scene and (sometimes) safety of a citrus trial, in ``data``; returns the duration."""
    w = np.asarray(CAMERA_RATE_WEIGHTS)
    cam_hz = float(rng.choice(CAMERA_RATES_HZ, p=w / w.sum()))
    ctrl_hz = cam_hz * (2.0 if cam_hz <= 500.0 and rng.random() < 0.25 else 1.0)
    phys_hz = ctrl_hz * float(rng.choice((1.0, 2.0, 3.0), p=(0.6, 0.2, 0.2)))
    lo, hi = spec.duration_s
    duration = _r(rng.uniform(lo, hi), 3) if hi > lo else lo
    data["duration_s"] = max(duration, lo)
    data["physics_rate_hz"] = phys_hz
    data["controller"]["rate_hz"] = ctrl_hz
    if rng.random() < 0.3:
        data["controller"]["switching"]["halt_on_proximity"] = True
    for name, cam in data["cameras"].items():
        cam["rate_hz"] = cam_hz
        if name == "hand":
            cam["pixel_noise_px"] = _r(rng.uniform(0.0, 2.0))
    world = data["world"]
    world["fruit_position_mm"] = [_r(x + rng.normal(0.0, 30.0), 2) for x in world["fruit_position_mm"]]
    world["motion"]["amplitude_deg"] = _r(rng.uniform(0.0, 15.0))
    world["motion"]["omega_rad_s"] = _r(rng.uniform(3.0, 10.0))
    if arm and rng.random() < 0.3:
        data["robot"]["joint_speed_scale"] = _r(rng.uniform(0.3, 1.0))
    if rng.random() < spec.safety_fraction:
        data["safety"] = {**data.get("safety", {}), **_safety(rng, arm)}
    return float(data["duration_s"])


def draw_config(spec: StressSpec, index: int) -> RunConfig:
    """The validated configuration of trial ``index`` (see the module docstring), from ``default_rng([seed,
    index])`` alone."""
    rng = np.random.default_rng([spec.seed, int(index)])
    seed = int(rng.integers(0, RUN_SEED_MAX))  # == run_seed(spec, index)
    world = spec.worlds[int(rng.integers(len(spec.worlds)))]
    data = copy.deepcopy(_preset_data(WORLDS[world]))
    data["name"] = f"stress-{spec.seed}-{index}"
    data["seed"] = seed
    controllers = controllers_for(world)
    data["controller"]["kind"] = controllers[int(rng.integers(len(controllers)))]
    if world_kind(world) == "citrus_kinematic":
        duration = _citrus(data, rng, spec, arm=world == "citrus_panda")
    else:
        data["world"]["scene_seed"] = int(rng.integers(0, 2**31))
        duration = float(data.get("duration_s", 8.0))
    kinds = fault_kinds_for(world)
    n = int(rng.choice(len(N_FAULTS_P), p=N_FAULTS_P))
    chosen = [kinds[int(k)] for k in rng.choice(len(kinds), size=min(n, len(kinds)), replace=False)]
    data["faults"] = [{"kind": k, **_fault(k, rng, duration, bool(rng.random() < SEVERE_P))} for k in chosen]
    try:
        return validate(data)
    except ConfigKeyError as exc:  # a generator bug: say which trial, so that it can be reproduced
        raise StressSpecError(f"stress trial {index} (seed {spec.seed}): the generated configuration is invalid: "
                              f"{exc}") from None


class StressPlan(SweepPlan):
    """``trials`` stress trials as a one-point sweep plan, for the sweep machinery (store, backends): row ``i`` is
    trial ``i``, id ``t000042``, its seed the trial's run seed; its configuration :func:`draw_config`."""

    def __init__(self, spec: StressSpec, trials: int) -> None:
        self.spec = spec
        super().__init__(_preset_config(spec.worlds[0]), SweepGrid([]), trials, base_seed=0)
        self._width = max(6, len(str(self.trials - 1)))

    def row_id(self, point: int, trial: int) -> str:
        return f"t{trial:0{self._width}d}"

    def row(self, index: int) -> Row:
        if not 0 <= index < self.n_rows:
            raise IndexError(f"trial index {index} outside [0, {self.n_rows})")
        return Row(int(index), 0, int(index), run_seed(self.spec, index), self.row_id(0, index))

    def config(self, row: Row) -> RunConfig:
        return draw_config(self.spec, row.index)

    def manifest(self) -> dict[str, Any]:
        return {"base": {"stress": self.spec.to_json()}, "grid": [], "trials": self.trials,
                "base_seed": self.spec.seed}

    def __repr__(self) -> str:
        return f"StressPlan({self.spec!r}, trials={self.trials}, fingerprint={self.fingerprint})"


# --- counting the commands --------------------------------------------------------------------------------------------
@dataclass
class CommandCounter:
    """A recorder that counts, per controller tick, the NaN and over-limit commands and the statuses (module
    docstring). Limits: ``v_max`` (m/s) and ``w_max`` (rad/s) on the twist norms, ``qdot_max`` on each joint rate,
    ``q_bounds`` on each joint position, ``twist_joints``: the joint command is a camera twist ``[v, w]`` (the free
    flyer) and gets the twist limits."""

    v_max: float
    w_max: float
    qdot_max: np.ndarray | None = None
    q_bounds: tuple[np.ndarray, np.ndarray] | None = None
    twist_joints: bool = False
    ticks: int = 0
    nan_commands: int = 0
    over_limit_commands: int = 0
    max_v: float = 0.0
    max_w: float = 0.0
    statuses: dict[int, int] = field(default_factory=dict)
    first_bad_t: float | None = None

    @staticmethod
    def for_config(cfg: RunConfig) -> CommandCounter:
        s = cfg.safety
        qdot = bounds = None
        if cfg.robot.kind == "panda":
            from harvest_servo.robots.panda import panda

            qdot = np.asarray(panda().qdot_max, float) * cfg.robot.joint_speed_scale
        elif cfg.robot.kind == "scara":
            from harvest_servo.robots.scara import ScaraGeometry

            g = ScaraGeometry()
            bounds = (np.asarray(g.lower, float), np.asarray(g.upper, float))
        return CommandCounter(s.v_max_m_s, s.w_max_rad_s, qdot, bounds, twist_joints=cfg.robot.kind == "free_flyer")

    @staticmethod
    def _norm(x: Any) -> float:
        """The largest row norm of ``x`` (..., 3) (``math.hypot``: no overflow); NaN if ``x`` holds a non-finite
        value. Plain floats: a tick's command is one row, where numpy's per-call overhead would dominate."""
        lst = np.asarray(x, float).ravel().tolist()
        if not all(map(math.isfinite, lst)):
            return math.nan
        return max((math.hypot(*lst[i:i + 3]) for i in range(0, len(lst), 3)), default=0.0)

    def _twist(self, v: Any, w: Any) -> tuple[bool, bool]:
        """(NaN, over the limit) of the twist ``(v, w)``; tracks the largest norms."""
        vn, wn = self._norm(v), self._norm(w)
        if math.isnan(vn) or math.isnan(wn):
            return True, False
        self.max_v, self.max_w = max(self.max_v, vn), max(self.max_w, wn)
        return False, vn > self.v_max + TOLERANCE or wn > self.w_max + TOLERANCE

    def record(self, t: float, world: Any, robot: RobotState, estimate: Any, command: Command,
               joint_command: JointCommand) -> None:
        self.ticks += 1
        nan = over = False
        tw = command.twist
        if tw is not None:
            n, o = self._twist(tw.v, tw.w)
            nan, over = nan or n, over or o
        if command.setpoint_m is not None and not np.isfinite(np.asarray(command.setpoint_m, float)).all():
            nan = True
        qd = joint_command.velocity
        if qd is not None:
            qd = np.asarray(qd, float)
            if not np.isfinite(qd).all():
                nan = True
            elif self.twist_joints and qd.shape[-1:] == (6,):
                _, o = self._twist(qd[..., :3], qd[..., 3:])
                over = over or o
            elif self.qdot_max is not None and qd.shape[-1:] == self.qdot_max.shape:
                over = over or bool(np.any(np.abs(qd) > self.qdot_max + TOLERANCE))
        q = joint_command.position
        if q is not None:
            q = np.asarray(q, float)
            if not np.isfinite(q).all():
                nan = True
            elif self.q_bounds is not None and q.shape[-1:] == self.q_bounds[0].shape:
                lo, hi = self.q_bounds
                over = over or bool(np.any(q < lo - TOLERANCE) or np.any(q > hi + TOLERANCE))
        self.nan_commands += nan
        self.over_limit_commands += over
        if (nan or over) and self.first_bad_t is None:
            self.first_bad_t = float(t)
        for s in np.ravel(np.asarray(command.status)):
            k = int(s)
            self.statuses[k] = self.statuses.get(k, 0) + 1

    def result(self) -> None:
        return None

    def count(self, *statuses: Status) -> int:
        return sum(self.statuses.get(int(s), 0) for s in statuses)


# --- one trial --------------------------------------------------------------------------------------------------------
def _where(exc: BaseException, depth: int = 4) -> str | None:
    """The innermost ``depth`` frames of ``exc``'s traceback, outermost first: ``file:line in function > ...``."""
    frames = traceback.extract_tb(exc.__traceback__)[-depth:]
    if not frames:
        return None
    parts = []
    for f in frames:
        root = f.filename.rfind("harvest_servo" + os.sep)
        parts.append(f"{f.filename[root:] if root >= 0 else f.filename}:{f.lineno} in {f.name}")
    return " > ".join(parts)


def stress_trial(cfg: RunConfig) -> dict[str, Any]:
    """Run ``cfg`` once (no log) with a :class:`CommandCounter`; never raises (a crash is recorded). The flat,
    JSON-safe record of ``trials.jsonl``'s ``metrics``."""
    tap = CommandCounter.for_config(cfg)
    m: dict[str, Any] = {"world": world_label(cfg), "controller": cfg.controller.kind,
                         "faults": [f.kind for f in cfg.faults], "safety_randomized": cfg.safety != _preset_safety(cfg),
                         "duration_s": cfg.duration_s, "camera_rate_hz": _camera_rate(cfg)}
    crash: dict[str, Any] | None = None
    result = None
    try:
        result = execute(cfg, log=False, tap=tap)
    except Exception as exc:  # any exception is a finding: record it, the stress run goes on
        crash = {"crash_type": type(exc).__name__, "crash_message": " ".join(str(exc).split())[:500],
                 "crash_where": _where(exc)}
    metrics = dict(result.metrics) if result is not None else {}
    success = bool(metrics.get("reached", metrics.get("success", False)))
    aborts, halts = tap.count(Status.ABORTED), tap.count(*HALT_STATUSES)
    if crash is not None:
        outcome = StressOutcome.CRASHED
    elif aborts:
        outcome = StressOutcome.ABORTED
    elif success:
        outcome = StressOutcome.SUCCEEDED
    elif halts:
        outcome = StressOutcome.HALTED
    else:
        outcome = StressOutcome.TIMED_OUT
    m.update({"outcome": outcome.value, "ticks": tap.ticks, "nan_commands": tap.nan_commands,
              "over_limit_commands": tap.over_limit_commands, "first_bad_command_t_s": tap.first_bad_t,
              "halt_ticks": halts, "abort_ticks": aborts, "non_finite_caught": tap.count(Status.NON_FINITE),
              "max_v_m_s": tap.max_v, "max_w_rad_s": tap.max_w, "success": success})
    for key in ("final_depth_error_mm", "steady_rms_px", "t_depth_s", "status", "cause", "final_error_px"):
        if key in metrics:
            m[key] = metrics[key]
    if crash is not None:
        m.update(crash)
    return m


def _preset_safety(cfg: RunConfig) -> Any:
    return _preset_config(world_label(cfg)).safety if world_label(cfg) in WORLDS else cfg.safety


def _camera_rate(cfg: RunConfig) -> float | None:
    cams = cfg.cameras
    cam = cams.get("hand") or cams.get("eih")
    return None if cam is None else float(cam.rate_hz)


# --- the summary, read back from trials.jsonl -------------------------------------------------------------------------
def _tally() -> dict[str, int]:
    return {"trials": 0, "successes": 0, "halts": 0, "aborts": 0, "timeouts": 0, "crashes": 0}


_TALLY_KEY = {StressOutcome.SUCCEEDED: "successes", StressOutcome.HALTED: "halts", StressOutcome.ABORTED: "aborts",
              StressOutcome.TIMED_OUT: "timeouts", StressOutcome.CRASHED: "crashes"}


def summarize_trials(records: Iterable[Mapping[str, Any]]) -> dict[str, Any]:
    """The counts of ``metrics.json`` from the records of ``trials.jsonl`` (consumed one at a time; in index order
    the result is the same bytes whatever order the trials ran in). A record whose trial failed at the sweep level
    (``metrics`` null, ``error`` set) counts as a crash."""
    total = _tally()
    out: dict[str, Any] = {"commands": 0, "nan_commands": 0, "over_limit_commands": 0, "non_finite_caught": 0}
    by_fault: dict[str, dict[str, int]] = {}
    by_world: dict[str, dict[str, int]] = {}
    by_controller: dict[str, dict[str, int]] = {}
    crashes: list[dict[str, Any]] = []
    bad: list[int] = []
    n_crashes = 0
    for rec in records:
        m = rec.get("metrics") or {}
        if rec.get("metrics") is None:
            err = str(rec.get("error") or "unknown error")
            m = {"outcome": StressOutcome.CRASHED.value, "crash_type": err.split(":", 1)[0],
                 "crash_message": err, "faults": []}
        outcome = StressOutcome(m.get("outcome", StressOutcome.CRASHED.value))
        key = _TALLY_KEY[outcome]
        groups = [total]
        for table, name in ((by_world, m.get("world", "?")), (by_controller, m.get("controller", "?"))):
            groups.append(table.setdefault(str(name), _tally()))
        for kind in (m.get("faults") or ["none"]):
            groups.append(by_fault.setdefault(str(kind), _tally()))
        for g in groups:
            g["trials"] += 1
            g[key] += 1
        for k in ("nan_commands", "over_limit_commands", "non_finite_caught"):
            out[k] += int(m.get(k) or 0)
        out["commands"] += int(m.get("ticks") or 0)
        if (m.get("nan_commands") or m.get("over_limit_commands")) and len(bad) < MAX_CRASHES_LISTED:
            bad.append(int(rec["index"]))
        if outcome is StressOutcome.CRASHED:
            n_crashes += 1
            if len(crashes) < MAX_CRASHES_LISTED:
                crashes.append({"trial": int(rec["index"]), "seed": rec.get("seed"), "world": m.get("world"),
                                "controller": m.get("controller"), "faults": m.get("faults"),
                                "type": m.get("crash_type"), "message": m.get("crash_message"),
                                "where": m.get("crash_where")})
    return {"trials": total["trials"], "crashes": total["crashes"], "nan_commands": out["nan_commands"],
            "over_limit_commands": out["over_limit_commands"], "halts": total["halts"], "aborts": total["aborts"],
            "successes": total["successes"], "timeouts": total["timeouts"], "commands": out["commands"],
            "non_finite_caught": out["non_finite_caught"], "by_fault": dict(sorted(by_fault.items())),
            "by_world": dict(sorted(by_world.items())), "by_controller": dict(sorted(by_controller.items())),
            "crash_list": crashes, "bad_command_trials": bad}


def deterministic(metrics: Mapping[str, Any]) -> dict[str, Any]:
    """``metrics`` without :data:`RUN_KEYS` (what two runs of the same stress share)."""
    return {k: v for k, v in metrics.items() if k not in RUN_KEYS}


# --- the run ----------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class StressResult:
    """What :func:`run_stress` did: the directory, the metrics (``metrics.json``) and the files written."""

    out_dir: Path
    metrics: dict[str, Any]
    files: list[str]

    @property
    def complete(self) -> bool:
        return bool(self.metrics.get("complete"))


def _check_dir(out: Path, resume: bool) -> None:
    held = (out / MANIFEST).exists()
    if held and not resume:
        n = _count_lines(out / TRIALS)
        raise StressDirError(f"--out {out} holds a stress run ({n} finished trials); pass --resume to complete it, "
                             "or give a new directory")
    if resume and not held:
        raise StressDirError(f"--resume: {out} holds no stress run to resume (no {MANIFEST}); drop --resume to "
                             "start one there")


def _count_lines(path: Path) -> int:
    try:
        with open(path, "rb") as f:
            return sum(1 for line in f if line.endswith(b"\n"))
    except OSError:
        return 0


def _children_peak_rss_mb() -> float:
    rss = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return rss / 2**20 if sys.platform == "darwin" else rss / 1024.0


def run_stress(spec: StressSpec, trials: int, out_dir: Path | str, backend: Backend | None = None, *,
               trial: Trial | None = None, progress: bool = False, resume: bool = False,
               stop_after: int | None = None) -> StressResult:
    """Run (or, with ``resume``, complete) ``trials`` stress trials of ``spec`` into ``out_dir`` on ``backend``
    (default ``LocalBackend(1)``) with ``trial`` (default :func:`stress_trial`); ``stop_after``: run at most that
    many trials now (the rest by a later ``resume``). Writes ``metrics.json``, ``report.md``, the plot and the
    crashed trials' configurations (module docstring)."""
    backend = backend if backend is not None else LocalBackend(1)
    trial = trial if trial is not None else stress_trial
    plan = StressPlan(spec, trials)
    out = Path(os.path.abspath(os.path.expanduser(str(out_dir))))
    _check_dir(out, resume)
    t0 = time.perf_counter()
    with TrialStore(out, plan) as store:
        n_resumed = store.n_done
        pending: Iterable[Row] = store.pending()
        if stop_after is not None:
            pending = itertools.islice(pending, int(stop_after))
        n_run = run_rows(store, backend, trial, ((row, plan.config(row)) for row in pending), total=plan.n_rows,
                         progress=progress, desc="stress")
        wall = time.perf_counter() - t0
        counts = summarize_trials(store.records())
        n_done = store.n_done
    metrics: dict[str, Any] = {
        **counts, "trials_planned": plan.n_rows, "complete": n_done == plan.n_rows, "seed": spec.seed,
        "worlds": list(spec.worlds), "duration_s": list(spec.duration_s), "fingerprint": plan.fingerprint,
        "backend": backend.name, "workers": backend.workers, "trials_run": n_run, "trials_resumed": n_resumed,
        "wall_s": wall, "trials_per_s": n_run / wall if n_run and wall > 0 else None}
    files = [TRIALS, METRICS_JSON, REPORT_MD]
    crash_files = write_crash_configs(out, plan, metrics["crash_list"])
    files += crash_files
    if write_plot(out / PLOT_PNG, metrics["by_fault"]):
        files.append(PLOT_PNG)
    metrics["peak_rss_mb"] = peak_rss_mb()
    metrics["peak_rss_workers_mb"] = _children_peak_rss_mb() if backend.workers > 1 else None
    write_atomic(out / METRICS_JSON, dumps(metrics, indent=1) + "\n")
    write_atomic(out / REPORT_MD, render_report(metrics, crash_files, PLOT_PNG in files))
    return StressResult(out, metrics, files)


def only_trial(spec: StressSpec, index: int) -> tuple[RunConfig, dict[str, Any]]:
    """Trial ``index`` of ``spec`` alone (to rerun a crash): its configuration and record."""
    cfg = draw_config(spec, index)
    return cfg, stress_trial(cfg)


def write_crash_configs(out: Path, plan: StressPlan, crashes: Sequence[Mapping[str, Any]]) -> list[str]:
    names = []
    for c in crashes[:MAX_CRASH_FILES]:
        i = int(c["trial"])
        name = f"crash_{i}.yaml"
        write_atomic(out / name, f"# stress trial {i} (seed {plan.spec.seed}): {c.get('type')}: "
                                 f"{c.get('message')}\n" + to_yaml(plan.config(plan.row(i))))
        names.append(name)
    return names


def write_plot(path: Path, by_fault: Mapping[str, Mapping[str, int]]) -> bool:
    """Outcome fractions per fault kind (stacked horizontal bars); False when there is nothing to draw."""
    if not by_fault:
        return False
    from harvest_servo.report.plotting import plt, save

    kinds = list(by_fault)
    n = np.array([by_fault[k]["trials"] for k in kinds], float)
    fig, ax = plt.subplots(figsize=(7.5, 0.35 * len(kinds) + 1.6))
    left = np.zeros(len(kinds))
    colors = {"successes": "tab:green", "halts": "tab:orange", "aborts": "tab:red", "timeouts": "tab:gray",
              "crashes": "black"}
    y = np.arange(len(kinds))
    for key, color in colors.items():
        frac = np.array([by_fault[k][key] for k in kinds], float) / np.maximum(n, 1.0)
        ax.barh(y, frac, left=left, color=color, label=key)
        left += frac
    ax.set_yticks(y, [f"{k} ({int(t)})" for k, t in zip(kinds, n, strict=True)])
    ax.invert_yaxis()
    ax.set_xlim(0.0, 1.0)
    ax.set_xlabel("fraction of the trials with this fault (trials in brackets; 'none': no fault)")
    ax.set_title("stress run: outcome by fault kind")
    ax.legend(fontsize=7, ncol=5, loc="lower center", bbox_to_anchor=(0.5, 1.08))
    save(fig, path)
    return True


def _table(name: str, groups: Mapping[str, Mapping[str, int]]) -> list[str]:
    lines = [f"| {name} | trials | successes | success rate | halts | aborts | timeouts | crashes |",
             "|---|---|---|---|---|---|---|---|"]
    for k, g in groups.items():
        rate = g["successes"] / g["trials"] if g["trials"] else None
        lines.append(f"| {cell(k)} | {g['trials']} | {g['successes']} | {format_value(rate, 3)} | {g['halts']} | "
                     f"{g['aborts']} | {g['timeouts']} | {g['crashes']} |")
    return lines


def render_report(m: Mapping[str, Any], crash_files: Sequence[str], plot: bool) -> str:
    worlds = ",".join(m["worlds"])
    lo, hi = m["duration_s"]
    rerun = f"harvest-servo stress --seed {m['seed']} --worlds {worlds} --duration {lo:g} {hi:g} --only-trial"
    done = "" if m["complete"] else (f" (**incomplete**: {m['trials']} of {m['trials_planned']} trials; "
                                     "complete it with `--resume`)")
    tput = format_value(m["trials_per_s"], 3)
    lines = [
        "# Stress run", "",
        f"{m['trials']} randomized trials{done}, seed {m['seed']}, worlds {worlds}, durations {lo:g}-{hi:g} s; "
        f"fingerprint `{m['fingerprint']}`.", "",
        "| count | value | target |", "|---|---|---|",
        f"| crashes | {m['crashes']} | 0 |", f"| NaN commands | {m['nan_commands']} | 0 |",
        f"| over-limit commands | {m['over_limit_commands']} | 0 |",
        f"| commands checked (controller ticks) | {m['commands']} | |",
        f"| non-finite caught by the safety stage (ticks, status NON_FINITE) | {m['non_finite_caught']} | |",
        f"| successes | {m['successes']} | |", f"| halts | {m['halts']} | |", f"| aborts | {m['aborts']} | |",
        f"| timeouts | {m['timeouts']} | |", "",
        f"This call ran {m['trials_run']} trials ({m['trials_resumed']} resumed) on {m['backend']} x{m['workers']} in "
        f"{m['wall_s']:.1f} s ({tput} trials/s); peak RSS of the driver {m['peak_rss_mb']:.0f} MB"
        + (f", of a worker {m['peak_rss_workers_mb']:.0f} MB" if m.get("peak_rss_workers_mb") else "") + ".", "",
        "Outcome of a trial, the first that applies: crashed (an exception), aborted (a command with status "
        "ABORTED), succeeded (citrus: reached; tomato: harvested), halted (status HALTED, STALE, HALT_SINGULARITY "
        "or HALT_COLLISION), timed out. A trial with several faults counts under each.", "",
        "## By fault kind", "", *_table("fault", m["by_fault"]), "",
        *([f"![outcome by fault kind]({PLOT_PNG})", ""] if plot else []),
        "## By world", "", *_table("world", m["by_world"]), "",
        "## By controller", "", *_table("controller", m["by_controller"]), ""]
    if m["crash_list"]:
        lines += ["## Crashes", "", "| trial | world | controller | faults | exception | where | rerun |",
                  "|---|---|---|---|---|---|---|"]
        for c in m["crash_list"]:
            f = f"crash_{c['trial']}.yaml"
            again = f"`{rerun} {c['trial']}`" + (f" or `harvest-servo run {f} --out DIR`" if f in crash_files else "")
            lines.append(f"| {c['trial']} | {cell(c['world'])} | {cell(c['controller'])} | "
                         f"{cell(','.join(c['faults'] or []) or 'none')} | {cell(c['type'])}: "
                         f"{cell(c['message'])} | {cell(c['where'] or '-')} | {again} |")
        lines.append("")
    if m["bad_command_trials"]:
        lines += ["## Trials with NaN or over-limit commands", "",
                  ", ".join(str(i) for i in m["bad_command_trials"]) + f" (rerun one with `{rerun} I`)", ""]
    return "\n".join(lines)


__all__ = ["DEFAULT_WORLDS", "WORLDS", "CommandCounter", "StressDirError", "StressOutcome", "StressPlan",
           "StressResult", "StressSpec", "StressSpecError", "deterministic", "draw_config",
           "only_trial", "run_seed", "run_stress", "stress_trial", "summarize_trials"]
