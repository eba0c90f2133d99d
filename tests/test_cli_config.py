"""``harvest-servo config show | check``: what ``show`` prints loads back to the same configuration; bad files and
overrides exit 2 with one line naming the key path."""

import pytest

from harvest_servo.cli import main
from harvest_servo.config.load import load_config
from harvest_servo.config.presets import PRESETS, preset


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_show_then_check_round_trips(name, tmp_path, capsys):
    assert main(["config", "show", name]) == 0
    text = capsys.readouterr().out
    f = tmp_path / f"{name}.yaml"
    f.write_text(text)
    assert load_config(f) == preset(name)
    assert main(["config", "check", str(f)]) == 0
    assert "ok" in capsys.readouterr().out


def test_set_overrides_show(capsys, tmp_path):
    assert main(["config", "show", "mehta2016", "--set", "controller.gains.k_omega=2.5"]) == 0
    f = tmp_path / "c.yaml"
    f.write_text(capsys.readouterr().out)
    assert load_config(f).controller.gains.k_omega == 2.5


@pytest.mark.parametrize("argv, needle", [
    (["config", "show", "mehta2016", "--set", "controller.gains.k_omega=-1"], "controller.gains.k_omega"),
    (["config", "show", "mehta2016", "--set", "controller.gains.k_omgea=1"], "did you mean k_omega"),
    (["config", "check", "/nonexistent/file.yaml"], "FILE"),
])
def test_bad_input_exits_2_with_one_line(argv, needle, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0]


def test_bad_file_names_the_key(tmp_path, capsys):
    f = tmp_path / "bad.yaml"
    f.write_text("world:\n  kind: citrus_kinematic\n  fruit:\n    d_ox_mm: -3\n")
    assert main(["config", "check", str(f)]) == 2
    assert "world.fruit.d_ox_mm" in capsys.readouterr().err
