"""The free subsystem linearised about its equilibrium (DESIGN §4).

About an equilibrium of the free joints (q'_f = 0, the driven joints at their pose and
speed at time t, zero driven acceleration) the free dynamics linearise to

    M δq'' + C δq' + K δq = 0,   K = -∂(Q_f - F_f)/∂q_f,   C = -∂(Q_f - F_f)/∂q'_f,

so K holds the SDE springs plus gravity's (and, for a moving robot, centrifugal)
stiffness, C the SDE dampers plus gyroscopic terms. The modal integrator's exact linear
tail (:mod:`rfemb.integrate`) and the natural modes (:mod:`rfemb.analysis`) start here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rfemb.dynamics._partitioned import (
    PartitionedSystem,
    _mass_matrix_and_bias,
    initial_equilibrium,
    per_pose,
)

__all__ = ["LinearModel", "linearize"]


@dataclass(frozen=True, eq=False)
class LinearModel:
    """Free subsystem linearised at time t; nf free coordinates.

    Attributes:
      t: s.  q: (n,) full equilibrium configuration.  free: (nf,) free joint indices.
      M, C, K: (nf, nf) kg·m², N·m·s/rad, N·m/rad.
      driven: (k,) driven joint indices.  M_fd: (nf, k) the mass matrix's coupling block,
        through which the driven accelerations force the free joints.
    """

    t: float
    q: np.ndarray
    free: np.ndarray
    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    driven: np.ndarray | None = None
    M_fd: np.ndarray | None = None


@per_pose
def linearize(system: PartitionedSystem, t: float) -> LinearModel:
    """Linearise the free dynamics about their equilibrium at time t (K and C exact: the complex step of
    :func:`rfemb.dynamics._tangent.force_jacobians`).

    Cached per model and driven pose and speed (:func:`rfemb.dynamics._partitioned.per_pose`).

    Args:
      t: s, the time whose driven pose and speed are used.
    """
    from rfemb.dynamics._tangent import force_jacobians  # compiled: imported on first use

    nf = system.free.size
    q_f = initial_equilibrium(system, t)
    f = system.free
    K, C = force_jacobians(system, t, q_f)
    q, qd, _ = system.full_state(t, q_f, np.zeros(nf), t + 1e-12)
    M, _ = _mass_matrix_and_bias(system.model, q, qd)
    d = system.driven
    return LinearModel(float(t), q, f.copy(), M[np.ix_(f, f)], C, K, d.copy(), M[np.ix_(f, d)])
