"""A stop advisor: from a state during a motion, the stop within limits that leaves the least vibration.

Precomputed per model (:class:`StopAdvisor`), for each start pose p on the scenario's path (phase A
and its braking, where an abort or a protective stop may come) and each candidate duration T_n:
the beam linearised at that stop's end pose (q_p + w·T_n/2, the final pose fixed as for the
paper's braking of length T_n), and the plan minimising the residual measure
(:mod:`rfemb.analysis._plan_linear`) as a linear function of the state,

    c = C_pn x,   x = (a₀_i, -w_i per planned joint;  δz₀;  d_pn),

with a₀ the joints' accelerations, w their speeds, δz₀ the beam's deviation from the end pose's
equilibrium and d_pn the defect: the part of the beam's end state the linear model misses (the
equilibrium's drift with the pose, the speed's loads), learnt by simulating the advised stops from
the path's own states (:data:`DEFECT_ROUNDS` rounds of the planner's fixed point). A query
(:meth:`StopAdvisor.plan_stop`) takes the start pose nearest the state's and bisects the durations
for the shortest whose velocity, acceleration and jerk coefficient hulls
(:meth:`rfemb.analysis._plan_basis.StopBasis.hull`) meet the limits: a few small matrix products per
probe. Off the path the nearest pose's defect is used, an approximation the tests measure.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rfemb._errors import ModelError
from rfemb.analysis._plan import GRID, SMOOTHING, Limits, _Problem
from rfemb.analysis._plan_basis import StopBasis
from rfemb.analysis._plan_linear import free_response, held_pose, response_matrix, weights
from rfemb.analysis._scenario import Scenario
from rfemb.dynamics import fast_mass_matrix_and_bias
from rfemb.integrate import ModalNotApplicable, simulate

__all__ = ["StopState", "StopAdvice", "StopAdvisor", "DEFECT_ROUNDS", "HULLS"]

HULLS = ("velocity", "acceleration", "jerk")
"""The limits a query checks, on their B-spline coefficients."""

DEFECT_ROUNDS = 2
"""Simulations per table entry that learn its defect."""


@dataclass(frozen=True)
class StopState:
    """The state a stop starts from.

    Attributes:
      t: s.  q, qd: (k,) the planned joints' positions and speeds, rad (m), rad/s (m/s).
      z: (2nf,) the beam's free coordinates and rates (q_f, q'_f).  qdd: (k,) their accelerations (default 0).
    """

    t: float
    q: np.ndarray
    qd: np.ndarray
    z: np.ndarray
    qdd: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class StopAdvice:
    """The advised stop.

    Attributes:
      joints: (k,) the planned joints.  duration: T, s.  basis: its :class:`StopBasis`.
      coefficients: (k, nb) rad/s² (m/s²).  pose: index of the start pose used.
      measure: the predicted residual measure (m² or J).  state: the :class:`StopState` it starts from.
    """

    joints: tuple
    duration: float
    basis: StopBasis
    coefficients: np.ndarray
    pose: int
    measure: float
    state: StopState

    def drives(self) -> dict:
        """joint -> :class:`rfemb.model.Piecewise`: constant speed up to the state's time, then the stop."""
        s = self.state
        return {
            j: self.basis.drive(c, float(w), float(q - w * s.t), float(s.t))
            for j, c, q, w in zip(self.joints, self.coefficients, s.q, s.qd)
        }


@dataclass(frozen=True, eq=False)
class _Entry:
    """One start pose and duration: the gain C (c = C x), the end state's map (δz(T) = end x), the
    measure's (S end: the measure is its squared norm), the end pose's equilibrium z_eq (2nf,) and
    its slope (2nf, k) in the planned joints' pose (the equilibrium of a stop ending Δq further is
    z_eq + slope Δq)."""

    basis: StopBasis
    C: np.ndarray
    end: np.ndarray
    measure: np.ndarray
    z_eq: np.ndarray
    slope: np.ndarray


class StopAdvisor:
    """Precomputed stops of a scenario's braked joints (see the module docstring).

    Args:
      scenario: with :class:`rfemb.model.Braking` drives: the planned joints and their path.
      durations: (N,) s, the candidates (default 10 from 1.5 first-mode periods to 2·Δt_b).
      starts: (P,) s, the path's times whose states are the start poses (default 9 from 0 to t_stop - T₁).
      objective: the residual measure (:data:`rfemb.analysis._plan_linear.OBJECTIVES`).
    """

    def __init__(self, scenario: Scenario, *, durations=None, starts=None, objective: str = "tip"):
        probe = _Problem(scenario, scenario.braking_time, 1, "fixed")
        self.joints, self.speeds = probe.joints, probe.speeds
        period = float(scenario.modes().periods_s[0])
        if durations is None:
            durations = np.linspace(1.5 * period, 2.0 * scenario.braking_time, 10)
        self.durations = np.sort(np.asarray(durations, dtype=float))
        self.starts = np.linspace(0.0, scenario.t_stop - period, 9) if starts is None else np.asarray(starts, float)
        self.scenario = scenario
        path = scenario.simulate(**GRID)
        self._states = [self._path_state(path, float(t)) for t in self.starts]
        self._poses = np.array([s.q for s in self._states])
        self.tables = [[self._entry(s.q, T, period, objective) for T in self.durations] for s in self._states]
        nf2 = 2 * scenario.system.free.size
        self.defects = np.zeros((self.starts.size, self.durations.size, nf2))
        self._hulls = [self._hull(self.tables[0][n].basis) for n in range(self.durations.size)]
        self._slopes = np.array([[entry.slope for entry in row] for row in self.tables])  # (P, N, 2nf, k)
        self._z_eq = np.array([[entry.z_eq for entry in row] for row in self.tables])  # (P, N, 2nf)
        for _ in range(DEFECT_ROUNDS):
            self._learn_defects()

    def _path_state(self, result, t: float) -> StopState:
        """The scenario's own state at t (the planned joints' motion and the simulated beam)."""
        motion = [self.scenario.drives[j](t) for j in self.joints]
        return StopState(
            t,
            np.array([m[0] for m in motion]),
            np.array([m[1] for m in motion]),
            result.free_state([t])[0],
            np.array([m[2] for m in motion]),
        )

    def _entry(self, q: np.ndarray, duration: float, period: float, objective: str) -> _Entry:
        """The table entry of a start pose q (k,) and a duration."""
        basis = StopBasis(float(duration), max(6, math.ceil(2.0 * duration / period)))
        k, nb = len(self.joints), basis.size
        end = q + 0.5 * self.speeds * duration
        driven = list(self.scenario.system.driven)
        pose = np.array([self.scenario.drives[j](self.scenario.t_stop)[0] for j in driven])
        pose[[driven.index(j) for j in self.joints]] = end
        model = held_pose(self.scenario, pose)
        E = np.vstack([np.eye(nb)[0], np.eye(nb)[-1], basis.end("velocity"), basis.end("position")])
        # a(0), a(T), ∫a, ∫∫a = (a0, 0, -w, -w·T/2): the columns act on (a0, -w)
        particular = np.linalg.pinv(E) @ np.array([[1.0, 0.0], [0.0, 0.0], [0.0, 1.0], [0.0, 0.5 * duration]])
        _, sv, vt = np.linalg.svd(E)
        null = vt[int((sv > 1e-12 * sv[0]).sum()) :].T
        P, N = np.kron(np.eye(k), particular), np.kron(np.eye(k), null)
        columns = np.concatenate([np.arange(nb) + nb * driven.index(j) for j in self.joints])
        G = response_matrix(model, basis)[:, columns]
        ev, U = np.linalg.eigh(weights(model, objective))
        S = (U * np.sqrt(np.clip(ev, 0.0, None))).T
        inputs = np.hstack([G @ P, free_response(model, duration), np.eye(G.shape[0])])  # δz(T) = G c + these x
        R = np.kron(np.eye(k), basis.hull("jerk") @ null) * math.sqrt(basis.step / duration)
        weight = math.sqrt(SMOOTHING) * np.abs(S @ G @ N).max() / max(np.abs(R).max(), 1e-300)
        A = np.vstack([S @ G @ N, weight * R])
        Y = np.linalg.lstsq(A, -np.vstack([S @ inputs, np.zeros((R.shape[0], inputs.shape[1]))]), rcond=None)[0]
        C = np.hstack([P, np.zeros((P.shape[0], inputs.shape[1] - P.shape[1]))]) + N @ Y
        end = G @ C + np.hstack([np.zeros_like(G @ P), inputs[:, P.shape[1] :]])
        return _Entry(basis, C, end, S @ end, model.z_eq, self._slope(model, pose, driven))

    def _slope(self, model, pose: np.ndarray, driven: list, step: float = 1e-6) -> np.ndarray:
        """(2nf, k) ∂z_eq/∂q of the planned joints: K⁻¹ ∂f/∂q_d, f the free joints' static force
        (springs, gravity) at the equilibrium, by central differences (f is smooth: error O(step²))."""
        system = self.scenario.system
        free = system.free
        q = np.zeros(self.scenario.model.n)
        q[system.driven], q[free] = pose, model.z_eq[: free.size]
        zero = np.zeros_like(q)

        def force(q):
            _, F = fast_mass_matrix_and_bias(self.scenario.model, q, zero)
            return self.scenario.model.spring_damper_forces(q, zero)[free] - F[free]

        columns = []
        for j in self.joints:
            e = np.zeros_like(q)
            e[j] = step
            columns.append(np.linalg.solve(model.K, (force(q + e) - force(q - e)) / (2.0 * step)))
        return np.vstack([np.column_stack(columns), np.zeros((free.size, len(self.joints)))])

    def _hull(self, basis: StopBasis) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(rows (R, k·nb), quantity (R,) index in :data:`HULLS`, joint (R,)): every hull coefficient."""
        k = len(self.joints)
        blocks, quantity, joint = [], [], []
        for r, key in enumerate(HULLS):
            H = basis.hull(key)
            blocks.append(np.kron(np.eye(k), H))
            quantity.append(np.full(k * H.shape[0], r))
            joint.append(np.repeat(np.arange(k), H.shape[0]))
        return np.vstack(blocks), np.concatenate(quantity), np.concatenate(joint)

    def _x(self, state: StopState, p: int, n: int) -> np.ndarray:
        """x of `state` for entry (p, n): the end pose's equilibrium moved by the state's offset from
        pose p, the defect interpolated along the path between p and its neighbour on the state's side."""
        k = len(self.joints)
        a0 = np.zeros(k) if state.qdd is None else np.asarray(state.qdd, dtype=float)
        u = np.column_stack([a0, -np.asarray(state.qd, dtype=float)]).ravel()
        entry = self.tables[p][n]
        offset = np.asarray(state.q, dtype=float) - self._poses[p]
        z_eq = entry.z_eq + entry.slope @ offset
        return np.concatenate([u, np.asarray(state.z, dtype=float) - z_eq, self._defects_along(offset, p)[n]])

    def _defects_along(self, offset: np.ndarray, p: int) -> np.ndarray:
        """(N, 2nf) the defects of pose p interpolated towards its neighbour on the offset's side of the path."""
        for other in (p + 1, p - 1):
            if 0 <= other < self.starts.size:
                along = self._poses[other] - self._poses[p]
                share = float(offset @ along / (along @ along))
                if share > 0.0:
                    share = min(share, 1.0)
                    return (1.0 - share) * self.defects[p] + share * self.defects[other]
        return self.defects[p]

    def _learn_defects(self) -> None:
        """One round: simulate every entry's advice from its path state, keep what the linear model missed."""
        nf = self.scenario.system.free.size
        for p, state in enumerate(self._states):
            for n in range(self.durations.size):
                entry, x = self.tables[p][n], self._x(state, p, n)
                c = entry.C @ x
                advice = StopAdvice(
                    self.joints, float(self.durations[n]), entry.basis, c.reshape(len(self.joints), -1), p, 0.0, state
                )
                end = state.t + advice.duration
                options = dict(t_start=state.t, q_free0=state.z[:nf], qd_free0=state.z[nf:])
                drives = self.scenario.drives | advice.drives()
                try:
                    run = simulate(self.scenario.model, drives, end + 0.01, fallback="raise", **options, **GRID)
                except ModalNotApplicable:
                    continue  # a stop too hard for this duration; its limits will refuse it anyway
                self.defects[p, n] += run.free_state([end])[0] - entry.z_eq - entry.end @ x  # offset 0

    def plan_stop(self, state: StopState, limits: Limits | None = None) -> StopAdvice:
        """The shortest candidate stop from `state` whose coefficient hulls meet `limits` (ModelError if none)."""
        limits = Limits() if limits is None else limits
        k = len(self.joints)
        w = np.asarray(state.qd, dtype=float)
        table = np.full((3, k), np.inf)  # velocity, acceleration, jerk bounds per joint
        for r, key in enumerate(HULLS):
            given = limits.values(key, k)
            if given is not None:
                table[r] = given
        q = np.asarray(state.q, dtype=float)
        p = int(np.argmin(np.abs(self._poses - q).sum(axis=1)))
        offset = q - self._poses[p]
        a0 = np.zeros(k) if state.qdd is None else np.asarray(state.qdd, dtype=float)
        deviation = np.asarray(state.z, dtype=float) - self._z_eq[p] - self._slopes[p] @ offset  # (N, 2nf)
        tails = np.hstack([deviation, self._defects_along(offset, p)])
        u = np.column_stack([a0, -w]).ravel()

        def candidate(n):
            x = np.concatenate([u, tails[n]])
            c = self.tables[p][n].C @ x
            rows, quantity, joint = self._hulls[n]
            values = rows @ c + np.where(quantity == 0, w[joint], 0.0)
            return (c, x) if (np.abs(values) <= table[quantity, joint]).all() else None

        lo, hi = -1, self.durations.size - 1  # bisection: feasibility taken to grow with the duration
        best = candidate(hi)
        if best is None:  # not so here (a stop begun mid-braking): the shortest feasible by a scan
            for n in range(self.durations.size - 1):
                best = candidate(n)
                if best is not None:
                    return self._advice(state, p, n, *best)
            raise ModelError(
                f"no candidate stop ({self.durations[0]:.4g} to {self.durations[-1]:.4g} s) meets the limits"
            )
        found = hi
        while hi - lo > 1:
            mid = (lo + hi) // 2
            trial = candidate(mid)
            if trial is None:
                lo = mid
            else:
                hi, best, found = mid, trial, mid
        return self._advice(state, p, found, *best)

    def _advice(self, state: StopState, p: int, n: int, c: np.ndarray, x: np.ndarray) -> StopAdvice:
        entry = self.tables[p][n]
        m = entry.measure @ x
        k = len(self.joints)
        return StopAdvice(self.joints, float(self.durations[n]), entry.basis, c.reshape(k, -1), p, float(m @ m), state)
