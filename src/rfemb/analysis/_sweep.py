"""Batched braking sweeps: many braking lengths of one scenario in one call.

Every case of a sweep shares most of its work, and the sweep does it once:

* the initial equilibrium (the t = 0 state is the same for every Δt_b);
* phase A: the constant-speed motion is the same trajectory for every case up to that
  case's own t_bo, so one modal integration visits every t_bo in turn;
* phase C: the final pose is the same for every Δt_b, so the final static equilibrium,
  the linearisation about it and its modes are computed once, and so is the matrix of
  modal exponentials over the residual window (the window starts 0.05 s after each
  case's own stop).

Per case only phase B (the braking itself) is integrated, and the residual metrics come
from the modal amplitudes at the stop. A case whose modal assumptions fail is simulated
on its own with the Radau fallback (and is marked so).

An optimiser that asks for a few lengths at a time keeps a :class:`Sweeper`, which does the
shared work once for all its calls: phase A's run is kept (and branched from its stored steps,
to the bit as a new run would give; run again only for a later braking start) and so is phase C.
"""

from __future__ import annotations

import copy
import dataclasses
import time
import warnings
from dataclasses import dataclass

import numpy as np

from rfemb._errors import FallbackWarning, ModelError
from rfemb.analysis._metrics import modal_ranges, observation_rows
from rfemb.analysis._scenario import WINDOW_DELAY, Scenario
from rfemb.dynamics import PartitionedSystem, initial_equilibrium, linearize
from rfemb.integrate import _modal as modal
from rfemb.integrate._errors import ModalUnsupported
from rfemb.integrate._free_dynamics import drive_table
from rfemb.integrate._remainder import modal_setup
from rfemb.integrate._simulate import MODAL_MAX_STEP

__all__ = ["SweepResult", "braking_sweep", "Sweeper"]


@dataclass(frozen=True, eq=False)
class SweepResult:
    """Residual vibration for every braking length of a sweep (N cases, k joints).

    Attributes:
      braking_times: (N,) s.  tip_range: (N,) m.  joint_range: (N, k) rad.
      joints: (k,) 0-based joint indices of `joint_range`.  methods: (N,) "modal" or "Radau".
      fallbacks: (N,) why a case fell back, else None.  wall_time_s: whole sweep.
    """

    braking_times: np.ndarray
    tip_range: np.ndarray
    joint_range: np.ndarray
    joints: tuple
    methods: tuple
    fallbacks: tuple
    wall_time_s: float


def braking_sweep(scenario: Scenario, braking_times, *, max_step: float = MODAL_MAX_STEP) -> SweepResult:
    """Residual tip and joint ranges of `scenario` for every braking length.

    Args:
      scenario: e.g. ``rfemb.analysis._scenario.planar(damping=1.0)``; its model, damping and
        robot are kept, only Δt_b changes (:meth:`Scenario.with_braking`).
      braking_times: (N,) s.  max_step: s, modal step.
    """
    return Sweeper(scenario, max_step)(braking_times)


class Sweeper:
    """:func:`braking_sweep` of one scenario, called many times (an optimiser's iterations), its shared work done
    once for all the calls: the initial equilibrium and phase A's run (a :class:`rfemb.integrate._modal.Trunk`,
    run again only when a call's braking starts later than it reaches), and the linear tail (phase C). A call's
    results are those of :func:`braking_sweep` on its lengths alone.

    Args:
      scenario: as :func:`braking_sweep`.  max_step: s, modal step.
    """

    def __init__(self, scenario: Scenario, max_step: float = MODAL_MAX_STEP):
        self.scenario, self.max_step = scenario, max_step
        self._trunk = None  # (system whose drives are in phase A up to the trunk's end, modal.Trunk)
        self._tail = None

    def __call__(self, braking_times) -> SweepResult:
        """The :class:`SweepResult` of `braking_times` ((N,) s)."""
        start = time.perf_counter()
        scenario = self.scenario
        times = np.asarray(braking_times, dtype=float)
        if times.ndim != 1 or times.size == 0 or not np.isfinite(times).all():
            raise ModelError(f"`braking_times` must be a non-empty 1-D array of finite values, got shape {times.shape}")
        cases = [scenario.with_braking(float(b)) for b in times]
        linear, spans, fallbacks = self._modal(cases)
        tip, joint = spans[:, 0].copy(), spans[:, 1:].copy()
        methods = ["modal"] * len(cases)
        for i in np.flatnonzero(~linear):  # each on its own, with the general fallback
            case = cases[i]
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", FallbackWarning)  # the result records the fallback
                res = case.simulate()
            vib = case.residual(res)
            tip[i], joint[i] = vib.tip_range, [vib.joint_range[j] for j in case.residual_joints]
            methods[i] = res.method
            fallbacks[i] = (
                res.fallback or fallbacks[i] or "post-stop state too far from equilibrium for the linear tail"
            )
        return SweepResult(
            times.copy(),
            tip,
            joint,
            tuple(scenario.residual_joints),
            tuple(methods),
            tuple(fallbacks),
            time.perf_counter() - start,
        )

    def linear_tip(self, braking_time: float) -> float | None:
        """Residual tip range (m) of one braking length (s) by the sweep's modal path alone (phases A and B, the
        linear tail), None when that path refuses it (nothing else is simulated)."""
        linear, spans, _ = self._modal([self.scenario.with_braking(float(braking_time))])
        return float(spans[0, 0]) if linear[0] else None

    def _modal(self, cases: list[Scenario]) -> tuple[np.ndarray, np.ndarray, list]:
        """(linear (N,) bool: the cases the modal path gives, their (tip, joint ranges) (N, 1 + k), nan elsewhere,
        (N,) why each case's modal path was refused, None where it was not)."""
        spans = np.full((len(cases), 1 + len(self.scenario.residual_joints)), np.nan)
        try:
            if self._tail is None:
                self._tail = LinearTail(self.scenario)
            system, shared = self._phase_a(cases)
        except ModalUnsupported as why:  # the linear tail or phase A: every case
            return np.zeros(len(cases), dtype=bool), spans, [str(why)] * len(cases)
        states, whys = self._braked_states(system, shared, cases)
        linear = np.array([why is None for why in whys])
        linear[linear] = self._tail.accepts(states[linear])
        spans[linear] = self._tail.ranges(states[linear])
        return linear, spans, whys

    def _phase_a(self, cases: list[Scenario]):
        """(system, modal.Trunk) reaching every case's t_bo: the kept one, else a new one to the latest t_bo (its
        case's drives are still in phase A at every other case's t_bo)."""
        latest = max(cases, key=lambda c: c.t_brake)
        if self._trunk is None or self._trunk[1].end < latest.t_brake:
            system = latest.system
            q0 = initial_equilibrium(system, 0.0)
            setup = modal_setup(system, q0).about(system, q0, 0.0)
            z0 = np.concatenate([q0, np.zeros(system.free.size)])
            self._trunk = system, modal.trunk(system, setup, 0.0, z0, latest.t_brake, self.max_step)
        return self._trunk

    def _braked_states(self, system: PartitionedSystem, shared, cases: list[Scenario]) -> tuple[np.ndarray, list]:
        """((N, 2nf) free states at every case's t_stop, nan where its phase B was refused; (N,) why each was
        refused or None): phase A shared (the trunk `shared` of `system`, branched at every t_bo exactly as the
        case's own simulation would step), phase B its own, by ETDRK4's rule (a braking piece alone: 83 steps
        for 345 evaluations, the exponential Adams steps 198 for 226 at 1.4x the time; :mod:`rfemb.integrate._modal`'s
        wall times)."""
        setup, nf = shared.setup, system.free.size
        braking, _ = shared.states([c.t_brake for c in cases])
        states, whys = np.full((len(cases), 2 * nf), np.nan), [None] * len(cases)
        for i, (case, z) in enumerate(zip(cases, braking)):
            own = _driven_by(system, case)
            try:
                own_setup = dataclasses.replace(setup, table=drive_table(own.drives)).about(own, z[:nf], case.t_brake)
                states[i] = modal.integrate_piece(
                    own, own_setup, case.t_brake, case.t_stop, z, self.max_step, multistep=False
                )[1]
            except ModalUnsupported as why:  # this case alone takes the general path
                whys[i] = str(why)
        return states, whys


def _driven_by(system: PartitionedSystem, case: Scenario) -> PartitionedSystem:
    """`system` with the drives of `case`, which drives the same joints (a copy; not split and validated again)."""
    own = copy.copy(system)
    own.drives = tuple(case.drives[int(j)] for j in system.driven)
    return own


class LinearTail:
    """The shared linear tail: final equilibrium, its linearisation (`linear`), its modes and the observation rows
    of the tip and the scenario's residual joints."""

    def __init__(self, scenario: Scenario):
        system = scenario.system
        nf = system.free.size
        self.linear = linear = linearize(system, scenario.t_stop)
        self.z_eq = np.concatenate([linear.q[system.free], np.zeros(nf)])
        response = modal.linear_response(linear, self.z_eq, 0.0, self.z_eq)  # its modes only
        self.lam = response.lam
        self.V, self.Vinv = response.V, np.linalg.inv(response.V)
        rows = observation_rows(
            scenario.model, linear.q, system.free, scenario.tip_frame, scenario.vertical, scenario.residual_joints
        )
        self.modal_rows = rows @ response.V  # (1 + k, 2nf)
        self.window = (WINDOW_DELAY, scenario.t_end - scenario.t_stop)  # relative to each stop

    def accepts(self, states: np.ndarray) -> np.ndarray:
        """(N,) bool: the motion after the stop stays close enough to the equilibrium for the
        linear tail (the bound of :meth:`rfemb.integrate._modal.LinearResponse.deflection_bound`)."""
        nf = self.z_eq.size // 2
        c = (states - self.z_eq) @ self.Vinv.T
        bound = np.abs(self.V[None, :nf, :] * c[:, None, :]).sum(axis=2).max(axis=1)
        return bound <= modal.MAX_LINEAR_DEFLECTION

    def ranges(self, states: np.ndarray) -> np.ndarray:
        """(N, 1 + k) peak-to-peak of tip and joints over the window, for stop states (N, 2nf)."""
        c = (states - self.z_eq) @ self.Vinv.T  # (N, 2nf) modal coordinates at the stop
        amplitudes = (self.modal_rows[None, :, :] * c[:, None, :]).reshape(-1, self.lam.size)
        spans = modal_ranges(amplitudes, self.lam, *self.window)
        return spans.reshape(states.shape[0], self.modal_rows.shape[0])
