"""General stiff method: Radau IIA (order 5, L-stable) in the modal coordinates of the linear part.

The same exact split as :mod:`rfemb.integrate._modal`, w' = Λ w + g(t, w) with Λ the eigenvalues of
the constant linear SDE part and g its remainder in modal coordinates, is integrated with
the three-stage Radau IIA collocation method. The Newton matrix is taken from the linear
part alone, I - hλA per mode, so it is diagonal in the modes and factorised once per step
size (3x3 per mode); the stage equations are then solved by the simplified iteration

    W⁽ᵏ⁺¹⁾ = (I - hλA)⁻¹ (w_n 1 + h A g(W⁽ᵏ⁾)),

which converges fast because g is small next to the stiff part. Unlike the modal
integrator it makes no assumption after the stop (it integrates every piece) and needs
no small-deflection linearisation: it is the general reference for any tree. The
iteration's failure to converge (strong nonlinearity) is reported, and the caller then
falls back to SciPy's adaptive Radau.

Step rule (documented instead of an error estimate): the largest h ≤ `max_step` that
divides each smooth piece evenly. Dense output is exponential: within a step the
remainder is the quadratic through its three stage values and the linear part is exact.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from rfemb.integrate import _modal as modal
from rfemb.dynamics._compiled import kernel_model

__all__ = ["RADAU_A", "RADAU_C", "RadauPiece", "integrate_piece"]

_S6 = math.sqrt(6.0)
RADAU_C = np.array([(4.0 - _S6) / 10.0, (4.0 + _S6) / 10.0, 1.0])
"""Collocation nodes of Radau IIA-5."""
RADAU_A = np.array([
    [(88.0 - 7.0 * _S6) / 360.0, (296.0 - 169.0 * _S6) / 1800.0, (-2.0 + 3.0 * _S6) / 225.0],
    [(296.0 + 169.0 * _S6) / 1800.0, (88.0 + 7.0 * _S6) / 360.0, (-2.0 - 3.0 * _S6) / 225.0],
    [(16.0 - _S6) / 36.0, (16.0 + _S6) / 36.0, 1.0 / 9.0],
])
"""Butcher matrix of Radau IIA-5 (stiffly accurate: the last row is the weights)."""


@njit(cache=True)
def _radau_piece(kern, free, driven, table, stiffness, damping, rest, A_v, V, Vinv_v, t0, h, steps, w0,
                 P, PA, nodes, tol, max_iter, W, G):
    """Radau IIA-5 over `steps` equal steps; W (steps+1, m) states, G (steps, 3, m) stage remainders.

    Returns (status, steps done, remainder evaluations); status 1: the stage iteration did not converge.
    """
    piece = t0 + 0.5 * h * steps
    m = w0.size
    ws = modal.make_stage_workspace(modal.parent_count(kern), free.size, driven.size)
    stages = np.empty((3, m), dtype=np.complex128)
    g = np.empty((3, m), dtype=np.complex128)
    W[0] = w0
    w = w0.copy()
    modal._remainder(kern, free, driven, table, stiffness, damping, rest, A_v, V, Vinv_v, t0, piece, w, g[2], ws)
    evaluations = 1
    for s in range(steps):
        t = t0 + s * h
        g[0] = g[2]  # first guess: the remainder at the step start, on every stage
        g[1] = g[2]
        converged = False
        for it in range(max_iter):
            change, size = 0.0, 0.0
            for k in range(m):
                for i in range(3):
                    v = (P[k, i, 0] + P[k, i, 1] + P[k, i, 2]) * w[k]
                    for j in range(3):
                        v += PA[k, i, j] * g[j, k]
                    if it > 0:
                        change = max(change, abs(v - stages[i, k]))
                    size = max(size, abs(v))
                    stages[i, k] = v
            if it > 0 and change <= tol * (1.0 + size):
                converged = True
                break
            for j in range(3):
                modal._remainder(kern, free, driven, table, stiffness, damping, rest, A_v, V, Vinv_v,
                                 t + nodes[j] * h, piece, stages[j], g[j], ws)
            evaluations += 3
        if not converged:
            return 1, s, evaluations
        G[s] = g
        w = stages[2].copy()
        W[s + 1] = w
    return 0, steps, evaluations


def _step_matrices(lam: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """P = (I - hλA)⁻¹ and P·hA per mode, each (m, 3, 3) complex."""
    eye = np.eye(3)
    P = np.linalg.inv(eye[None] - h * lam[:, None, None] * RADAU_A[None])
    return P, P @ (h * RADAU_A)


@dataclass(frozen=True, eq=False)
class RadauPiece:
    """Dense solution over one piece: callable t (M,) -> y (2nf, M).

    Within step k: w(t_k + τ) = e^{λτ} w_k + b0 τ φ1 + b1 τ² φ2 + 2 b2 τ³ φ3 (φ at λτ), with
    g(s) = b0 + b1 s + b2 s² the quadratic through the stage remainders.
    """

    t0: float
    h: float
    lam: np.ndarray
    V: np.ndarray
    W: np.ndarray
    G: np.ndarray

    def __call__(self, t) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        k, tau = modal.step_of(t, self.t0, self.h, self.G.shape[0])
        nodes = RADAU_C * self.h
        vander = np.vander(nodes, 3, increasing=True)  # g(node_i) = Σ_p b_p node_i^p
        b = np.einsum("pi,kim->kpm", np.linalg.inv(vander), self.G)  # (steps, 3, m)
        z = self.lam[None, :] * tau
        phi1, phi2, phi3 = modal.phi_functions(z, 3)
        bk = b[k]
        w = np.exp(z) * self.W[k] + bk[:, 0] * tau * phi1 + bk[:, 1] * tau**2 * phi2 + 2 * bk[:, 2] * tau**3 * phi3
        return (self.V @ w.T).real


def integrate_piece(system, setup: modal.ModalSetup, t0: float, t1: float, z0: np.ndarray, max_step: float, *,
                    tol: float = 1e-12, max_iter: int = 12):
    """Radau IIA-5 over one smooth piece; returns (RadauPiece, z(t1) (2nf,), evaluations)."""
    steps = max(1, math.ceil((t1 - t0) / max_step - 1e-9))
    h = (t1 - t0) / steps
    P, PA = _step_matrices(setup.lam, h)
    km = kernel_model(system.model)
    m = setup.lam.size
    nf = m // 2
    W = np.empty((steps + 1, m), dtype=np.complex128)
    G = np.empty((steps, 3, m), dtype=np.complex128)
    status, done, evaluations = _radau_piece(km.arrays(), system.free, system.driven, setup.table, km.stiffness, km.damping,
                                km.rest, setup.A_v, setup.V, np.ascontiguousarray(setup.Vinv[:, nf:]), float(t0),
                                float(h), steps, setup.Vinv @ z0.astype(np.complex128), P, PA, RADAU_C, tol,
                                max_iter, W, G)
    if status != 0:
        raise modal.ModalUnsupported(
            f"Radau stage iteration did not converge at t = {t0 + done * h:.6g} s (nonlinearity too strong "
            "for the linear part's Jacobian)"
        )
    return RadauPiece(float(t0), float(h), setup.lam, setup.V, W, G), (setup.V @ W[-1]).real, evaluations
