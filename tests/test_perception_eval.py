"""Perception evaluation on rendered scenes and the ``perception eval | detect`` commands (fast: small scenes)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from harvest_servo.cli import perception as perception_cli
from harvest_servo.cli import run_command
from harvest_servo.cli.inputs import Parser
from harvest_servo.runs.perception_eval import evaluate_perception, render_scene

pytest.importorskip("mujoco")


def _parser() -> Parser:
    p = Parser(prog="harvest-servo")
    sub = p.add_subparsers(dest="command", required=True)
    perception_cli.add_parser(sub)
    return p


def _run(argv: list[str]) -> int:
    p = _parser()
    try:
        ns = p.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    return run_command(ns.func, ns)


def _no_nan(x: object) -> None:
    if isinstance(x, float):
        assert math.isfinite(x)
    elif isinstance(x, dict):
        for v in x.values():
            _no_nan(v)
    elif isinstance(x, list):
        for v in x:
            _no_nan(v)


@pytest.fixture(scope="module")
def result() -> dict:
    return evaluate_perception("citrus", 3, [0.0, 0.3], seed=0)


def test_evaluation_is_sane(result: dict) -> None:
    rows = {(r["occlusion"], r["detector"]): r for r in result["levels"]}
    clear = rows[(0.0, "color")]
    assert clear["n_fruit"] >= 3
    assert clear["precision"] >= 0.9 and clear["recall"] >= 0.6
    assert clear["centroid_px_median"] <= 3.0
    # fruit behind other fruit (and the grove's branches) count as occluded at level 0 too (the ground truth's
    # full silhouettes); the outer-canopy leaves of level 0.3 add to that
    assert clear["occlusion_measured"] < 0.2
    occ = rows[(0.3, "color")]
    assert occ["occlusion_measured"] > clear["occlusion_measured"] + 0.1
    assert occ["depth_error_pct_median"] < occ["depth_error_pct_median_without_fit"]
    seg = rows[(0.0, "segmentation")]
    assert seg["precision"] == 1.0 and seg["recall"] == 1.0
    _no_nan(result)
    json.dumps(result, allow_nan=False)
    assert isinstance(result["missed"], list) and result["targets"]


def test_eval_cli_writes_files_and_rejects_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "ev"
    assert _run(["perception", "eval", "--world", "citrus", "--scenes", "1", "--occlusion", "0,0.3",
                 "--out", str(out), "--json"]) == 0
    res = json.loads((out / "perception.json").read_text())
    assert len(res["levels"]) == 4
    assert json.loads(capsys.readouterr().out)["world"] == "citrus"
    assert "| occlusion" in (out / "report.md").read_text()
    assert (out / "perception.png").stat().st_size > 0
    for bad, flag in ((["--occlusion", "0,x"], "--occlusion"), (["--occlusion", "0,1.5"], "--occlusion"),
                      (["--scenes", "0"], "--scenes")):
        assert _run(["perception", "eval", *bad, "--out", str(tmp_path / "bad")]) == 2
        err = capsys.readouterr().err.strip()
        assert flag in err and len(err.splitlines()) == 1


@pytest.fixture(scope="module")
def grove_frame() -> np.ndarray:
    return render_scene("citrus", 0.0, 0).rgb


def test_detect_png_and_video(tmp_path: Path, grove_frame: np.ndarray, capsys: pytest.CaptureFixture) -> None:
    png = tmp_path / "grove.png"
    cv2.imwrite(str(png), grove_frame[..., ::-1])
    out = tmp_path / "det"
    assert _run(["perception", "detect", str(png), "--out", str(out)]) == 0
    d = json.loads((out / "detections.json").read_text())
    assert len(d["images"]) == 1 and len(d["images"][0]["detections"]) >= 1
    det0 = d["images"][0]["detections"][0]
    assert {"centroid_px", "area_px2", "axes_px", "label", "confidence", "fitted"} <= set(det0)
    assert (out / "grove_det.png").is_file()

    import imageio.v2 as imageio

    mp4 = tmp_path / "clip.mp4"
    with imageio.get_writer(str(mp4), fps=5, macro_block_size=1) as w:
        for k in range(5):
            w.append_data(np.roll(grove_frame, 2 * k, axis=1))
    out2 = tmp_path / "det2"
    assert _run(["perception", "detect", str(mp4), "--out", str(out2)]) == 0
    d2 = json.loads((out2 / "detections.json").read_text())
    assert [r["frame"] for r in d2["images"]] == [0, 1, 2, 3, 4]
    assert all(r["detections"] for r in d2["images"])
    assert (out2 / "clip_det.mp4").stat().st_size > 0
    capsys.readouterr()

    assert _run(["perception", "detect", str(tmp_path / "missing.png"), "--out", str(tmp_path / "x")]) == 2
    assert "missing.png" in capsys.readouterr().err
    junk = tmp_path / "junk.png"
    junk.write_bytes(b"not an image")
    assert _run(["perception", "detect", str(junk), "--out", str(tmp_path / "y")]) == 2
    err = capsys.readouterr().err.strip()
    assert "junk.png" in err and len(err.splitlines()) == 1


ISSUE_KEYS = {"occlusion", "detector", "precision", "recall", "centroid_px_median", "centroid_px_p95",
              "depth_error_pct_median", "depth_error_pct_median_without_fit"}


def test_greenhouse_eval_has_the_issue_keys_finite_or_null() -> None:
    res = evaluate_perception("greenhouse", 1, [0.0], seed=3)
    assert {r["detector"] for r in res["levels"]} == {"color", "segmentation"}
    for r in res["levels"]:
        assert ISSUE_KEYS <= set(r)
        for k in ISSUE_KEYS - {"detector"}:
            assert r[k] is None or (isinstance(r[k], float) and math.isfinite(r[k]))
    color = next(r for r in res["levels"] if r["detector"] == "color")
    assert color["n_fruit"] >= 5 and color["recall_70"] >= 0.6 and color["precision"] >= 0.8, color  # a hard scene


def test_ground_truth_silhouettes_count_fruit_behind_fruit_as_occluded() -> None:
    sc = render_scene("greenhouse", 0.0, 3)
    F = len(sc.visible_px)
    assert sc.silhouette.shape == (F, *sc.owner.shape)
    ious, behind = [], 0
    for k in range(F):
        own, sil = sc.owner == k, sc.silhouette[k]
        if sil.sum() >= 100 and not sc.clipped[k]:
            np.testing.assert_allclose(sc.centre_px[k], np.argwhere(sil)[:, ::-1].mean(0))
            if own.sum() >= 0.97 * sil.sum():  # not hidden by another fruit: the exact outline is the render's
                ious.append((own & sil).sum() / (own | sil).sum())
            elif own.sum() < 0.8 * sil.sum():  # another fruit in front: occluded, although no leaf hides it
                behind += 1
                assert sc.fraction[k] < 0.85
    assert len(ious) >= 3 and min(ious) > 0.95
    assert behind >= 1
    assert np.all(sc.fraction <= 1.0)


def test_detect_directory_and_missing_camera(tmp_path: Path, grove_frame: np.ndarray,
                                             capsys: pytest.CaptureFixture) -> None:
    d = tmp_path / "pics"
    d.mkdir()
    for k in range(2):
        cv2.imwrite(str(d / f"f{k}.png"), np.roll(grove_frame, 5 * k, axis=0)[..., ::-1])
    (d / "notes.txt").write_text("not a picture")
    out = tmp_path / "det"
    assert _run(["perception", "detect", str(d), "--out", str(out)]) == 0
    res = json.loads((out / "detections.json").read_text())
    assert [Path(r["file"]).name for r in res["images"]] == ["f0.png", "f1.png"]
    assert all(r["detections"] for r in res["images"])
    capsys.readouterr()
    empty = tmp_path / "empty"
    empty.mkdir()
    assert _run(["perception", "detect", str(empty), "--out", str(tmp_path / "e")]) == 2
    assert "empty" in capsys.readouterr().err
    # no camera on this machine (index 63 is free everywhere): a clear one-line error naming the flag, exit 2
    assert _run(["perception", "detect", "--camera", "63", "--out", str(tmp_path / "cam")]) == 2
    err = capsys.readouterr().err.strip()
    assert "--camera" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "cam").exists()
    assert _run(["perception", "detect", "--out", str(tmp_path / "none")]) == 2
    assert "--camera" in capsys.readouterr().err
