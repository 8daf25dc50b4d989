"""Newton-Euler dynamics, kinetostatic elimination and projection (paper, Eqs. 4-6).

For every body B^k the Newton-Euler equations (Eq. 4) are written with the accelerations
of Eq. 3, so the inertial force and torque are affine in q'':

    m^k x''^k - f^{k,e}                = m^k A^{1,k} q'' + m^k x^{k,R} - f^{k,e}
    I^k omega'^k + omega^k x I^k omega^k - t^{k,e}
                                       = I^k A^{2,k} q'' + I^k omega^{k,R} + omega^k x I^k omega^k - t^{k,e}

The kinetostatic principle eliminates the successor interactions: the load that J^i
transmits to B^i balances the inertial and external loads of the whole subtree of B^i
(Eq. 5), the torque taken about the joint's location:

    f^i = C^{1,i} q'' + D^{1,i} + E^{1,i},    t^i = C^{2,i} q'' + D^{2,i} + E^{2,i}

C collects the q'' coefficients, D the velocity-dependent inertial effects, E the external
forces (gravity included). Projecting f^i on a^i and t^i on e^i (Eq. 6) gives

    M(q) q'' + F(q, q', f_e, t_e, t) = Q.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rfemb._errors import ModelError
from rfemb.dynamics._kinematics import Kinematics, _cross, _skew, kinematics
from rfemb.model import Model

__all__ = [
    "InteractionTables",
    "interaction_tables",
    "mass_matrix_and_bias",
    "inverse_dynamics",
    "joint_loads",
    "mechanical_energy",
]


@dataclass(frozen=True, eq=False)
class InteractionTables:
    """Tables of Eq. 5 for every joint; n coordinates.

    Attributes:
      C1, C2: (n, 3, n) q''-coefficients of the joint force (N per unit q'') and torque.
      D1, D2: (n, 3) velocity-dependent inertial parts, N and N·m.
      E1, E2: (n, 3) parts due to external forces and gravity, N and N·m.
      Torques are about the joint's location (the origin of B^i), all in the base frame.
    """

    C1: np.ndarray
    C2: np.ndarray
    D1: np.ndarray
    D2: np.ndarray
    E1: np.ndarray
    E2: np.ndarray


def _external(model: Model, f_ext, t_ext) -> tuple[np.ndarray, np.ndarray]:
    """External force (gravity added) and torque on every body, each (n, 3), base frame."""
    f = model.mass[:, None] * model.gravity[None, :]
    t = np.zeros((model.n, 3))
    for name, value, total in (("f_ext", f_ext, f), ("t_ext", t_ext, t)):
        if value is not None:
            v = np.asarray(value, dtype=float)
            if v.shape != (model.n, 3) or not np.isfinite(v).all():
                raise ModelError(f"`{name}` must be a finite array of shape ({model.n}, 3), got shape {v.shape}")
            total += v
    return f, t


def interaction_tables(model: Model, kin: Kinematics, f_ext=None, t_ext=None) -> InteractionTables:
    """Eqs. 4-5: Newton-Euler per body, then the kinetostatic sums over each subtree.

    Args:
      kin: from :func:`rfemb.dynamics._kinematics.kinematics`.
      f_ext: (n, 3) N, net external force at each mass centre (gravity is added here).
      t_ext: (n, 3) N·m, net external torque on each body.
    """
    n = model.n
    f_e, t_e = _external(model, f_ext, t_ext)
    I_world = kin.T @ model.inertia @ kin.T.transpose(0, 2, 1)  # I^k in the base frame

    # Eq. 4, per body: columns 0..n-1 multiply q'', column n is the remainder, n+1 external.
    linear = np.empty((n, 3, n + 2))
    linear[:, :, :n] = model.mass[:, None, None] * kin.A1
    linear[:, :, n] = model.mass[:, None] * kin.com_accel_R
    linear[:, :, n + 1] = -f_e
    angular = np.empty((n, 3, n + 2))  # about each body's mass centre
    angular[:, :, :n] = I_world @ kin.A2
    angular[:, :, n] = np.einsum("kab,kb->ka", I_world, kin.omega_R) + _cross(
        kin.omega, np.einsum("kab,kb->ka", I_world, kin.omega)
    )
    angular[:, :, n + 1] = -t_e

    # Eq. 5, kinetostatic principle: J^i carries the loads of every body of its subtree;
    # the moment about the joint location o^i is sum_k [angular_k + (x^k - o^i) x linear_k].
    subtree = model.subtree  # subtree[i, k]: B^k is B^i or one of its successors
    moment_about_base = angular + _skew(kin.com) @ linear
    force = (subtree @ linear.reshape(n, -1)).reshape(n, 3, n + 2)
    torque = (subtree @ moment_about_base.reshape(n, -1)).reshape(n, 3, n + 2) - _skew(kin.origin) @ force
    return InteractionTables(
        C1=force[:, :, :n],
        C2=torque[:, :, :n],
        D1=force[:, :, n],
        D2=torque[:, :, n],
        E1=force[:, :, n + 1],
        E2=torque[:, :, n + 1],
    )


def _project(kin: Kinematics, force: np.ndarray, torque: np.ndarray) -> np.ndarray:
    """Eq. 6 projection: a^i . force^i + e^i . torque^i for every joint i."""
    if force.ndim == 3:
        return np.einsum("ia,ian->in", kin.a, force) + np.einsum("ia,ian->in", kin.e, torque)
    return np.einsum("ia,ia->i", kin.a, force) + np.einsum("ia,ia->i", kin.e, torque)


def mass_matrix_and_bias(model: Model, q, qd, *, f_ext=None, t_ext=None) -> tuple[np.ndarray, np.ndarray]:
    """M(q) (n, n) and F(q, q', f_e, t_e) (n,) of Eq. 6, so that M q'' + F = Q.

    F holds Coriolis/centrifugal effects, gravity and the external loads; the joint
    spring-dampers belong to Q (see :meth:`rfemb.model.Model.spring_damper_forces`).

    Args:
      q: (n,) rad or m.  qd: (n,) rad/s or m/s.
      f_ext, t_ext: optional (n, 3) external force (N) at each mass centre and torque (N·m).
    """
    kin = kinematics(model, model.state_vector("q", q), model.state_vector("qd", qd))
    tab = interaction_tables(model, kin, f_ext, t_ext)
    M = _project(kin, tab.C1, tab.C2)
    F = _project(kin, tab.D1 + tab.E1, tab.D2 + tab.E2)
    return 0.5 * (M + M.T), F


def inverse_dynamics(model: Model, q, qd, qdd, *, f_ext=None, t_ext=None) -> np.ndarray:
    """Joint forces Q = M(q) q'' + F(q, q') (n,) needed for the motion (q, q', q'')."""
    M, F = mass_matrix_and_bias(model, q, qd, f_ext=f_ext, t_ext=t_ext)
    return M @ model.state_vector("qdd", qdd) + F


def joint_loads(model: Model, q, qd, qdd, joints=None, *, f_ext=None, t_ext=None) -> tuple[np.ndarray, np.ndarray]:
    """Full joint interaction force and torque vectors of Eq. 5.

    The load the predecessor exerts on B^i through J^i (driving and constraint parts),
    base frame, torque about the joint's location.

    Args:
      q, qd, qdd: (n,) state and accelerations.
      joints: indices to report (default: all).
    Returns:
      force: (k, 3) N;  torque: (k, 3) N·m.
    """
    kin = kinematics(model, model.state_vector("q", q), model.state_vector("qd", qd))
    tab = interaction_tables(model, kin, f_ext, t_ext)
    idx = np.arange(model.n) if joints is None else np.array([model.joint_index(j) for j in np.atleast_1d(joints)])
    qdd = model.state_vector("qdd", qdd)
    force = tab.C1[idx] @ qdd + tab.D1[idx] + tab.E1[idx]
    torque = tab.C2[idx] @ qdd + tab.D2[idx] + tab.E2[idx]
    return force, torque


def mechanical_energy(model: Model, q, qd) -> float:
    """Kinetic + gravitational + spring energy, J, at (q (n,), q' (n,))."""
    q, qd = model.state_vector("q", q), model.state_vector("qd", qd)
    kin = kinematics(model, q, qd)
    kinetic = 0.5 * (model.mass @ np.einsum("ka,ka->k", kin.com_velocity, kin.com_velocity))
    I_world = kin.T @ model.inertia @ kin.T.transpose(0, 2, 1)
    kinetic += 0.5 * np.einsum("ka,kab,kb->", kin.omega, I_world, kin.omega)
    gravity = -model.mass @ (kin.com @ model.gravity)
    spring = 0.5 * model.stiffness @ (np.asarray(q) - model.rest) ** 2
    return float(kinetic + gravity + spring)
