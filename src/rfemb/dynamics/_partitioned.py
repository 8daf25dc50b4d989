"""The partitioned system: some joints driven (prescribed), the others free.

The coordinates split into driven joints d, whose q_d(t), q'_d(t), q''_d(t) come from
drives, and free joints f (the beam's SDEs), which follow (DESIGN §1)

    M_ff q''_f = Q_f - F_f - M_fd q''_d,      Q_f = -k (q_f - rest) - c q'_f,

while the driving forces that realise the motion are an output:

    Q_d = M_dd q''_d + M_df q''_f + F_d.

M and F come from the compiled kernel (:mod:`rfemb.dynamics._compiled`), equal to the paper's
formulation in :mod:`rfemb.dynamics._newton_euler` to round-off.
"""

from __future__ import annotations

import functools
import weakref
from collections.abc import Mapping

import numpy as np

from rfemb._errors import ModelError, SimulationError
from rfemb.model import AbstractDrive, Model

__all__ = ["PartitionedSystem", "initial_equilibrium", "per_pose"]


def _mass_matrix_and_bias(model: Model, q, qd) -> tuple[np.ndarray, np.ndarray]:
    """:func:`rfemb.dynamics._compiled.fast_mass_matrix_and_bias`, its module (and Numba) imported on the first
    call: reading a model file (``rfemb check``) builds systems without loading the kernels."""
    from rfemb.dynamics._compiled import fast_mass_matrix_and_bias

    return fast_mass_matrix_and_bias(model, q, qd)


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

    def driven_motion_many(self, t: np.ndarray, piece: float) -> np.ndarray:
        """(m, 3, k): q_d, q'_d, q''_d at times t (m,) on the piece containing `piece`."""
        out = np.empty((t.size, 3, self.driven.size))
        for j, d in enumerate(self.drives):
            if d.vectorized:
                out[:, :, j] = np.stack(np.broadcast_arrays(*d(t, piece), t)[:3], axis=1)
            else:
                out[:, :, j] = [d(ti, piece) for ti in t]
        return out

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
        M, F = _mass_matrix_and_bias(self.model, q, qd)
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
        M, F = _mass_matrix_and_bias(self.model, q, qd)
        step = 1e-6 * max(1.0, np.abs(qd).max())
        dF = np.empty((nf, nf))
        for col, j in enumerate(f):
            qd_j = qd.copy()
            qd_j[j] += step
            dF[:, col] = (_mass_matrix_and_bias(self.model, q, qd_j)[1][f] - F[f]) / step
        Minv = np.linalg.inv(M[np.ix_(f, f)])
        J = np.zeros((2 * nf, 2 * nf))
        J[:nf, nf:] = np.eye(nf)
        J[nf:, :nf] = -Minv * self.model.stiffness[f]
        J[nf:, nf:] = -Minv @ (np.diag(self.model.damping[f]) + dF)
        return J


def per_pose(fn):
    """Cache `fn(system, t, **options)` per model, driven pose and driven speed at t.

    What such a function computes (an equilibrium, a linearisation) depends on nothing
    else, so e.g. every braking length of a scenario shares the initial and the final
    equilibrium. The cache lives as long as the model; array results are read-only.
    """
    cache: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()

    @functools.wraps(fn)
    def cached(system: PartitionedSystem, t: float = 0.0, **options):
        motion = system.driven_motion(t, t + 1e-12)
        key = (motion[0].tobytes(), motion[1].tobytes(), system.free.tobytes(), tuple(sorted(options.items())))
        per_model = cache.setdefault(system.model, {})
        if key not in per_model:
            value = fn(system, t, **options)
            if isinstance(value, np.ndarray):
                value.setflags(write=False)
            per_model[key] = value
        return per_model[key]

    return cached


def _stiffest(system: PartitionedSystem, q, qd) -> float:
    """ω_max² (1/s²) of the free joints' springs on their mass matrix at (q, q')."""
    from scipy.linalg import eigh  # on first use: SciPy's linear algebra costs 0.15 s to import

    M, _ = _mass_matrix_and_bias(system.model, q, qd)
    f = system.free
    return float(eigh(np.diag(system.model.stiffness[f]), M[np.ix_(f, f)], eigvals_only=True)[-1])


def _newton(residual, jacobian, x: np.ndarray, *, iterations: int = 30) -> np.ndarray:
    """A root of `residual` (nf,) -> (nf,) near `x` by Newton's method with the Jacobian `jacobian` (nf,) ->
    (nf, nf), kept while each step at least halves the residual's max norm (else refreshed).

    Stops when a step changes x by ≤ 1e-13 of its size (round-off), when even a fresh Jacobian's step does not
    reduce the residual, or after `iterations`; returns the best point found (the caller checks it). It replaces
    SciPy's hybr without importing scipy.optimize (~0.2 s at start-up).
    """
    r = residual(x)
    J, fresh = jacobian(x), True
    for _ in range(iterations):
        try:
            dx = np.linalg.solve(J, -r)
        except np.linalg.LinAlgError:
            return x
        r_new = residual(x + dx)
        if not (np.isfinite(r_new).all() and np.abs(r_new).max() < np.abs(r).max()):
            if fresh:
                return x
            J, fresh = jacobian(x), True
            continue
        halved = np.abs(r_new).max() <= 0.5 * np.abs(r).max()
        x, r = x + dx, r_new
        if np.abs(dx).max() <= 1e-13 * np.abs(x).max():
            return x
        J, fresh = (J, False) if halved else (jacobian(x), True)
    return x


def free_force(system: PartitionedSystem, t: float):
    """The free joints' generalized force with every acceleration zero, at the driven pose and speed of time t.

    Returns a function (q_f (nf,), q'_f (nf,)) -> Q_f - F_f (nf,), N·m or N: the spring-dampers' forces minus the
    bias forces (gravity, Coriolis and centrifugal) of Eq. 6 with q'' = 0. It vanishes exactly at a rest
    equilibrium (q'_f = 0, q''_d = 0: M_ff q''_f = Q_f - F_f). The drives are evaluated once, not per call.
    """
    q, qd, _ = system.full_state(t, np.zeros(system.free.size), np.zeros(system.free.size), t + 1e-12)
    model, f = system.model, system.free
    k, c, rest = model.stiffness[f], model.damping[f], model.rest[f]

    def force(q_f, qd_f):
        q[f], qd[f] = q_f, qd_f
        _, F = _mass_matrix_and_bias(model, q, qd)
        return -k * (q_f - rest) - c * qd_f - F[f]

    return force


@per_pose
def initial_equilibrium(system: PartitionedSystem, t: float = 0.0, *, tol: float = 1e-9) -> np.ndarray:
    """Free coordinates q_f (nf,) for which the free accelerations vanish at time t.

    The robot is at its pose and speed at t with zero driven acceleration, the SDEs at
    rest (q'_f = 0); gravity and centrifugal effects are included (DESIGN §3).

    Results are cached per model and driven pose and speed (:func:`per_pose`); the array
    returned is read-only.

    Accepted when |q''_f| ≤ `tol` (rad/s²), or when it is at the round-off floor of the
    solve, 1e3·eps·|q_f|·ω_max² (an error of one ulp in q_f moves the stiffest mode's
    acceleration by ω_max² times as much; finely cut beams have a large ω_max).

    Raises:
      SimulationError: if no such state is found.
    """
    from rfemb.dynamics._tangent import force_jacobians  # compiled: imported on first use

    zero = np.zeros(system.free.size)
    force = free_force(system, t)
    q_f = _newton(lambda q_f: force(q_f, zero), lambda q_f: -force_jacobians(system, t, q_f, rates=False)[0], zero)
    piece = t + 1e-12
    worst = np.abs(system.accelerations(t, q_f, zero, piece, qdd_d=np.zeros(system.driven.size))[2][system.free]).max()
    q, qd, _ = system.full_state(t, q_f, zero, piece)
    if not (worst <= tol or worst <= 1e3 * np.finfo(float).eps * np.abs(q_f).max() * _stiffest(system, q, qd)):
        raise SimulationError(f"initial equilibrium not found (largest free acceleration {worst:.3g} rad/s²)", t, q, qd)
    return q_f
