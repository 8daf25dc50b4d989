"""Structure-exploiting integrator for RFE beams: exponential integration in modal coordinates.

The free (SDE) dynamics M_ff(q) q''_f = -K q_f - C q'_f - F_f - M_fd q''_d are split
exactly into a constant linear part and a remainder (:mod:`rfemb.integrate._remainder`),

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
piece table, :func:`rfemb.integrate._free_dynamics.drive_table`); A is diagonalisable with a well-conditioned
eigenbasis; during the motion the deflections stay small
(|q_f| ≤ `max_deflection`) and the mass matrix close to M0 (relative change ≤
`max_mass_change`); after the stop the residual deflection is small enough for the
linearisation (≤ `max_linear_deflection`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit

from rfemb.integrate._errors import ModalUnsupported
from rfemb.integrate._etd import phi_functions, step_of, uniform_grid
from rfemb.integrate._remainder import ModalSetup, make_remainder_workspace, remainder
from rfemb.integrate._stepper import PieceCounts

__all__ = [
    "integrate_piece",
    "phi_coefficients",
    "Etdrk4Coefficients",
    "LinearResponse",
    "ModalPiece",
    "linear_response",
]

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


class Etdrk4Coefficients(NamedTuple):
    """ETDRK4's coefficients for one step h (Cox & Matthews 2002), each (m,) complex.

    Attributes:
      E: exp(hλ).
      E2: exp(hλ/2).
      Q: s, the half-step weight of the remainder.
      f1, f2, f3: s, the full step's weights of the stage remainders.
    """

    E: np.ndarray
    E2: np.ndarray
    Q: np.ndarray
    f1: np.ndarray
    f2: np.ndarray
    f3: np.ndarray


class StepChecks(NamedTuple):
    """What ETDRK4 checks at every step.

    Attributes:
      M0: (nf, nf) the free mass matrix of the split.
      max_deflection: rad, largest |q_f|.
      max_mass_change: largest max|M_ff - M0| relative to max|M0|.
    """

    M0: np.ndarray
    max_deflection: float
    max_mass_change: float


@njit(cache=True)
def _etdrk4_piece(split, grid, w0, coeffs, checks, W, N):
    """ETDRK4 over a :class:`rfemb.integrate._etd.UniformGrid`; fills W and N (steps + 1, m) complex.

    Args:
      split: the :class:`rfemb.integrate._remainder.ModalSplit`.
      grid: the steps.
      w0: (m,) complex modal state at grid.t0.
      coeffs: :class:`Etdrk4Coefficients` of grid.h.
      checks: :class:`StepChecks`.
      W: (steps + 1, m) output, the modal states.
      N: (steps + 1, m) output, the remainders at those states.

    Returns (0, steps) on success, (1, s) if a check failed at step s (W valid up to row s).
    """
    t0, h, steps = grid
    E, E2, Q, f1, f2, f3 = coeffs
    piece = t0 + 0.5 * h * steps
    m = w0.size
    W[0] = w0
    Na = np.empty(m, dtype=np.complex128)
    Nb = np.empty(m, dtype=np.complex128)
    Nc = np.empty(m, dtype=np.complex128)
    Nw = np.empty(m, dtype=np.complex128)
    M0norm = np.abs(checks.M0).max()
    ws = make_remainder_workspace(split)
    w = w0.copy()
    for s in range(steps):
        t = t0 + s * h
        dmax, Mff = remainder(split, t, piece, w, Nw, ws)
        if dmax > checks.max_deflection or np.abs(Mff - checks.M0).max() > checks.max_mass_change * M0norm:
            return 1, s
        N[s] = Nw
        a = E2 * w + Q * Nw
        remainder(split, t + 0.5 * h, piece, a, Na, ws)
        b = E2 * w + Q * Na
        remainder(split, t + 0.5 * h, piece, b, Nb, ws)
        c = E2 * a + Q * (2.0 * Nb - Nw)
        remainder(split, t + h, piece, c, Nc, ws)
        w = E * w + f1 * Nw + 2.0 * f2 * (Na + Nb) + f3 * Nc
        W[s + 1] = w
    remainder(split, t0 + steps * h, piece, w, Nw, ws)
    N[steps] = Nw
    return 0, steps


def phi_coefficients(lam: np.ndarray, h: float, points: int = 32) -> Etdrk4Coefficients:
    """ETDRK4 coefficients of one step.

    Contour integrals over a circle of radius 1 around each h·λ avoid the cancellation of
    the φ-functions for small |h·λ| (Kassam & Trefethen 2005).

    Args:
      lam: (m,) complex modal rates, 1/s.
      h: s, step.
      points: quadrature points on each circle.
    """
    z = h * lam[:, None] + np.exp(2j * np.pi * (np.arange(points) + 0.5) / points)[None, :]
    ez, ez2 = np.exp(z), np.exp(z / 2)
    Q = h * np.mean((ez2 - 1.0) / z, axis=1)
    f1 = h * np.mean((-4.0 - z + ez * (4.0 - 3.0 * z + z * z)) / z**3, axis=1)
    f2 = h * np.mean((2.0 + z + ez * (z - 2.0)) / z**3, axis=1)
    f3 = h * np.mean((-4.0 - 3.0 * z - z * z + ez * (4.0 - z)) / z**3, axis=1)
    return Etdrk4Coefficients(np.exp(h * lam), np.exp(0.5 * h * lam), Q, f1, f2, f3)


@dataclass(frozen=True, eq=False)
class ModalPiece:
    """Dense solution over one smooth piece [t0, t1], t1 = t0 + steps·h: callable t (M,) -> y (2nf, M).

    Within step k: the linear part exactly, the remainder linear between its values at the
    step's ends (w = e^{λτ} w_k + τ φ1 N_k + τ² φ2 (N_{k+1} - N_k)/h), plus (τ/h)² times
    that formula's O(h³) miss of the ETDRK4 value at the step's end, so the dense solution
    passes through every step value and is continuous across steps and pieces.

    Attributes:
      t0, t1: s, the piece.
      h: s, the step.
      lam: (m,) complex modal rates, 1/s.
      V: (m, m) complex eigenvectors.
      W: (steps + 1, m) complex modal states at the steps.
      N: (steps + 1, m) complex remainders there.
    """

    t0: float
    t1: float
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

    y(t) = z_eq + Re(V diag(exp(λ (t - t0))) c), callable t (M,) -> y (2nf, M).

    Attributes:
      t0: s, start.
      z_eq: (2nf,) the equilibrium (q_f, 0).
      lam: (2nf,) complex modal rates of the linearisation, 1/s.
      V: (2nf, 2nf) complex eigenvectors.
      c: (2nf,) complex modal amplitudes at t0.
      t1: s, end of validity: the solution is exact for every t ≥ t0 (default +inf).
    """

    t0: float
    z_eq: np.ndarray
    lam: np.ndarray
    V: np.ndarray
    c: np.ndarray
    t1: float = math.inf

    def __call__(self, t) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        return self.z_eq[:, None] + (self.V @ (np.exp(np.outer(self.lam, t - self.t0)) * self.c[:, None])).real

    def deflection_bound(self) -> float:
        """rad, an upper bound of |q_f(t) - q_eq| for all t ≥ t0: Σ_k |V_ik c_k| (decaying modes)."""
        nf = self.z_eq.size // 2
        return float(np.abs(self.V[:nf] * self.c[None, :]).sum(axis=1).max())


def integrate_piece(
    system,
    setup: ModalSetup,
    t0: float,
    t1: float,
    z0: np.ndarray,
    max_step: float,
    *,
    max_deflection: float = MAX_DEFLECTION,
    max_mass_change: float = MAX_MASS_CHANGE,
):
    """ETDRK4 over one smooth piece (a :class:`rfemb.integrate._stepper.PieceIntegrator`).

    Args:
      system: the :class:`rfemb.dynamics.PartitionedSystem`.
      setup: its :class:`rfemb.integrate._remainder.ModalSetup`.
      t0, t1: s, the piece (no drive breakpoint inside).
      z0: (2nf,) free state (q_f, q'_f) at t0.
      max_step: s, largest step (:func:`rfemb.integrate._etd.uniform_grid`).
      max_deflection: rad, largest |q_f| accepted.
      max_mass_change: largest relative change of M_ff from M0 accepted.

    Returns:
      (ModalPiece, z(t1) (2nf,), PieceCounts).

    Raises:
      ModalUnsupported: a check failed (its time and state attached).
    """
    grid = uniform_grid(t0, t1, max_step)
    W = np.empty((grid.steps + 1, setup.lam.size), dtype=np.complex128)
    N = np.empty_like(W)
    checks = StepChecks(setup.M0, max_deflection, max_mass_change)
    status, done = _etdrk4_piece(
        setup.split(system),
        grid,
        setup.Vinv @ z0.astype(np.complex128),
        phi_coefficients(setup.lam, grid.h),
        checks,
        W,
        N,
    )
    if status != 0:
        t_fail = grid.t0 + done * grid.h
        raise ModalUnsupported(
            f"at t = {t_fail:.6g} s the deflection exceeds {max_deflection} rad or the mass matrix "
            f"changed by more than {max_mass_change:.0%} from M0",
            t_fail,
            (setup.V @ W[done]).real,
        )
    piece = ModalPiece(grid.t0, float(t1), grid.h, setup.lam, setup.V, W, N)
    return piece, (setup.V @ W[-1]).real, PieceCounts(4 * grid.steps + 1, grid.steps)


def linear_response(linear, z_eq: np.ndarray, t0: float, z0: np.ndarray) -> LinearResponse:
    """Exact linear solution about an equilibrium.

    Args:
      linear: the linearisation (:func:`rfemb.dynamics.linearize`): M, K, C (nf, nf).
      z_eq: (2nf,) the equilibrium (q_f, 0).
      t0: s, start.
      z0: (2nf,) free state at t0.
    """
    nf = linear.M.shape[0]
    Minv = np.linalg.inv(linear.M)
    A = np.block([[np.zeros((nf, nf)), np.eye(nf)], [-Minv @ linear.K, -Minv @ linear.C]])
    lam, V = np.linalg.eig(A)
    c = np.linalg.solve(V, (z0 - z_eq).astype(np.complex128))
    return LinearResponse(float(t0), z_eq, lam, V, c)
