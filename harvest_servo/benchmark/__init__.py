"""Issue 10's harvest benchmark, as pure definitions: the scenario table (:mod:`.scenarios`), the controller table
(:mod:`.controllers`) and the statistics with confidence intervals (:mod:`.stats`). Running them is
:mod:`harvest_servo.runs.benchmark`; the command line ``harvest-servo benchmark`` (:mod:`harvest_servo.cli.benchmark`).
"""

from harvest_servo.benchmark.controllers import BENCH_CONTROLLERS, BenchController, bench_controller
from harvest_servo.benchmark.scenarios import BENCH_SCENARIOS, DEFAULT_SCENARIOS, BenchScenario, bench_scenario
from harvest_servo.benchmark.stats import Interval, mean_interval, wilson_interval

__all__ = ["BENCH_CONTROLLERS", "BENCH_SCENARIOS", "DEFAULT_SCENARIOS", "BenchController", "BenchScenario",
           "Interval", "bench_controller", "bench_scenario", "mean_interval", "wilson_interval"]
