"""The ROS-free tomato node core (issue 11, Wang et al. dual-camera IBVS as SCARA joint setpoints): the event
converges on the synthetic tomato sim; a stopped stream gives one hold at the measured joints, a stale image never
a setpoint; a clock jump restarts the event."""

from __future__ import annotations

import numpy as np

from harvest_servo.control.tomato_event import EventEnd, EventPhase
from harvest_servo.node.records import ImageRecord, JointStateRecord, NodeStatus
from harvest_servo.node.tomato_core import TomatoNodeCore
from harvest_servo.node.tomato_sim import JOINT_NAMES, SyntheticTomatoSim

DT = 1.0 / 30


class Clock:
    def __init__(self) -> None:
        self.t = 50.0

    def __call__(self) -> float:
        return self.t


def _loop(core, sim, clock, seconds, cameras=True):  # type: ignore[no-untyped-def]
    outs = []
    for k in range(round(seconds / DT)):
        core.on_joint_state(JointStateRecord(clock.t, JOINT_NAMES, sim.joint_state()))
        steps = []
        if cameras and k % 2 == 0:
            for c in ("eth", "eih"):
                rgb, depth = sim.render(c)
                steps.append(core.on_image(ImageRecord(c, clock.t, rgb, depth if c == "eth" else None)))
        steps.append(core.tick())
        for o in steps:
            if o.publish:
                outs.append(o)
                sim.command(o.joint_positions)
        sim.step(DT)
        clock.t += DT
        if core.outcome is not None:
            break
    return outs


def test_event_converges_with_finite_joint_setpoints():
    clock = Clock()
    sim, core = SyntheticTomatoSim(), TomatoNodeCore(clock=clock)
    outs = _loop(core, sim, clock, 10.0)
    assert core.outcome is not None and core.outcome.end is EventEnd.CONVERGED, core.outcome
    assert core.node_status is NodeStatus.DONE
    assert sim.truth().eih_error_px < 20.0  # the threshold (8) of the law at 640 x 480
    assert len(outs) == core.counts["setpoints"] >= 2
    for o in outs:
        assert o.joint_names == JOINT_NAMES and o.joint_positions is not None
        assert np.all(np.isfinite(o.joint_positions)) and o.latency_s >= 0.0
        assert core.placement.robot.reachable(o.setpoint_m)
    # nothing more once done
    assert not core.tick().publish


def test_stopped_stream_holds_once_and_stale_images_are_not_used():
    clock = Clock()
    sim = SyntheticTomatoSim(joint_speed=(0.01, 0.05, 0.05, 0.05))  # a slow arm: the move outlasts the timeout
    core = TomatoNodeCore(clock=clock)
    outs = _loop(core, sim, clock, 0.2)
    assert len(outs) == 1 and sim.moving  # the standoff setpoint, still moving
    later = _loop(core, sim, clock, 1.5, cameras=False)
    assert len(later) == 1 and core.node_status in (NodeStatus.HALTING, NodeStatus.HALTED)
    hold = later[0]
    assert not np.allclose(hold.joint_positions, outs[0].joint_positions, atol=1e-3)  # stopped on the way
    assert not sim.moving and np.allclose(sim.q, hold.joint_positions, atol=5e-3)
    # an old image of the awaited camera, after the arm stopped: never a setpoint
    used = core.counts["used"]
    rgb, _ = sim.render("eih")
    out = core.on_image(ImageRecord("eih", clock.t - 1.0, rgb))
    assert not out.publish and core.counts["used"] == used
    # a fresh one resumes the iterations
    out = core.on_image(ImageRecord("eih", clock.t, rgb))
    assert core.counts["used"] == used + 1 and out.node_status is NodeStatus.RUNNING


def test_clock_jump_restarts_the_event():
    clock = Clock()
    sim, core = SyntheticTomatoSim(), TomatoNodeCore(clock=clock)
    _loop(core, sim, clock, 0.3)
    assert core.counts["setpoints"] >= 1
    clock.t -= 5.0
    out = core.tick()
    assert out.node_status is NodeStatus.TIME_JUMP and core.counts["time_jumps"] == 1
    assert core.placement.controller.phase is EventPhase.SELECT
    outs = _loop(core, sim, clock, 10.0)  # a new event from the new clock
    assert core.outcome is not None and core.outcome.end is EventEnd.CONVERGED and outs
