"""Load, override, validate and print a run's configuration.

``load_config(source, overrides)`` takes a preset name (``mehta2016``, ``wang``, ``visp-4pts``), a path to a YAML
file or a mapping, applies ``key.path=value`` overrides (values typed as YAML scalars, so ``2`` is an int, ``0.5`` a
float, ``true`` a bool, ``[1, 2, 3]`` a list, and ``1e-3`` a float as a user means it), validates against
:class:`~harvest_servo.config.schema.RunConfig` and returns the frozen, validated model. Every problem (a bad value,
an unknown key, a malformed override or file) raises one exception type, :class:`ConfigKeyError`, whose message has
one line per problem naming the full key path and the valid range, e.g.::

    controller.gains.k_omega: must be > 0 and <= 10000, got -1
    controller.gains.k_omgea: unknown key; did you mean k_omega?

``to_yaml(config)`` prints a config such that ``from_yaml(to_yaml(c)) == c`` (floats are written with ``repr``).
"""

from __future__ import annotations

import copy
import difflib
import math
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import UnionType
from typing import Any, Union, get_args, get_origin

import annotated_types
import yaml
from pydantic import BaseModel, ValidationError

from harvest_servo.config.schema import RunConfig
from harvest_servo.errors import ConfigurationError


class _Loader(yaml.SafeLoader):
    """YAML with YAML 1.2's floats: ``1e-3`` and ``1e3`` are numbers (YAML 1.1 wants a dot: ``1.0e-3``)."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."))

_NUMBER = re.compile(r"^[-+]?((\d+\.?\d*|\.\d+)([eE][-+]?\d+)?|nan|inf|infinity)$", re.IGNORECASE)


class ConfigKeyError(ConfigurationError):
    """A configuration is invalid. ``problems`` holds ``(key_path, message)`` pairs, one per problem; the key path
    is dotted (``cameras.hand.intrinsics.fx``), ``""`` for the document as a whole. ``str(err)`` has one line
    ``key.path: message`` per problem."""

    def __init__(self, problems: Sequence[tuple[str, str]]) -> None:
        self.problems: tuple[tuple[str, str], ...] = tuple((str(k), str(m)) for k, m in problems)
        super().__init__("\n".join(f"{k or '<config>'}: {m}" for k, m in self.problems))

    @property
    def key(self) -> str:
        """The key path of the first problem."""
        return self.problems[0][0] if self.problems else ""

    @property
    def keys(self) -> tuple[str, ...]:
        return tuple(k for k, _ in self.problems)


# --- reading ---------------------------------------------------------------------------------------------------------
def _parse_yaml(text: str, origin: str) -> dict[str, Any]:
    try:
        data = yaml.load(text, Loader=_Loader)
    except yaml.YAMLError as exc:
        raise ConfigKeyError([("", f"{origin} is not valid YAML: {exc}")]) from exc
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigKeyError([("", f"{origin} must be a mapping of sections, got {type(data).__name__}")])
    return data


def _source_dict(source: Mapping[str, Any] | str | Path) -> dict[str, Any]:
    if isinstance(source, Mapping):
        return copy.deepcopy(dict(source))
    if isinstance(source, str):
        from harvest_servo.config.presets import PRESETS  # presets import this module

        if source in PRESETS:
            return _parse_yaml(PRESETS[source], f"preset {source!r}")
        path = Path(source)
        if not path.is_file():
            raise ConfigKeyError([("", f"{source!r} is neither a preset ({sorted(PRESETS)}) nor a file")])
        source = path
    if isinstance(source, Path):
        try:
            text = source.read_text(encoding="utf-8")
        except OSError as exc:
            raise ConfigKeyError([("", f"cannot read {str(source)!r}: {exc}")]) from exc
        return _parse_yaml(text, repr(str(source)))
    raise ConfigKeyError([("", f"a config source must be a preset name, a path or a mapping, got "
                                f"{type(source).__name__}")])


# --- overrides -------------------------------------------------------------------------------------------------------
def parse_override(text: str) -> tuple[str, Any]:
    """``"key.path=value"`` -> ``("key.path", value)`` with ``value`` typed as a YAML scalar (or flow list/map);
    numbers YAML 1.1 leaves as strings (``1e-3``, ``nan``, ``inf``) become floats, to be validated."""
    key, sep, raw = text.partition("=")
    key = key.strip()
    if not sep or not key or any(not part for part in key.split(".")):
        raise ConfigKeyError([(key, f"an override must read key.path=value, got {text!r}")])
    raw = raw.strip()
    try:
        value = yaml.load(raw, Loader=_Loader) if raw else ""
    except yaml.YAMLError as exc:
        raise ConfigKeyError([(key, f"value {raw!r} is not a YAML scalar: {exc}")]) from exc
    if isinstance(value, str) and _NUMBER.match(value):
        value = float(value)
    return key, value


def apply_overrides(data: dict[str, Any], overrides: Sequence[str] | Mapping[str, Any]) -> dict[str, Any]:
    """A copy of ``data`` with each override set at its dotted key path (intermediate sections created)."""
    out = copy.deepcopy(data)
    items = overrides.items() if isinstance(overrides, Mapping) else (parse_override(o) for o in overrides)
    for key, value in items:
        parts = str(key).split(".")
        node: Any = out
        for i, part in enumerate(parts[:-1]):
            nxt = node.get(part)
            if nxt is None:
                nxt = node[part] = {}
            elif not isinstance(nxt, dict):
                raise ConfigKeyError([(key, f"{'.'.join(parts[:i + 1])} is a value, not a section")])
            node = nxt
        node[parts[-1]] = value
    return out


# --- validation errors -----------------------------------------------------------------------------------------------
def _fmt(v: Any) -> str:
    if isinstance(v, bool) or v is None:
        return repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        text = f"{v:g}"
        return text + ".0" if text.lstrip("-").isdigit() else text  # 3.0 stays visibly a float
    if isinstance(v, str):
        return repr(v)
    text = repr(v)
    return text if len(text) <= 80 else text[:77] + "..."


def _bound(v: Any) -> str:
    """A range bound as written by a person: ``0``, ``1e+06``."""
    if isinstance(v, int) and not isinstance(v, bool):
        return str(v)
    return f"{v:g}" if isinstance(v, float) else repr(v)


def _unwrap(tp: Any) -> Any:
    """Strip ``Optional[...]`` (``X | None``) from an annotation."""
    if get_origin(tp) in (Union, UnionType):
        args = [a for a in get_args(tp) if a is not type(None)]
        if len(args) == 1:
            return args[0]
    return tp


def _model_at(loc: Sequence[Any]) -> tuple[type[BaseModel] | None, Any]:
    """The model class owning the last element of ``loc`` and that field's ``FieldInfo`` (None where unknown)."""
    model: Any = RunConfig
    field = None
    i = 0
    while i < len(loc):
        if not (isinstance(model, type) and issubclass(model, BaseModel)):
            return None, None
        name = loc[i]
        if name not in model.model_fields:
            return (model, None) if i == len(loc) - 1 else (None, None)
        field = model.model_fields[name]
        if i == len(loc) - 1:
            return model, field
        tp = _unwrap(field.annotation)
        if get_origin(tp) is dict:  # cameras: the next element is the camera's name
            tp = get_args(tp)[1]
            i += 1
        model = tp
        i += 1
    return None, None


def _element_info(loc: Sequence[Any]) -> Any:
    """The ``FieldInfo`` of a tuple element (``world.fruit_position_mm.2``, ``cameras.c.extrinsics.rotation.0.1``)."""
    j = len(loc)
    while j > 0 and isinstance(loc[j - 1], int):
        j -= 1
    _, field = _model_at(loc[:j])
    if field is None:
        return None
    tp = _unwrap(field.annotation)
    for index in loc[j:]:
        args = get_args(_unwrap(tp))
        if get_origin(_unwrap(tp)) is not tuple or index >= len(args):
            return None
        tp = args[index]
    meta = get_args(tp)[1:]
    return meta[0] if meta and hasattr(meta[0], "metadata") else None


def _interval(field: Any) -> str | None:
    parts = []
    for m in getattr(field, "metadata", ()):
        if isinstance(m, annotated_types.Gt):
            parts.append(f"> {_bound(m.gt)}")
        elif isinstance(m, annotated_types.Ge):
            parts.append(f">= {_bound(m.ge)}")
        elif isinstance(m, annotated_types.Lt):
            parts.append(f"< {_bound(m.lt)}")
        elif isinstance(m, annotated_types.Le):
            parts.append(f"<= {_bound(m.le)}")
    return " and ".join(parts) if parts else None


def _path(loc: Sequence[Any]) -> str:
    return ".".join(str(x) for x in loc)


# --- faults ------------------------------------------------------------------------------------------------------
#: faults of a camera's detections (they need an image: not the citrus seed_bias localiser)
_IMAGE_FAULTS = ("detection_dropout", "dropout_bursts", "pixel_outliers", "wrong_target", "depth_error",
                 "fruit_leaves_view")
_TYPE_WANTS = {"int": "an integer", "flo": "a number", "boo": "true or false", "str": "a string"}


def _fault_field_interval(field: Any, rest: Sequence[Any]) -> str | None:
    """The valid interval of a fault section's field, or of the element ``rest`` of a tuple field."""
    if field is None:
        return None
    if not rest:
        return _interval(field)
    args = get_args(_unwrap(field.annotation))
    if not args or not isinstance(rest[0], int) or rest[0] >= len(args):
        return None
    meta = get_args(args[rest[0]])[1:]
    return _interval(meta[0]) if meta and hasattr(meta[0], "metadata") else None


def _fault_message(err: Mapping[str, Any]) -> tuple[str, str]:
    """A validation problem under ``faults``: the key is ``faults[i].field`` (``faults[i].kind`` for the kind)."""
    from harvest_servo.config.schema import FAULT_SECTIONS, MAX_FAULTS

    loc = tuple(err["loc"])
    kind, ctx, got = err["type"], err.get("ctx") or {}, _fmt(err.get("input"))
    kinds = sorted(FAULT_SECTIONS)
    if len(loc) == 1:
        if kind == "too_long":
            return "faults", f"at most {MAX_FAULTS} faults, got {len(err.get('input') or ())}"
        return "faults", f"must be a list of fault sections (each a mapping with a kind), got {got}"
    at = f"faults[{loc[1]}]"
    if len(loc) == 2:
        if kind == "union_tag_invalid":
            return f"{at}.kind", f"must be one of {kinds}, got {ctx.get('tag')!r}"
        if kind == "union_tag_not_found":
            return f"{at}.kind", f"missing; every fault names its kind, one of {kinds}"
        return at, f"must be a section (a mapping with a kind), got {got}"
    model = FAULT_SECTIONS.get(str(loc[2]))
    name, rest = (loc[3], loc[4:]) if len(loc) > 3 else ("", ())
    path = f"{at}.{name}" + "".join(f"[{x}]" for x in rest)
    field = model.model_fields.get(str(name)) if model is not None else None
    rng = _fault_field_interval(field, rest)
    if kind == "extra_forbidden":
        names = sorted(n for n in (model.model_fields if model is not None else {}) if n != "kind")
        close = difflib.get_close_matches(str(name), names, n=1, cutoff=0.5)
        hint = f"did you mean {close[0]}?" if close else f"valid keys of a {loc[2]} fault: {', '.join(names)}"
        return path, f"unknown key; {hint}"
    if kind in ("missing", "too_long", "too_short") and rest:
        n = len(get_args(_unwrap(field.annotation))) if field is not None else 0
        return f"{at}.{name}", f"must have exactly {n} entries, got {_fmt(err.get('input'))}"
    if kind in ("too_long", "too_short") and field is not None:
        return path, f"must have exactly {len(get_args(_unwrap(field.annotation)))} entries, got {got}"
    if kind == "missing":
        return path, f"missing; a {loc[2]} fault needs it{' (' + rng + ')' if rng else ''}"
    if kind in ("greater_than", "greater_than_equal", "less_than", "less_than_equal"):
        if rng is None:
            op = {"greater_than": ">", "greater_than_equal": ">=", "less_than": "<", "less_than_equal": "<="}[kind]
            rng = f"{op} {_bound(next(iter(ctx.values())))}"
        return path, f"must be {rng}, got {got}"
    if kind == "finite_number":
        return path, f"must be a finite number{' ' + rng if rng else ''}, got {got}"
    if kind == "literal_error":
        return path, f"must be one of {ctx.get('expected')}, got {got}"
    if kind == "string_pattern_mismatch":
        return path, f"a name must start with a letter or _ and hold only letters, digits, _ and -, got {got}"
    if kind[:3] in _TYPE_WANTS and kind.endswith(("_parsing", "_type", "_from_float")):
        return path, f"must be {_TYPE_WANTS[kind[:3]]}{' ' + rng if rng else ''}, got {got}"
    msg = str(err.get("msg", kind)).removeprefix("Value error, ")
    return path, f"{msg[:1].lower() + msg[1:]}, got {got}"


def fault_problems(cfg: RunConfig) -> list[tuple[str, str]]:
    """Faults that cannot act in ``cfg``'s world, each named ``faults[i].kind`` (the kinds the world supports and
    the worlds the fault supports) or ``faults[i].camera`` (the cameras it may act on there)."""
    from harvest_servo.config.schema import FAULT_SECTIONS, fault_camera

    world = cfg.world.kind
    problems = []
    for i, sec in enumerate(cfg.faults):
        kind = getattr(sec, "kind", type(sec).__name__)
        if world not in sec.worlds:
            here = sorted(k for k, c in FAULT_SECTIONS.items() if world in c.worlds)
            problems.append((f"faults[{i}].kind", f"{kind!r} does not apply to world {world!r}; it applies to "
                                                  f"{list(sec.worlds)}; {world!r} supports {here}"))
            continue
        cam = fault_camera(sec, world)
        allowed = sec.cameras.get(world, ())
        if sec.cameras and cam not in allowed:
            problems.append((f"faults[{i}].camera", f"{kind!r} acts on one of {list(allowed)} in world {world!r}, "
                                                    f"got {cam!r}"))
        elif (world == "citrus_kinematic" and cam == "fixed" and kind in _IMAGE_FAULTS
              and cfg.estimator.fixed_camera_source != "fixed_camera"):
            problems.append((f"faults[{i}].camera", f"{kind!r} on the fixed camera needs "
                                                    "estimator.fixed_camera_source = 'fixed_camera' (with "
                                                    "'seed_bias' the fixed camera delivers no image)"))
    return problems


def _message(err: Mapping[str, Any]) -> tuple[str, str]:
    loc = tuple(err["loc"])
    if loc[:1] == ("faults",):
        return _fault_message(err)
    kind = err["type"]
    ctx = err.get("ctx") or {}
    got = _fmt(err.get("input"))
    if kind == "extra_forbidden":
        model, _ = _model_at(loc)
        names = sorted(model.model_fields) if model is not None else []
        close = difflib.get_close_matches(str(loc[-1]), names, n=1, cutoff=0.5)
        hint = f"did you mean {close[0]}?" if close else f"valid keys: {', '.join(names)}"
        return _path(loc), f"unknown key; {hint}"
    if loc and loc[-1] == "[key]":
        return _path(loc[:-1]), ("a name must start with a letter or _ and hold only letters, digits, _ and -, "
                                 f"got {got}")
    if loc and isinstance(loc[-1], int) and kind in ("missing", "too_long"):
        _, parent = _model_at(loc[:-1])
        n = len(get_args(_unwrap(parent.annotation))) if parent is not None else None
        want = f"exactly {n} entries" if n else "more entries"
        return _path(loc[:-1]), f"must have {want}, got {_fmt(err.get('input'))}"
    _, field = _model_at(loc)
    if field is None and loc and isinstance(loc[-1], int):  # an element of a constrained tuple
        field = _element_info(loc)
    if kind in ("too_long", "too_short") and field is not None and get_origin(_unwrap(field.annotation)) is tuple:
        args = get_args(_unwrap(field.annotation))
        if args and args[-1] is not Ellipsis:
            return _path(loc), f"must have exactly {len(args)} entries, got {got}"
    rng = _interval(field) if field is not None else None
    if kind in ("greater_than", "greater_than_equal", "less_than", "less_than_equal"):
        if rng is None:  # a constrained tuple element: the bound pydantic reports
            op = {"greater_than": ">", "greater_than_equal": ">=", "less_than": "<", "less_than_equal": "<="}[kind]
            rng = f"{op} {_bound(next(iter(ctx.values())))}"
        return _path(loc), f"must be {rng}, got {got}"
    if kind == "finite_number":
        return _path(loc), f"must be a finite number{' ' + rng if rng else ''}, got {got}"
    if kind == "literal_error":
        return _path(loc), f"must be one of {ctx.get('expected')}, got {got}"
    if kind in ("int_parsing", "int_from_float", "float_parsing", "bool_parsing", "int_type", "float_type",
                "bool_type", "string_type"):
        want = {"int": "an integer", "flo": "a number", "boo": "true or false", "str": "a string"}[kind[:3]]
        return _path(loc), f"must be {want}{' ' + rng if rng else ''}, got {got}"
    if kind == "model_type" or kind == "dict_type":
        return _path(loc), f"must be a section (a mapping of keys), got {got}"
    msg = str(err.get("msg", kind))
    msg = msg.removeprefix("Value error, ")
    msg = msg[:1].lower() + msg[1:]
    if kind == "value_error" or "got" in msg:  # our validators state the offending values themselves
        return _path(loc), msg
    return _path(loc), f"{msg}, got {got}"


def _multiple(rate_hz: float, base_hz: float, rtol: float = 1e-9) -> bool:
    """Is the period ``1 / rate_hz`` an integer multiple (>= 1) of ``1 / base_hz``? (as the runner requires)"""
    ratio = base_hz / rate_hz
    n = round(ratio)
    return n >= 1 and abs(ratio - n) <= rtol * max(1.0, ratio)


def consistency_problems(cfg: RunConfig) -> list[tuple[str, str]]:
    """Checks across sections, each named by the key it blames: every camera's and the controller's period must
    be an integer multiple of the physics step (the runner's rule); for the citrus laws, ``z_d`` and the depth the
    law converges to, ``z_d / alpha``, must lie in the estimator's depth range (else the estimate goes
    out of range before the robot reaches the fruit)."""
    problems = []
    phys = cfg.physics_rate_hz
    if not _multiple(cfg.controller.rate_hz, phys):
        problems.append(("controller.rate_hz", f"the controller period 1/{_bound(cfg.controller.rate_hz)} s must be an "
                                               f"integer multiple of the physics step 1/{_bound(phys)} s"))
    for name, cam in cfg.cameras.items():
        if not _multiple(cam.rate_hz, phys):
            problems.append((f"cameras.{name}.rate_hz", f"the camera period 1/{_bound(cam.rate_hz)} s must be an "
                                                        f"integer multiple of the physics step 1/{_bound(phys)} s"))
    if cfg.controller.kind in ("robust_citrus", "nonrobust_citrus", "predictive_robust", "fruit_ibvs", "fruit_pbvs",
                               "dual_camera_citrus"):
        z_d = cfg.controller.switching.z_d_mm / 1000.0
        lo, hi = cfg.estimator.depth_range_m
        z_inf = z_d / cfg.controller.gains.alpha
        if not (lo <= z_d <= hi and lo <= z_inf <= hi):
            problems.append(("controller.switching.z_d_mm",
                             f"z_d = {_bound(z_d)} m and z_d / alpha = {_bound(z_inf)} m must lie in "
                             f"estimator.depth_range_m = [{_bound(lo)}, {_bound(hi)}] m"))
    problems.extend(fault_problems(cfg))
    return problems


def validate(data: Mapping[str, Any]) -> RunConfig:
    """Validate a plain mapping into a :class:`RunConfig` (fields, then :func:`consistency_problems`); problems
    raise :class:`ConfigKeyError`."""
    try:
        cfg = RunConfig.model_validate(dict(data))
    except ValidationError as exc:
        raise ConfigKeyError([_message(e) for e in exc.errors()]) from None
    problems = consistency_problems(cfg)
    if problems:
        raise ConfigKeyError(problems)
    return cfg


# --- public API ------------------------------------------------------------------------------------------------------
def load_config(source: Mapping[str, Any] | str | Path = "mehta2016",
                overrides: Sequence[str] | Mapping[str, Any] = ()) -> RunConfig:
    """A validated :class:`RunConfig` from a preset name, a YAML file or a mapping, with ``key.path=value``
    overrides (a list of strings as ``--set`` gives them, or a ``{key.path: value}`` mapping) applied first."""
    if isinstance(overrides, str):
        overrides = [overrides]
    return validate(apply_overrides(_source_dict(source), overrides))


def from_yaml(text: str, overrides: Sequence[str] | Mapping[str, Any] = ()) -> RunConfig:
    """A validated :class:`RunConfig` from YAML text (what :func:`to_yaml` or ``config show`` printed)."""
    if isinstance(overrides, str):
        overrides = [overrides]
    return validate(apply_overrides(_parse_yaml(text, "the YAML text"), overrides))


def to_dict(config: RunConfig) -> dict[str, Any]:
    """Plain, JSON-safe data (tuples as lists) of a config."""
    return config.model_dump(mode="json")


class _Dumper(yaml.SafeDumper):
    """Block style for sections, flow style for vectors and matrices (``[1.0, 2.0, 3.0]``)."""


def _represent_list(dumper: yaml.SafeDumper, data: list[Any]) -> yaml.Node:
    flat = all(not isinstance(x, dict | list) for x in data) or all(
        isinstance(x, list) and all(not isinstance(y, dict | list) for y in x) for x in data)
    return dumper.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=flat and bool(data))


_Dumper.add_representer(list, _represent_list)


def to_yaml(config: RunConfig) -> str:
    """YAML text of a config, sections in schema order, vectors in flow style; ``from_yaml(to_yaml(c)) == c``."""
    return yaml.dump(to_dict(config), Dumper=_Dumper, sort_keys=False, default_flow_style=False, width=120,
                     allow_unicode=True)


__all__ = [
    "ConfigKeyError",
    "apply_overrides",
    "consistency_problems",
    "fault_problems",
    "from_yaml",
    "load_config",
    "parse_override",
    "to_dict",
    "to_yaml",
    "validate",
]
