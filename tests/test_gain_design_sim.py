"""The inverse gain design of Sect. 6 checked by simulation: the run finishes within the requested time."""

from dataclasses import replace

import numpy as np

from harvest_servo.experiments.mehta2016.reproduction import Mehta2016Config, gain_design_check


def test_designed_gains_meet_requested_cycle_time():
    cfg = replace(Mehta2016Config(), duration_s=4.0)
    res = gain_design_check(cfg, np.random.default_rng(0), quick=True)
    (case,) = res["cases"]
    assert case["bound_total_s"] <= case["requested_cycle_time_s"] + 1e-6
    assert case["simulated_cycle_time_s"] is not None
    assert case["within_request"]
