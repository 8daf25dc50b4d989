"""Exponential Adams weights on non-uniform steps: the predictor and corrector of :mod:`rfemb.integrate._modal`.

For w' = λ w + N(t) over a step [t, t + h] the variation-of-constants formula is exact,

    w(t + h) = e^{hλ} w(t) + ∫₀ʰ e^{(h - s)λ} N(t + s) ds,

and an exponential Adams method replaces N by the polynomial p through stored values at earlier times
(Hochbruck & Ostermann, "Exponential integrators", Acta Numerica 2010, §2.5; Calvo & Palencia 2006). With the
nodes x_j = (t_j - t)/h in units of the step and p = Σ_j ℓ_j(s/h) N_j (ℓ_j the Lagrange basis over the nodes),

    ∫₀ʰ e^{(h - s)λ} (s/h)^i ds = h i! φ_{i+1}(hλ),   φ_p(z) = Σ_k z^k/(k + p)!,

so each value's weight is Σ_i a_ji h i! φ_{i+1}(hλ), a_ji the coefficients of ℓ_j in powers of s/h: one small
expansion per step for all modes (the nodes do not depend on the mode), then one exponential and the φ-functions
per mode. The predictor takes the :data:`HISTORY` values at the current and the previous times (degree 4: local
error O(h⁶)); the corrector adds the value at the predicted state at t + h (node 1, degree 5). As λ → 0 they are
the classical fifth-order Adams-Bashforth and sixth-order Adams-Moulton weights.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["HISTORY", "adams_coefficients", "adams_workspace", "phi_moments"]

HISTORY = 5
"""Remainder values the predictor interpolates: the current one and four before it."""


SERIES_TERMS = 24
"""Terms of φ_n's series where |z| < 2 (the next term is below 2²⁴/30! ≈ 6e-26 of the sum)."""
_RECIPROCALS = 1.0 / np.arange(1.0, SERIES_TERMS + HISTORY + 3)
"""1/j for j = 1, 2, ...: the series' factors (a product, not a division, per term)."""


@njit(cache=True)
def phi_moments(z, h, g):
    """g (n,) complex: g_i = h i! φ_{i+1}(z) for i < n = g.size, the moments ∫₀ʰ e^{(h - s)λ} (s/h)^i ds at z = hλ.

    Where |z| < 2 the series of the highest, φ_n = Σ_k z^k/(k + n)! (:data:`SERIES_TERMS` terms), and downward
    φ_p = 1/p! + z φ_{p+1} (stable there: the error shrinks by |z|/(p + 1) < 1 a step); elsewhere the recurrence
    φ_{p+1} = (φ_p - 1/p!)/z upward from φ_0 = e^z, whose cancellation costs at most ~p!·eps/2^p relative.
    """
    n = g.size
    if abs(z) < 2.0:
        s = 0.0j
        for k in range(SERIES_TERMS - 1, -1, -1):  # Horner: n! φ_n = Σ_k z^k n!/(k + n)!
            s = s * z * _RECIPROCALS[k + n] + 1.0
        factorial = 1.0
        for p in range(2, n + 1):
            factorial *= p
        g[n - 1] = s / factorial
        for p in range(n - 1, 0, -1):
            factorial /= p + 1
            g[p - 1] = 1.0 / factorial + z * g[p]
    else:
        prev, inverse = np.exp(z), 1.0 / z
        factorial = 1.0
        for p in range(1, n + 1):
            prev = (prev - 1.0 / factorial) * inverse
            factorial *= p
            g[p - 1] = prev
    factorial = 1.0
    for i in range(n):
        if i > 0:
            factorial *= i
        g[i] *= h * factorial


@njit(cache=True)
def _basis(x, out):
    """ρ = max|x_j|, and out (n, n) with column j ℓ_j's coefficients in powers of s/(hρ): ℓ_j the Lagrange basis
    over the nodes x (n,) in units of h, expanded as Π_{l≠j} (y - y_l)/(y_j - y_l) in y = x/ρ (in that scaled
    variable the coefficients stay moderate for any step history)."""
    n = x.size
    rho = np.abs(x).max()
    for j in range(n):
        for i in range(n):
            out[i, j] = 0.0
        out[0, j] = 1.0
        degree, denominator = 0, 1.0
        for other in range(n):
            if other == j:
                continue
            y = x[other] / rho
            denominator *= x[j] / rho - y
            degree += 1
            for i in range(degree, 0, -1):  # multiply by (y' - y)
                out[i, j] = out[i - 1, j] - y * out[i, j]
            out[0, j] = -y * out[0, j]
        for i in range(n):
            out[i, j] /= denominator
    return rho


@njit(cache=True, inline="always")
def _weights(basis, rho, g, scaled, out, offset, k):
    """out[offset + j, k] = ∫₀ʰ e^{(h - s)λ} ℓ_j(s/h) ds from the moments g of :func:`phi_moments` and
    :func:`_basis`'s (coefficients, ρ); `scaled` (≥ n,) complex scratch for the moments of s/(hρ)."""
    n = basis.shape[0]
    factor = 1.0
    for i in range(n):
        scaled[i] = g[i] * factor
        factor /= rho
    for j in range(n):
        acc = 0.0j
        for i in range(n):
            acc += basis[i, j] * scaled[i]
        out[offset + j, k] = acc


@njit(cache=True)
def adams_workspace():
    """The scratch arrays of :func:`adams_coefficients`: (nodes with the step's end (HISTORY + 1,), the two bases'
    coefficients (HISTORY, HISTORY) and (HISTORY + 1, HISTORY + 1), the moments and the scaled moments (HISTORY + 1,)
    complex)."""
    return (
        np.empty(HISTORY + 1),
        np.empty((HISTORY, HISTORY)),
        np.empty((HISTORY + 1, HISTORY + 1)),
        np.empty(HISTORY + 1, dtype=np.complex128),
        np.empty(HISTORY + 1, dtype=np.complex128),
    )


@njit(cache=True)
def adams_coefficients(lam, mirror, h, nodes, P, C, ws):
    """The predictor's and corrector's weights of one step h (s) for the rates lam (m,).

    Args:
      lam: (m,) complex modal rates, 1/s.
      mirror: (m,) int64, for the other mode of a conjugate pair the kept one (its weights are the conjugates),
        else -1 (:class:`rfemb.integrate._remainder.ModalSplit`).
      h: s, the step.
      nodes: (HISTORY,) the history's times relative to the step's start in units of h (nodes[0] = 0, then the
        earlier ones, < 0).
      P: (HISTORY + 1, m) complex output: P[0] = e^{hλ}, P[1 + j] the predictor's weight of the value at nodes[j].
      C: (HISTORY + 1, m) complex output: C[0] the corrector's weight of the predicted value (at node 1),
        C[1 + j] its weight of the value at nodes[j].
      ws: :func:`adams_workspace`.
    """
    both, predictor, corrector, g, scaled = ws
    n = nodes.size
    both[0] = 1.0
    both[1:] = nodes
    rho_p = _basis(nodes, predictor)
    rho_c = _basis(both, corrector)
    for k in range(lam.size):
        if mirror[k] >= 0:
            continue
        z = h * lam[k]
        phi_moments(z, h, g)
        P[0, k] = np.exp(z)
        _weights(predictor, rho_p, g, scaled, P, 1, k)
        _weights(corrector, rho_c, g, scaled, C, 0, k)
    for k in range(lam.size):
        if mirror[k] >= 0:
            for r in range(n + 1):
                P[r, k] = P[r, mirror[k]].conjugate()
                C[r, k] = C[r, mirror[k]].conjugate()
