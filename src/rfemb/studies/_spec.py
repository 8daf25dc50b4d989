"""The study spec: a model and the values of some of its parameters (docs/study.md).

Every parameter is a key path of the model file ("braking.time", "beams[0].damping.per_sde",
"beams[0].stiffness_scale", ...), set through :func:`rfemb.io.load_scenario`'s
overrides, so any parameter of any model can be studied. The grid is the Cartesian product
of the values (the last parameter varies fastest). A spec comes from a TOML file
(:func:`read_spec`), a mapping (:func:`spec_from_mapping`) or ``--param`` options
(:func:`parse_param_option`, :meth:`StudySpec.with_parameters`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import itertools
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rfemb._errors import ModelError
from rfemb.io import shipped_models
from rfemb.io._schema import did_you_mean, read_toml

__all__ = [
    "StudySpec",
    "read_spec",
    "spec_from_mapping",
    "resolve_model",
    "parameter_values",
    "parse_param_option",
    "canonical",
    "is_number",
    "BRAKING",
    "METRICS",
    "DEFAULT_CHUNK",
    "MAX_CASES",
]

BRAKING = "braking.time"
"""The parameter whose cases share a model and run as one batched sweep."""

METRICS = ("residual_tip_range_mm", "residual_joint_range_mrad")
"""Metrics a study can record (the second: one column per residual joint)."""

DEFAULT_CHUNK = 50
"""Cases per chunk: one Dask task, ~0.25 s of batched planar cases (~5 ms each; a chunk
of 20 costs ~5.7 ms a case, one of 50 ~4.8 ms: phase A and the linear tail are shared)."""

MAX_CASES = 1_000_000
"""Largest grid accepted (a typo in a range should not start a month-long study)."""

_SPEC_KEYS = ("model", "parameters", "settings")
_SETTINGS_KEYS = ("metrics", "chunk")
_RANGE_KEYS = (("start", "stop", "num"), ("start", "stop", "step"))
_RANGE_FIELDS = {"start", "stop", "num", "step"}


@dataclass(frozen=True)
class StudySpec:
    """What to compute: a model and the values of some of its parameters.

    Attributes:
      model: a shipped model's name, or a model file's path (absolute once read from a spec).
      parameters: ((key path, (value, ...)), ...) in grid order; the grid is their
        Cartesian product, the last parameter varying fastest.
      metrics: the recorded metrics, a subset of :data:`METRICS` in that order.
      chunk: cases per chunk (one Dask task), ≥ 1.
    """

    model: str
    parameters: tuple
    metrics: tuple = METRICS
    chunk: int = DEFAULT_CHUNK

    @property
    def keys(self) -> tuple[str, ...]:
        """The parameters' key paths, in grid order."""
        return tuple(key for key, _ in self.parameters)

    @property
    def n_cases(self) -> int:
        """The grid's size: the product of the parameters' value counts."""
        return math.prod(len(values) for _, values in self.parameters)

    def cases(self):
        """(index, {key path: value}) of every case, in grid order."""
        for index, values in enumerate(itertools.product(*(v for _, v in self.parameters))):
            yield index, dict(zip(self.keys, values))

    def case(self, index: int) -> dict:
        """{key path: value} of one case.

        Args:
          index: the case's grid index, 0 ≤ index < :attr:`n_cases`.
        """
        values = {}
        for key, options in reversed(self.parameters):
            index, at = divmod(index, len(options))
            values[key] = options[at]
        return dict(reversed(values.items()))

    def with_parameters(self, parameters, model: str | None = None) -> StudySpec:
        """This spec with more parameters, or other values, and maybe another model; validated.

        Args:
          parameters: ((key path, (value, ...)), ...) added to or replacing the spec's own; a
            key given twice is an error (its second values would silently replace the first).
          model: another model (see :attr:`model`), or None to keep the spec's.
        """
        keys = [key for key, _ in parameters]
        twice = next((key for key in keys if keys.count(key) > 1), None)
        if twice is not None:
            raise ModelError(f"parameter {twice!r} is given twice; expected each key path once, with all its values")
        merged = dict(self.parameters) | dict(parameters)
        spec = dataclasses.replace(self, model=model or self.model, parameters=tuple(merged.items()))
        _check_grid(spec)
        return spec


def read_spec(path: Path) -> StudySpec:
    """The study spec in a TOML file.

    Args:
      path: the spec file; a model path in it is relative to the file's folder.
    """
    path = Path(path)
    data, _ = read_toml(path)  # size, encoding and nesting checked as for a model file
    return spec_from_mapping(data, base=path.parent, name=str(path))


def spec_from_mapping(data: dict, *, base: Path = Path("."), name: str = "spec") -> StudySpec:
    """A validated :class:`StudySpec` from the spec's TOML document.

    Args:
      data: the document: ``model``, ``parameters`` and optionally ``settings``.
      base: the folder a relative model path is taken from.
      name: the spec's name in error messages.
    """
    settings = _check_document(data, name)
    parameters = tuple(
        (key, parameter_values(value, f"{name}: parameters.{key!r}")) for key, value in data["parameters"].items()
    )
    spec = StudySpec(
        model=resolve_model(data["model"], base),
        parameters=parameters,
        metrics=_metrics(settings.get("metrics", list(METRICS)), name),
        chunk=_chunk_size(settings.get("chunk", DEFAULT_CHUNK), name),
    )
    _check_grid(spec)
    return spec


def _check_document(data: dict, name: str) -> dict:
    """The spec document's settings table, once its keys, model and parameters are checked."""
    _check_keys(data, _SPEC_KEYS, name)
    if "model" not in data or not isinstance(data["model"], str):
        raise ModelError(f"{name}: model: expected a shipped model's name or a model file's path (a string)")
    if not isinstance(data.get("parameters"), dict) or not data["parameters"]:
        raise ModelError(f"{name}: parameters: expected a table of at least one key path = values")
    settings = data.get("settings", {})
    if not isinstance(settings, dict):
        raise ModelError(f"{name}: settings: expected a table")
    _check_keys(settings, _SETTINGS_KEYS, f"{name}: settings")
    for key, value in data["parameters"].items():
        _check_quoted(key, value, name)
    return settings


def _check_quoted(key: str, value, name: str) -> None:
    """An unquoted dotted key (``braking.time = [...]``) is a nested table in TOML: say so."""
    path = key
    while isinstance(value, dict) and value and not set(value) <= _RANGE_FIELDS:
        inner, value = next(iter(value.items()))
        path = f"{path}.{inner}"
    if path != key:
        raise ModelError(
            f'{name}: parameters.{key}: found a table, not values; key paths must be quoted: "{path}" = [...]'
        )


def resolve_model(model: str, base: Path) -> str:
    """A shipped model's name as it is; a file path made absolute.

    Args:
      model: a shipped model's name or a model file's path.
      base: the folder a relative path is taken from.
    """
    if model in shipped_models():
        return model
    return str((Path(base) / model).resolve())


def parameter_values(given, where: str) -> tuple:
    """The values of one parameter: a list as it is, or a range table expanded.

    Args:
      given: a list of distinct finite numbers, strings or true/false; or a range table,
        ``{start, stop, num}`` (num ≥ 2 equally spaced values, both ends included) or
        ``{start, stop, step}`` (start, start + step, ... ≤ stop), with start < stop.
      where: the parameter's place in error messages.
    """
    if isinstance(given, list):
        if not given:
            raise ModelError(f"{where}: empty list; expected at least one value")
        for value in given:
            _check_value(value, where)
        if len(set(map(canonical, given))) != len(given):
            raise ModelError(f"{where}: values repeat; expected distinct values")
        return tuple(given)
    if isinstance(given, dict):
        return _range(given, where)
    raise ModelError(
        f"{where}: found {given!r}; expected a list of values or a range table "
        "{start, stop, num} / {start, stop, step}"
    )


def _range(given: dict, where: str) -> tuple:
    """The values of a range table (see :func:`parameter_values`), as floats."""
    keys = set(given)
    if keys not in [set(k) for k in _RANGE_KEYS]:
        raise ModelError(f"{where}: range has keys {sorted(keys)}; expected start, stop and num or step")
    start, stop = (_finite(given[k], f"{where}.{k}") for k in ("start", "stop"))
    if not start < stop:
        raise ModelError(f"{where}: start must be < stop, got {start:g} and {stop:g}")
    if "num" in given:
        num = given["num"]
        if not isinstance(num, int) or isinstance(num, bool) or num < 2:
            raise ModelError(f"{where}.num: found {num!r}; expected an integer ≥ 2")
        _check_count(num, where)
        return tuple(float(v) for v in np.linspace(start, stop, num))
    step = _finite(given["step"], f"{where}.step")
    if step <= 0:
        raise ModelError(f"{where}.step: found {step:g}; expected a number > 0")
    count = math.floor((stop - start) / step * (1 + 1e-12)) + 1
    _check_count(count, where)
    return tuple(float(v) for v in start + step * np.arange(count))


def parse_param_option(text: str) -> tuple[str, tuple]:
    """``KEY=V1,V2,...`` or ``KEY=START:STOP:NUM`` (a ``--param`` option) -> (key, values).

    Values are numbers where they parse as numbers, true/false, otherwise strings. A
    value is a range only when it is numbers separated by ':' (so a text value may hold
    ':', as in ``robot.urdf=rfemb:robots/gantry_arm.urdf``); empty items are refused.

    Args:
      text: the option's value.
    """
    key, sep, values = text.partition("=")
    key = key.strip()
    if not sep or not key or not values.strip():
        raise ModelError(f"--param {text!r}: expected KEY=V1,V2,... or KEY=START:STOP:NUM")
    where = f"--param {key}"
    items = [item.strip() for item in values.split(",")]
    if "" in items:
        raise ModelError(f"{where}: empty value in {values!r}; expected V1,V2,... with no empty item")
    parts = [_scalar(part) for part in items[0].split(":")]
    if len(items) == 1 and len(parts) > 1 and all(is_number(part) for part in parts):
        if len(parts) != 3:
            raise ModelError(f"{where}: range {values!r}; expected START:STOP:NUM")
        start, stop, num = parts
        return key, _range({"start": start, "stop": stop, "num": num}, where)
    return key, parameter_values([_scalar(v) for v in items], where)


def _scalar(text: str):
    """One ``--param`` value: an int, a float, true/false, else the text (stripped)."""
    text = text.strip()
    for convert in (int, float):
        with contextlib.suppress(ValueError):
            return convert(text)
    return {"true": True, "false": False}.get(text, text)


def is_number(value) -> bool:
    """True for an int or a float, not for true/false.

    Args:
      value: any value.
    """
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _check_keys(table: dict, allowed, where: str) -> None:
    """ModelError naming the first key of `table` not in `allowed` (with a suggestion)."""
    for key in table:
        if key not in allowed:
            raise ModelError(f"{where}: unknown key {key!r}{did_you_mean(key, allowed)}; expected {', '.join(allowed)}")


def _check_value(value, where: str) -> None:
    """ModelError unless `value` is a finite number, a string or true/false."""
    if isinstance(value, (bool, str)):
        return
    if isinstance(value, (int, float)) and math.isfinite(value):
        return
    raise ModelError(f"{where}: found {value!r}; expected finite numbers, strings or true/false")


def _finite(value, where: str) -> float:
    """`value` as a float if it is a finite number (not true/false); ModelError otherwise."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ModelError(f"{where}: found {value!r}; expected a finite number")
    return float(value)


def _check_count(count: int, where: str) -> None:
    """ModelError if a range has more than :data:`MAX_CASES` values."""
    if count > MAX_CASES:
        raise ModelError(f"{where}: {count} values; at most {MAX_CASES}")


def _metrics(given, name: str) -> tuple:
    """``settings.metrics`` checked, in the order of :data:`METRICS`."""
    if not isinstance(given, list) or not given or any(m not in METRICS for m in given):
        raise ModelError(
            f"{name}: settings.metrics: found {given!r}; expected a non-empty list of {', '.join(map(repr, METRICS))}"
        )
    return tuple(m for m in METRICS if m in given)


def _chunk_size(given, name: str) -> int:
    """``settings.chunk`` checked: an integer ≥ 1."""
    if not isinstance(given, int) or isinstance(given, bool) or given < 1:
        raise ModelError(f"{name}: settings.chunk: found {given!r}; expected an integer ≥ 1")
    return given


def _check_grid(spec: StudySpec) -> None:
    """ModelError if the grid has more than :data:`MAX_CASES` cases."""
    if spec.n_cases > MAX_CASES:
        raise ModelError(f"the grid has {spec.n_cases} cases; at most {MAX_CASES}")


def canonical(value) -> str:
    """Text of a parameter value in the table and in hashes (floats round-trip exactly).

    Args:
      value: a number, a string or true/false.
    """
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)
