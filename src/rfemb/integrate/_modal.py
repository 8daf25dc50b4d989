"""Structure-exploiting integrator for RFE beams: exponential integration in modal coordinates.

The free (SDE) dynamics M_ff(q) q''_f = -K q_f - C q'_f - F_f - M_fd q''_d are split
exactly into a constant linear part and a remainder,

    z' = A z + [0; N(t, z)],   z = (q_f, q'_f),   A = [[0, I], [-M0⁻¹K, -M0⁻¹C]],
    N = q''_f(t, z) - (-M0⁻¹K q_f - M0⁻¹C q'_f),

with M0 the beam's mass matrix at the initial state and K, C the SDE springs and dampers.
A holds every stiff mode and is integrated exactly mode by mode (A = V Λ V⁻¹); N —
gravity, the inertial forcing of the robot's motion, Coriolis and centrifugal terms and
the mass matrix's change — is smooth and small and is stepped explicitly with the
fourth-order exponential Runge-Kutta method ETDRK4 (Cox & Matthews 2002; φ-function
coefficients by contour integrals, Kassam & Trefethen 2005). N is evaluated exactly
(compiled kernel of the paper's formulation), so the method only approximates its time
dependence within a step.

Step rule (documented instead of an error estimate): within every smooth piece of the
drives the step is the largest h ≤ `max_step` that divides the piece evenly; pieces
restart exactly at drive breakpoints.

After the stop (all drives at rest) the system is autonomous; its solution is taken as
the exact solution of the system linearised about the final static equilibrium,
δz(t) = V_c exp(Λ_c (t - t_stop)) V_c⁻¹ δz(t_stop), which errs by the square of the
residual deflection (relative ~1e-5 for the paper's cases).

Assumptions checked (the caller falls back to the general Radau method when one fails,
and records why): drives are polynomial (`Braking`, `Locked`, `Piecewise`: one compiled
piece table, :func:`drive_table`); A is diagonalisable with a well-conditioned
eigenbasis; during the motion the deflections stay small
(|q_f| ≤ `max_deflection`) and the mass matrix close to M0 (relative change ≤
`max_mass_change`); after the stop the residual deflection is small enough for the
linearisation (≤ `max_linear_deflection`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from rfemb.dynamics._compiled import kernel_model, make_workspace, mass_matrix_and_bias_ws
from rfemb.model._drives import PolynomialDrive

__all__ = ["ModalUnsupported", "ModalSetup", "modal_setup", "integrate_piece", "phi_coefficients",
           "LinearResponse", "ModalPiece", "linear_response", "drive_table"]

MAX_DEFLECTION = 0.01
"""rad, largest SDE angle for which the modal split is trusted (the same bound as the linear
tail's). ETDRK4 has no error estimate here; the remainder grows with the deflection, and on
an undamped three-section beam a 0.0101 rad oscillation already drifted the energy by 1e-3
over 1 s at 10 ms steps, so larger deflections go to the general method. The paper's cases
stay below 6e-3 rad."""
MAX_MASS_CHANGE = 0.02
"""largest relative change of M_ff from M0 during the motion."""
MAX_LINEAR_DEFLECTION = 0.01
"""rad, largest SDE deviation from the final equilibrium for the linear post-stop solution."""


class ModalUnsupported(Exception):
    """The modal integrator's assumptions do not hold; the message says which."""


def drive_table(drives) -> np.ndarray:
    """(k, P, D + 2) compiled form of polynomial drives (:class:`rfemb.model._drives.PolynomialDrive`).

    Slice j is drive j's piece table ``[start, a_0, ..., a_D]`` per row, padded to the
    most pieces P (rows starting at +inf, never chosen) and the highest degree D (zero
    coefficients, which leave Horner's scheme exact).
    """
    tables = []
    for d in drives:
        if not isinstance(d, PolynomialDrive):
            raise ModalUnsupported(f"drive {type(d).__name__} is not compiled (only polynomial drives are: "
                                   "Braking, Locked, Piecewise)")
        tables.append(d.pieces)
    rows = max((p.shape[0] for p in tables), default=1)
    width = max((p.shape[1] for p in tables), default=2)
    table = np.zeros((len(tables), rows, width))
    table[:, :, 0] = np.inf
    for j, p in enumerate(tables):
        table[j, : p.shape[0], : p.shape[1]] = p
    return table


@njit(cache=True)
def _driven_motion(table, t, piece, q, qd, qdd):
    """Polynomial drives (:func:`drive_table`) at t on the pieces containing `piece`.

    The same operations as :func:`rfemb.model._drives.evaluate_pieces`, so bit-identical to it
    (no fused multiply-adds: Numba compiles without fastmath).
    """
    degree = table.shape[2] - 2
    for j in range(table.shape[0]):
        i = max(np.searchsorted(table[j, :, 0], piece, side="right") - 1, 0)
        tau = t - table[j, i, 0]
        x, v, a = 0.0, 0.0, 0.0
        for p in range(degree, -1, -1):
            c = table[j, i, 1 + p]
            x = x * tau + c
            if p >= 1:
                v = v * tau + p * c
            if p >= 2:
                a = a * tau + p * (p - 1) * c
        q[j], qd[j], qdd[j] = x, v, a


@njit(cache=True)
def make_stage_workspace(n, nf, nd):
    """Scratch arrays of :func:`free_accelerations` (allocated once per integration)."""
    return (make_workspace(n), np.empty((2, n)), np.empty((3, nd)), np.empty((n, n)), np.empty(n),
            np.empty((2, nf, nf)), np.empty((4, nf)))


@njit(cache=True)
def _cholesky_solve(A, b, L, out):
    """Solve A out = b for symmetric positive-definite A (nf, nf); L is scratch (nf, nf)."""
    m = b.size
    for i in range(m):
        for j in range(i + 1):
            s = A[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = np.sqrt(s) if i == j else s / L[j, j]
    for i in range(m):  # forward: L y = b
        s = b[i]
        for k in range(i):
            s -= L[i, k] * out[k]
        out[i] = s / L[i, i]
    for i in range(m - 1, -1, -1):  # backward: Lᵀ x = y
        s = out[i]
        for k in range(i + 1, m):
            s -= L[k, i] * out[k]
        out[i] = s / L[i, i]


@njit(cache=True)
def free_accelerations(kern, free, driven, table, stiffness, damping, rest, t, piece, qf, vf, out_acc, ws):
    """Fill out_acc with q''_f (nf,) of the partitioned dynamics at t; returns M_ff (nf, nf).

    `ws` from :func:`make_stage_workspace`; the returned M_ff is a view into it.
    """
    parent, revolute, axis, origin, com, mass, inertia, gravity = kern
    kernel_ws, state, motion, M, F, mats, vecs = ws
    q, qd = state[0], state[1]
    nf, nd = free.size, driven.size
    _driven_motion(table, t, piece, motion[0], motion[1], motion[2])
    for j in range(nd):
        q[driven[j]] = motion[0, j]
        qd[driven[j]] = motion[1, j]
    for j in range(nf):
        q[free[j]] = qf[j]
        qd[free[j]] = vf[j]
    mass_matrix_and_bias_ws(parent, revolute, axis, origin, com, mass, inertia, gravity, q, qd, M, F, kernel_ws)
    Mff, L = mats[0], mats[1]
    rhs = vecs[0]
    for a in range(nf):
        i = free[a]
        s = -stiffness[i] * (q[i] - rest[i]) - damping[i] * qd[i] - F[i]
        for b in range(nd):
            s -= M[i, driven[b]] * motion[2, b]
        rhs[a] = s
        for b in range(nf):
            Mff[a, b] = M[i, free[b]]
    _cholesky_solve(Mff, rhs, L, out_acc)
    return Mff


@njit(cache=True)
def _remainder(kern, free, driven, table, stiffness, damping, rest, A_v, V, Vinv_v, t, piece, w, out, ws):
    """N in modal coordinates: out = V⁻¹[0; q''_f - A_v z] with z = Re(V w); returns (max|q_f|, M_ff)."""
    nf = free.size
    m = w.size
    acc, zq, zv = ws[6][1], ws[6][2], ws[6][3]
    dmax = 0.0
    for r in range(m):
        s = 0.0
        for c in range(m):
            s += (V[r, c] * w[c]).real
        if r < nf:
            zq[r] = s
            dmax = max(dmax, abs(s))
        else:
            zv[r - nf] = s
    Mff = free_accelerations(kern, free, driven, table, stiffness, damping, rest, t, piece, zq, zv, acc, ws)
    for r in range(nf):  # N_v = q''_f - A_v z, kept in acc
        s = acc[r]
        for c in range(nf):
            s -= A_v[r, c] * zq[c] + A_v[r, nf + c] * zv[c]
        acc[r] = s
    for r in range(m):
        s = 0.0 + 0.0j
        for c in range(nf):
            s += Vinv_v[r, c] * acc[c]
        out[r] = s
    return dmax, Mff


@njit(cache=True)
def sample_partitioned(kern, free, driven, table, stiffness, damping, rest, t, piece, y, loads,
                       q_out, qd_out, qdd_out, Q_out, force_out, torque_out):
    """Full q, q', q'', Q = M q'' + F and the Eq. 5 loads at `loads` joints, for samples t (N,).

    piece: (N,) a time inside each sample's smooth piece.  y: (N, 2nf) free states.
    force_out, torque_out: (N, L, 3), base frame, torque about the joint's location.
    """
    n, nf, nd = parent_count(kern), free.size, driven.size
    ws = make_stage_workspace(n, nf, nd)
    acc = np.empty(nf)
    qdd = np.empty(n)
    for s in range(t.size):
        free_accelerations(kern, free, driven, table, stiffness, damping, rest, t[s], piece[s], y[s, :nf],
                           y[s, nf:], acc, ws)
        q, qd, motion, M, F = ws[1][0], ws[1][1], ws[2], ws[3], ws[4]
        C1, C2 = ws[0][2][0], ws[0][2][1]
        for j in range(nd):
            qdd[driven[j]] = motion[2, j]
        for j in range(nf):
            qdd[free[j]] = acc[j]
        for i in range(n):
            v = F[i]
            for j in range(n):
                v += M[i, j] * qdd[j]
            Q_out[s, i] = v
            q_out[s, i], qd_out[s, i], qdd_out[s, i] = q[i], qd[i], qdd[i]
        for m in range(loads.size):
            i = loads[m]
            for c in range(3):
                f, tq = C1[i, c, n], C2[i, c, n]
                for j in range(n):
                    f += C1[i, c, j] * qdd[j]
                    tq += C2[i, c, j] * qdd[j]
                force_out[s, m, c], torque_out[s, m, c] = f, tq


@njit(cache=True)
def parent_count(kern):
    """Number of bodies n of a kernel model tuple."""
    return kern[0].size


@njit(cache=True)
def _etdrk4_piece(kern, free, driven, table, stiffness, damping, rest, A_v, V, Vinv_v, M0,
                  t0, h, steps, w0, E, E2, Q, f1, f2, f3, max_deflection, max_mass_change,
                  W, Nstore):
    """ETDRK4 over `steps` equal steps from t0; fills W (steps+1, 2nf) and N (steps+1, 2nf).

    Returns 0 on success, 1 if a deflection or mass-matrix check failed (index in W stops).
    """
    piece = t0 + 0.5 * h * steps
    m = w0.size
    W[0] = w0
    Na = np.empty(m, dtype=np.complex128)
    Nb = np.empty(m, dtype=np.complex128)
    Nc = np.empty(m, dtype=np.complex128)
    Nw = np.empty(m, dtype=np.complex128)
    M0norm = np.abs(M0).max()
    ws = make_stage_workspace(parent_count(kern), free.size, driven.size)
    w = w0.copy()
    for s in range(steps):
        t = t0 + s * h
        dmax, Mff = _remainder(kern, free, driven, table, stiffness, damping, rest, A_v, V, Vinv_v, t, piece, w, Nw, ws)
        if dmax > max_deflection or np.abs(Mff - M0).max() > max_mass_change * M0norm:
            return 1, s
        Nstore[s] = Nw
        a = E2 * w + Q * Nw
        _remainder(kern, free, driven, table, stiffness, damping, rest, A_v, V, Vinv_v, t + 0.5 * h, piece, a, Na, ws)
        b = E2 * w + Q * Na
        _remainder(kern, free, driven, table, stiffness, damping, rest, A_v, V, Vinv_v, t + 0.5 * h, piece, b, Nb, ws)
        c = E2 * a + Q * (2.0 * Nb - Nw)
        _remainder(kern, free, driven, table, stiffness, damping, rest, A_v, V, Vinv_v, t + h, piece, c, Nc, ws)
        w = E * w + f1 * Nw + 2.0 * f2 * (Na + Nb) + f3 * Nc
        W[s + 1] = w
    _remainder(kern, free, driven, table, stiffness, damping, rest, A_v, V, Vinv_v, t0 + steps * h, piece, w, Nw, ws)
    Nstore[steps] = Nw
    return 0, steps


def phi_coefficients(lam: np.ndarray, h: float, points: int = 32):
    """ETDRK4 coefficients (E, E2, Q, f1, f2, f3), each (m,) complex, for modal rates `lam`.

    Contour integrals over a circle of radius 1 around each h·λ avoid the cancellation of
    the φ-functions for small |h·λ| (Kassam & Trefethen 2005).
    """
    z = h * lam[:, None] + np.exp(2j * np.pi * (np.arange(points) + 0.5) / points)[None, :]
    ez, ez2 = np.exp(z), np.exp(z / 2)
    Q = h * np.mean((ez2 - 1.0) / z, axis=1)
    f1 = h * np.mean((-4.0 - z + ez * (4.0 - 3.0 * z + z * z)) / z**3, axis=1)
    f2 = h * np.mean((2.0 + z + ez * (z - 2.0)) / z**3, axis=1)
    f3 = h * np.mean((-4.0 - 3.0 * z - z * z + ez * (4.0 - z)) / z**3, axis=1)
    return np.exp(h * lam), np.exp(0.5 * h * lam), Q, f1, f2, f3


def phi_functions(z: np.ndarray, count: int) -> list[np.ndarray]:
    """φ1..φ_count of z (any shape), φ_p(z) = Σ_k z^k/(k + p)!: closed forms, and the series
    where |z| < 0.2 (the closed forms cancel there)."""
    small = np.abs(z) < 0.2
    zs = np.where(small, 1.0, z)
    out, closed, term = [], np.exp(zs), np.ones_like(zs)
    for p in range(1, count + 1):
        closed = (closed - term) / zs  # φ_p = (φ_{p-1} - 1/(p-1)!)/z, φ_0 = e^z
        term = np.full_like(zs, 1.0 / math.factorial(p))
        series = sum(z**k / math.factorial(k + p) for k in range(8))
        out.append(np.where(small, series, closed))
    return out


def step_of(t: np.ndarray, t0: float, h: float, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """(step index k (M,), time into the step τ (M, 1)) of times t (M,) on a uniform grid."""
    k = np.clip(np.floor((t - t0) / h).astype(int), 0, steps - 1)
    return k, (t - (t0 + k * h))[:, None]


@dataclass(frozen=True, eq=False)
class ModalSetup:
    """What the modal integrator precomputes for a partitioned system.

    Attributes:
      M0: (nf, nf) beam mass matrix at the initial state.  lam: (2nf,) eigenvalues of A.
      V, Vinv: (2nf, 2nf) its eigenvectors and their inverse.  A_v: (nf, 2nf) lower rows of A.
      table: (k, P, D + 2) compiled drives (:func:`drive_table`).
    """

    M0: np.ndarray
    lam: np.ndarray
    V: np.ndarray
    Vinv: np.ndarray
    A_v: np.ndarray
    table: np.ndarray


def modal_setup(system, q_free0: np.ndarray, *, max_condition: float = 1e8) -> ModalSetup:
    """Modal split of `system` (a PartitionedSystem) about its initial free state."""
    table = drive_table(system.drives)
    model, f = system.model, system.free
    nf = f.size
    acc = np.empty(nf)
    km = kernel_model(model)
    ws = make_stage_workspace(model.n, nf, system.driven.size)
    M0 = free_accelerations(km.arrays(), f, system.driven, table, km.stiffness, km.damping, km.rest,
                            0.0, 0.0, q_free0, np.zeros(nf), acc, ws).copy()
    M0inv = np.linalg.inv(M0)
    A_v = np.hstack([-M0inv * km.stiffness[f], -M0inv * km.damping[f]])
    A = np.vstack([np.hstack([np.zeros((nf, nf)), np.eye(nf)]), A_v])
    lam, V = np.linalg.eig(A)
    cond = np.linalg.cond(V)
    if not np.isfinite(cond) or cond > max_condition:
        raise ModalUnsupported(f"the linear part's eigenbasis is ill-conditioned (cond {cond:.2g} > {max_condition:.0e})")
    return ModalSetup(M0, lam.astype(np.complex128), V.astype(np.complex128), np.linalg.inv(V).astype(np.complex128),
                      A_v, table)


@dataclass(frozen=True, eq=False)
class ModalPiece:
    """Dense solution over one smooth piece [t0, t0 + steps·h]: callable t (m,) -> y (2nf, m).

    Within step k: the linear part exactly, the remainder linear between its values at the
    step's ends (w = e^{λτ} w_k + τ φ1 N_k + τ² φ2 (N_{k+1} - N_k)/h), plus (τ/h)² times
    that formula's O(h³) miss of the ETDRK4 value at the step's end, so the dense solution
    passes through every step value and is continuous across steps and pieces.
    """

    t0: float
    h: float
    lam: np.ndarray
    V: np.ndarray
    W: np.ndarray
    N: np.ndarray

    def __call__(self, t) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        k, tau = step_of(t, self.t0, self.h, self.W.shape[0] - 1)
        w = self._interpolant(k, tau)
        miss = self.W[k + 1] - self._interpolant(k, np.full_like(tau, self.h))
        return (self.V @ (w + (tau / self.h) ** 2 * miss).T).real

    def _interpolant(self, k: np.ndarray, tau: np.ndarray) -> np.ndarray:
        z = self.lam[None, :] * tau
        phi1, phi2 = phi_functions(z, 2)
        slope = (self.N[k + 1] - self.N[k]) / self.h
        return np.exp(z) * self.W[k] + tau * phi1 * self.N[k] + tau**2 * phi2 * slope


@dataclass(frozen=True, eq=False)
class LinearResponse:
    """Exact solution of the system linearised about an equilibrium z_eq, from t0.

    y(t) = z_eq + Re(V diag(exp(λ (t - t0))) c), callable t (m,) -> y (2nf, m).
    """

    t0: float
    z_eq: np.ndarray
    lam: np.ndarray
    V: np.ndarray
    c: np.ndarray

    def __call__(self, t) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        return self.z_eq[:, None] + (self.V @ (np.exp(np.outer(self.lam, t - self.t0)) * self.c[:, None])).real

    def deflection_bound(self) -> float:
        """rad, an upper bound of |q_f(t) - q_eq| for all t ≥ t0: Σ_k |V_ik c_k| (decaying modes)."""
        nf = self.z_eq.size // 2
        return float(np.abs(self.V[:nf] * self.c[None, :]).sum(axis=1).max())


def integrate_piece(system, setup: ModalSetup, t0: float, t1: float, z0: np.ndarray, max_step: float, *,
                    max_deflection: float = MAX_DEFLECTION, max_mass_change: float = MAX_MASS_CHANGE):
    """ETDRK4 over one smooth piece; returns (ModalPiece, z(t1) (2nf,), evaluations)."""
    steps = max(1, math.ceil((t1 - t0) / max_step - 1e-9))
    h = (t1 - t0) / steps
    coeffs = phi_coefficients(setup.lam, h)
    km = kernel_model(system.model)
    m = setup.lam.size
    nf = m // 2
    W = np.empty((steps + 1, m), dtype=np.complex128)
    N = np.empty((steps + 1, m), dtype=np.complex128)
    w0 = setup.Vinv @ z0.astype(np.complex128)
    status, done = _etdrk4_piece(km.arrays(), system.free, system.driven, setup.table, km.stiffness, km.damping,
                                 km.rest, setup.A_v, setup.V, np.ascontiguousarray(setup.Vinv[:, nf:]), setup.M0,
                                 float(t0), float(h), steps, w0, *coeffs, max_deflection, max_mass_change, W, N)
    if status != 0:
        raise ModalUnsupported(
            f"at t = {t0 + done * h:.6g} s the deflection exceeds {max_deflection} rad or the mass matrix "
            f"changed by more than {max_mass_change:.0%} from M0"
        )
    piece = ModalPiece(float(t0), float(h), setup.lam, setup.V, W, N)
    return piece, (setup.V @ W[-1]).real, 4 * steps + 1


def linear_response(linear, z_eq: np.ndarray, t0: float, z0: np.ndarray) -> LinearResponse:
    """Exact linear solution from state z0 at t0 about equilibrium z_eq (both (2nf,))."""
    nf = linear.M.shape[0]
    Minv = np.linalg.inv(linear.M)
    A = np.block([[np.zeros((nf, nf)), np.eye(nf)], [-Minv @ linear.K, -Minv @ linear.C]])
    lam, V = np.linalg.eig(A)
    c = np.linalg.solve(V, (z0 - z_eq).astype(np.complex128))
    return LinearResponse(float(t0), z_eq, lam, V, c)
