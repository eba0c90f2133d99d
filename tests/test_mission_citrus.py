"""The citrus harvest mission on the MuJoCo grove: fruit mapped from pixels, approached, gripped, detached, carried
back and dropped on one persistent world; the detach-failure path; determinism."""

from dataclasses import replace

import numpy as np
import pytest

from harvest_servo.config.load import load_config
from harvest_servo.robots.panda import panda
from harvest_servo.runs.mission_citrus import CitrusSkills, MissionCitrusWorld, run_citrus_mission
from harvest_servo.runs.simulate_citrus import START_CAMERA
from harvest_servo.worlds.arm_world import place_arm_for_camera
from harvest_servo.worlds.mj.arm import PANDA_CAM_IN_FLANGE
from harvest_servo.worlds.mj.citrus_world import MjCitrusSetup, look_at
from harvest_servo.worlds.mj.grove import GroveParams
from harvest_servo.worlds.mj.render import gl_backend


def _gl() -> bool:
    try:
        return gl_backend() is not None
    except Exception:
        return False


pytestmark = pytest.mark.skipif(not _gl(), reason="no OpenGL backend (EGL or OSMesa) can be created here")

GROVE = GroveParams(n_fruit=2, n_leaves=20, seed=0)


@pytest.fixture(scope="module")
def mission():
    return run_citrus_mission(GROVE, seed=0)


def _survey(perception: str):
    setup = MjCitrusSetup(grove=GROVE, physics_dt=1.0 / 600.0)
    world = MissionCitrusWorld(setup, 0, place_arm_for_camera(panda(), PANDA_CAM_IN_FLANGE, START_CAMERA))
    world.reset(np.random.default_rng([0, 1]))
    skills = CitrusSkills(world, load_config("mehta2016-panda"), perception=perception)
    assert skills.hand.rgb == skills.fixed.rgb == (perception == "color")  # the approach's cameras read pixels
    try:
        r = skills.survey()
    finally:
        skills.close()
    return r, skills.events[0]["truth"], setup


def test_a_short_mission_from_pixels_harvests_fruit(mission):
    # perception "color": the survey and the approach's hand and fixed cameras detect the fruit from RGB pixels
    report, extra = mission
    j = report.to_json()
    assert j["present"] == 2 and j["detected"] >= 1
    assert j["harvested"] >= 1 and j["success_rate"] > 0
    assert j["cycle_s_mean"] is not None and 1.0 < j["cycle_s_mean"] < 30.0
    # the weld released, the fruit carried back to the start pose and dropped there
    assert extra["harvested_truth"] and set(extra["harvested_truth"]) <= set(extra["detached"])
    steps = [e["skill"] for e in extra["events"]]
    for s in ("survey", "approach", "grip", "detach", "retrieve", "drop", "dropped"):
        assert s in steps
    assert extra["real_time_factor"] > 0 and extra["sim_s"] == pytest.approx(report.total_s, abs=0.1)


def test_the_survey_maps_the_fruit_in_view():
    r, truth, setup = _survey("segmentation")
    assert len(r.observations) == 2
    for o in r.observations:
        assert np.min(np.linalg.norm(truth - o.mean, axis=1)) < 0.05  # within a few cm of the truth
    r, truth, setup = _survey("color")  # from pixels: the depth from size is the weak direction (occlusion)
    assert len(r.observations) == 2
    c = setup.fixed_pose.t
    for o in r.observations:
        ray = (o.mean - c) / np.linalg.norm(o.mean - c)
        d = truth - c
        across = np.linalg.norm(d - np.outer(d @ ray, ray), axis=1)
        assert np.min(across) < 0.02  # on the fruit's line of sight within 2 cm
        assert o.label.name == "RIPE"


def test_a_stem_too_strong_to_pull_is_a_detach_failure():
    report, extra = run_citrus_mission(replace(GROVE, detach_force_n=500.0), seed=0, max_attempts=2)
    j = report.to_json()
    assert j["harvested"] == 0 and sum(j["failures"].values()) == 2  # both fruit failed, after the retries
    assert j["failures"].get("detach_failed", 0) >= 1 and len(j["attempts"]) == 4
    by_fruit: dict[int, list[str]] = {}
    for a in j["attempts"]:
        by_fruit.setdefault(a["fruit_id"], []).append(a["cause"])
    assert ["detach_failed", "detach_failed"] in by_fruit.values()  # gripped twice, the stem held twice
    assert not extra["detached"]  # no weld released


def test_same_seed_same_report(mission):
    again, _ = run_citrus_mission(GROVE, seed=0)
    assert again.to_json() == mission[0].to_json()


def test_the_mission_log_and_outputs(mission, tmp_path):
    from mcap.reader import make_reader

    from harvest_servo.mission.mission import MissionStep
    from harvest_servo.runs.simulation import write_mission
    from harvest_servo.stages.records import Status

    report, extra = mission
    log = extra["run_log"]
    (st,) = log.statuses
    steps = st.fields["step"][1]
    assert steps[0] is MissionStep.SURVEY
    # the log follows the mission: each harvest step appears, in the mission's order for the first fruit
    first = [s for i, s in enumerate(steps) if i == 0 or s is not steps[i - 1]]
    assert first[:7] == [MissionStep.SURVEY, MissionStep.APPROACH, MissionStep.GRIP, MissionStep.DETACH,
                         MissionStep.RETRIEVE, MissionStep.DROP, MissionStep.APPROACH]
    statuses = st.fields["status"][1]
    assert all(s is Status.OK for s, k in zip(statuses, steps, strict=True) if k is not MissionStep.APPROACH)
    # sampled at LOG_HZ over the whole mission
    assert log.time_span[1] == pytest.approx(extra["sim_s"], abs=0.2)
    assert np.median(np.diff(st.t)) == pytest.approx(0.1, abs=0.02)
    # the survey's fixed-camera detections are the mapped fruit; the hand camera saw the target during the approach
    dets = {d.camera: d for d in log.detections}
    assert len(dets["fixed"].detections[0]) == report.detected
    hand_seen = [bool(d) for d, k in zip(dets["cih"].detections, steps, strict=True) if k is MissionStep.APPROACH]
    assert np.mean(hand_seen) > 0.5
    assert all(not d for d, k in zip(dets["cih"].detections, steps, strict=True) if k is MissionStep.GRIP)
    files = write_mission(report, extra, tmp_path, world="citrus grove", controller="robust_citrus",
                          perception="color")
    assert {"metrics.json", "report.md", "mission_timeline.png", "run.mcap"} <= set(files)
    with open(tmp_path / "run.mcap", "rb") as f:
        topics = {c.topic for c in make_reader(f).get_summary().channels.values()}
    assert {"/mission/status", "/tf", "/scene/fruit", "/camera_fixed/detections"} <= topics
    att = report.to_json()["attempts"]
    assert att[0]["start_s"] == pytest.approx(1.0 / 30.0)  # after the survey: one frame of the 30 Hz camera
    for a in att:
        assert sum(a["step_s"]) == pytest.approx(a["duration_s"])


def _grip_in_front(swing_deg: float, **options):
    """The grip skill alone: the hand camera 0.145 m from a fruit's rest position (the IR switch), looking at it,
    the stems swung ``swing_deg`` out at the start, no wind."""
    grove = GroveParams(n_fruit=2, n_leaves=0, seed=0)
    setup = MjCitrusSetup(grove=grove, physics_dt=1.0 / 600.0)
    start = place_arm_for_camera(panda(), PANDA_CAM_IN_FLANGE, START_CAMERA)
    rest = np.array(MissionCitrusWorld(setup, 0, start).grove.fruit[0].rest_position_m)
    ray = (rest - START_CAMERA.t) / np.linalg.norm(rest - START_CAMERA.t)
    q = place_arm_for_camera(panda(), PANDA_CAM_IN_FLANGE, look_at(rest - 0.145 * ray, rest), start)
    world = MissionCitrusWorld(setup, 0, q, wind=False, initial_swing_deg=swing_deg)
    world.reset(np.random.default_rng([0, 1]))
    skills = CitrusSkills(world, load_config("mehta2016-panda"), **options)
    skills.reached = 0
    try:
        r = skills._grip()
        opening = world.arm.gripper_opening(world.data)
    finally:
        skills.close()
    return r, skills, opening


def test_the_grip_opens_wide_and_the_optional_servo_holds_the_swinging_fruit():
    r, skills, opening = _grip_in_front(20.0)
    assert skills.grip_opening_m == pytest.approx(skills.world.arm_info.max_opening_m)  # the full 90 mm
    assert skills.grip_log[0]["frames"] == 0  # no servo by default: the blind forward move
    assert r.ok and skills.held == 0 and opening < 0.08
    r, skills, opening = _grip_in_front(20.0, grip_servo=True)
    assert r.ok and skills.held == 0 and opening < 0.08  # both jaws on the fruit, squeezed
    (log,) = skills.grip_log
    assert log["tracked"] >= 0.8 * log["frames"] > 0  # the hand camera kept the fruit through the forward move
    assert 0.0 <= log["waited_s"] <= skills.grip_wait_s + 1e-9  # held the depth while the fruit was off the axis


def test_the_grip_options_are_checked():
    from harvest_servo.errors import InvalidParameterError

    with pytest.raises(InvalidParameterError, match="grip_opening_m"):
        _grip_in_front(0.0, grip_opening_m=0.2)
