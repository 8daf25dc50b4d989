"""Simulation of a partitioned system: drives prescribed exactly, free joints integrated.

Two integrators, selected by `method`:

* ``"modal"`` (default): the structure-exploiting exponential integrator of
  :mod:`rfemb.integrate._modal` — the stiff linear SDE part exact mode by mode, the smooth remainder
  by ETDRK4, and the exact linearised solution after the stop. When its assumptions do
  not hold it falls back to ``"Radau"`` and records why (`SimulationResult.fallback`), or
  with ``fallback="raise"`` raises :class:`ModalNotApplicable`.
* ``"modal-radau"``: the general stiff method of :mod:`rfemb.integrate._radau`, Radau IIA-5 in the
  same modal coordinates with the linear part's Jacobian, on every piece (no linearisation).
* a SciPy ``solve_ivp`` method (``"Radau"``, L-stable, order 5, with the SDE springs'
  Jacobian; ``"BDF"``, ``"LSODA"``, ``"DOP853"``, ``"RK45"``), adaptive error control.

Either way the system is integrated piece by piece between the drives' breakpoints, so
no step straddles a jump of q''_d, and the result keeps the continuous solution. The modal
methods are registered in :data:`MODAL_METHODS` by their piece integrator
(:class:`rfemb.integrate._stepper.PieceIntegrator`).
"""

from __future__ import annotations

import enum
import math
import time
import warnings
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from rfemb._errors import FallbackWarning, ModelError, SimulationError
from rfemb.dynamics import PartitionedSystem, initial_equilibrium, joint_loads, linearize
from rfemb.dynamics._frames import frame_positions
from rfemb.dynamics._partitioned import _NonFinite
from rfemb.integrate import _modal as modal
from rfemb.integrate import _radau as radau
from rfemb.integrate._errors import ModalNotApplicable, ModalUnsupported
from rfemb.integrate._free_dynamics import driven_motions, empty_samples, free_problem, sample_partitioned
from rfemb.integrate._methods import FALLBACKS, METHODS, energy_rule_error
from rfemb.integrate._remainder import modal_setup
from rfemb.integrate._stepper import PieceCounts, PieceIntegrator
from rfemb.model import Model

__all__ = [
    "PartitionedSystem",
    "SimulationResult",
    "Status",
    "simulate",
    "initial_equilibrium",
    "warm_up",
    "warm_up_model",
    "METHODS",
    "FALLBACKS",
    "ModalMethod",
    "MODAL_METHODS",
    "ModalNotApplicable",
]

MODAL_MAX_STEP = modal.MAX_STEP
"""s, default largest step of the modal integrator (its step rule chooses the steps below it)."""

MAX_WALL = 3600.0
"""s, the default wall-time budget of one :func:`simulate` (finite: a run that creeps, e.g. on a
drive's undeclared jump, stops with a SimulationError)."""

MAX_EVALUATIONS = 100_000_000
"""The default budget of free-dynamics evaluations of one :func:`simulate` (a 100-section spatial
beam under Radau takes ~1e5)."""

MODAL_RADAU_MAX_STEP = 2e-3
"""s, default step of the compiled Radau IIA-5 in modal coordinates (planar case: 5e-6 relative
error of the residual at 2 ms, 3e-4 at 5 ms)."""


@dataclass(frozen=True)
class ModalMethod:
    """A method in modal coordinates.

    Attributes:
      stepper: its piece integrator.
      linear_tail: whether the exact linear solution replaces the stepper once every drive is at rest.
      max_step: s, its default largest step.
      tolerance: the stepper's keyword for the step rule's tolerance (`simulate`'s `step_tol`), None if it
        has no error-controlled step rule.
      energy: the stepper's keyword for `simulate`'s `energy_tol`, None if it has no energy step rule.
    """

    stepper: PieceIntegrator
    linear_tail: bool
    max_step: float
    tolerance: str | None = None
    energy: str | None = None


MODAL_METHODS: dict[str, ModalMethod] = {
    "modal": ModalMethod(modal.integrate_piece, True, MODAL_MAX_STEP, "tol"),
    "modal-radau": ModalMethod(radau.integrate_piece, False, MODAL_RADAU_MAX_STEP, energy="energy_tol"),
}
"""The methods of :data:`METHODS` in modal coordinates."""


class Status(enum.Enum):
    """Outcome of a simulation; values are the messages.

    A returned result always has SUCCESS: a failed integration raises
    :class:`rfemb.SimulationError` with the time and state instead of returning a result.
    """

    SUCCESS = "The integration reached the end of the time span."


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """A simulation's continuous solution, with samples computed on first access.

    Attributes (N samples on a grid of spacing `sample_dt` plus the piece boundaries,
    n joints, k driven):
      t: (N,) s.  q, qd, qdd: (N, n) rad (m), rad/s, rad/s².
      driven, free: joint indices (0-based; paper numbering is index + 1).
      driving_torques: (N, k) N·m (N for prismatic), Q_d that realises the prescribed motion.
      frames: name -> (N, 3) m, positions of the model's named frames (e.g. "tip").
      loads: joint index -> (force (N, 3) N, torque (N, 3) N·m), the full joint
        interaction of Eq. 5 at the `loads_at` joints (base frame, torque about the joint).
      status: :class:`Status`.  nfev, njev, nlu, n_steps: integrator counts (all pieces).
      segments: ((t0, t1), ...) the smooth pieces integrated separately.
      method: the integrator used.  fallback: why "modal" fell back to Radau, else None.
      rtol, atol: SciPy tolerances (None for "modal").  max_step: s.
    """

    system: PartitionedSystem
    segments: tuple
    dense: tuple = field(repr=False)
    status: Status
    nfev: int
    njev: int
    nlu: int
    n_steps: int
    method: str
    rtol: float | None
    atol: float | None
    max_step: float
    sample_dt: float
    loads_at: tuple
    fallback: str | None = None

    @property
    def model(self) -> Model:
        return self.system.model

    @property
    def driven(self) -> np.ndarray:
        return self.system.driven

    @property
    def free(self) -> np.ndarray:
        return self.system.free

    @property
    def success(self) -> bool:
        return self.status is Status.SUCCESS

    @property
    def message(self) -> str:
        return self.status.value

    @property
    def t_span(self) -> tuple[float, float]:
        return self.segments[0][0], self.segments[-1][1]

    def _piece_of(self, t: np.ndarray) -> np.ndarray:
        """Index of the piece that holds each time (right-continuous, last piece closed)."""
        ends = np.array([b for _, b in self.segments])
        return np.minimum(np.searchsorted(ends, t, side="right"), len(ends) - 1)

    def free_state(self, t) -> np.ndarray:
        """(M, 2nf) free coordinates and rates (q_f, q'_f) at times t (M,), from the dense solution."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        lo, hi = self.t_span
        if t.size and (t.min() < lo - 1e-12 or t.max() > hi + 1e-12):
            raise ModelError(f"`t` must lie in the simulated span [{lo}, {hi}] s")
        which = self._piece_of(t)
        y = np.empty((t.size, 2 * self.free.size))
        for s in np.unique(which):
            sel = which == s
            y[sel] = self.dense[s](t[sel]).T
        return y

    def state(self, t) -> tuple[np.ndarray, np.ndarray]:
        """Full q, q' at any times (M,) in the simulated span: (M, n) each."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        y = self.free_state(t)
        nf, n = self.free.size, self.model.n
        q, qd = np.empty((t.size, n)), np.empty((t.size, n))
        q[:, self.free], qd[:, self.free] = y[:, :nf], y[:, nf:]
        which = self._piece_of(t)
        if self._problem is not None:  # the compiled drives, bit-identical to driven_motion_many
            motion = np.empty((t.size, 3, self.driven.size))
            driven_motions(self._problem.table, t, self._middles[which], motion)
            q[:, self.driven], qd[:, self.driven] = motion[:, 0], motion[:, 1]
            return q, qd
        for s in np.unique(which):
            sel = np.flatnonzero(which == s)
            motion = self.system.driven_motion_many(t[sel], self._middles[s])  # (m, 3, k)
            q[np.ix_(sel, self.driven)], qd[np.ix_(sel, self.driven)] = motion[:, 0], motion[:, 1]
        return q, qd

    @cached_property
    def _problem(self):
        """The system's :class:`rfemb.integrate._free_dynamics.FreeProblem`, None when a drive has no compiled
        form."""
        try:
            return free_problem(self.system)
        except ModalUnsupported:
            return None

    @cached_property
    def _middles(self) -> np.ndarray:
        """(pieces,) s, the middle of each piece (the time that selects its drives' polynomials)."""
        return np.array([0.5 * (a + b) for a, b in self.segments])

    def frame_positions(self, frame: str, t) -> np.ndarray:
        """Positions (M, 3) m of a named frame at times (M,), from the dense solution."""
        if frame not in self.model.frames:
            raise ModelError(f"unknown frame {frame!r}; frames: {sorted(self.model.frames)}")
        q, _ = self.state(t)
        return frame_positions(self.model, q, [frame])[:, 0]

    @cached_property
    def _samples(self) -> dict:
        """Accelerations, driving torques, frames and loads on the sample grid."""
        t = self._samples_grid()
        out, loads = self._samples_at(t, self._piece_of(t))
        names = list(self.model.frames)
        positions = frame_positions(self.model, out["q"], names)
        frames = {name: positions[:, k] for k, name in enumerate(names)}
        return {"t": t, **out, "loads": loads, "frames": frames}

    def _samples_grid(self) -> np.ndarray:
        """(N,) s, the sample times: a grid of spacing `sample_dt` plus every piece boundary."""
        lo, hi = self.t_span
        times = np.array([a for a, _ in self.segments] + [hi])
        return np.unique(np.concatenate([np.arange(lo, hi, self.sample_dt), times]))

    def _samples_at(self, t, which) -> tuple[dict, dict]:
        """Joint samples ("q", "qd", "qdd", "Q": (M, n) each) and the loads at `loads_at` at times t (M,) s, each on
        its piece `which` (M,) (a time at a piece's end gives that piece's one-sided limit)."""
        y = np.empty((t.size, 2 * self.free.size))
        for s in np.unique(which):
            sel = which == s
            y[sel] = self.dense[s](t[sel]).T
        pieces = self._middles[which]
        if self._problem is None:  # drives without a compiled form
            return self._samples_python(t, pieces, y)
        return self._samples_compiled(t, pieces, y)

    def _samples_compiled(self, t, pieces, y):
        """:meth:`_samples` by :func:`rfemb.integrate._free_dynamics.sample_partitioned`; raises
        ModalUnsupported for drives without a compiled form."""
        problem = self._problem
        if problem is None:
            raise ModalUnsupported("a drive has no compiled form")
        out = empty_samples(t.size, self.model.n, len(self.loads_at))
        sample_partitioned(problem, t, pieces, np.ascontiguousarray(y), np.array(self.loads_at, dtype=np.int64), out)
        joints = {key: getattr(out, key) for key in ("q", "qd", "qdd", "Q")}
        return joints, {j: (out.force[:, m], out.torque[:, m]) for m, j in enumerate(self.loads_at)}

    def _samples_python(self, t, pieces, y):
        """:meth:`_samples` by :meth:`PartitionedSystem.accelerations` and :func:`joint_loads` (any drive)."""
        nf, n = self.free.size, self.model.n
        out = {key: np.empty((t.size, n)) for key in ("q", "qd", "qdd", "Q")}
        loads = {j: (np.empty((t.size, 3)), np.empty((t.size, 3))) for j in self.loads_at}
        for i in range(t.size):
            q, qd, qdd, Q = self.system.accelerations(t[i], y[i, :nf], y[i, nf:], pieces[i])
            out["q"][i], out["qd"][i], out["qdd"][i], out["Q"][i] = q, qd, qdd, Q
            if self.loads_at:
                force, torque = joint_loads(self.model, q, qd, qdd, self.loads_at)
                for m, j in enumerate(self.loads_at):
                    loads[j][0][i], loads[j][1][i] = force[m], torque[m]
        return out, loads

    @property
    def t(self) -> np.ndarray:
        return self._samples["t"]

    @property
    def q(self) -> np.ndarray:
        return self._samples["q"]

    @property
    def qd(self) -> np.ndarray:
        return self._samples["qd"]

    @property
    def qdd(self) -> np.ndarray:
        return self._samples["qdd"]

    @property
    def driving_torques(self) -> np.ndarray:
        return self._samples["Q"][:, self.driven]

    @property
    def frames(self) -> dict:
        return self._samples["frames"]

    @property
    def loads(self) -> dict:
        return self._samples["loads"]


def _check_options(model, t_start, t_end, method, rtol, atol, sample_dt, max_step, loads_at, fallback, extra=()):
    if fallback not in FALLBACKS:
        raise ModelError(f"`fallback` must be one of {', '.join(map(repr, FALLBACKS))}, got {fallback!r}")
    for key, val in (("t_start", t_start), ("t_end", t_end)):
        if not isinstance(val, (int, float, np.floating, np.integer)) or not math.isfinite(val):
            raise ModelError(f"`{key}` must be a finite number of seconds, got {val!r}")
    if not t_end > t_start:
        raise ModelError(f"`t_end` must exceed `t_start` ({t_start} s), got {t_end}")
    if method not in METHODS:
        raise ModelError(f"`method` must be one of {', '.join(METHODS)}, got {method!r}")
    for key, val in (("rtol", rtol), ("atol", atol), ("sample_dt", sample_dt), ("max_step", max_step), *extra):
        if not (isinstance(val, (int, float, np.floating)) and val > 0 and not math.isnan(val)):
            raise ModelError(f"`{key}` must be a number > 0, got {val!r}")
    return tuple(model.joint_index(j) for j in loads_at)


def simulate(
    model: Model,
    drives,
    t_end: float,
    *,
    t_start: float = 0.0,
    q_free0=None,
    qd_free0=None,
    method: str = "modal",
    rtol: float = 1e-6,
    atol: float = 1e-8,
    sample_dt: float = 1e-3,
    loads_at=(),
    max_step: float | None = None,
    fallback: str = "radau",
    step_tol: float | None = None,
    energy_tol: float | None = None,
    max_wall: float = MAX_WALL,
    max_evaluations: int = MAX_EVALUATIONS,
) -> SimulationResult:
    """Simulate `model` with the joints in `drives` prescribed and the others free.

    The steps: check the options, build the :class:`PartitionedSystem`, the initial state, the pieces between the
    drives' breakpoints, then integrate them with a modal method (falling back to Radau when it does not apply)
    or a SciPy method, and return the result.

    Args:
      model: the tree.
      drives: joint (name or index) -> :class:`rfemb.model.AbstractDrive`.
      t_end: s, end of the simulation.
      t_start: s, start of the simulation.
      q_free0: (nf,) initial free coordinates; default the initial equilibrium (:func:`initial_equilibrium`).
      qd_free0: (nf,) initial free rates; default at rest.
      method: one of :data:`METHODS`: "modal" (default), "modal-radau" (both in modal coordinates, see
        `fallback`) or a SciPy method.
      rtol: relative error tolerance of the SciPy methods (and of a modal fallback).
      atol: absolute error tolerance of the SciPy methods (and of a modal fallback).
      sample_dt: s, spacing of the samples (`t`, `q`, ...; the dense solution is exact).
      loads_at: joints whose full interaction loads (Eq. 5) are sampled.
      max_step: s, largest step (default: 0.1 s for "modal", whose step rule chooses shorter ones, 2 ms for
        "modal-radau", unbounded for SciPy).
      fallback: one of :data:`FALLBACKS`, when a modal method's assumptions fail: "radau" (default) runs SciPy's
        "Radau" instead, warns (:class:`rfemb.FallbackWarning`) and records why (`SimulationResult.fallback`);
        "raise" raises :class:`ModalNotApplicable`.
      step_tol: the "modal" step rule's local error tolerance, relative to the free coordinates' scale (default
        :data:`rfemb.integrate._modal.TOLERANCE`; see :mod:`rfemb.integrate._modal`).
      energy_tol: 1/s, "modal-radau" only: the energy each undamped mode may lose per second, which shortens
        its fixed step (default none; see :mod:`rfemb.integrate._radau`).
      max_wall: s of wall time the integration may take (default :data:`MAX_WALL`; inf: no limit).
      max_evaluations: free-dynamics evaluations it may spend (default :data:`MAX_EVALUATIONS`).

    Raises:
      ModelError: bad input.
      SimulationError: the integrator failed, or used up `max_wall` or `max_evaluations` (time and state given).
      ModalNotApplicable: with ``fallback="raise"``, the modal method does not apply (why, time and state given).
    """
    step = _default_max_step(method) if max_step is None else max_step
    extra = (("max_wall", max_wall), ("max_evaluations", max_evaluations))
    extra += () if step_tol is None else (("step_tol", step_tol),)
    extra += () if energy_tol is None else (("energy_tol", energy_tol),)
    loads_idx = _check_options(model, t_start, t_end, method, rtol, atol, sample_dt, step, loads_at, fallback, extra)
    if energy_tol is not None and energy_rule_error(method) is not None:
        raise ModelError(f"`energy_tol` {energy_rule_error(method)}")
    system = PartitionedSystem(model, drives)
    y0 = _initial_state(system, t_start, q_free0, qd_free0)
    times = _piece_boundaries(system, t_start, t_end)
    common = _common_fields(system, times, sample_dt, loads_idx)
    budget = _Budget(system, max_wall, max_evaluations)
    reason = None
    if method in MODAL_METHODS:
        try:
            return _simulate_modal(system, times, y0, method, step, common, (step_tol, energy_tol), budget)
        except ModalUnsupported as why:
            reason = _fall_back(system, method, why, fallback, t_start, y0)
            method, step = "Radau", (math.inf if max_step is None else max_step)
    return _simulate_scipy(system, times, y0, method, rtol, atol, step, common, budget, fallback=reason)


class _Budget:
    """The wall time and free-dynamics evaluations one :func:`simulate` may spend.

    Args:
      system: the :class:`PartitionedSystem` (for the state in the error).
      max_wall: s from now.
      max_evaluations: evaluations.
    """

    def __init__(self, system, max_wall: float, max_evaluations: float):
        self.system, self.max_wall, self.max_evaluations = system, max_wall, max_evaluations
        self.deadline, self.evaluations = time.perf_counter() + max_wall, 0

    def charge(self, evaluations: int, t: float, z: np.ndarray, piece: float | None = None) -> None:
        """Count `evaluations` more, made up to time `t` (s) in free state `z` (2nf,); SimulationError
        naming t and the state once either budget is used up."""
        self.evaluations += evaluations
        if self.evaluations > self.max_evaluations:
            what = f"evaluation budget used up ({self.evaluations} > max_evaluations = {self.max_evaluations})"
        elif time.perf_counter() > self.deadline:
            what = f"wall-time budget used up (max_wall = {self.max_wall:g} s)"
        else:
            return
        nf = self.system.free.size
        q, qd, _ = self.system.full_state(t, z[:nf], z[nf:], piece)
        raise SimulationError(what, t, q, qd)

    def rhs(self, t: float, y: np.ndarray, piece: float | None = None) -> np.ndarray:
        """The system's right-hand side, each call charged."""
        self.charge(1, t, y, piece)
        return self.system.rhs(t, y, piece)


def _default_max_step(method) -> float:
    """s, the default largest step of `method` (one of :data:`METHODS`): its :class:`ModalMethod`'s, else unbounded."""
    return MODAL_METHODS[method].max_step if method in MODAL_METHODS else math.inf


def _initial_state(system, t_start, q_free0, qd_free0) -> np.ndarray:
    """(2nf,) the free coordinates and rates (q_f, q'_f) at `t_start`.

    Args:
      system: the :class:`PartitionedSystem`.
      t_start: s.
      q_free0: (nf,) rad or m, or None for the initial equilibrium (:func:`initial_equilibrium`).
      qd_free0: (nf,) rad/s or m/s, or None for rest.
    """
    nf = system.free.size
    q_f = initial_equilibrium(system, t_start) if q_free0 is None else _vector("q_free0", q_free0, nf)
    qd_f = np.zeros(nf) if qd_free0 is None else _vector("qd_free0", qd_free0, nf)
    return np.concatenate([q_f, qd_f])


def _piece_boundaries(system, t_start, t_end) -> np.ndarray:
    """s, the boundaries of the smooth pieces integrated separately: t_start, the breakpoints inside, t_end.

    Args:
      system: the :class:`PartitionedSystem` (its drives' breakpoints).
      t_start: s.
      t_end: s.
    """
    cuts = system.breakpoints
    return np.concatenate([[t_start], cuts[(cuts > t_start) & (cuts < t_end)], [t_end]])


def _common_fields(system, times, sample_dt, loads_at) -> dict:
    """The :class:`SimulationResult` fields that do not depend on the integrator.

    Args:
      system: the :class:`PartitionedSystem`.
      times: s, the piece boundaries (:func:`_piece_boundaries`).
      sample_dt: s, spacing of the samples.
      loads_at: joint indices whose loads are sampled.
    """
    return dict(
        system=system,
        segments=tuple(zip(times[:-1], times[1:])),
        status=Status.SUCCESS,
        sample_dt=sample_dt,
        loads_at=loads_at,
    )


def _simulate_modal(system, times, y0, method, max_step, common, tolerances, budget) -> SimulationResult:
    """The result of a method of :data:`MODAL_METHODS`; raises ModalUnsupported when it does not apply.

    Args:
      system: the :class:`PartitionedSystem`.
      times: s, the piece boundaries.
      y0: (2nf,) the initial free state.
      method: its name in :data:`MODAL_METHODS`.
      max_step: s, largest step.
      common: the fields of :func:`_common_fields`.
      budget: the :class:`_Budget` its evaluations are charged to.
      tolerances: (step_tol, energy_tol) of :func:`simulate`, None for the method's default.
    """
    dense, counts = _integrate_modal(system, times, y0, max_step, MODAL_METHODS[method], tolerances, budget)
    return SimulationResult(
        dense=dense,
        nfev=counts.evaluations,
        njev=0,
        nlu=0,
        n_steps=counts.steps,
        method=method,
        rtol=None,
        atol=None,
        max_step=max_step,
        **common,
    )


def _fall_back(system, method, why: ModalUnsupported, fallback, t_start, y0) -> str:
    """Why the modal `method` does not apply, with a :class:`rfemb.FallbackWarning` (Radau runs next).

    Args:
      system: the :class:`PartitionedSystem`.
      method: the modal method's name.
      why: the reason, with its time and state when known.
      fallback: one of :data:`FALLBACKS`; "raise" raises :class:`ModalNotApplicable` instead of warning.
      t_start: s, the time of the error when `why` has none.
      y0: (2nf,) the state of the error when `why` has none.
    """
    if fallback == "raise":
        raise _not_applicable(system, method, why, t_start, y0) from why
    reason = str(why)
    # stacklevel 3: the warning names the caller of simulate, as when simulate warned itself
    warnings.warn(f"{method} integrator not applicable ({reason}); using Radau", FallbackWarning, stacklevel=3)
    return reason


def _simulate_scipy(system, times, y0, method, rtol, atol, max_step, common, budget, fallback=None) -> SimulationResult:
    """The result of a SciPy method (:data:`rfemb.integrate._methods.SCIPY_METHODS`).

    Args:
      system: the :class:`PartitionedSystem`.
      times: s, the piece boundaries.
      y0: (2nf,) the initial free state.
      method: its name in :data:`rfemb.integrate._methods.SCIPY_METHODS`.
      rtol: relative error tolerance.
      atol: absolute error tolerance.
      max_step: s, largest step.
      common: the fields of :func:`_common_fields`.
      budget: the :class:`_Budget` its evaluations are charged to.
      fallback: why a modal method fell back to this one, None if none did.
    """
    dense, counts = _integrate_scipy(system, times, y0, method, rtol, atol, max_step, budget)
    return SimulationResult(
        dense=dense,
        nfev=int(counts[0]),
        njev=int(counts[1]),
        nlu=int(counts[2]),
        n_steps=int(counts[3]),
        method=method,
        rtol=rtol,
        atol=atol,
        max_step=max_step,
        fallback=fallback,
        **common,
    )


def _not_applicable(system, method, why: ModalUnsupported, t_start, y0) -> ModalNotApplicable:
    """The public error for `why`, at its time and state (the start when it has none)."""
    t, z = (t_start, y0) if why.t is None else (why.t, why.z)
    nf = system.free.size
    q, qd, _ = system.full_state(t, z[:nf], z[nf:])
    return ModalNotApplicable(method, str(why), t, q, qd)


def _integrate_scipy(system, times, y, method, rtol, atol, max_step, budget):
    """solve_ivp piece by piece; returns (dense callables, counts (nfev, njev, nlu, steps))."""
    dense, counts = [], np.zeros(4, dtype=int)
    for a, b in zip(times[:-1], times[1:]):
        sol = _solve_piece(system, a, b, y, method, rtol, atol, max_step, budget)
        counts += (sol.nfev, sol.njev, sol.nlu, sol.t.size - 1)
        dense.append(sol.sol)
        y = sol.y[:, -1]
    return tuple(dense), counts


def _solve_piece(system, a, b, y, method, rtol, atol, max_step, budget):
    """solve_ivp's solution over one piece, the drives' motion being that of the piece.

    Args:
      system: the :class:`PartitionedSystem`.
      a: s, start of the piece.
      b: s, end of the piece.
      y: (2nf,) the free state at `a`.
      method: a SciPy method.
      rtol: relative error tolerance.
      atol: absolute error tolerance.
      max_step: s, largest step.
      budget: the :class:`_Budget` every right-hand side evaluation is charged to.

    Raises:
      SimulationError: non-finite accelerations, a failed step or a used-up budget (time and state given).
    """
    from scipy.integrate import solve_ivp  # imported here: scipy.integrate costs ~0.6 s at start-up

    nf = system.free.size
    piece = 0.5 * (a + b)
    implicit = {"jac": system.stiff_jacobian} if method in ("Radau", "BDF") else {}
    try:
        sol = solve_ivp(
            budget.rhs,
            (a, b),
            y,
            method=method,
            rtol=rtol,
            atol=atol,
            dense_output=True,
            max_step=max_step,
            args=(piece,),
            **implicit,
        )
    except _NonFinite as err:
        q, qd, _ = system.full_state(err.t, err.y[:nf], err.y[nf:], piece)
        raise SimulationError("non-finite free accelerations", err.t, q, qd) from None
    if sol.status != 0:
        q, qd, _ = system.full_state(sol.t[-1], sol.y[:nf, -1], sol.y[nf:, -1], piece)
        raise SimulationError(f"{method} failed ({sol.message})", sol.t[-1], q, qd)
    return sol


def _integrate_modal(system, times, y, max_step, method: ModalMethod, tolerances, budget):
    """`method`'s stepper on every piece; with its linear tail the exact linear solution once
    every drive is at rest; `tolerances` (step_tol, energy_tol; None: the default) go to a stepper with such a
    step rule; every piece's evaluations are charged to `budget`. Returns (dense pieces, PieceCounts of all
    pieces)."""
    keys = (method.tolerance, method.energy)
    options = {key: value for key, value in zip(keys, tolerances) if key is not None and value is not None}
    nf = system.free.size
    setup = modal_setup(system, y[:nf], t=times[0])
    at_rest = max((b for d in system.drives for b in d.breakpoints), default=times[0])
    dense, evals, steps = [], 0, 0
    for a, b in zip(times[:-1], times[1:]):
        reference = y[:nf]  # during the motion: the configuration where the piece starts
        if a >= at_rest - 1e-12:
            response, reference = _linear_tail(system, a, y)
            if method.linear_tail and response is not None:
                dense.append(response)
                y = response(b)[:, 0]
                continue
        setup = setup.about(system, reference, a)
        piece, y, counts = method.stepper(system, setup, a, b, y, max_step, **options)
        if not np.isfinite(y).all():
            q, qd, _ = system.full_state(b, y[:nf], y[nf:], b)
            raise SimulationError("non-finite state in the modal integrator", b, q, qd)
        dense.append(piece)
        evals += counts.evaluations
        steps += counts.steps
        budget.charge(counts.evaluations, b, y, b)
    return tuple(dense), PieceCounts(evals, steps)


def _linear_tail(system, a, y):
    """(the exact solution of the system linearised at `a`, or None when its deflection bound (position and
    speed) exceeds :data:`rfemb.integrate._modal.MAX_LINEAR_DEFLECTION`; the static equilibrium q_f (nf,)).

    Args:
      system: the :class:`PartitionedSystem`, every drive at rest from `a` on.
      a: s, start of the piece.
      y: (2nf,) the free state at `a`.
    """
    linear = linearize(system, a)
    z_eq = np.concatenate([linear.q[system.free], np.zeros(system.free.size)])
    response = modal.linear_response(linear, z_eq, a, y)
    return (response if response.deflection_bound() <= modal.MAX_LINEAR_DEFLECTION else None), z_eq[: z_eq.size // 2]


def _vector(name, value, size):
    v = np.asarray(value, dtype=float)
    if v.shape != (size,) or not np.isfinite(v).all():
        raise ModelError(f"`{name}` must be a finite vector of shape ({size},), got shape {v.shape}")
    return v


def warm_up() -> None:
    """Load (or, on the very first run, compile) every compiled kernel of the default path.

    Simulates a one-section beam on a braked revolute joint, so that timings taken after
    this call exclude Numba's one-time work (loading its on-disk cache costs ~1 s per process).
    """
    from rfemb.model import Braking

    result = simulate(warm_up_model(), {0: Braking(0.1, 0.05, 0.05)}, 0.2, loads_at=(0,))
    _ = result.driving_torques  # the compiled sampling
    result.state([0.1])  # the compiled drives of the dense solution


def warm_up_model() -> Model:
    """The model :func:`warm_up` simulates: a braked revolute joint ``root`` (joint 0, about z) carrying a 0.2 m
    one-section beam along x."""
    from rfemb.model import TreeBuilder, add_beam, beam_from_elements

    builder = TreeBuilder(gravity=(0.0, -9.81, 0.0))
    root = builder.revolute("root", parent=None, axis="z")
    beam = beam_from_elements(
        length=0.2,
        sde_positions=[0.1],
        masses=[0.1, 0.1],
        perpendicular=[1e-4, 1e-4],
        axial=1e-6,
        stiffness=100.0,
        damping=0.1,
    )
    add_beam(builder, beam, parent=root, axis="x", bending_axis="z")
    return builder.compile()
