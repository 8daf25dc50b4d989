"""Computing a study's cases: a chunk of cases in, one outcome per case out (on a worker).

Cases that differ only in "braking.time" share their model, so their chunks are batched
sweeps (:func:`rfemb.analysis.braking_sweep`: shared phase A and linear tail);
otherwise every case is one :meth:`Scenario.simulate` and :meth:`Scenario.residual`. A
case that fails (a ModelError or SimulationError of that case) is an "error" outcome with
its message; any other exception fails the chunk, not its cases.
"""

from __future__ import annotations

import contextlib
import math
import warnings
from dataclasses import dataclass

from rfemb._errors import FallbackWarning, ModelError, SimulationError
from rfemb.analysis import Scenario, braking_sweep
from rfemb.io import load_scenario
from rfemb.studies._spec import BRAKING, is_number

__all__ = ["Chunk", "Outcome", "evaluate_chunk", "one_line", "CASE_ERRORS", "STATUS_OK", "STATUS_ERROR"]

CASE_ERRORS = (ModelError, SimulationError)
"""A case's own failures (its error row); anything else a task raises is a cluster failure."""

STATUS_OK, STATUS_ERROR = "ok", "error"


@dataclass(frozen=True)
class Chunk:
    """One task of a study: a run of its cases.

    Attributes:
      number: position in :meth:`Study.chunks`.
      model: as :attr:`StudySpec.model`.
      cases: ((index, {key path: value}), ...).
      batched: the cases differ only in BRAKING (one batched sweep).
      joints: the study's residual joints (0-based).
    """

    number: int
    model: str
    cases: tuple
    batched: bool
    joints: tuple

    @property
    def indices(self) -> list[int]:
        """The cases' grid indices, in chunk order."""
        return [index for index, _ in self.cases]


@dataclass(frozen=True)
class Outcome:
    """One case's result.

    Attributes:
      index: the case's grid index.
      status: "ok" or "error".
      tip_range: m, residual tip range (NaN on error).
      joint_range: (k,) rad, residual range of each of the study's k joints (() on error).
      method: integrator ("modal", "Radau", ...; "" on error).
      fallback: why "modal" fell back, else "".
      error: "Type: message" of the failure (:func:`one_line`), else "".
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
        """The "error" outcome of a case.

        Args:
          index: the case's grid index.
          err: the case's failure.
        """
        return cls(index, STATUS_ERROR, error=one_line(err))


def one_line(err: BaseException) -> str:
    """``Type: message`` of an exception on one line (``Type`` alone without a message).

    Args:
      err: the exception.
    """
    text = " ".join(str(err).split())
    return f"{type(err).__name__}: {text}" if text else type(err).__name__


def evaluate_chunk(chunk: Chunk) -> list[Outcome]:
    """The outcomes of every case of a chunk, in chunk order (runs on a worker).

    A case's own failure (:data:`CASE_ERRORS`) is its "error" outcome; any other exception
    is raised, as a failure of the task, not of its cases.

    Args:
      chunk: from :meth:`Study.chunks`.
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FallbackWarning)  # fallbacks are recorded in the outcome
        if chunk.batched:
            return _evaluate_batched(chunk)
        return [
            _evaluate_case(index, lambda v=values: load_scenario(chunk.model, v), chunk.joints)
            for index, values in chunk.cases
        ]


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
    """The case `values` loaded from the chunk's model, its residual joints checked."""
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
    if _sweepable(base) and is_number(braking) and 0.0 < braking <= 2.0 * base.equivalent_time:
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
            return {
                index: Outcome(
                    index,
                    STATUS_OK,
                    float(sweep.tip_range[i]),
                    tuple(float(v) for v in sweep.joint_range[i]),
                    sweep.methods[i],
                    sweep.fallbacks[i] or "",
                )
                for i, index in enumerate(cases)
            }
    return {index: _evaluate_case(index, lambda c=case: c, joints) for index, case in cases.items()}


def _evaluate_case(index: int, scenario_of, joints: tuple) -> Outcome:
    """One case: ``scenario_of()`` simulated, its residual vibration measured.

    Args:
      index: the case's grid index.
      scenario_of: () -> the case's Scenario (called inside, so that a failure to load is the case's).
      joints: the study's residual joints (0-based).
    """
    try:
        scenario = scenario_of()
        _check_joints(scenario, joints)
        result = scenario.simulate()
        vib = scenario.residual(result)
    except CASE_ERRORS as err:
        return Outcome.failed(index, err)
    return Outcome(
        index,
        STATUS_OK,
        float(vib.tip_range),
        tuple(float(vib.joint_range[j]) for j in joints),
        result.method,
        result.fallback or "",
    )


def _check_joints(scenario: Scenario, joints: tuple) -> None:
    """ModelError unless `scenario` reports the study's residual joints `joints` (0-based)."""
    if tuple(scenario.residual_joints) != tuple(joints):
        raise ModelError(
            f"this case reports residual joints {[j + 1 for j in scenario.residual_joints]}, "
            f"the study's table {[j + 1 for j in joints]}"
        )
