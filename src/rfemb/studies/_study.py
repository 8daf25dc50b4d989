"""A study: a spec checked against its model, with its case ids, digest, table layout and chunks.

The chunks (:meth:`Study.chunks`) depend only on the spec, never on the cluster or on what
a resumed table already holds, so any run gives the same numbers, bit for bit.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass

from rfemb._errors import ModelError
from rfemb._version import __version__
from rfemb.io import load_scenario
from rfemb.studies._evaluate import Chunk, Outcome
from rfemb.studies._executor import chunked
from rfemb.studies._spec import BRAKING, StudySpec, canonical

__all__ = ["Study", "prepare_study"]


@dataclass(frozen=True)
class Study:
    """A spec checked against its model: case ids, joints and the spec's digest.

    Attributes:
      spec: the :class:`StudySpec`.
      joints: 0-based residual joints of the model (the table's joint columns, paper
        numbering = index + 1).
      model_id: the model's SHA-256 (of the file and every file it references), or its name.
      digest: SHA-256 (hex) of model_id, parameters, metrics and chunk size; a table made
        by another digest is not resumed.
      case_ids: (n_cases,) str, "index-hash" (the index zero-padded to one width).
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
        """The table row of one case, :meth:`columns` long: mm and mrad, floats written to
        round-trip exactly, empty metric cells on error.

        Args:
          outcome: the case's outcome (:func:`rfemb.studies._evaluate.evaluate_chunk`).
        """
        metrics = []
        if "residual_tip_range_mm" in self.spec.metrics:
            metrics.append(outcome.tip_range * 1e3)
        if "residual_joint_range_mrad" in self.spec.metrics:
            metrics += [v * 1e3 for v in outcome.joint_range] or [math.nan] * len(self.joints)
        shown = ["" if math.isnan(m) else repr(m) for m in metrics]
        values = self.spec.case(outcome.index).values()
        return [
            self.case_ids[outcome.index],
            *map(canonical, values),
            outcome.status,
            *shown,
            outcome.method,
            outcome.fallback,
            outcome.error,
        ]

    def metadata(self) -> dict:
        """The table's `#` lines (no timing, no cluster: a resumed table equals a fresh one)."""
        spec = self.spec
        return {
            "rfemb_study": __version__,
            "model": spec.model,
            "model_id": self.model_id,
            "parameters": {k: [canonical(v) for v in values] for k, values in spec.parameters},
            "metrics": list(spec.metrics),
            "chunk": spec.chunk,
            "n_cases": spec.n_cases,
            "spec_sha256": self.digest,
        }

    def chunks(self) -> list[Chunk]:
        """The study's chunks, in a fixed order: the cases in grid order or, when
        :attr:`batched`, groups of cases sharing every parameter but BRAKING (in order of
        first appearance), cut into runs of ``spec.chunk`` cases."""
        groups = self._groups() if self.batched else [list(self.spec.cases())]
        runs = [run for group in groups for run in chunked(group, self.spec.chunk)]
        return [
            Chunk(number, self.spec.model, tuple(run), self.batched, self.joints) for number, run in enumerate(runs)
        ]

    def _groups(self) -> list[list]:
        """The cases, (index, values), grouped by their values of every parameter but BRAKING."""
        groups: dict[tuple, list] = {}
        for index, values in self.spec.cases():
            shared = tuple(canonical(v) for k, v in values.items() if k != BRAKING)
            groups.setdefault(shared, []).append((index, values))
        return list(groups.values())


def prepare_study(spec: StudySpec) -> Study:
    """A spec checked against its model, its case ids and digest fixed.

    Loads the model once with its defaults (for its SHA-256 and residual joints) and, for
    every parameter, with its values in turn until one loads: a key path no value of which
    gives a valid model (an unknown key, a misspelt one) is an error here, while a value
    that fails for some cases only becomes those cases' error rows.

    Args:
      spec: the study's spec.
    """
    base = load_scenario(spec.model)
    for key, values in spec.parameters:
        _check_parameter(spec.model, key, values)
    model_id = base.source_sha256 or spec.model
    return Study(
        spec, tuple(int(j) for j in base.residual_joints), model_id, _digest(spec, model_id), _case_ids(spec, model_id)
    )


def _digest(spec: StudySpec, model_id: str) -> str:
    """SHA-256 (hex) of what the table's rows depend on: model, parameters, metrics and chunk size."""
    return _sha256(
        {
            "model": model_id,
            "parameters": [[k, [canonical(v) for v in values]] for k, values in spec.parameters],
            "metrics": list(spec.metrics),
            "chunk": spec.chunk,
        }
    )


def _case_ids(spec: StudySpec, model_id: str) -> tuple[str, ...]:
    """(n_cases,) "index-hash": the grid index zero-padded, 10 hex digits of the case's model and values."""
    width = len(str(max(spec.n_cases - 1, 0)))
    return tuple(
        f"{index:0{width}d}-{_sha256([model_id, {k: canonical(v) for k, v in values.items()}])[:10]}"
        for index, values in spec.cases()
    )


def _check_parameter(model: str, key: str, values) -> None:
    """ModelError unless some value of the parameter `key` gives a valid model (the first value's error)."""
    first = None
    for value in values:
        try:
            load_scenario(model, {key: value})
            return
        except ModelError as err:
            first = first or err
    raise ModelError(f"parameter {key!r}: no value gives a valid model: {first}")


def _sha256(data) -> str:
    """SHA-256 (hex) of `data` as canonical JSON (sorted keys)."""
    return hashlib.sha256(json.dumps(data, sort_keys=True, ensure_ascii=False).encode()).hexdigest()
