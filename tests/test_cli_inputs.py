"""Every subcommand and every option refuses bad values the same way: exit code 2, no traceback, exactly one
line on stderr that names the flag as typed (and, for numbers, the valid range).

The probes are generated from the parser itself (every leaf subcommand, every numeric option, every ``--out``),
so an option added later is probed without a change here. Nothing runs: the experiments, the demo, the analyses
and the servo scenario are replaced by functions that fail the test if a bad value ever reaches them.
"""

import os
import subprocess
import sys

import pytest

from harvest_servo.cli import build_parser, main
from harvest_servo.cli.inputs import NumberType, OutputDirType, leaf_parsers
from harvest_servo.experiments import registry

BAD_NUMBERS = ["-1", "nan", "inf", "-inf", "1e308", "-1e308"]
#: valid values of the options taking several numbers whose default is not a valid example
VALID_NARGS = {"--adaptive": ["4", "0.4", "30"]}
#: options that take MIN MAX-like pairs, and a reversed (min > max) example
REVERSED = {"--z-eth": ["0.7", "0.6"], "--z-eih": ["0.2", "0.1"], "--adaptive": ["0.4", "4", "30"]}




LEAVES = dict(leaf_parsers(build_parser()))


def _tiny_png() -> str:
    import tempfile

    import cv2
    import numpy as np

    path = os.path.join(tempfile.mkdtemp(prefix="hs-probe-"), "tiny.png")
    cv2.imwrite(path, np.zeros((4, 4, 3), np.uint8))
    return path


#: valid examples of required positional arguments (by dest) and required options (by flag)
POSITIONAL = {"config": "visp-4pts", "files": _tiny_png(), "bag": _tiny_png()}
REQUIRED = {"--cycle-time": "3", "--trials": "2", "--param": "controller.ibvs.lambda_=0.5,1"}


def _required_args(prefix, parser, out_dir, without):
    """Valid values for the required positionals and options of a subcommand, except the probed flag
    ``without``."""
    args = []
    for a in parser._actions:
        if not a.option_strings and a.required and a.dest in POSITIONAL:
            args.insert(0, POSITIONAL[a.dest])
            continue
        flag = a.option_strings[0] if a.option_strings else None
        if not a.required or flag is None or flag == without:
            continue
        if isinstance(a.type, OutputDirType):
            args += [flag, str(out_dir)]
        elif flag in REQUIRED:
            args += [flag, REQUIRED[flag]]
        else:  # pragma: no cover - a new required option needs a valid example here
            raise AssertionError(f"no valid example for the required {flag} of {' '.join(prefix)}")
    return args


def _numeric(parser):
    return [a for a in parser._actions
            if a.option_strings and (isinstance(a.type, NumberType) or a.type in (int, float))]


def _outs(parser):
    return [a for a in parser._actions if isinstance(a.type, OutputDirType)]


def _valid_rest(a):
    n = a.nargs if isinstance(a.nargs, int) else 1
    flag = a.option_strings[0]
    if flag in VALID_NARGS:
        return VALID_NARGS[flag]
    return [str(v) for v in a.default] if n > 1 else []


def _cases():
    for prefix, p in LEAVES.items():
        for a in _numeric(p):
            flag = a.option_strings[0]
            n = a.nargs if isinstance(a.nargs, int) else 1
            for bad in BAD_NUMBERS:
                if n == 1:
                    yield pytest.param(prefix, [f"{flag}={bad}"], flag, a, id=f"{'-'.join(prefix)} {flag}={bad}")
                    yield pytest.param(prefix, [flag, bad], flag, a, id=f"{'-'.join(prefix)} {flag} {bad}")
                else:
                    for i in range(n):
                        vals = list(_valid_rest(a))
                        vals[i] = bad
                        yield pytest.param(prefix, [flag, *vals], flag, a,
                                           id=f"{'-'.join(prefix)} {flag} {' '.join(vals)}")
            if flag in REVERSED:
                yield pytest.param(prefix, [flag, *REVERSED[flag]], flag, None,
                                   id=f"{'-'.join(prefix)} {flag} min>max")


@pytest.fixture(autouse=True)
def nothing_runs(monkeypatch):
    """A bad value that slips through fails the test instead of starting a run."""
    def refuse(*a, **k):
        raise AssertionError("a bad value reached the computation")

    for name in registry.names():
        monkeypatch.setattr(registry.get_experiment(name), "run", refuse)
    monkeypatch.setattr("harvest_servo.experiments.mehta2016.reproduction.demo_run", refuse)
    monkeypatch.setattr("harvest_servo.analysis.citrus_bounds.design_gains_for_cycle_time", refuse)
    monkeypatch.setattr("harvest_servo.analysis.dual_camera_gain.analyze_dual_camera_gain", refuse)
    monkeypatch.setattr("harvest_servo.runs.execute.execute", refuse)
    monkeypatch.setattr("harvest_servo.runs.trial.run_trial", refuse)
    monkeypatch.setattr("harvest_servo.runs.simulate_citrus.simulate_citrus", refuse)
    monkeypatch.setattr("harvest_servo.runs.perception_eval.evaluate_perception", refuse)
    try:
        import harvest_servo.scenarios.visp_4pts as v4
    except ImportError:  # pragma: no cover
        return
    monkeypatch.setattr(v4, "run_visp_4pts", refuse)


def _check(capsys, argv, flag, rng=None):
    rc = main(argv)
    err = capsys.readouterr().err
    assert rc == 2, f"{argv}: exit code {rc}, stderr {err!r}"
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, f"{argv}: {len(lines)} stderr lines: {err!r}"
    assert flag in lines[0], f"{argv}: {lines[0]!r} does not name {flag}"
    if rng is not None:
        assert rng in lines[0], f"{argv}: {lines[0]!r} does not give the valid range {rng}"
    return lines[0]


def test_probes_cover_every_subcommand_and_option():
    expected = {("demo",), ("analyze", "citrus-gains"), ("analyze", "dual-camera-gain")}
    expected |= {("reproduce", n) for n in registry.names()}
    assert expected <= set(LEAVES)
    flags = {a.option_strings[0] for p in LEAVES.values() for a in _numeric(p)}
    assert {"--seed", "--cycle-time", "--e-omega0", "--e-v2-0", "--r-f", "--r-b", "--image-ball",
            "--rotation-share", "--f-eth", "--f-eih", "--z-eth", "--z-eih"} <= flags
    for prefix in expected - {("analyze", "citrus-gains"), ("analyze", "dual-camera-gain")}:
        assert _outs(LEAVES[prefix]), prefix


@pytest.mark.parametrize("prefix, bad, flag, action", list(_cases()))
def test_bad_number(prefix, bad, flag, action, capsys, tmp_path):
    argv = [*prefix, *_required_args(prefix, LEAVES[prefix], tmp_path / "out", flag), *bad]
    rng = action.type.interval if action is not None and isinstance(action.type, NumberType) else None
    _check(capsys, argv, flag, rng)
    assert not (tmp_path / "out").exists()


def _out_probes(tmp_path):
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("not ours")
    probes = {"empty": "", "blank": "  ", "existing file": str(a_file), "under a file": str(a_file / "sub"),
              "non-empty foreign directory": str(foreign)}
    if os.path.isdir("/proc"):
        probes["uncreatable parent"] = "/proc/harvest-servo-probe/out"
    if os.geteuid() != 0:  # root may write anywhere
        ro = tmp_path / "read_only"
        ro.mkdir()
        ro.chmod(0o500)
        probes["read-only parent"] = str(ro / "out")
    return probes


@pytest.mark.parametrize("prefix", [k for k, p in LEAVES.items() if _outs(p)], ids="-".join)
def test_bad_out(prefix, capsys, tmp_path):
    for what, value in _out_probes(tmp_path).items():
        base = _required_args(prefix, LEAVES[prefix], tmp_path / "unused", "--out")
        assert _check(capsys, [*prefix, *base, "--out", value], "--out"), what
    assert (tmp_path / "foreign" / "notes.txt").read_text() == "not ours"
    assert not list(tmp_path.glob(".*tmp-*"))


@pytest.mark.parametrize("argv, flag", [
    (["reproduce", "mehta2016", "--out", "x", "--seed", "1.5"], "--seed"),
    (["reproduce", "mehta2016", "--out", "x", "--seed", "99999999999999999999"], "--seed"),
    (["reproduce", "mehta2016"], "--out"),
    (["analyze", "citrus-gains"], "--cycle-time"),
    (["analyze", "citrus-gains", "--cycle-time", "3", "--preset", "lab"], "--preset"),
    (["analyze", "citrus-gains", "--cycle-time", "3", "--cycle"], "--cycle"),  # no abbreviations
    (["analyze", "dual-camera-gain", "--z-eth", "0.5"], "--z-eth"),
    (["demo", "--bogus"], "--bogus"),
])
def test_usage_errors_are_one_line(argv, flag, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and flag in lines[0], err
    assert lines[0].startswith("harvest-servo")


def test_real_process_has_no_traceback(tmp_path):
    """The console entry in a real process: exit code 2, one stderr line, nothing on stdout."""
    a_file = tmp_path / "f"
    a_file.write_text("x")
    for argv, flag in ((["analyze", "citrus-gains", "--cycle-time", "1e308", "--json"], "--cycle-time"),
                       (["analyze", "citrus-gains", "--cycle-time", "3", "--image-ball", "-5"], "--image-ball"),
                       (["demo", "--out", str(a_file)], "--out"),
                       (["reproduce", "mehta2016", "--out", "", "--quick"], "--out")):
        r = subprocess.run([sys.executable, "-m", "harvest_servo.cli", *argv], capture_output=True, text=True,
                           timeout=120)
        assert r.returncode == 2, (argv, r.stderr)
        assert "Traceback" not in r.stderr and r.stdout == ""
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and flag in lines[0], (argv, r.stderr)
