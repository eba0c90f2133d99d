"""Collision monitoring in the kinematic citrus world (issue 10): the fruit's stem and configured branch capsules
against the robot's capsule model, through the safety stage; the joint-acceleration key on the Panda."""

from __future__ import annotations

import math
from collections import Counter
from types import SimpleNamespace

import numpy as np
import pytest

from harvest_servo.analysis.depth_from_size import FruitGeometry
from harvest_servo.config import ConfigKeyError, from_yaml, load_config, to_yaml
from harvest_servo.config.schema import SafetySection
from harvest_servo.geometry.se3 import SE3
from harvest_servo.geometry.twist import Twist
from harvest_servo.runs.citrus import run_citrus_config
from harvest_servo.safety.collision import CapsuleSet, capsule_distance
from harvest_servo.safety.limits import TwistLimits
from harvest_servo.safety.servo_safety import build_safety_stage
from harvest_servo.stages.records import Command, CommandKind, RobotState, Status
from harvest_servo.worlds.citrus_collision import STEM_NAME, CitrusSceneDistance, camera_sphere, stem_pivot
from harvest_servo.worlds.citrus_world import CitrusScene, CitrusWorld, FreeFlyingCamera
from harvest_servo.worlds.fruit_motion import GustSway, PendulumSway


def _world(cam_t, phase=(0.0, 1.3), r=0.4) -> CitrusWorld:
    B = len(phase)
    fruit = np.tile([0.5, 0.4, 2.5], (B, 1))
    scene = CitrusScene(fruit, fruit.copy(), PendulumSway(np.full(B, r), phase=np.asarray(phase)),
                        FruitGeometry(0.038, 0.036), 1.0, 0.15, 0.0)
    R = np.broadcast_to(np.eye(3), (B, 3, 3)).copy()
    return CitrusWorld(FreeFlyingCamera(SE3(R, np.tile(cam_t, (B, 1)))), scene)


def _state(world: CitrusWorld) -> RobotState:
    return RobotState(world.truth().camera_pose)


def test_the_stem_capsule_matches_brute_force_sampling_as_the_fruit_sways():
    world = _world([0.62, 0.35, 2.3])
    prov = CitrusSceneDistance(world, camera_sphere(0.04), stem_radius_m=0.005)
    s = np.linspace(0.0, 1.0, 40001)[:, None]
    for t in np.linspace(0.0, 1.0, 9):
        world.set_time(float(t))
        prox = prov.min_distance(_state(world))
        pivot, fruit = prov.stem()
        np.testing.assert_allclose(np.linalg.norm(fruit - pivot, axis=-1), 0.4, atol=1e-12)  # a rigid stem
        np.testing.assert_allclose(pivot, stem_pivot(world.scene.motion, world.scene.fruit_b0))
        for b in range(world.batch):
            pts = pivot[b] + s * (fruit[b] - pivot[b])
            c = world.truth().camera_pose.t[b]
            brute = float(np.min(np.linalg.norm(pts - c, axis=-1))) - 0.04 - 0.005
            assert prox.distance_m[b] == pytest.approx(brute, abs=1e-7)
            np.testing.assert_allclose(prox.point_m[b], c - 0.04 * prox.normal[b], atol=1e-12)
            assert prov.last_obstacle[b] == STEM_NAME
    # the pivot is the sway's, also under a gust
    gust = GustSway(world.scene.motion, 0.5, np.array([0.3, 0.0, 0.0]))
    np.testing.assert_allclose(stem_pivot(gust, world.scene.fruit_b0), pivot)


def _cmd(v) -> Command:
    return Command(CommandKind.TWIST, np.zeros(1, int), twist=Twist(np.atleast_2d(np.asarray(v, float)),
                                                                     np.zeros((1, 3)), "cih"))


def test_inside_the_halt_distance_an_approach_halts_and_moving_away_is_allowed():
    world = _world([0.0, 0.0, 0.0], phase=(0.0,))
    # a branch across the optical axis (camera z = base z), 10 mm from the camera sphere's surface
    branch = CapsuleSet(np.array([[-0.5, 0.0, 0.07]]), np.array([[0.5, 0.0, 0.07]]), np.array([0.02]))
    prov = CitrusSceneDistance(world, camera_sphere(0.04), branch, stem_radius_m=0.003)
    stage = build_safety_stage(TwistLimits(), SafetySection(collision_decelerate_m=0.1, collision_halt_m=0.02),
                               distance=prov)
    est = SimpleNamespace(stamp_s=math.nan)
    out = stage.filter(_cmd([0.0, 0.0, 0.2]), est, _state(world), 0.0, 0.01)
    assert Status(int(out.status[0])) is Status.HALT_COLLISION and np.all(np.asarray(out.twist.v) == 0.0)
    out = stage.filter(_cmd([0.0, 0.0, -0.2]), est, _state(world), 0.01, 0.01)
    assert Status(int(out.status[0])) is Status.OK and np.reshape(out.twist.v, 3)[2] == -0.2
    # between the distances: scaled linearly
    world.body.t[:] = [0.0, 0.0, -0.04]  # gap 0.05 m
    out = stage.filter(_cmd([0.0, 0.0, 0.2]), est, _state(world), 0.02, 0.01)
    assert Status(int(out.status[0])) is Status.DECELERATE_COLLISION
    assert np.reshape(out.twist.v, 3)[2] == pytest.approx(0.2 * (0.05 - 0.02) / 0.08)
    assert prov.last_obstacle == ["capsule_0"]


def _branch_across_the_path() -> tuple[np.ndarray, np.ndarray]:
    """A branch (mm) across the free flyer's path of the mehta2016 preset, at its position after 0.6 s."""
    p = np.array([0.17304289, 0.24733948, 1.65088315])
    d = np.array([0.0755, 0.0715, 0.3853])
    u = np.cross(d / np.linalg.norm(d), [1.0, 0.0, 0.0])
    u /= np.linalg.norm(u)
    return (p - 0.3 * u) * 1000.0, (p + 0.3 * u) * 1000.0


def test_an_approach_slows_down_and_never_gets_closer_than_the_halt_distance_to_a_branch():
    a, b = _branch_across_the_path()
    obstacle = {"from_mm": a.tolist(), "to_mm": b.tolist(), "radius_mm": 20.0}
    base = {"duration_s": 2.0, "world.obstacles": [obstacle]}
    free = run_citrus_config(load_config("mehta2016", base))
    P = free.log.transforms[0].pose.t
    gap = capsule_distance(P, P, 0.04, a / 1000.0, b / 1000.0, 0.02)[0]
    assert gap.min() < 0.0  # unmonitored, the camera passes through the branch
    cfg = load_config("mehta2016", {**base, "safety.collision_decelerate_m": 0.1, "safety.collision_halt_m": 0.02})
    res = run_citrus_config(cfg)
    P = res.log.transforms[0].pose.t
    gap = capsule_distance(P, P, 0.04, a / 1000.0, b / 1000.0, 0.02)[0]
    statuses = Counter(res.log.statuses[0].fields["status"][1])
    assert statuses[Status.DECELERATE_COLLISION] > 100
    assert gap.min() >= 0.02 - 1e-9 and gap[-1] < 0.021  # stopped at the halt distance
    speed = np.linalg.norm(np.diff(P, axis=0), axis=-1) / np.diff(res.log.transforms[0].t)
    near = gap[1:] < 0.05
    assert near.any() and speed[near].max() < 0.5 * speed.max()


def test_the_default_numbers_are_unchanged_and_obstacles_alone_change_nothing():
    plain = run_citrus_config(load_config("mehta2016", ["duration_s=1.0"]), log=False).metrics
    a, b = _branch_across_the_path()
    ob = load_config("mehta2016", {"duration_s": 1.0, "world.obstacles": [
        {"from_mm": a.tolist(), "to_mm": b.tolist(), "radius_mm": 20.0}]})
    assert run_citrus_config(ob, log=False).metrics == plain
    assert from_yaml(to_yaml(ob)) == ob
    assert load_config("mehta2016").world.obstacles == () and load_config("mehta2016").safety.joint_accel_max_rad_s2 \
        is None


def test_the_joint_acceleration_key_acts_on_the_panda_and_is_refused_on_the_free_flyer():
    def camera_speed(overrides):
        tf = run_citrus_config(load_config("mehta2016-panda", ["duration_s=1.0", *overrides])).log.transforms[0]
        return np.linalg.norm(np.diff(tf.pose.t, axis=0), axis=-1) / np.diff(tf.t)

    plain, slow = camera_speed([]), camera_speed(["safety.joint_accel_max_rad_s2=2.0"])
    assert slow.max() < 0.5 * plain.max()  # 2 rad/s^2 for 1 s: the joints (and so the camera) stay slow
    with pytest.raises(ConfigKeyError, match=r"safety\.joint_accel_max_rad_s2"):
        run_citrus_config(load_config("mehta2016", ["duration_s=0.1", "safety.joint_accel_max_rad_s2=2.0"]))
    with pytest.raises(ConfigKeyError, match=r"safety\.joint_accel_max_rad_s2"):
        load_config("mehta2016", ["safety.joint_accel_max_rad_s2=0"])


def test_the_panda_is_monitored_along_its_links():
    cfg = load_config("mehta2016-panda", {"duration_s": 0.3, "safety.collision_decelerate_m": 0.1})
    assert run_citrus_config(cfg, log=False).metrics["duration_s"] == pytest.approx(0.3)


@pytest.mark.parametrize(("obstacle", "key", "words"), [
    ({"from_mm": [0, 0, 0], "to_mm": [0, 0, 100], "radius_mm": -5.0}, "world.obstacles.0.radius_mm", "> 0"),
    ({"from_mm": [0, 0, 0], "to_mm": [0, 0, 100], "radius_mm": 1e9}, "world.obstacles.0.radius_mm", "<= 10000"),
    ({"from_mm": [0, 0, 0], "to_mm": [0, 0, 100]}, "world.obstacles.0.radius_mm", "required"),
    ({"from_mm": [0, 0, 1e9], "to_mm": [0, 0, 100], "radius_mm": 5.0}, "world.obstacles.0.from_mm.2", "100000"),
    ({"from_mm": [0, 0, 0], "to_mm": [0, float("nan"), 100], "radius_mm": 5.0}, "world.obstacles.0.to_mm.1",
     "finite"),
    ({"from_mm": [0, 0, 0], "to_mm": [0, 0, 100], "radius_mm": 5.0, "radius": 1}, "world.obstacles.0.radius",
     "unknown key"),
])
def test_obstacle_config_errors_name_the_key(obstacle, key, words):
    with pytest.raises(ConfigKeyError) as err:
        load_config("mehta2016", {"world.obstacles": [obstacle]})
    text = str(err.value)
    assert key in text and words in text, text


def test_the_collision_rule_runs_in_the_kinematic_citrus_world():
    # the citrus world now gives a distance provider: configuring the rule there runs (it raised before)
    cfg = load_config("mehta2016", {"duration_s": 0.05, "safety.collision_decelerate_m": 0.1})
    assert run_citrus_config(cfg, log=False).metrics["duration_s"] == pytest.approx(0.05)
