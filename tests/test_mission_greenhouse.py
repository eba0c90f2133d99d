"""The tomato mission on the MuJoCo greenhouse: consecutive events, failed fruit left out after the retry limit,
mission metrics; the target estimator's exclusion list."""

import numpy as np
import pytest

from harvest_servo.perception.target_selection import EthDetection
from harvest_servo.perception.tomato_pixels import TomatoPerception
from harvest_servo.runs.mission_greenhouse import mission_metrics, run_greenhouse_mission
from harvest_servo.runs.simulation import FruitOutcome, SimulationResult
from harvest_servo.worlds.mj.greenhouse import GreenhouseParams

CLEAR = GreenhouseParams(seed=3, leaves_per_plant=0, plants_per_row=1, trusses_per_plant=1,
                         tomatoes_per_truss=(2, 2), ripe_fraction=1.0)
#: one truss of three, two ripe and one unripe (fruit 1), no leaves
MIXED = GreenhouseParams(seed=3, leaves_per_plant=0, plants_per_row=1, trusses_per_plant=1,
                         tomatoes_per_truss=(3, 3), ripe_fraction=0.5)


def _gl_ok() -> bool:
    from harvest_servo.worlds.mj.render import gl_backend

    try:
        return gl_backend() is not None
    except Exception:  # no GL context at all
        return False


def test_excluded_positions_are_left_out_of_the_selection():
    from harvest_servo.estimation.tomato_target import TomatoTargetEstimator

    est = TomatoTargetEstimator(region=None)  # type: ignore[arg-type]  (the region is not reached here)
    boxes = [EthDetection(100.0, 50.0, 0.5, 40.0, 0.95, True, 1), EthDetection(300.0, 60.0, 0.5, 40.0, 0.95, True, 2)]
    assert all(est._kept(b) for b in boxes)
    est.exclude(103.0, 52.0)
    assert [est._kept(b) for b in boxes] == [False, True]
    est.reset()  # a new event keeps the mission's memory
    assert not est._kept(boxes[0])


def test_mission_metrics_count_events_and_causes():
    def f(i, ok, cause):
        return FruitOutcome(i, ok, 5.0 if ok else None, 1.0, {}, 8.0, {"cause": cause})

    r = SimulationResult("greenhouse", "dual_camera_ibvs", [f(3, False, "pedicel_occlusion"), f(3, True, "none"),
                                                            f(5, True, "none"), f(-1, False, "no_target")], 20.0, 2.0)
    m = mission_metrics(r, present=4)
    assert (m["present"], m["detected"], m["attempted"], m["harvested"]) == (4, 2, 3, 2)
    assert m["failures"] == {"pedicel_occlusion": 1} and m["success_rate"] == pytest.approx(2 / 3)
    assert m["cycle_s_mean"] == 5.0


def test_a_clear_plant_is_harvested_and_the_mission_stops_when_nothing_is_left():
    if not _gl_ok():
        pytest.skip("no OpenGL backend (EGL or OSMesa) can be created here")
    result, m = run_greenhouse_mission(CLEAR, video=False, perception=TomatoPerception.MODEL)
    assert m["present"] >= 1 and m["harvested"] >= 1
    assert m["attempted"] <= 2 * m["present"] and m["harvested"] <= m["attempted"]
    assert result.fruits[-1].fruit_id == -1 or len(result.fruits) == 2 * m["present"]  # ended: nothing left
    assert np.isfinite(m["cycle_s_mean"])


def test_a_mission_from_pixels_harvests_ripe_fruit_and_leaves_the_unripe_on_the_plant():
    if not _gl_ok():
        pytest.skip("no OpenGL backend (EGL or OSMesa) can be created here")
    import mujoco

    from harvest_servo.worlds.mj.greenhouse import add_greenhouse

    toms = add_greenhouse(mujoco.MjSpec(), MIXED).tomatoes
    unripe = [i for i, t in enumerate(toms) if not t.ripe]
    assert unripe and any(t.ripe for t in toms)
    result, m = run_greenhouse_mission(MIXED, video=False)  # the mission's default: colour from pixels
    assert result.settings["perception"] == "color"
    assert m["harvested"] >= 1 and np.isfinite(m["cycle_s_mean"])
    assert all(toms[f.fruit_id].ripe for f in result.fruits if f.fruit_id >= 0)  # only ripe fruit selected
    last = result.log.fruit.centres[-1]  # NaN once picked
    assert np.all(np.isfinite(last[unripe]))  # the unripe fruit are still on the plant
    assert result.log is not None and len(result.log.statuses) >= 1  # the MCAP log's content is filled


def test_simulate_greenhouse_mission_cli(tmp_path, capsys):
    import json

    from harvest_servo.cli import main

    if not _gl_ok():
        pytest.skip("no OpenGL backend (EGL or OSMesa) can be created here")
    out = tmp_path / "g"
    assert main(["simulate", "--world", "greenhouse", "--controller", "dual-camera-ibvs", "--mission",
                 "--perception", "color", "--scene-seed", "3", "--no-video", "--out", str(out)]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    m = metrics["mission"]
    assert {"present", "detected", "attempted", "harvested", "success_rate", "cycle_s_mean", "cycle_s_p95",
            "failures"} <= set(m)
    assert m["attempted"] >= 1 and metrics["perception"] == "color"
    assert "perception color" in capsys.readouterr().out


@pytest.mark.parametrize("args, flag", [(["--controller", "robust_citrus"], "--controller"),
                                        (["--perception", "segmentation"], "--perception")])
def test_simulate_greenhouse_rejects_other_controllers_and_perceptions(tmp_path, capsys, args, flag):
    from harvest_servo.cli import main

    assert main(["simulate", "--world", "greenhouse", "--mission", *args, "--out", str(tmp_path / "x")]) == 2
    assert flag in capsys.readouterr().err
