"""The free force's exact Jacobians by the complex step: the linearisation's K and C, Newton's Jacobian.

The free joints' force with every acceleration zero, Q_f - F_f (:func:`rfemb.dynamics._partitioned.free_force`),
has the Jacobians

    K = -∂(Q_f - F_f)/∂q_f = k + ∂F_f/∂q_f,   C = -∂(Q_f - F_f)/∂q'_f = c + ∂F_f/∂q'_f,

with k, c the spring-dampers' diagonal. The compiled M + F pass is dtype-generic (arithmetic, cos and sin), so
F(q + i·h·e_j) = F(q) + i·h·∂F/∂q_j + O(h²) with no subtraction: column j of ∂F/∂q_f is Im F / h to round-off
for any h small enough (Squire & Trapp 1998), where central differences lose half the digits. Only F is needed,
so each evaluation is the RNEA alone (:func:`_bias`: the forward pass of :mod:`rfemb.dynamics._compiled`, then the
subtree loads summed leaves first), O(n) without the mass matrix's O(n d) CRBA; one compiled call does all 2·nf
complex evaluations.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from rfemb.dynamics._compiled import _FA, _FL, _forward_pass, _get3, _motion_times, _parent, kernel_model
from rfemb.dynamics._partitioned import PartitionedSystem

__all__ = ["force_jacobians"]

STEP = 1e-30
"""Imaginary step h of the complex-step derivative (far below any coordinate's round-off: its own error is O(h²))."""


@njit(cache=True, inline="always")
def _bias(body, q, qd, F, B):
    """F (n,) of Eq. 6 at (q, q') (gravity included), without M: the RNEA's forward pass, then F_i = S_i · (i's
    subtree load), the loads summed into their predecessors leaves first (moments about the base origin: no shift);
    B the (n + 1, 49) scratch of :class:`rfemb.dynamics._compiled.KernelWorkspace`."""
    _forward_pass(body, q, qd, B)
    for i in range(F.size - 1, -1, -1):
        f0, f1, f2 = _get3(B, i, _FA)
        f3, f4, f5 = _get3(B, i, _FL)
        F[i] = _motion_times(B, i, f0, f1, f2, f3, f4, f5)
        p = _parent(body, i)
        if p >= 0:
            for c in range(_FA, _FL + 3):
                B[p, c] += B[i, c]


@njit(cache=True)
def _bias_jacobians(body, q, qd, free, rates, K, C, bodies):
    """Fill K (nf, nf) with ∂F_f/∂q_f and, when `rates`, C (nf, nf) with ∂F_f/∂q'_f at (q, q') (n,) by the complex
    step :data:`STEP`; `bodies` (n + 1, 49) complex scratch (:class:`rfemb.dynamics._compiled.KernelWorkspace`)."""
    nf = free.size
    qc, vc = q.astype(np.complex128), qd.astype(np.complex128)
    F = np.empty(q.size, np.complex128)
    for j in range(nf):
        i = free[j]
        qc[i] += 1j * STEP
        _bias(body, qc, vc, F, bodies)
        qc[i] = q[i]
        for a in range(nf):
            K[a, j] = F[free[a]].imag / STEP
        if rates:
            vc[i] += 1j * STEP
            _bias(body, qc, vc, F, bodies)
            vc[i] = qd[i]
            for a in range(nf):
                C[a, j] = F[free[a]].imag / STEP


def force_jacobians(system: PartitionedSystem, t: float, q_f, qd_f=None, *, rates: bool = True):
    """(K, C) (nf, nf) of the free force at the driven pose and speed of time t and the free state (q_f, q'_f).

    Args:
      system: the partitioned system.
      t: s, the time whose driven pose and speed are used (their acceleration plays no part).
      q_f: (nf,) free coordinates, rad (m).
      qd_f: (nf,) free rates, rad/s (m/s); default zero.
      rates: whether to compute C (else it is None): the equilibrium's Newton needs K alone.

    Returns: K in N·m/rad (N/m), C in N·m·s/rad (N·s/m) or None.
    """
    nf = system.free.size
    q, qd, _ = system.full_state(t, q_f, np.zeros(nf) if qd_f is None else qd_f, t + 1e-12)
    km = kernel_model(system.model)
    f = system.free
    K, C = np.empty((nf, nf)), np.empty((nf, nf) if rates else (0, 0))
    _bias_jacobians(km.arrays().body, q, qd, f, rates, K, C, np.empty(km.bodies.shape, np.complex128))
    K[np.diag_indices(nf)] += system.model.stiffness[f]
    if not rates:
        return K, None
    C[np.diag_indices(nf)] += system.model.damping[f]
    return K, C
