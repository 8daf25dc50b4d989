"""Parameter studies: a grid over any model parameters, run on Dask, resumable.

A study is a model (a shipped name or a model file) and, for some of its parameters, the
values to try; every parameter is a key path of the model file ("braking.time",
"beams[0].damping.per_sde", "beams[0].stiffness_scale", ...), set through
:func:`rfemb.io._modelfile.load_scenario`'s overrides, so any parameter of any model can be
studied. The grid is the Cartesian product of the values (the last parameter varies
fastest). Spec format and command line: docs/study.md.

Execution (:func:`run_study`): the cases are cut into chunks, each chunk one Dask task.
Cases that differ only in "braking.time" share their model, so their chunks are batched
sweeps (:func:`rfemb.analysis._sweep.braking_sweep`: shared phase A and linear tail); otherwise
every case is one :meth:`Scenario.simulate` and :func:`rfemb.analysis._metrics.residual_vibration`.
The chunks depend only on the spec, never on the cluster or on what a resumed table
already holds, so any run gives the same numbers, bit for bit. Rows are appended to the
CSV table (flushed and fsynced) as chunks finish; at the end the table is rewritten
sorted by case id, atomically. A case that fails (a ModelError or SimulationError of
that case) is a row with status "error" and the error message; a task that fails on the
cluster (a killed worker, a lost connection, a worker with other code) is no row: the run
stops with :class:`StudyInterrupted` once the other tasks are done, and a resumed run
computes only the cases missing from the table.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import contextlib
import csv
import dataclasses
import hashlib
import importlib.metadata
import io
import itertools
import json
import logging
import math
import os
import time
import tomllib
import urllib.parse
import uuid
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rfemb._version import __version__
from rfemb.io._schema import did_you_mean
from rfemb._errors import ModelError, SimulationError
from rfemb.analysis._metrics import residual_vibration
from rfemb.io._modelfile import load_scenario, shipped_models
from rfemb.io._files import atomic_path
from rfemb.analysis._scenario import Scenario
from rfemb.analysis._sweep import braking_sweep

__all__ = ["StudySpec", "Study", "Chunk", "Outcome", "StudySummary", "StudyTable", "ClusterError", "StudyInterrupted",
           "read_spec", "spec_from_mapping", "resolve_model", "parameter_values", "parse_param_option",
           "prepare_study", "evaluate_chunk", "check_table_path", "resumable_rows",
           "run_study", "study_client", "scheduler_address", "read_table", "summary_path", "write_summary",
           "plot_study", "BRAKING", "METRICS", "DEFAULT_CHUNK", "MAX_CASES", "START_TIMEOUT"]

BRAKING = "braking.time"
"""The parameter whose cases share a model and run as one batched sweep."""

METRICS = ("residual_tip_range_mm", "residual_joint_range_mrad")
"""Metrics a study can record (the second: one column per residual joint)."""

DEFAULT_CHUNK = 50
"""Cases per chunk: one Dask task, ~0.25 s of batched planar cases (~5 ms each; a chunk
of 20 costs ~5.7 ms a case, one of 50 ~4.8 ms: phase A and the linear tail are shared)."""

MAX_CASES = 1_000_000
"""Largest grid accepted (a typo in a range should not start a month-long study)."""

RETRIES = 2
"""Times Dask reruns a chunk whose task raised (a killed worker's task is rerun anyway)."""

START_TIMEOUT = 60.0
"""s given to each local worker to start, and to a scheduler to answer (under load a
worker starts in ~3 s)."""

CASE_ERRORS = (ModelError, SimulationError)
"""A case's own failures (its error row); anything else a task raises is a cluster failure."""

STATUS_OK, STATUS_ERROR = "ok", "error"

_SPEC_KEYS = ("model", "parameters", "settings")
_SETTINGS_KEYS = ("metrics", "chunk")
_RANGE_KEYS = (("start", "stop", "num"), ("start", "stop", "step"))
_RANGE_FIELDS = {"start", "stop", "num", "step"}


# --------------------------------------------------------------------------- the spec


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
        return tuple(key for key, _ in self.parameters)

    @property
    def n_cases(self) -> int:
        return math.prod(len(values) for _, values in self.parameters)

    def cases(self):
        """(index, {key path: value}) of every case, in grid order."""
        for index, values in enumerate(itertools.product(*(v for _, v in self.parameters))):
            yield index, dict(zip(self.keys, values))

    def case(self, index: int) -> dict:
        """{key path: value} of the case at grid `index`."""
        values = {}
        for key, options in reversed(self.parameters):
            index, at = divmod(index, len(options))
            values[key] = options[at]
        return dict(reversed(values.items()))

    def with_parameters(self, parameters, model: str | None = None) -> StudySpec:
        """This spec with `parameters` ((key, values), ...) added or replacing its own, and
        maybe another model; the result is validated. A key given twice in `parameters` is
        an error (its second values would silently replace the first)."""
        keys = [key for key, _ in parameters]
        twice = next((key for key in keys if keys.count(key) > 1), None)
        if twice is not None:
            raise ModelError(f"parameter {twice!r} is given twice; expected each key path once, with all its values")
        merged = dict(self.parameters) | dict(parameters)
        spec = dataclasses.replace(self, model=model or self.model, parameters=tuple(merged.items()))
        _check_grid(spec)
        return spec


def read_spec(path: Path) -> StudySpec:
    """The study spec in the TOML file `path` (a model path in it is relative to the file)."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as err:
        raise ModelError(f"{path}: invalid TOML: {err}") from None
    except UnicodeDecodeError:
        raise ModelError(f"{path}: not a UTF-8 text file") from None
    return spec_from_mapping(data, base=path.parent, name=str(path))


def spec_from_mapping(data: dict, *, base: Path = Path("."), name: str = "spec") -> StudySpec:
    """A validated :class:`StudySpec` from the spec's TOML document `data`.

    `base`: the folder a relative model path is taken from.  `name`: for error messages.
    """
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
    parameters = tuple((key, parameter_values(value, f"{name}: parameters.{key!r}"))
                       for key, value in data["parameters"].items())
    spec = StudySpec(model=resolve_model(data["model"], base), parameters=parameters,
                     metrics=_metrics(settings.get("metrics", list(METRICS)), name),
                     chunk=_chunk_size(settings.get("chunk", DEFAULT_CHUNK), name))
    _check_grid(spec)
    return spec


def _check_quoted(key: str, value, name: str) -> None:
    """An unquoted dotted key (``braking.time = [...]``) is a nested table in TOML: say so."""
    path = key
    while isinstance(value, dict) and value and not set(value) <= _RANGE_FIELDS:
        inner, value = next(iter(value.items()))
        path = f"{path}.{inner}"
    if path != key:
        raise ModelError(f"{name}: parameters.{key}: found a table, not values; key paths must be quoted: "
                         f'"{path}" = [...]')


def resolve_model(model: str, base: Path) -> str:
    """A shipped model's name as it is; a file path made absolute, relative to `base`."""
    if model in shipped_models():
        return model
    return str((Path(base) / model).resolve())


def parameter_values(given, where: str) -> tuple:
    """The values of one parameter: a list as it is, or a range table expanded.

    Ranges: ``{start, stop, num}`` (num ≥ 2 equally spaced values, both ends included) or
    ``{start, stop, step}`` (start, start + step, ... ≤ stop), with start < stop.
    """
    if isinstance(given, list):
        if not given:
            raise ModelError(f"{where}: empty list; expected at least one value")
        for value in given:
            _check_value(value, where)
        if len(set(map(_canonical, given))) != len(given):
            raise ModelError(f"{where}: values repeat; expected distinct values")
        return tuple(given)
    if isinstance(given, dict):
        return _range(given, where)
    raise ModelError(f"{where}: found {given!r}; expected a list of values or a range table "
                     "{start, stop, num} / {start, stop, step}")


def _range(given: dict, where: str) -> tuple:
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
    if len(items) == 1 and len(parts) > 1 and all(_is_number(part) for part in parts):
        if len(parts) != 3:
            raise ModelError(f"{where}: range {values!r}; expected START:STOP:NUM")
        start, stop, num = parts
        return key, _range({"start": start, "stop": stop, "num": num}, where)
    return key, parameter_values([_scalar(v) for v in items], where)


def _scalar(text: str):
    text = text.strip()
    for convert in (int, float):
        with contextlib.suppress(ValueError):
            return convert(text)
    return {"true": True, "false": False}.get(text, text)


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _check_keys(table: dict, allowed, where: str) -> None:
    for key in table:
        if key not in allowed:
            raise ModelError(f"{where}: unknown key {key!r}{did_you_mean(key, allowed)}; "
                             f"expected {', '.join(allowed)}")


def _check_value(value, where: str) -> None:
    if isinstance(value, (bool, str)):
        return
    if isinstance(value, (int, float)) and math.isfinite(value):
        return
    raise ModelError(f"{where}: found {value!r}; expected finite numbers, strings or true/false")


def _finite(value, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ModelError(f"{where}: found {value!r}; expected a finite number")
    return float(value)


def _check_count(count: int, where: str) -> None:
    if count > MAX_CASES:
        raise ModelError(f"{where}: {count} values; at most {MAX_CASES}")


def _metrics(given, name: str) -> tuple:
    if not isinstance(given, list) or not given or any(m not in METRICS for m in given):
        raise ModelError(f"{name}: settings.metrics: found {given!r}; expected a non-empty list of "
                         f"{', '.join(map(repr, METRICS))}")
    return tuple(m for m in METRICS if m in given)


def _chunk_size(given, name: str) -> int:
    if not isinstance(given, int) or isinstance(given, bool) or given < 1:
        raise ModelError(f"{name}: settings.chunk: found {given!r}; expected an integer ≥ 1")
    return given


def _check_grid(spec: StudySpec) -> None:
    if spec.n_cases > MAX_CASES:
        raise ModelError(f"the grid has {spec.n_cases} cases; at most {MAX_CASES}")


def _canonical(value) -> str:
    """Text of a parameter value in the table and in hashes (floats round-trip exactly)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


# --------------------------------------------------------------------------- the study


@dataclass(frozen=True)
class Study:
    """A spec checked against its model: case ids, joints and the spec's digest.

    Attributes:
      spec: the :class:`StudySpec`.  joints: 0-based residual joints of the model (the
        table's joint columns, paper numbering = index + 1).  model_id: the model's
        SHA-256 (of the file and every file it references), or its name.
      digest: SHA-256 (hex) of model_id, parameters, metrics and chunk size; a table
        made by another digest is not resumed.  case_ids: (n_cases,) str, "index-hash".
    """

    spec: StudySpec
    joints: tuple
    model_id: str
    digest: str
    case_ids: tuple

    @property
    def batched(self) -> bool:
        """True when the cases run as batched braking sweeps (BRAKING is a parameter)."""
        return BRAKING in self.spec.keys

    def columns(self) -> list[str]:
        """The table's header: case id, parameters, status, metrics, method, fallback, error."""
        metrics = []
        if "residual_tip_range_mm" in self.spec.metrics:
            metrics.append("residual_tip_range_mm")
        if "residual_joint_range_mrad" in self.spec.metrics:
            metrics += [f"residual_joint_range_mrad_{j + 1}" for j in self.joints]
        return ["case_id", *self.spec.keys, "status", *metrics, "method", "fallback", "error"]

    def row(self, outcome: Outcome) -> list[str]:
        """The table row of `outcome`: mm and mrad, floats written to round-trip exactly,
        empty metric cells on error."""
        metrics = []
        if "residual_tip_range_mm" in self.spec.metrics:
            metrics.append(outcome.tip_range * 1e3)
        if "residual_joint_range_mrad" in self.spec.metrics:
            metrics += [v * 1e3 for v in outcome.joint_range] or [math.nan] * len(self.joints)
        shown = ["" if math.isnan(m) else repr(m) for m in metrics]
        values = self.spec.case(outcome.index).values()
        return [self.case_ids[outcome.index], *map(_canonical, values), outcome.status, *shown, outcome.method,
                outcome.fallback, outcome.error]

    def metadata(self) -> dict:
        """The table's `#` lines (no timing, no cluster: a resumed table equals a fresh one)."""
        spec = self.spec
        return {"rfemb_study": __version__, "model": spec.model, "model_id": self.model_id,
                "parameters": {k: [_canonical(v) for v in values] for k, values in spec.parameters},
                "metrics": list(spec.metrics), "chunk": spec.chunk, "n_cases": spec.n_cases,
                "spec_sha256": self.digest}

    def chunks(self) -> list[Chunk]:
        """The study's chunks, in a fixed order: groups of cases sharing every parameter
        but BRAKING (in order of first appearance), cut into runs of `chunk` cases."""
        if not self.batched:
            cases = list(self.spec.cases())
            runs = [cases[i:i + self.spec.chunk] for i in range(0, len(cases), self.spec.chunk)]
        else:
            groups: dict[tuple, list] = {}
            for index, values in self.spec.cases():
                shared = tuple(_canonical(v) for k, v in values.items() if k != BRAKING)
                groups.setdefault(shared, []).append((index, values))
            runs = [g[i:i + self.spec.chunk] for g in groups.values() for i in range(0, len(g), self.spec.chunk)]
        return [Chunk(number, self.spec.model, tuple(run), self.batched, self.joints) for number, run in enumerate(runs)]


def prepare_study(spec: StudySpec) -> Study:
    """Check `spec` against its model and fix its case ids and digest.

    Loads the model once with its defaults (for its SHA-256 and residual joints) and, for
    every parameter, with its values in turn until one loads: a key path no value of which
    gives a valid model (an unknown key, a misspelt one) is an error here, while a value
    that fails for some cases only becomes those cases' error rows.
    """
    base = load_scenario(spec.model)
    for key, values in spec.parameters:
        _check_parameter(spec.model, key, values)
    model_id = base.source_sha256 or spec.model
    digest = _sha256({"model": model_id, "parameters": [[k, [_canonical(v) for v in values]]
                                                         for k, values in spec.parameters],
                      "metrics": list(spec.metrics), "chunk": spec.chunk})
    width = len(str(max(spec.n_cases - 1, 0)))
    case_ids = tuple(f"{index:0{width}d}-{_sha256([model_id, {k: _canonical(v) for k, v in values.items()}])[:10]}"
                     for index, values in spec.cases())
    return Study(spec, tuple(int(j) for j in base.residual_joints), model_id, digest, case_ids)


def _check_parameter(model: str, key: str, values) -> None:
    first = None
    for value in values:
        try:
            load_scenario(model, {key: value})
            return
        except ModelError as err:
            first = first or err
    raise ModelError(f"parameter {key!r}: no value gives a valid model: {first}")


def _sha256(data) -> str:
    return hashlib.sha256(json.dumps(data, sort_keys=True, ensure_ascii=False).encode()).hexdigest()


# --------------------------------------------------------------------------- evaluation


@dataclass(frozen=True)
class Chunk:
    """One Dask task: a run of cases of one study.

    Attributes:
      number: position in :meth:`Study.chunks`.  model: as :attr:`StudySpec.model`.
      cases: ((index, {key path: value}), ...).  batched: the cases differ only in BRAKING
        (one batched sweep).  joints: the study's residual joints (0-based).
    """

    number: int
    model: str
    cases: tuple
    batched: bool
    joints: tuple

    @property
    def indices(self) -> list[int]:
        return [index for index, _ in self.cases]


@dataclass(frozen=True)
class Outcome:
    """One case's result.

    Attributes:
      index: the case's grid index.  status: "ok" or "error".  tip_range: m, residual tip
      range (NaN on error).  joint_range: (k,) rad, the study's joints.  method: integrator
      ("modal", "Radau", ...; "" on error).  fallback: why "modal" fell back, else "".
      error: "Type: message" of the failure, else "".
    """

    index: int
    status: str
    tip_range: float = math.nan
    joint_range: tuple = ()
    method: str = ""
    fallback: str = ""
    error: str = ""

    @classmethod
    def failed(cls, index: int, err: BaseException) -> Outcome:
        text = " ".join(str(err).split())  # one line
        return cls(index, STATUS_ERROR, error=f"{type(err).__name__}: {text}")


def evaluate_chunk(chunk: Chunk) -> list[Outcome]:
    """The outcomes of every case of `chunk` (runs on a Dask worker). A case's own failure
    (:data:`CASE_ERRORS`) is its "error" outcome; any other exception is raised, as a
    failure of the task, not of its cases."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # fallbacks are recorded in the outcome
        if chunk.batched:
            return _evaluate_batched(chunk)
        return [_evaluate_case(index, lambda v=values: load_scenario(chunk.model, v), chunk.joints)
                for index, values in chunk.cases]


def _evaluate_batched(chunk: Chunk) -> list[Outcome]:
    """One braking sweep over the chunk's braking lengths (all else shared).

    Every case is its own :func:`load_scenario`: the first case that loads is loaded, and
    any other case whose braking length the model file surely accepts (see
    :func:`_rebraked`) is that scenario with its own braking length, the same scenario
    without the cost of a load. So a case's row never depends on its place in the chunk.
    See :func:`_swept` for when the cases run one by one instead.
    """
    outcomes, valid, base = {}, {}, None
    for index, values in chunk.cases:
        try:
            valid[index] = _loaded(chunk, values) if base is None else _rebraked(base, chunk.model, values)
        except CASE_ERRORS as err:
            outcomes[index] = Outcome.failed(index, err)
            continue
        if base is None:
            base = valid[index]
    if valid:
        outcomes.update(_swept(base, valid, chunk.joints))
    return [outcomes[index] for index in chunk.indices]


def _loaded(chunk: Chunk, values: dict) -> Scenario:
    scenario = load_scenario(chunk.model, values)
    _check_joints(scenario, chunk.joints)
    return scenario


def _rebraked(base: Scenario, model: str, values: dict) -> Scenario:
    """The scenario of the case `values`, which differs from `base`'s only in BRAKING.

    ``base.with_braking(Δt_b)`` when the sweep can run `base` and Δt_b is a plain number
    with 0 < Δt_b ≤ 2·T_eq, which the model file accepts as it is (``[braking] time``);
    any other value (true, a string, "500 ms", out of range) is loaded from the model file,
    which reads it or raises its own error for it.
    """
    braking = values[BRAKING]
    if _sweepable(base) and _is_number(braking) and 0.0 < braking <= 2.0 * base.equivalent_time:
        return base.with_braking(braking)
    return load_scenario(model, values)


def _sweepable(base: Scenario) -> bool:
    """True when a braking sweep of `base` gives each case's own scenario: the model runs
    on the sweep's "modal" integrator, and its end time follows the stop (``settle``; a
    ``simulation.t_end`` would stay put while the sweep moves it with the stop)."""
    simulation = base.parameters.get("model", {}).get("simulation", {})
    return base.solver.get("method", "modal") == "modal" and "t_end" not in simulation


def _swept(base: Scenario, cases: dict, joints: tuple) -> dict[int, Outcome]:
    """index -> outcome of `cases` ({index: scenario}, `base` with other braking lengths):
    one batched sweep, or each case on its own when the sweep fails or `base` is not
    :func:`_sweepable`."""
    if _sweepable(base):
        with contextlib.suppress(Exception):  # the fast path; if it fails, each case on its own below says why
            sweep = braking_sweep(base, [case.braking_time for case in cases.values()])
            return {index: Outcome(index, STATUS_OK, float(sweep.tip_range[i]),
                                   tuple(float(v) for v in sweep.joint_range[i]), sweep.methods[i],
                                   sweep.fallbacks[i] or "") for i, index in enumerate(cases)}
    return {index: _evaluate_case(index, lambda c=case: c, joints) for index, case in cases.items()}


def _evaluate_case(index: int, scenario_of, joints: tuple) -> Outcome:
    """One case: ``scenario_of()`` simulated, its residual vibration measured."""
    try:
        scenario = scenario_of()
        _check_joints(scenario, joints)
        result = scenario.simulate()
        vib = residual_vibration(result, scenario.window, frame=scenario.tip_frame, vertical=scenario.vertical,
                                 joints=scenario.residual_joints)
    except CASE_ERRORS as err:
        return Outcome.failed(index, err)
    return Outcome(index, STATUS_OK, float(vib.tip_range), tuple(float(vib.joint_range[j]) for j in joints),
                   result.method, result.fallback or "")


def _check_joints(scenario: Scenario, joints: tuple) -> None:
    if tuple(scenario.residual_joints) != tuple(joints):
        raise ModelError(f"this case reports residual joints {[j + 1 for j in scenario.residual_joints]}, "
                         f"the study's table {[j + 1 for j in joints]}")


# --------------------------------------------------------------------------- the table


@dataclass(frozen=True)
class StudyTable:
    """A study table read back: metadata (the `#` lines), header and rows (strings)."""

    metadata: dict
    columns: list
    rows: list

    def column(self, name: str) -> list[str]:
        at = self.columns.index(name)
        return [row[at] for row in self.rows]


def read_table(path: Path) -> StudyTable:
    """The study table at `path`; an incomplete last line (a killed run's) is left out."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise ModelError(f"{path}: not a study table (not UTF-8 text)") from None
    if not text.endswith("\n"):
        text = text[:text.rfind("\n") + 1]
    lines = text.splitlines(keepends=True)
    metadata = {}
    while lines and lines[0].startswith("#"):
        key, _, value = lines.pop(0)[1:].partition(":")
        with contextlib.suppress(json.JSONDecodeError):
            metadata[key.strip()] = json.loads(value)
    records = list(csv.reader(lines))
    if not records:
        raise ModelError(f"{path}: not a study table (no header)")
    return StudyTable(metadata, records[0], [r for r in records[1:] if len(r) == len(records[0])])


def _csv_text(rows) -> str:
    buffer = io.StringIO()
    csv.writer(buffer, lineterminator="\n").writerows(rows)
    return buffer.getvalue()


def _table_text(study: Study, rows) -> str:
    head = "".join(f"# {key}: {json.dumps(value, ensure_ascii=False)}\n" for key, value in study.metadata().items())
    return head + _csv_text([study.columns(), *rows])


def _replace_atomically(path: Path, text: str) -> None:
    """`text` written over `path` atomically (:func:`rfemb.io._files.atomic_path`: fsynced,
    permissions from the umask)."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8", newline="")


def check_table_path(path) -> Path:
    """`path` as a Path if it names a CSV file (suffix .csv, any case); ModelError otherwise."""
    path = Path(path)
    if path.suffix.lower() != ".csv":
        raise ModelError(f"{str(path)!r}: a study table is CSV; expected a file name ending in .csv")
    return path


def resumable_rows(study: Study, path: Path, *, retry_errors: bool = False) -> dict[int, list[str]]:
    """index -> row of the table at `path` to keep when resuming it, after checking that
    this study made it (ModelError otherwise). `retry_errors`: leave out the error rows,
    so that their cases are computed again."""
    table = read_table(path)
    made_by = table.metadata.get("spec_sha256")
    if made_by != study.digest:
        raise ModelError(f"{path} was made by another study ({_difference(table.metadata, study.metadata())}); "
                         "refusing to resume it: use another --out, or --overwrite to start again")
    if table.columns != study.columns():
        raise ModelError(f"{path}: columns {table.columns} differ from this study's {study.columns()}; "
                         "refusing to resume it")
    position = {case_id: index for index, case_id in enumerate(study.case_ids)}
    rows, status = {}, table.columns.index("status")
    for row in table.rows:
        if row[0] not in position:
            raise ModelError(f"{path}: case {row[0]!r} is not a case of this study; refusing to resume it")
        if not (retry_errors and row[status] == STATUS_ERROR):
            rows.setdefault(position[row[0]], row)
    return rows


def _difference(found: dict, wanted: dict) -> str:
    if "spec_sha256" not in found:
        return "no study metadata"
    differ = [key for key in ("model_id", "parameters", "metrics", "chunk") if found.get(key) != wanted[key]]
    return f"{', '.join(differ) or 'spec'} differ"


# --------------------------------------------------------------------------- execution


class ClusterError(RuntimeError):
    """The Dask cluster could not be started or reached, or its workers cannot run this study."""


class StudyInterrupted(ClusterError):
    """The study stopped on a failure of the cluster, not of a case (a lost connection,
    a task that kept failing); the table keeps every finished case, --resume completes it."""


@dataclass(frozen=True)
class StudySummary:
    """What a run did (written as JSON next to the table; the table itself has no timing).

    Attributes:
      table: the table's path.  n_cases: grid size.  n_ok, n_errors: rows by status.
      cases_computed: cases computed by this run.  cases_reused: rows taken from the
      resumed table.  chunks_computed: Dask tasks run.  workers: the cluster's workers.
      scheduler: its address.  compute_time_s: from the first task submitted to the last
      row written.  wall_time_s: from `started` (see :func:`run_study`) to the summary
      written; ``rfemb study`` counts from its start, before the cluster starts, and writes
      the summary again once the cluster has shut down.  cases_per_s: cases_computed /
      compute_time_s.  spec_sha256: the study's digest.
    """

    table: str
    n_cases: int
    n_ok: int
    n_errors: int
    cases_computed: int
    cases_reused: int
    chunks_computed: int
    workers: int
    scheduler: str
    wall_time_s: float
    compute_time_s: float
    cases_per_s: float
    spec_sha256: str
    rfemb: str = __version__


def summary_path(table: Path) -> Path:
    """Where the summary JSON of the table `table` goes: ``NAME.summary.json`` beside it."""
    table = Path(table)
    return table.with_name(f"{table.stem}.summary.json")


def write_summary(summary: StudySummary) -> Path:
    """Write `summary` as JSON to :func:`summary_path` of its table (atomically); its path."""
    path = summary_path(summary.table)
    _replace_atomically(path, json.dumps(dataclasses.asdict(summary), indent=2) + "\n")
    return path


def run_study(study: Study, out: Path, client, *, resume: bool = False, retry_errors: bool = False,
              on_progress=None, started: float | None = None) -> StudySummary:
    """Compute every case of `study` missing from the table `out`, on the Dask `client`.

    Args:
      study: from :func:`prepare_study`.  out: the CSV table, ``*.csv`` (written as cases
        finish, sorted at the end) - ``NAME.summary.json`` goes next to it.
      client: a connected :class:`distributed.Client` (:func:`study_client`).
      resume: keep the rows of an existing table made by the same study (ModelError if
        another study made it) and compute only the missing cases; else start afresh.
      retry_errors: with `resume`, compute the cases of its error rows again.
      on_progress: called as ``on_progress(done, total, computed, elapsed_s)`` after every
        chunk (done: rows in the table; computed: cases computed by this run).
      started: ``time.perf_counter()`` when the run began, for the summary's wall time
        (default: now).

    Returns:
      The :class:`StudySummary` (also written as JSON).

    Raises:
      StudyInterrupted: a task failed on the cluster, not in a case (after Dask's retries),
        or the cluster went away; raised once every other task has ended, their rows kept.
    """
    from distributed import as_completed

    started = time.perf_counter() if started is None else started
    out = check_table_path(out)
    if retry_errors and not resume:
        raise ModelError("retry_errors applies to a resumed table only (resume=True)")
    rows = resumable_rows(study, out, retry_errors=retry_errors) if resume and out.exists() else {}
    reused = len(rows)
    _replace_atomically(out, _table_text(study, rows.values()))  # drops a killed run's partial line
    chunks = [c for c in study.chunks() if any(i not in rows for i in c.indices)]
    computed, failed, first_submit, run = 0, [], time.perf_counter(), uuid.uuid4().hex[:8]
    with open(out, "a", encoding="utf-8", newline="") as fh:
        futures = {client.submit(evaluate_chunk, chunk, key=f"rfemb-study-{study.digest[:12]}-{run}-{chunk.number}",
                                 retries=RETRIES): chunk for chunk in chunks}
        for future in as_completed(futures):
            chunk = futures.pop(future)
            try:
                outcomes = future.result()
            except (Exception, concurrent.futures.CancelledError) as err:  # noqa: BLE001 - the task's, not a case's
                failed.append((chunk, err))
                continue
            new = {o.index: study.row(o) for o in outcomes if o.index not in rows}
            fh.write(_csv_text(new.values()))
            fh.flush()
            os.fsync(fh.fileno())
            rows.update(new)
            computed += len(new)
            if on_progress is not None:
                on_progress(len(rows), study.spec.n_cases, computed, time.perf_counter() - first_submit)
    if failed:
        raise StudyInterrupted(_failures(failed, len(chunks), len(rows), study.spec.n_cases))
    compute_time = time.perf_counter() - first_submit
    _replace_atomically(out, _table_text(study, [rows[i] for i in sorted(rows)]))
    status = study.columns().index("status")
    n_ok = sum(row[status] == STATUS_OK for row in rows.values())
    summary = StudySummary(str(out), study.spec.n_cases, n_ok, len(rows) - n_ok, computed, reused, len(chunks),
                           len(client.nthreads()), str(client.scheduler.address),
                           time.perf_counter() - started, compute_time,
                           computed / compute_time if computed and compute_time > 0 else 0.0, study.digest)
    write_summary(summary)
    return summary


def _failures(failed: list, n_chunks: int, n_rows: int, n_cases: int) -> str:
    """One line on the tasks that failed on the cluster: how many, the first one's error."""
    chunk, err = min(failed, key=lambda f: f[0].number)
    return (f"{len(failed)} of {n_chunks} tasks failed on the Dask cluster, not in a case (chunk {chunk.number}: "
            f"{_one_line(err)}); the table keeps {n_rows} of {n_cases} cases: rerun with --resume to compute the rest")


def _one_line(err: BaseException) -> str:
    text = " ".join(str(err).split())
    return f"{type(err).__name__}: {text}" if text else type(err).__name__


def scheduler_address(text: str) -> str:
    """`text` if it is a Dask scheduler address ``tcp://HOST:PORT``; ModelError otherwise."""
    parts = urllib.parse.urlsplit(text)
    try:
        port = parts.port
    except ValueError:
        port = None
    if parts.scheme != "tcp" or not parts.hostname or not port or parts.path or parts.query or parts.fragment \
            or parts.username is not None:
        raise ModelError(f"scheduler address {text!r}: expected tcp://HOST:PORT (PORT 1-65535), "
                         "e.g. tcp://10.0.0.5:8786")
    return text


@contextlib.contextmanager
def study_client(*, workers: int | None = None, scheduler: str | None = None, timeout: float = START_TIMEOUT):
    """A Dask client for a study: its workers run this rfemb version, their compiled kernels loaded.

    Args:
      workers: local worker processes (default: the CPUs this process may use); only
        without `scheduler`.  The local cluster: one thread per worker, scheduler on
        127.0.0.1 (a free port), no dashboard, its logs silenced (failures are rows).
      scheduler: address of an existing Dask scheduler, ``tcp://HOST:PORT``.
      timeout: s given to each local worker to start, or to the scheduler to answer.

    Raises:
      ModelError: bad arguments.  ClusterError: the cluster did not start or answer in
        time, has no workers, or its workers run another rfemb version.
    """
    from rfemb.integrate._simulate import warm_up

    if scheduler is not None and workers is not None:
        raise ModelError("the workers of an existing Dask cluster are its own: give a scheduler or a worker count")
    if workers is not None and workers < 1:
        raise ModelError(f"the worker count must be ≥ 1, got {workers}")
    if not (_is_number(timeout) and timeout > 0 and math.isfinite(timeout)):
        raise ModelError(f"the cluster timeout must be a number of seconds > 0, got {timeout!r}")
    with contextlib.ExitStack() as stack:
        if scheduler is None:
            target = stack.enter_context(_local_cluster(workers or _available_cpus(), timeout))
        else:
            target = scheduler_address(scheduler)
            _answers(target, timeout)
        client = stack.enter_context(_connected(target, timeout))
        _check_workers(client)
        client.run(warm_up)
        yield client


@contextlib.contextmanager
def _local_cluster(n: int, timeout: float):
    """A LocalCluster of `n` one-thread worker processes; each must start within `timeout` s
    (the nannies' ``death_timeout``: a worker that does not start in time fails the start)."""
    from distributed import LocalCluster

    try:
        with warnings.catch_warnings():  # the scheduler's unused HTTP server takes another port than 8787: no news
            warnings.filterwarnings("ignore", message="Port .* is already in use", category=UserWarning)
            cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                                   scheduler_port=0, dashboard_address=None, silence_logs=logging.CRITICAL,
                                   death_timeout=timeout)
    except Exception as err:  # noqa: BLE001 - any start failure is one line
        raise ClusterError(f"the local Dask cluster of {n} worker{'s' * (n != 1)} did not start (each worker may take "
                           f"{timeout:g} s): {_one_line(err)}") from None
    with cluster:
        yield cluster


def _answers(address: str, timeout: float) -> None:
    """ClusterError unless a Dask connection to `address` completes its handshake within
    `timeout` s (distributed's Client waits for the handshake of a silent peer forever)."""
    from distributed.comm import connect

    async def handshake():
        comm = await asyncio.wait_for(connect(address, timeout=timeout), timeout)
        await comm.close()

    with concurrent.futures.ThreadPoolExecutor(1) as pool:  # its own event loop, whoever calls
        try:
            pool.submit(asyncio.run, handshake()).result()
        except (TimeoutError, OSError) as err:
            raise ClusterError(f"no Dask scheduler answered at {address} within {timeout:g} s ({_one_line(err)})") \
                from None


@contextlib.contextmanager
def _connected(target, timeout: float):
    """A Client of `target` (a cluster or an address), connected within `timeout` s."""
    from distributed import Client

    try:
        client = Client(target, timeout=timeout)
    except Exception as err:  # noqa: BLE001 - any connection failure is one line
        raise ClusterError(f"cannot connect to the Dask scheduler {getattr(target, 'scheduler_address', target)} "
                           f"within {timeout:g} s: {_one_line(err)}") from None
    with client:
        yield client


def _check_workers(client) -> None:
    """ClusterError unless the cluster has workers and every one runs this rfemb version."""
    try:
        versions = client.run(importlib.metadata.version, "rfemb")
    except Exception as err:  # noqa: BLE001 - a worker without rfemb, or one that cannot answer
        raise ClusterError(f"cannot read the workers' rfemb version ({_one_line(err)}); they need rfemb {__version__}") \
            from None
    if not versions:
        raise ClusterError(f"the Dask scheduler {client.scheduler.address} has no workers")
    other = {worker: v for worker, v in versions.items() if v != __version__}
    if other:
        worker, version = next(iter(other.items()))
        raise ClusterError(f"{len(other)} of {len(versions)} workers run another rfemb ({worker}: rfemb {version}); "
                           f"this study needs rfemb {__version__} on every worker")


def _available_cpus() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


# --------------------------------------------------------------------------- the plot


def plot_study(table: StudyTable, path: Path):
    """The study's first metric against its parameters, written to `path` (format from the
    suffix, default png); error rows are left out. Returns the matplotlib Figure.

    Two parameters, neither BRAKING: a heat map (log colour scale). Otherwise the metric
    (log axis) against BRAKING (else the first parameter), one line per combination of
    the other parameters, and one panel per value of the last of them when there are at
    least two others and it has at most :data:`MAX_PANELS` values. A parameter with a
    text or true/false value is an axis of categories, its values in grid order.

    Raises:
      ModelError: no case succeeded (nothing to plot).
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    options = table.metadata["parameters"]  # key -> values (text), in grid order
    keys = list(options)
    metric = table.columns[len(keys) + 2]
    ok = [dict(zip(table.columns, r)) for r in table.rows if r[table.columns.index("status")] == STATUS_OK]
    if not ok:
        raise ModelError("no case succeeded: nothing to plot")
    heat = len(keys) == 2 and BRAKING not in keys
    x_key = keys[1] if heat else (BRAKING if BRAKING in keys else keys[0])
    others = [k for k in keys if k != x_key]
    panel_key = others[-1] if not heat and len(others) >= 2 and len(options[others[-1]]) <= MAX_PANELS else None
    panels = options[panel_key] if panel_key else [None]
    fig = Figure(figsize=(4.5 + 3.5 * len(panels), 5.5), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, len(panels), sharey=True, squeeze=False)[0]
    for ax, value in zip(axes, panels):
        rows = [r for r in ok if panel_key is None or r[panel_key] == value]
        if heat:
            _heat_map(fig, ax, rows, _Axis(x_key, options[x_key]), _Axis(others[0], options[others[0]]), metric)
        else:
            _lines(ax, rows, _Axis(x_key, options[x_key]), [k for k in others if k != panel_key], options, metric)
        ax.set_title(f"{panel_key} = {value}" if panel_key else "", fontsize=9)
    if not heat and len(axes[0].get_lines()) > 1:
        fig.legend(handles=axes[0].get_lines(), loc="outside lower center", ncols=min(5, len(axes[0].get_lines())),
                   fontsize=7)
    fig.suptitle(f"{table.metadata['model']}: {_label(metric)}, {table.metadata['n_cases']} cases "
                 f"({len(table.rows) - len(ok)} errors)", fontsize=10)
    with open(path, "wb") as fh:
        fig.savefig(fh, format=Path(path).suffix[1:].lower() or "png", dpi=150)
    return fig


MAX_PANELS = 4
"""Most panels of a study plot (one per value of the last parameter other than x)."""


class _Axis:
    """One parameter on a plot axis: its values' coordinates, numbers as they are, or
    categories 0, 1, ... in grid order when any value is text or true/false."""

    def __init__(self, key: str, texts: list[str]):
        numbers = [_number(text) for text in texts]
        self.key, self.categories = key, None if None not in numbers else list(texts)
        self.at = dict(zip(texts, numbers)) if self.categories is None else {t: float(i) for i, t in enumerate(texts)}

    def label(self, ax, which: str) -> None:
        """Name the x or y axis of `ax` (`which`), with one tick per category."""
        getattr(ax, f"set_{which}label")(self.key)
        if self.categories is not None:
            getattr(ax, f"set_{which}ticks")(range(len(self.categories)), self.categories, fontsize=8)


def _number(text: str) -> float | None:
    """The finite number `text` reads as, else None (text, true/false)."""
    with contextlib.suppress(ValueError):
        value = float(text)
        if math.isfinite(value):
            return value
    return None


def _label(metric: str) -> str:
    if metric == "residual_tip_range_mm":
        return "residual tip range (mm)"
    return f"residual range of joint {metric.rsplit('_', 1)[1]} (mrad)"


def _heat_map(fig, ax, rows, x: _Axis, y: _Axis, metric: str) -> None:
    from matplotlib.colors import LogNorm

    xs, ys = sorted(set(x.at.values())), sorted(set(y.at.values()))
    grid = np.full((len(ys), len(xs)), np.nan)
    for r in rows:
        grid[ys.index(y.at[r[y.key]]), xs.index(x.at[r[x.key]])] = float(r[metric])
    mesh = ax.pcolormesh(xs, ys, grid, shading="nearest", norm=LogNorm())
    fig.colorbar(mesh, ax=ax, label=_label(metric))
    x.label(ax, "x")
    y.label(ax, "y")


def _lines(ax, rows, x: _Axis, line_keys: list, options: dict, metric: str) -> None:
    """One line per combination of `line_keys` (in grid order), `metric` against `x`
    (with markers when x is categories)."""
    for combination in itertools.product(*(options[k] for k in line_keys)):
        points = sorted((x.at[r[x.key]], float(r[metric])) for r in rows
                        if all(r[k] == v for k, v in zip(line_keys, combination)))
        if points:
            xs, ys = np.array(points).T
            ax.plot(xs, ys, lw=1.0, marker="o" if x.categories else None,
                    label=", ".join(f"{k} = {v}" for k, v in zip(line_keys, combination)) or None)
    ax.set_yscale("log")
    x.label(ax, "x")
    ax.set_ylabel(_label(metric))
    ax.grid(True, which="both", alpha=0.3)
