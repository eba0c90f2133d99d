"""Run configuration: one YAML file per run, validated by pydantic into the library's frozen types.

:mod:`~harvest_servo.config.schema` (the models, seed units at the edge), :mod:`~harvest_servo.config.load`
(loading, ``key.path=value`` overrides, one error type :class:`ConfigKeyError`, YAML printing) and
:mod:`~harvest_servo.config.presets` (``mehta2016``, ``wang``, ``visp-4pts`` and the conversions to SI types).
"""

from harvest_servo.config.load import ConfigKeyError, from_yaml, load_config, parse_override, to_yaml
from harvest_servo.config.presets import PRESETS, preset
from harvest_servo.config.schema import RunConfig

__all__ = ["PRESETS", "ConfigKeyError", "RunConfig", "from_yaml", "load_config", "parse_override", "preset",
           "to_yaml"]
