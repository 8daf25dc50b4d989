"""Partitioned forward dynamics with exactly prescribed (driven) joints.

The coordinates split into driven joints d, whose q_d(t), q'_d(t), q''_d(t) come from
drives, and free joints f (the beam's SDEs), which follow (DESIGN §1)

    M_ff q''_f = Q_f - F_f - M_fd q''_d,      Q_f = -k (q_f - rest) - c q'_f,

while the driving forces that realise the motion are an output:

    Q_d = M_dd q''_d + M_df q''_f + F_d.

The first-order system in y = (q_f, q'_f) is integrated piece by piece between the
drives' breakpoints (no step straddles a jump of q''_d) with an adaptive SciPy method.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import root

from .drives import AbstractDrive
from .dynamics import joint_loads, mass_matrix_and_bias
from .errors import ModelError, SimulationError
from .kinematics import frame_position
from .model import Model

__all__ = ["PartitionedSystem", "SimulationResult", "Status", "simulate", "initial_equilibrium", "METHODS"]

METHODS = ("Radau", "BDF", "LSODA", "DOP853", "RK45")
"""Integration methods accepted by :func:`simulate` (SciPy ``solve_ivp`` names)."""


class Status(enum.Enum):
    """Outcome of a simulation; values are the messages."""

    SUCCESS = "The integration reached the end of the time span."


class _NonFinite(ArithmeticError):
    def __init__(self, t, y):
        self.t, self.y = t, y


class PartitionedSystem:
    """A model with some joints driven; evaluates the free-joint dynamics.

    Args:
      model: the tree.
      drives: mapping joint (name or index) -> :class:`AbstractDrive`; the other joints are free.
    """

    def __init__(self, model: Model, drives: Mapping):
        if not isinstance(drives, Mapping):
            raise ModelError(f"`drives` must map joints to drives, got {type(drives).__name__}")
        index = {}
        for joint, drive in drives.items():
            i = model.joint_index(joint)
            if not isinstance(drive, AbstractDrive):
                raise ModelError(f"drive of joint {model.names[i]!r} must be an AbstractDrive, got {drive!r}")
            if i in index:
                raise ModelError(f"joint {model.names[i]!r} has two drives")
            index[i] = drive
        self.model = model
        self.driven = np.array(sorted(index), dtype=np.intp)
        self.free = np.setdiff1d(np.arange(model.n), self.driven)
        if self.free.size == 0:
            raise ModelError("every joint is driven: nothing to simulate")
        self.drives = tuple(index[i] for i in self.driven)

    @property
    def breakpoints(self) -> np.ndarray:
        """Sorted times (s) where a drive's q'' may jump."""
        return np.unique([b for d in self.drives for b in d.breakpoints])

    def driven_motion(self, t: float, piece: float | None = None) -> np.ndarray:
        """(3, k): q_d, q'_d, q''_d of the driven joints at t."""
        return np.array([d(t, piece) for d in self.drives]).reshape(-1, 3).T

    def full_state(self, t, q_f, qd_f, piece=None):
        """Full q, q' (n,) and the driven accelerations q''_d (k,) at t."""
        n = self.model.n
        q, qd = np.empty(n), np.empty(n)
        motion = self.driven_motion(t, piece)
        q[self.driven], qd[self.driven] = motion[0], motion[1]
        q[self.free], qd[self.free] = q_f, qd_f
        return q, qd, motion[2]

    def accelerations(self, t, q_f, qd_f, piece=None, qdd_d=None):
        """Full q, q', q'' (n,) and joint forces Q = M q'' + F (n,) at t.

        Q holds the driving forces on driven joints and the spring-damper forces on free ones.
        `qdd_d` overrides the drives' accelerations (used by the initial equilibrium).
        """
        q, qd, motion_qdd = self.full_state(t, q_f, qd_f, piece)
        qdd_d = motion_qdd if qdd_d is None else qdd_d
        M, F = mass_matrix_and_bias(self.model, q, qd)
        f, d = self.free, self.driven
        Q_f = self.model.spring_damper_forces(q, qd)[f]
        qdd = np.empty(self.model.n)
        qdd[d] = qdd_d
        qdd[f] = np.linalg.solve(M[np.ix_(f, f)], Q_f - F[f] - M[np.ix_(f, d)] @ qdd_d)
        return q, qd, qdd, M @ qdd + F

    def rhs(self, t: float, y: np.ndarray, piece: float | None = None) -> np.ndarray:
        """d/dt (q_f, q'_f) for the integrator; raises on non-finite values."""
        nf = self.free.size
        _, _, qdd, _ = self.accelerations(t, y[:nf], y[nf:], piece)
        out = np.concatenate([y[nf:], qdd[self.free]])
        if not np.isfinite(out).all():
            raise _NonFinite(t, y)
        return out


    def stiff_jacobian(self, t: float, y: np.ndarray, piece: float | None = None) -> np.ndarray:
        """Approximate d(rhs)/dy, (2nf, 2nf), for implicit methods' Newton iterations.

        [[0, I], [-M_ff⁻¹ K_ff, -M_ff⁻¹ (C_ff + dF_f/dq'_f)]] at the current state. The
        velocity block is exact (F is quadratic in q', so its difference quotient is exact
        up to round-off); the omitted position terms (gravity, centrifugal effects and
        mass-matrix changes) are smaller than the SDE stiffness by four orders of
        magnitude. Costs nf + 1 evaluations of F instead of 2nf + 1 by finite differences.
        """
        nf = self.free.size
        f = self.free
        q, qd, _ = self.full_state(t, y[:nf], y[nf:], piece)
        M, F = mass_matrix_and_bias(self.model, q, qd)
        step = 1e-6 * max(1.0, np.abs(qd).max())
        dF = np.empty((nf, nf))
        for col, j in enumerate(f):
            qd_j = qd.copy()
            qd_j[j] += step
            dF[:, col] = (mass_matrix_and_bias(self.model, q, qd_j)[1][f] - F[f]) / step
        Minv = np.linalg.inv(M[np.ix_(f, f)])
        J = np.zeros((2 * nf, 2 * nf))
        J[:nf, nf:] = np.eye(nf)
        J[nf:, :nf] = -Minv * self.model.stiffness[f]
        J[nf:, nf:] = -Minv @ (np.diag(self.model.damping[f]) + dF)
        return J


def initial_equilibrium(system: PartitionedSystem, t: float = 0.0, *, tol: float = 1e-9) -> np.ndarray:
    """Free coordinates q_f (nf,) for which the free accelerations vanish at time t.

    The robot is at its pose and speed at t with zero driven acceleration, the SDEs at
    rest (q'_f = 0); gravity and centrifugal effects are included (DESIGN §3).

    Raises:
      SimulationError: if no state with |q''_f| ≤ `tol` (rad/s²) is found.
    """
    nf = system.free.size
    zero = np.zeros(nf)
    no_accel = np.zeros(system.driven.size)
    piece = t + 1e-12

    def residual(q_f):
        return system.accelerations(t, q_f, zero, piece, qdd_d=no_accel)[2][system.free]

    sol = root(residual, zero, method="hybr", options={"xtol": 1e-15})
    q_f = sol.x
    worst = np.abs(residual(q_f)).max()
    if not worst <= tol:
        q, qd, _ = system.full_state(t, q_f, zero, piece)
        raise SimulationError(f"initial equilibrium not found (largest free acceleration {worst:.3g} rad/s²)", t, q, qd)
    return q_f


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """Samples of a simulation plus its continuous (dense) solution.

    Attributes (N samples, n joints, k driven):
      t: (N,) s.  q, qd, qdd: (N, n) rad (m), rad/s, rad/s².
      driven, free: joint indices (0-based; paper numbering is index + 1).
      driving_torques: (N, k) N·m (N for prismatic), Q_d that realises the prescribed motion.
      frames: name -> (N, 3) m, positions of the model's named frames (e.g. "tip").
      loads: joint index -> (force (N, 3) N, torque (N, 3) N·m), the full joint
        interaction of Eq. 5 (base frame, torque about the joint's location).
      status: :class:`Status`.  nfev, njev, nlu, n_steps: integrator counts (all pieces).
      segments: ((t0, t1), ...) the smooth pieces integrated separately.
      method, rtol, atol: the integrator settings.
    """

    system: PartitionedSystem
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    driving_torques: np.ndarray
    frames: dict
    loads: dict
    status: Status
    nfev: int
    njev: int
    nlu: int
    n_steps: int
    segments: tuple
    method: str
    rtol: float
    atol: float
    _dense: tuple = field(repr=False)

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

    def state(self, t) -> tuple[np.ndarray, np.ndarray]:
        """Full q, q' at any times (M,) in the simulated span, from the dense output: (M, n) each."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        ends = np.array([b for _, b in self.segments])
        lo, hi = self.segments[0][0], self.segments[-1][1]
        if t.size and (t.min() < lo - 1e-12 or t.max() > hi + 1e-12):
            raise ModelError(f"`t` must lie in the simulated span [{lo}, {hi}] s")
        which = np.minimum(np.searchsorted(ends, t, side="right"), len(ends) - 1)
        nf = self.free.size
        n = self.model.n
        q, qd = np.empty((t.size, n)), np.empty((t.size, n))
        for s in np.unique(which):
            sel = which == s
            y = self._dense[s](t[sel])
            q[np.ix_(sel, self.free)], qd[np.ix_(sel, self.free)] = y[:nf].T, y[nf:].T
            piece = 0.5 * sum(self.segments[s])
            motion = np.array([self.system.driven_motion(ti, piece) for ti in t[sel]])  # (m, 3, k)
            q[np.ix_(sel, self.driven)], qd[np.ix_(sel, self.driven)] = motion[:, 0], motion[:, 1]
        return q, qd

    def frame_positions(self, frame: str, t) -> np.ndarray:
        """Positions (M, 3) m of a named frame at times (M,), from the dense output."""
        if frame not in self.model.frames:
            raise ModelError(f"unknown frame {frame!r}; frames: {sorted(self.model.frames)}")
        q, _ = self.state(t)
        return frame_position(self.model, q, frame)


def _check_options(model, t_start, t_end, method, rtol, atol, sample_dt, max_step, loads_at):
    for key, val in (("t_start", t_start), ("t_end", t_end)):
        if not isinstance(val, (int, float, np.floating, np.integer)) or not math.isfinite(val):
            raise ModelError(f"`{key}` must be a finite number of seconds, got {val!r}")
    if not t_end > t_start:
        raise ModelError(f"`t_end` must exceed `t_start` ({t_start} s), got {t_end}")
    if method not in METHODS:
        raise ModelError(f"`method` must be one of {', '.join(METHODS)}, got {method!r}")
    for key, val in (("rtol", rtol), ("atol", atol), ("sample_dt", sample_dt), ("max_step", max_step)):
        if not (isinstance(val, (int, float, np.floating)) and val > 0 and not math.isnan(val)):
            raise ModelError(f"`{key}` must be a number > 0, got {val!r}")
    return tuple(model.joint_index(j) for j in loads_at)


def simulate(model: Model, drives: Mapping, t_end: float, *, t_start: float = 0.0, q_free0=None,
             qd_free0=None, method: str = "Radau", rtol: float = 1e-6, atol: float = 1e-8,
             sample_dt: float = 1e-3, loads_at=(), max_step: float = math.inf) -> SimulationResult:
    """Simulate `model` with the joints in `drives` prescribed and the others free.

    **Main arguments:**
      model: the tree.  drives: joint (name or index) -> :class:`rfemb.drives.AbstractDrive`.
      t_end: s, end of the simulation.

    **Other arguments:**
      t_start: s.  q_free0, qd_free0: (nf,) initial free coordinates and rates; default
        the initial equilibrium (:func:`initial_equilibrium`) at rest.
      method: a SciPy ``solve_ivp`` method of :data:`METHODS`; Radau (L-stable, order 5)
        suits the stiff SDE modes.  rtol, atol: its error tolerances.
      sample_dt: s, spacing of the stored samples (the dense solution is kept too).
      loads_at: joints whose full interaction loads (Eq. 5) are stored.
      max_step: s, largest integrator step.

    Raises:
      ModelError: bad input.  SimulationError: the integrator failed (time and state given).
    """
    loads_idx = _check_options(model, t_start, t_end, method, rtol, atol, sample_dt, max_step, loads_at)
    system = PartitionedSystem(model, drives)
    nf = system.free.size
    q_f = initial_equilibrium(system, t_start) if q_free0 is None else _vector("q_free0", q_free0, nf)
    qd_f = np.zeros(nf) if qd_free0 is None else _vector("qd_free0", qd_free0, nf)

    cuts = system.breakpoints
    times = np.concatenate([[t_start], cuts[(cuts > t_start) & (cuts < t_end)], [t_end]])
    y = np.concatenate([q_f, qd_f])
    dense, counts = [], np.zeros(4, dtype=int)
    for a, b in zip(times[:-1], times[1:]):
        piece = 0.5 * (a + b)
        try:
            implicit = {"jac": system.stiff_jacobian} if method in ("Radau", "BDF") else {}
            sol = solve_ivp(system.rhs, (a, b), y, method=method, rtol=rtol, atol=atol,
                            dense_output=True, max_step=max_step, args=(piece,), **implicit)
        except _NonFinite as err:
            q, qd, _ = system.full_state(err.t, err.y[:nf], err.y[nf:], piece)
            raise SimulationError("non-finite free accelerations", err.t, q, qd) from None
        if sol.status != 0:
            q, qd, _ = system.full_state(sol.t[-1], sol.y[:nf, -1], sol.y[nf:, -1], piece)
            raise SimulationError(f"{method} failed ({sol.message})", sol.t[-1], q, qd)
        counts += (sol.nfev, sol.njev, sol.nlu, sol.t.size - 1)
        dense.append(sol.sol)
        y = sol.y[:, -1]
    return _sample(system, times, tuple(dense), counts, sample_dt, loads_idx, method, rtol, atol)


def _vector(name, value, size):
    v = np.asarray(value, dtype=float)
    if v.shape != (size,) or not np.isfinite(v).all():
        raise ModelError(f"`{name}` must be a finite vector of shape ({size},), got shape {v.shape}")
    return v


def _sample(system, times, dense, counts, sample_dt, loads_idx, method, rtol, atol) -> SimulationResult:
    """Evaluate accelerations, driving torques, frames and loads on the sample grid."""
    model = system.model
    t = np.unique(np.concatenate([np.arange(times[0], times[-1], sample_dt), times]))
    piece_of = np.minimum(np.searchsorted(times, t, side="right") - 1, len(times) - 2)
    nf, n = system.free.size, model.n
    q, qd, qdd, Q = (np.empty((t.size, n)) for _ in range(4))
    loads = {j: (np.empty((t.size, 3)), np.empty((t.size, 3))) for j in loads_idx}
    for s in range(len(dense)):
        sel = np.flatnonzero(piece_of == s)
        y = dense[s](t[sel])
        piece = 0.5 * (times[s] + times[s + 1])
        for k, i in enumerate(sel):
            q[i], qd[i], qdd[i], Q[i] = system.accelerations(t[i], y[:nf, k], y[nf:, k], piece)
            if loads_idx:
                force, torque = joint_loads(model, q[i], qd[i], qdd[i], loads_idx)
                for m, j in enumerate(loads_idx):
                    loads[j][0][i], loads[j][1][i] = force[m], torque[m]
    frames = {name: frame_position(model, q, name) for name in model.frames}
    return SimulationResult(
        system=system, t=t, q=q, qd=qd, qdd=qdd, driving_torques=Q[:, system.driven], frames=frames,
        loads=loads, status=Status.SUCCESS, nfev=int(counts[0]), njev=int(counts[1]), nlu=int(counts[2]),
        n_steps=int(counts[3]), segments=tuple(zip(times[:-1], times[1:])), method=method, rtol=rtol,
        atol=atol, _dense=dense,
    )
