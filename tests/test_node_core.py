"""The ROS-free node core (issue 11): the configured citrus loop driven by image records closes on the synthetic
sim; the watchdog halts smoothly when the stream stops or the clock jumps, and never publishes a stale command."""

from __future__ import annotations

import numpy as np
import pytest

from harvest_servo.errors import ConfigurationError, InvalidParameterError
from harvest_servo.node.citrus_core import CitrusNodeCore
from harvest_servo.node.configs import ros_citrus_config
from harvest_servo.node.records import CameraInfoRecord, CameraPose, ImageRecord, NodeStatus
from harvest_servo.node.synthetic import SyntheticCitrusSim
from harvest_servo.node.watchdog import Watchdog, WatchdogLimits
from harvest_servo.stages.records import Status

DT = 1.0 / 30


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def _frame(core, sim, clock, cameras=("fixed", "hand")):  # type: ignore[no-untyped-def]
    out = None
    for n in cameras:
        rgb, depth = sim.render(n)
        out = core.on_image(ImageRecord(n, clock.t, rgb, depth), CameraPose(clock.t, sim.pose))
    return out


def _run(core, sim, clock, seconds):  # type: ignore[no-untyped-def]
    outs = []
    for _ in range(round(seconds / DT)):
        out = _frame(core, sim, clock)
        assert out is not None
        outs.append(out)
        if out.publish:
            sim.command(out.v, out.w, sim.t)
        sim.step(DT)
        clock.t += DT
    return outs


@pytest.fixture(scope="module")
def cfg():  # type: ignore[no-untyped-def]
    return ros_citrus_config()


def test_loop_reaches_the_fruit_within_limits(cfg):  # type: ignore[no-untyped-def]
    clock = Clock()
    sim, core = SyntheticCitrusSim(cfg), CitrusNodeCore(cfg, clock=clock)
    outs = _run(core, sim, clock, 7.0)
    assert sim.ever_reached and abs(sim.truth().depth_error_m) < 0.02
    v = np.array([o.v for o in outs])
    w = np.array([o.w for o in outs])
    assert np.all(np.isfinite(v)) and np.all(np.isfinite(w))
    assert np.linalg.norm(v, axis=1).max() <= cfg.safety.v_max_m_s * (1 + 1e-9)
    assert np.linalg.norm(w, axis=1).max() <= cfg.safety.w_max_rad_s * (1 + 1e-9)
    assert all(o.publish and o.node_status is NodeStatus.RUNNING and o.frame_id == "camera_hand" for o in outs)
    assert {str(o.phase) for o in outs} >= {"ROTATE", "TRANSLATE"}
    assert all(o.latency_s == 0.0 for o in outs)  # the fake clock does not move during a step
    assert core.latency_stats()["latency_count"] == len(outs)
    assert outs[-1].detections["hand"] and np.all(np.isfinite(outs[-1].target_m))


def test_stream_stop_gives_a_smooth_halt_then_silence(cfg):  # type: ignore[no-untyped-def]
    clock = Clock()
    sim, core = SyntheticCitrusSim(cfg), CitrusNodeCore(cfg, clock=clock)
    outs = _run(core, sim, clock, 2.0)  # mid-approach: commanding at the limits
    last = outs[-1]
    n0 = np.hypot(np.linalg.norm(last.v), np.linalg.norm(last.w))
    assert n0 > 0.1
    ticks = []
    for _ in range(60):  # the timer keeps ticking at 60 Hz, no image arrives
        clock.t += DT / 2
        ticks.append(core.tick(None))
    halting = [o for o in ticks if o.publish]
    assert halting and all(o.status is Status.STALE for o in halting)
    first = next(i for i, o in enumerate(ticks) if o.publish)
    age = DT + (first + 1) * DT / 2  # of the last image at that tick (it was taken one frame before)
    assert age > cfg.safety.timeout_s >= age - DT / 2  # the halt starts once the image is too old, not before
    v = np.array([np.linalg.norm(o.v) for o in halting])
    w = np.array([np.linalg.norm(o.w) for o in halting])
    assert np.all(np.diff(v) <= 1e-12) and np.all(np.diff(w) <= 1e-12)
    assert np.all(np.abs(np.diff(np.r_[np.linalg.norm(last.v), v])) <= cfg.safety.v_decel_m_s2 * DT / 2 + 1e-9)
    assert v[-1] == 0.0 and w[-1] == 0.0  # the last published command is zero ...
    after = ticks[ticks.index(halting[-1]) + 1:]
    assert after and not any(o.publish for o in after)  # ... and then nothing
    assert after[-1].node_status is NodeStatus.HALTED
    # a late image (older than the timeout) does not restart the commands
    rgb, depth = sim.render("hand")
    late = core.on_image(ImageRecord("hand", clock.t - 2 * cfg.safety.timeout_s, rgb, depth),
                         CameraPose(clock.t, sim.pose))
    assert late is not None and not late.publish
    # a fresh one does
    assert _frame(core, sim, clock).publish


def test_time_jump_resets_and_halts(cfg):  # type: ignore[no-untyped-def]
    clock = Clock()
    sim, core = SyntheticCitrusSim(cfg), CitrusNodeCore(cfg, clock=clock)
    outs = _run(core, sim, clock, 2.0)
    n0 = np.linalg.norm(outs[-1].v)
    clock.t -= 5.0  # e.g. a bag replayed from its start
    out = _frame(core, sim, clock)
    assert out.node_status is NodeStatus.TIME_JUMP and out.status is Status.STALE and out.publish
    assert np.linalg.norm(out.v) < n0 and np.linalg.norm(out.v) >= n0 - cfg.safety.v_decel_m_s2 * DT - 1e-9
    assert core.counts["time_jumps"] == 1
    clock.t += 10.0  # forward by more than the timeout
    assert _frame(core, sim, clock).node_status is NodeStatus.TIME_JUMP
    assert core.counts["time_jumps"] == 2


def test_waiting_before_images_and_pose(cfg):  # type: ignore[no-untyped-def]
    clock = Clock()
    sim, core = SyntheticCitrusSim(cfg), CitrusNodeCore(cfg, clock=clock)
    assert core.tick(None).node_status is NodeStatus.WAITING and not core.tick(None).publish
    rgb, depth = sim.render("hand")
    out = core.on_image(ImageRecord("hand", clock.t, rgb, depth), None)  # no tf yet
    assert out is not None and not out.publish and out.node_status is NodeStatus.WAITING


def test_camera_info_and_bad_input(cfg):  # type: ignore[no-untyped-def]
    core = CitrusNodeCore(cfg, clock=Clock())
    cam = core.models["hand"]
    core.set_camera_info(CameraInfoRecord("hand", cam, "my_camera_optical"))
    assert core.frame_ids["hand"] == "my_camera_optical"
    with pytest.raises(ConfigurationError, match="camera"):
        core.set_camera_info(CameraInfoRecord("left", cam))
    with pytest.raises(ConfigurationError, match=r"controller\.kind"):
        CitrusNodeCore(ros_citrus_config({"controller.kind": "classic_ibvs"}), clock=Clock())
    with pytest.raises(InvalidParameterError, match="timeout_s"):
        WatchdogLimits(timeout_s=0.0)


def test_watchdog_rules():
    wd = Watchdog(WatchdogLimits(timeout_s=0.5, v_decel=2.0, w_decel=4.0))
    assert not wd.time_jump(10.0) and not wd.time_jump(10.4) and wd.time_jump(9.0) and wd.time_jump(9.6)
    assert wd.stale(float("nan"), 0.0) and wd.stale(1.0, 1.6) and not wd.stale(1.0, 1.4)
    v, w = wd.halt(np.array([0.3, 0.0, 0.4]), np.array([0.0, 0.1, 0.0]), 0.1)
    assert np.linalg.norm(v) == pytest.approx(0.3, abs=1e-12) and np.all(w == 0.0)
    np.testing.assert_allclose(v / np.linalg.norm(v), [0.6, 0.0, 0.8])
