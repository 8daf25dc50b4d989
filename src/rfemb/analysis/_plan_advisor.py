"""A stop advisor: from a state during a motion, the stop within limits that leaves the least vibration.

Precomputed per model (:class:`StopAdvisor`), for each table state x_p on the scenario's path (phase
A and its braking, where an abort or a protective stop may come; both sides of braking's jump of the
acceleration) and each candidate duration T_n: the stop's accelerations c = P u + N y
(:class:`rfemb.analysis._plan_basis.StopBasis`, u = (a₀_i, -w_i) per planned joint: the exact
boundary conditions a(0) = a₀, a(T) = 0, from the speed w to rest, ending at q + w·T/2 + a₀·T²/12
where the smoothest such stop ends, for a₀ = 0 the end of the paper's braking of length T), and a
model of the beam's end state, its deviation from the end pose's equilibrium,

    δz(T) ≈ e_b + J (y - y_b) + K (x - x_p),   x = (q, w, a₀, z) the state (3k + 2nf,),

with (y_b, e_b) a simulated stop from x_p (the best of :data:`DEFECT_ROUNDS` rounds of the planner's
fixed point), K the simulated end state's sensitivity to the state (finite differences of full
simulations in the joints' q, w and a₀ and in the beam's :data:`LEARNT_MODES` slowest modes, whose
phase along the path turns faster than the table's states follow; the linear model's exact free
response in the faster modes, dead by the stop's end) and J the beam linearised at the end pose
(:mod:`rfemb.analysis._plan_linear`, in the deviation from the current pose's equilibrium), its
columns along the plan's largest gains replaced by the simulation's finite differences. The
measure's minimiser y(x) is then affine in x, and so are the advised coefficients, their predicted
residual and the joints' torques at :data:`PER_INTERVAL` samples per spline interval (linearised:
the base stop's simulated torques, their simulated sensitivity, and M_dd Δa for the rest).

A query (:meth:`StopAdvisor.plan_stop`) finds the chord between two neighbouring table states that
the state's pose lies on, interpolates each quantity along it by cubic Hermite (the two ends' values
and their affine maps' derivatives along the chord: the pose's second-order effects, gravity's,
follow), adds the two maps' blend applied to the state's offset from the chord (the vibration's
phase, speeds or a deflected beam off the path), and bisects the durations for the shortest whose
velocity, acceleration and jerk coefficient hulls (:meth:`rfemb.analysis._plan_basis.StopBasis.hull`)
and predicted torques meet the limits: a few small matrix products per probe.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass

import numpy as np

from rfemb._errors import ModelError
from rfemb.analysis._plan import GRID, PER_INTERVAL, Limits, _Problem
from rfemb.analysis._plan_basis import StopBasis
from rfemb.analysis._plan_linear import free_response, held_pose, response_matrix, weights
from rfemb.analysis._scenario import Scenario
from rfemb.dynamics import fast_mass_matrix_and_bias
from rfemb.integrate import ModalNotApplicable, simulate

__all__ = ["StopState", "StopAdvice", "StopAdvisor", "DEFECT_ROUNDS", "HULLS", "LEARNT_MODES", "TORQUE_MARGIN"]

HULLS = ("velocity", "acceleration", "jerk")
"""The limits a query checks on their B-spline coefficients (the torque on samples)."""

DEFECT_ROUNDS = 2
"""Simulations per table entry of the planner's fixed point before its sensitivities are learnt (a third
changes the advice's simulated residual by < 1e-4 mm: the learnt sensitivities make the last step Newton's)."""

LEARNT_MODES = 2
"""The beam's slowest modes whose effect on the end state is learnt by simulation (the faster ones
have died out by the end of every candidate stop and take the linear model's free response)."""

SMOOTHING = 1e-8
"""The weight of the jerk's energy against the measure (both normalised). 10⁴ times the planner's
(:data:`rfemb.analysis._plan.SMOOTHING`): the measure's directions that only large accelerations
reach (the second mode's, faster than the spline's intervals) are left alone, not cancelled by an
advice whose prediction its size makes unreliable (measured: 7× less residual from a deflected beam,
within 2× of the planner's weight on the path)."""

LEARNING = {"max_step": 5e-3, "step_tol": 1e300}
"""The learning simulations: the modal integrator on fixed 5 ms steps (a smooth function of the
state and the plan; their end state is within 1e-9 of :data:`rfemb.analysis._plan.GRID`'s 2.5 ms)."""

TORQUE_MARGIN = 0.02
"""The predicted torques (linearised) must keep this fraction below the torque limit: on the planar
path they are within 1.2 % of the simulated ones (docs/planning.md)."""

STEPS = {"q": 1e-3, "w": 1e-2, "a": 1e-1, "mode": 1e-4, "c": 5e-2}
"""Finite-difference steps: rad, rad/s, rad/s² on the joints; rad on a mode's largest joint angle;
rad/s² (the norm of the coefficients' change) on the plan."""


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

    def vector(self) -> np.ndarray:
        """(3k + 2nf,) x = (q, w, a₀, z)."""
        qdd = np.zeros_like(np.asarray(self.q, dtype=float)) if self.qdd is None else self.qdd
        return np.concatenate([np.asarray(v, dtype=float) for v in (self.q, self.qd, qdd, self.z)])


@dataclass(frozen=True, eq=False)
class StopAdvice:
    """The advised stop.

    Attributes:
      joints: (k,) the planned joints.  duration: T, s.  basis: its :class:`StopBasis`.
      coefficients: (k, nb) rad/s² (m/s²).  pose: index of the table state used (the nearer one).
      measure: the predicted residual measure (m² or J).  torque: (k,) the largest predicted |torque|
        at the samples, N·m (N).  state: the :class:`StopState` it starts from.
    """

    joints: tuple
    duration: float
    basis: StopBasis
    coefficients: np.ndarray
    pose: int
    measure: float
    torque: np.ndarray
    state: StopState

    def drives(self) -> dict:
        """joint -> :class:`rfemb.model.Piecewise`: constant speed up to the state's time, then the stop."""
        s = self.state
        return {
            j: self.basis.drive(c, float(w), float(q - w * s.t), float(s.t))
            for j, c, q, w in zip(self.joints, self.coefficients, s.q, s.qd)
        }


@dataclass(frozen=True, eq=False)
class _Stop:
    """The linear model of a stop of one duration from one state (see :meth:`StopAdvisor._stop`).

    Attributes (k planned joints, nb coefficients each, 2nf beam states, `free` null-space coordinates):
      basis: the :class:`StopBasis`.  P: (k·nb, 2k) c of u = (a₀_i, -w_i).  N: (k·nb, free) the null
      space of the boundary conditions (c = P u + N y).  G: (2nf, k·nb) the deviation η(T) per
      coefficient, η = δz - slope·(q_d - end) the deviation from the equilibrium at the current pose.
      S: (2nf, 2nf) the measure's root (W = SᵀS).  R: (rows, free) the jerk's spline coefficients per
      y, scaled as S G N (:func:`_solver`).  F: (2nf, 2nf) the free response over T.  z_eq: (2nf,) the
      equilibrium at the end pose `end` (k,).  slope: (2nf, k) its change per unit change of that pose.
      position: (k, k·nb) each joint's displacement beyond w·T.
      modes: (2nf, 2m) the learnt modes' steps.  project: (2m, 2nf) a deviation's coordinates along them.
    """

    basis: StopBasis
    P: np.ndarray
    N: np.ndarray
    G: np.ndarray
    S: np.ndarray
    R: np.ndarray
    F: np.ndarray
    z_eq: np.ndarray
    end: np.ndarray
    slope: np.ndarray
    position: np.ndarray
    modes: np.ndarray
    project: np.ndarray

    def deviation(self, z_end: np.ndarray, x: np.ndarray, c: np.ndarray) -> np.ndarray:
        """(2nf,) δz(T): the end state `z_end` less the equilibrium (to first order) at the end pose of
        the stop c from x, q + w·T + ∫∫a."""
        k = self.slope.shape[1]
        pose = x[:k] + x[k : 2 * k] * self.basis.duration + self.position @ c
        return z_end - self.z_eq - self.slope @ (pose - self.end)


@dataclass(frozen=True, eq=False)
class _Segment:
    """The stops between two neighbouring table states x_0, x_1 (Δ = x_1 - x_0), per duration: for each
    quantity {"coefficients", "measure", "torque", "hull"} the matrix M with the quantity M v at the
    chord's point s (0 at x_0, 1 at x_1) plus an offset ξ from it, v = (h₀₀, h₁₀, h₀₁, h₁₁, (1 - s) ξ, s ξ)
    (the cubic Hermite basis of the ends' values b₀, b₁ and tangents A₀Δ, A₁Δ, then the ends' affine
    maps A₀, A₁ blended); "hull" is the coefficients' hull rows (:meth:`StopAdvisor._check_rows`)."""

    first: int
    maps: list


class StopAdvisor:
    """Precomputed stops of a scenario's braked joints (see the module docstring).

    Args:
      scenario: with :class:`rfemb.model.Braking` drives: the planned joints and their path.
      durations: (N,) s, the candidates (default 10 from 1.5 first-mode periods to 2·Δt_b).
      starts: (P,) s, non-decreasing: the path's times whose states are the table's (a time given twice
        stands for the motion's two sides of a jump of the acceleration, the first its left limit);
        default 6 from 0 to t_brake and 5 from t_brake (twice, for braking's jump) to t_stop - T₁.
      objective: the residual measure (:data:`rfemb.analysis._plan_linear.OBJECTIVES`).

    Attributes: precompute_s, the precomputation's wall time; n_simulations, the simulations it ran.
    """

    def __init__(self, scenario: Scenario, *, durations=None, starts=None, objective: str = "tip"):
        begin = time.perf_counter()
        if scenario.braking_time is None:
            raise ModelError(f"scenario {scenario.name!r} has no braking drive: the advisor stops a braked motion")
        probe = _Problem(scenario, scenario.braking_time, 1, "fixed")
        self.joints, self.speeds = probe.joints, probe.speeds
        self.period = float(scenario.modes().periods_s[0])
        if durations is None:
            durations = np.linspace(1.5 * self.period, 2.0 * scenario.braking_time, 10)
        self.durations = np.sort(np.asarray(durations, dtype=float))
        if starts is None:
            t_b = scenario.t_brake
            starts = np.concatenate([np.linspace(0.0, t_b, 6), np.linspace(t_b, scenario.t_stop - self.period, 5)])
        self.starts = np.asarray(starts, dtype=float)
        steps = np.diff(self.starts)
        if self.starts.ndim != 1 or (steps < 0.0).any() or (steps[1:] + steps[:-1] == 0.0).any() or steps.sum() <= 0:
            raise ModelError(f"`starts` must be non-decreasing times (each at most twice), got {starts!r}")
        self.scenario, self.objective = scenario, objective
        self.n_simulations = 0
        path = scenario.simulate(**GRID)
        left = np.append(steps == 0.0, False)  # the first of two equal times: the motion's left limit
        self._states = [self._path_state(path, float(t), bool(b)) for t, b in zip(self.starts, left)]
        self._x = np.array([s.vector() for s in self._states])
        self.bases = [self._basis(T) for T in self.durations]
        self._checks = [self._check_rows(b) for b in self.bases]
        self.tables = [[self._learn(s, n) for n in range(self.durations.size)] for s in self._states]
        chords = np.flatnonzero(steps > 0.0)
        self._segments = [self._segment(p) for p in chords]
        self._chords = (self._x[chords], self._x[chords + 1] - self._x[chords])  # (S, dx) each: start, Δ
        self.precompute_s = time.perf_counter() - begin

    def _path_state(self, result, t: float, left: bool = False) -> StopState:
        """The scenario's own state at t (the planned joints' motion, with `left` its limit from
        before t, and the simulated beam)."""
        motion = [self.scenario.drives[j](t, t - 1e-9 if left else None) for j in self.joints]
        q, qd, qdd = (np.array([m[i] for m in motion]) for i in range(3))
        return StopState(t, q, qd, result.free_state([t])[0], qdd)

    def _basis(self, duration: float) -> StopBasis:
        return StopBasis(float(duration), max(6, math.ceil(2.0 * duration / self.period)))

    def _stop(self, state: StopState, basis: StopBasis) -> _Stop:
        """The linear model of the stop of `basis` from `state`: it ends at the pose q + w·T/2 + a₀·T²/12
        where the smoothest stop ends (the least jerk energy: its acceleration the quadratic from a₀ to 0
        that takes the speed w to 0; with a₀ = 0 the end of the paper's braking of length T)."""
        k, nb, T = len(self.joints), basis.size, basis.duration
        x = state.vector()
        end = x[:k] + 0.5 * x[k : 2 * k] * T + x[2 * k : 3 * k] * T * T / 12.0
        driven = list(self.scenario.system.driven)
        pose = np.array([self.scenario.drives[j](self.scenario.t_stop)[0] for j in driven])
        pose[[driven.index(j) for j in self.joints]] = end
        model = held_pose(self.scenario, pose)
        # a(0), a(T), ∫a, ∫∫a = (a0, 0, -w, a0·T²/12 - w·T/2): the columns act on (a0, -w)
        E = np.vstack([np.eye(nb)[0], np.eye(nb)[-1], basis.end("velocity"), basis.end("position")])
        values = np.array([[1.0, 0.0], [0.0, 0.0], [0.0, 1.0], [T * T / 12.0, 0.5 * T]])
        particular = np.linalg.pinv(E) @ values
        _, sv, vt = np.linalg.svd(E)
        null = vt[int((sv > 1e-12 * sv[0]).sum()) :].T
        P, N = np.kron(np.eye(k), particular), np.kron(np.eye(k), null)
        columns = np.concatenate([np.arange(nb) + nb * driven.index(j) for j in self.joints])
        slope = self._slope(model, pose, driven)
        position = np.kron(np.eye(k), basis.end("position"))
        # the deviation from the equilibrium at the current pose, η = δz - slope·(q_d - end), obeys the
        # linear model with the driven accelerations' input B - (0; slope): gravity's change with the pose
        nf = model.z_eq.size // 2
        shift = np.zeros((2 * nf, len(driven)))
        shift[nf:, [driven.index(j) for j in self.joints]] = -slope[:nf]
        G = response_matrix(dataclasses.replace(model, beta=model.beta + np.linalg.solve(model.V, shift)), basis)
        G = G[:, columns]
        ev, U = np.linalg.eigh(weights(model, self.objective))
        S = (U * np.sqrt(np.clip(ev, 0.0, None))).T
        R = np.kron(np.eye(k), basis.hull("jerk") @ null) * math.sqrt(basis.step / T)
        R *= np.abs(S @ G @ N).max() / max(np.abs(R).max(), 1e-300)
        modes, project = _slow_modes(model)
        F = free_response(model, T)
        return _Stop(basis, P, N, G, S, R, F, model.z_eq, end, slope, position, modes, project)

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

    def _check_rows(self, basis: StopBasis) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(rows (R, k·nb), quantity (R,) index in :data:`HULLS`, joint (R,), acceleration samples
        (k·S, k·nb)): every hull coefficient, and the map from c to the sampled accelerations."""
        k = len(self.joints)
        blocks, quantity, joint = [], [], []
        for r, key in enumerate(HULLS):
            H = basis.hull(key)
            blocks.append(np.kron(np.eye(k), H))
            quantity.append(np.full(k * H.shape[0], r))
            joint.append(np.repeat(np.arange(k), H.shape[0]))
        samples = np.kron(np.eye(k), basis.matrix(basis.samples(PER_INTERVAL), "acceleration"))
        return np.vstack(blocks), np.concatenate(quantity), np.concatenate(joint), samples

    def _run(self, stop: _Stop, x: np.ndarray, y: np.ndarray, t: float):
        """The simulated stop of null-space coordinates y from x at t: (δz(T) (2nf,), the sampled
        torques (k·S,), the simulation), or None where the modal integrator refuses."""
        k = len(self.joints)
        nf = (x.size - 3 * k) // 2
        q, w, a0, z = x[:k], x[k : 2 * k], x[2 * k : 3 * k], x[3 * k :]
        c = stop.P @ np.column_stack([a0, -w]).ravel() + stop.N @ y
        basis = stop.basis
        drives = dict(self.scenario.drives)
        for i, j in enumerate(self.joints):
            drives[j] = basis.drive(c.reshape(k, -1)[i], float(w[i]), float(q[i] - w[i] * t), t)
        options = dict(t_start=t, q_free0=z[:nf], qd_free0=z[nf:], fallback="raise", **LEARNING)
        self.n_simulations += 1
        try:
            run = simulate(
                self.scenario.model, drives, t + basis.duration, sample_dt=basis.step / PER_INTERVAL, **options
            )
        except ModalNotApplicable:
            return None
        times = t + basis.samples(PER_INTERVAL)
        Q = run.driving_torques[:, [list(run.driven).index(j) for j in self.joints]]
        torques = np.concatenate([np.interp(times, run.t, Q[:, i]) for i in range(k)])
        return stop.deviation(run.free_state([t + basis.duration])[0], x, c), torques, run

    def _mass(self, run, stop: _Stop, t: float) -> np.ndarray:
        """(k·S, k·S) the planned joints' mass-matrix block at each sample, acting on joint-major sampled
        accelerations: the torques' change per change of the accelerations (the beam's reaction left out)."""
        times = t + stop.basis.samples(PER_INTERVAL)
        q, qd = run.state(times)
        S, k = times.size, len(self.joints)
        out = np.zeros((k * S, k * S))
        for s in range(S):
            M = fast_mass_matrix_and_bias(run.model, q[s], qd[s])[0][np.ix_(self.joints, self.joints)]
            out[np.ix_(np.arange(k) * S + s, np.arange(k) * S + s)] = M
        return out

    def _learn(self, state: StopState, n: int) -> dict:
        """The table entry of a path state and the n-th duration: {quantity: (A, b)}, the affine maps of
        x - x_p (see the module docstring)."""
        stop = self._stop(state, self.bases[n])
        k = len(self.joints)
        x = state.vector()
        y_b, e_b, Q_b, run_b = self._fixed_point(stop, x, state.t)
        Ty = self._mass(run_b, stop, state.t) @ self._checks[n][3] @ stop.N
        GN, Ty = self._jacobian(stop, x, state.t, (y_b, e_b, Q_b), Ty)
        K, KT = self._sensitivities(stop, x, state.t, (y_b, e_b, Q_b))
        # δz(T) ≈ r_b + K ξ + G N y with r_b = e_b - G N y_b; y = -Y (r_b + K ξ); c = P u + N y
        r_b = e_b - GN @ y_b
        u = np.column_stack([x[2 * k : 3 * k], -x[k : 2 * k]]).ravel()
        U = np.zeros((2 * k, x.size))
        U[0::2, 2 * k : 3 * k], U[1::2, k : 2 * k] = np.eye(k), -np.eye(k)
        Y = _solver(stop.S, GN, stop.R)
        Yr, YK = Y @ r_b, Y @ K
        keep = stop.S @ (np.eye(e_b.size) - GN @ Y)
        return {
            "coefficients": (stop.P @ U - stop.N @ YK, stop.P @ u - stop.N @ Yr),
            "measure": (keep @ K, keep @ r_b),
            "torque": (KT - Ty @ YK, Q_b - Ty @ (Yr + y_b)),
        }

    def _fixed_point(self, stop: _Stop, x: np.ndarray, t: float):
        """(y, δz(T), sampled torques, simulation) of the best of :data:`DEFECT_ROUNDS` rounds of the
        planner's fixed point (each the least measure with the last simulation's defect)."""
        k = len(self.joints)
        # the start: the linear model's δz(T) at y = 0, the start's deviation η from its pose's equilibrium
        # left to itself
        nf = stop.slope.shape[0] // 2
        eta = x[3 * k :] - stop.z_eq - stop.slope @ (x[:k] - stop.end)
        eta[nf:] -= stop.slope[:nf] @ x[k : 2 * k]
        u = np.column_stack([x[2 * k : 3 * k], -x[k : 2 * k]]).ravel()
        r = stop.G @ stop.P @ u + stop.F @ eta
        GN = stop.G @ stop.N
        Y = _solver(stop.S, GN, stop.R)
        best = None
        for _ in range(DEFECT_ROUNDS):
            y = -Y @ r
            done = self._run(stop, x, y, t)
            if done is None:
                break
            if best is None or np.sum((stop.S @ done[0]) ** 2) < np.sum((stop.S @ best[1]) ** 2):
                best = (y, *done)
            r = done[0] - GN @ y
        if best is None:
            raise ModelError(f"the modal integrator refuses every stop of {stop.basis.duration:.4g} s from t = {t:.4g}")
        return best

    def _jacobian(self, stop: _Stop, x: np.ndarray, t: float, base, Ty: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(J (2nf, free), J_τ (k·S, free)): δz(T) and the sampled torques per y, the linear model's G N
        and `Ty` with their columns along the directions the least-measure solution uses (Y's
        2·:data:`LEARNT_MODES` largest gains) replaced by the simulation's finite differences (step
        :data:`STEPS` ["c"])."""
        y_b, e_b, Q_b = base
        GN = stop.G @ stop.N
        gains = np.linalg.svd(_solver(stop.S, GN, stop.R), full_matrices=False)[0][:, : 2 * LEARNT_MODES]
        J, JT = np.empty((e_b.size, gains.shape[1])), np.empty((Q_b.size, gains.shape[1]))
        for i, g in enumerate(gains.T):
            done = self._run(stop, x, y_b + STEPS["c"] * g, t)
            if done is None:
                raise ModelError(f"the modal integrator refuses a perturbed stop of {stop.basis.duration:.4g} s")
            J[:, i], JT[:, i] = (done[0] - e_b) / STEPS["c"], (done[1] - Q_b) / STEPS["c"]
        return GN + (J - GN @ gains) @ gains.T, Ty + (JT - Ty @ gains) @ gains.T

    def _sensitivities(self, stop: _Stop, x: np.ndarray, t: float, base) -> tuple[np.ndarray, np.ndarray]:
        """(K (2nf, dx), K_τ (k·S, dx)): δz(T) and the sampled torques per unit change of x at fixed y:
        finite differences of simulations in the joints' q, w, a₀ and the beam's learnt modes, the linear
        model's free response in the other modes (where the torques' change is left out)."""
        y_b, e_b, Q_b = base
        D = self._directions(stop)
        K, KT = np.empty((e_b.size, D.shape[1])), np.empty((Q_b.size, D.shape[1]))
        for i, d in enumerate(D.T):
            done = self._run(stop, x + d, y_b, t)
            if done is None:
                raise ModelError(f"the modal integrator refuses a perturbed stop of {stop.basis.duration:.4g} s")
            K[:, i], KT[:, i] = done[0] - e_b, done[1] - Q_b
        j = 3 * len(self.joints)
        beam = stop.F - stop.F @ stop.modes @ stop.project + K[:, j:] @ stop.project
        K = np.hstack([K[:, :j] / D[:j, :j].diagonal(), beam])
        return K, np.hstack([KT[:, :j] / D[:j, :j].diagonal(), KT[:, j:] @ stop.project])

    def _directions(self, stop: _Stop) -> np.ndarray:
        """(dx, d) the learnt steps of x: each joint's q, w and a₀ (:data:`STEPS`), then the beam's modes."""
        k = len(self.joints)
        D = np.zeros((3 * k + stop.F.shape[0], 3 * k + stop.modes.shape[1]))
        D[: 3 * k, : 3 * k] = np.diag(np.repeat([STEPS["q"], STEPS["w"], STEPS["a"]], k))
        D[3 * k :, 3 * k :] = stop.modes
        return D

    def _segment(self, p: int) -> _Segment:
        """The chord from table state p to p + 1 and its Hermite data per duration."""
        delta = self._x[p + 1] - self._x[p]

        def ends(one, two, n):
            out = {}
            for key in one:
                (A0, b0), (A1, b1) = one[key], two[key]
                out[key] = np.column_stack([b0, A0 @ delta, b1, A1 @ delta, A0, A1])
            out["hull"] = self._checks[n][0] @ out["coefficients"]
            return out

        return _Segment(p, [ends(*pair, n) for n, pair in enumerate(zip(self.tables[p], self.tables[p + 1]))])

    def _locate(self, x: np.ndarray) -> tuple[int, np.ndarray]:
        """(segment, v): the chord whose pose is nearest the query's (at a jump of the acceleration, the
        one whose a₀ is) and the vector v of :class:`_Segment` (s clamped to the chord: beyond the table's
        ends the end state's affine map alone)."""
        k = len(self.joints)
        x0, delta = self._chords
        d = delta[:, :k]
        s = np.clip(np.einsum("ij,ij->i", x[:k] - x0[:, :k], d) / np.einsum("ij,ij->i", d, d), 0.0, 1.0)
        gap = np.abs(x - x0 - s[:, None] * delta)
        i = int(np.argmin(gap[:, :k].sum(axis=1) + 1e-6 * gap[:, 2 * k : 3 * k].sum(axis=1)))
        s = float(s[i])
        off = x - x0[i] - s * delta[i]
        hermite = [2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, 3 * s**2 - 2 * s**3, s**3 - s**2]
        return i, np.concatenate([hermite, (1.0 - s) * off, s * off])

    def _checked(self, state: StopState) -> np.ndarray:
        """(3k + 2nf,) the state's vector; ModelError naming the field whose length or values are wrong."""
        k, m = len(self.joints), 2 * self.scenario.system.free.size
        for name, size in (("q", k), ("qd", k), ("qdd", k), ("z", m)):
            value = getattr(state, name)
            if value is None and name == "qdd":
                continue
            try:
                array = np.asarray(value, dtype=float)
            except (TypeError, ValueError):
                array = np.full(1, np.nan)
            if array.shape != (size,) or not np.isfinite(array).all():
                raise ModelError(f"`StopState.{name}` must be {size} finite numbers, got {value!r}")
        if not math.isfinite(float(state.t)):
            raise ModelError(f"`StopState.t` must be a finite time (s), got {state.t!r}")
        return state.vector()

    def plan_stop(self, state: StopState, limits: Limits | None = None) -> StopAdvice:
        """The shortest candidate stop from `state` whose coefficient hulls and sampled torques meet
        `limits` (ModelError if none)."""
        limits = Limits() if limits is None else limits
        k = len(self.joints)
        x = self._checked(state)
        w = x[k : 2 * k]
        table = np.full((3, k), np.inf)  # velocity, acceleration, jerk bounds per joint
        for r, key in enumerate(HULLS):
            given = limits.values(key, k)
            if given is not None:
                table[r] = given
        torque = limits.values("torque", k)
        i, v = self._locate(x)
        maps = self._segments[i].maps

        def candidate(n):
            _, quantity, joint, _ = self._checks[n]
            if not (np.abs(maps[n]["hull"] @ v + (quantity == 0) * w[joint]) <= table[quantity, joint]).all():
                return None
            tau = np.abs(maps[n]["torque"] @ v).reshape(k, -1).max(axis=1)
            if torque is not None and (tau > (1.0 - TORQUE_MARGIN) * torque).any():
                return None
            return n, tau

        best = self._shortest(candidate)
        if best is None:
            raise ModelError(
                f"no candidate stop ({self.durations[0]:.4g} to {self.durations[-1]:.4g} s) meets the limits"
            )
        n, tau = best
        c, m = maps[n]["coefficients"] @ v, maps[n]["measure"] @ v
        nearer = self._segments[i].first + int(v[2] > 0.5)
        basis = self.bases[n]
        return StopAdvice(self.joints, basis.duration, basis, c.reshape(k, -1), nearer, float(m @ m), tau, state)

    def _shortest(self, candidate):
        """The feasible `candidate(n)` of the shortest duration, or None: bisection (feasibility taken to
        grow with the duration), a scan where the longest is not feasible."""
        lo, hi = -1, self.durations.size - 1
        best = candidate(hi)
        if best is None:
            return next((found for found in map(candidate, range(hi)) if found is not None), None)
        while hi - lo > 1:
            mid = (lo + hi) // 2
            trial = candidate(mid)
            lo, hi, best = (mid, hi, best) if trial is None else (lo, mid, trial)
        return best


def _solver(S: np.ndarray, GN: np.ndarray, R: np.ndarray) -> np.ndarray:
    """(free, 2nf) Y: y = -Y r minimises |S (G N y + r)|² + :data:`SMOOTHING` |R y|²."""
    rhs = np.vstack([S, np.zeros((R.shape[0], S.shape[1]))])
    return np.linalg.lstsq(np.vstack([S @ GN, math.sqrt(SMOOTHING) * R]), rhs, rcond=None)[0]


def _slow_modes(model) -> tuple[np.ndarray, np.ndarray]:
    """(B (2nf, 2m), Π (2m, 2nf)): the :data:`LEARNT_MODES` slowest modes' real directions (each
    scaled to a largest joint angle of :data:`STEPS` ["mode"]) and the coordinates along them of a
    deviation δz (B Π δz is its part in those modes, exactly)."""
    oscillating = np.flatnonzero(model.lam.imag > 0.0)
    order = oscillating[np.argsort(model.lam.imag[oscillating])][:LEARNT_MODES]
    Vinv = np.linalg.inv(model.V)
    nf = model.V.shape[0] // 2
    columns, rows = [], []
    for m in order:
        v, u = model.V[:, m], Vinv[m]
        scale = STEPS["mode"] / np.abs(v[:nf]).max()
        # δz's part in the pair (v, v̄): 2 Re(v (u δz)) = Re v · 2Re(u δz) - Im v · 2Im(u δz)
        columns += [scale * v.real, scale * v.imag]
        rows += [2.0 * u.real / scale, -2.0 * u.imag / scale]
    return np.column_stack(columns), np.array(rows)
