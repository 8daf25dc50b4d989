"""Linearised free subsystem and its natural modes (DESIGN §4, `rfemb modes`).

About an equilibrium of the free joints (q'_f = 0, the driven joints at their pose and
speed at time t, zero driven acceleration) the free dynamics linearise to

    M δq'' + C δq' + K δq = 0,   K = -∂(Q_f - F_f)/∂q_f,   C = -∂(Q_f - F_f)/∂q'_f,

so K holds the SDE springs plus gravity's (and, for a moving robot, centrifugal)
stiffness, C the SDE dampers plus gyroscopic terms.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import eig, eigh

from .compiled import fast_mass_matrix_and_bias
from .partitioned import PartitionedSystem, initial_equilibrium

__all__ = ["LinearModel", "Modes", "linearize", "natural_modes"]


@dataclass(frozen=True, eq=False)
class LinearModel:
    """Free subsystem linearised at time t; nf free coordinates.

    Attributes:
      t: s.  q: (n,) full equilibrium configuration.  free: (nf,) free joint indices.
      M, C, K: (nf, nf) kg·m², N·m·s/rad, N·m/rad.
    """

    t: float
    q: np.ndarray
    free: np.ndarray
    M: np.ndarray
    C: np.ndarray
    K: np.ndarray


@dataclass(frozen=True, eq=False)
class Modes:
    """Natural modes, ascending in frequency.

    Attributes:
      frequencies_hz: (nf,) undamped natural frequencies.  periods_s: (nf,) their inverses.
      damping_ratios: (nf,) from the damped eigenproblem (≥ 1: overdamped).
      shapes: (nf, nf) mass-normalised undamped mode shapes, one per column.
    """

    frequencies_hz: np.ndarray
    periods_s: np.ndarray
    damping_ratios: np.ndarray
    shapes: np.ndarray


def linearize(system: PartitionedSystem, t: float, *, step: float = 1e-7) -> LinearModel:
    """Linearise the free dynamics about their equilibrium at time t (central differences).

    Args:
      t: s, the time whose driven pose and speed are used.
      step: rad (rad/s), finite-difference step; the force is nearly linear in q_f, so
        central differences err by O(step²) relative.
    """
    nf = system.free.size
    q_f = initial_equilibrium(system, t)
    piece = t + 1e-12
    f = system.free

    def free_force(q_f, qd_f):
        q, qd, _ = system.full_state(t, q_f, qd_f, piece)
        _, F = fast_mass_matrix_and_bias(system.model, q, qd)
        return system.model.spring_damper_forces(q, qd)[f] - F[f]

    zero = np.zeros(nf)
    K = np.empty((nf, nf))
    C = np.empty((nf, nf))
    for j, e in enumerate(np.eye(nf) * step):
        K[:, j] = -(free_force(q_f + e, zero) - free_force(q_f - e, zero)) / (2 * step)
        C[:, j] = -(free_force(q_f, e) - free_force(q_f, -e)) / (2 * step)
    q, qd, _ = system.full_state(t, q_f, zero, piece)
    M, _ = fast_mass_matrix_and_bias(system.model, q, qd)
    return LinearModel(float(t), q, f.copy(), M[np.ix_(f, f)], C, K)


def natural_modes(linear: LinearModel) -> Modes:
    """Undamped frequencies (from K, M) and damping ratios (from the damped eigenproblem).

    Damped eigenvalues λ come in complex pairs (ω = |λ|, ζ = -Re λ/|λ|) or, for
    overdamped modes, in real pairs λ1, λ2 (ω = √(λ1 λ2), ζ = -(λ1 + λ2)/(2ω)); real
    ones are paired in order of magnitude. Both lists are sorted by ω and matched by rank.
    """
    K = 0.5 * (linear.K + linear.K.T)
    w2, shapes = eigh(K, linear.M)
    omega = np.sqrt(np.clip(w2, 0.0, None))
    nf = omega.size
    Minv = np.linalg.inv(linear.M)
    A = np.block([[np.zeros((nf, nf)), np.eye(nf)], [-Minv @ linear.K, -Minv @ linear.C]])
    lam = eig(A, right=False)
    scale = np.abs(lam).max()
    complex_ = lam[lam.imag > 1e-9 * scale]
    real = np.sort(lam[np.abs(lam.imag) <= 1e-9 * scale].real)[::-1]
    pairs = [(abs(z), -z.real / abs(z)) for z in complex_]
    for l1, l2 in zip(real[0::2], real[1::2]):
        w = np.sqrt(l1 * l2)
        pairs.append((w, -(l1 + l2) / (2 * w)))
    pairs.sort()
    zeta = np.array([z for _, z in pairs][:nf])
    freq = omega / (2 * np.pi)
    with np.errstate(divide="ignore"):
        periods = 1.0 / freq
    return Modes(freq, periods, zeta, shapes)
