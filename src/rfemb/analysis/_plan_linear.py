"""The beam's state at the end of a stop as a linear function of the stop's coefficients.

The free subsystem linearised about its equilibrium at the final pose (robot stopped,
:func:`rfemb.dynamics.linearize`) is x' = A x + B u with x = δz = (δq_f, δq'_f) the deviation from
that equilibrium and u = q''_d the driven accelerations (:func:`rfemb.analysis.state_space`). With
A = V Λ V⁻¹ and β = V⁻¹ B, a joint i whose acceleration is Σ_j c_ij B_j(τ) on [0, T]
(:class:`rfemb.analysis._plan_basis.StopBasis`) leaves the modal state

    w(T) = Σ_ij β_:i c_ij R_:j,   R_mj = ∫₀^T e^{λ_m (T - s)} B_j(s) ds
         = Σ_l e^{λ_m (T - s_{l+1})} Σ_k b_jlk k! h^{k+1} φ_{k+1}(λ_m h),

exactly (B_j is a cubic b_jlk τ^k on interval l; φ_p the exponential integrators' φ-functions),
so δz(T) = Re(V w) = G c with G real (2nf, k·nb): :func:`response_matrix`. After the stop the
linear tail is the simulation's own (:func:`rfemb.integrate.simulate`): δz(t_stop + τ) =
Re(V e^{Λτ} V⁻¹ δz(T)), so the residual measures are quadratic forms δz(T)ᵀ W δz(T)
(:func:`weights`): the modal energy, or the mean square of the tip's vertical deviation over
the residual window (the residual range's smooth counterpart).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rfemb.analysis._metrics import observation_rows
from rfemb.analysis._plan_basis import StopBasis
from rfemb.analysis._scenario import WINDOW_DELAY, Scenario
from rfemb.dynamics import PartitionedSystem, linearize
from rfemb.integrate._etd import phi_functions
from rfemb.model import Locked

__all__ = [
    "OBJECTIVES",
    "FinalPose",
    "final_pose",
    "held_pose",
    "linearised",
    "response_matrix",
    "weights",
    "free_response",
]

OBJECTIVES = ("tip", "energy")
"""Residual measures a plan minimises: the tip's mean-square vertical deviation over the window, or
the beam's modal energy at the stop."""


@dataclass(frozen=True, eq=False)
class FinalPose:
    """The beam linearised about its equilibrium at a scenario's final pose.

    Attributes:
      z_eq: (2nf,) the equilibrium (q_f, 0), rad.  lam: (2nf,) complex modal rates, 1/s.
      V: (2nf, 2nf) complex eigenvectors of A.  beta: (2nf, k) complex V⁻¹B, per driven joint.
      M, K: (nf, nf) the linearisation's mass and stiffness matrices.
      tip_row: (2nf,) m per unit δz, the tip's vertical deviation.  window: (τ0, τ1) s after the stop.
    """

    z_eq: np.ndarray
    lam: np.ndarray
    V: np.ndarray
    beta: np.ndarray
    M: np.ndarray
    K: np.ndarray
    tip_row: np.ndarray
    window: tuple[float, float]


def final_pose(scenario: Scenario) -> FinalPose:
    """The linearisation at `scenario`'s stop (t_stop: every drive at rest) and its modes."""
    return linearised(scenario, scenario.system, scenario.t_stop)


def held_pose(scenario: Scenario, pose) -> FinalPose:
    """The linearisation with the driven joints held at `pose` ((k,) rad or m, scenario.system.driven order)."""
    driven = scenario.system.driven
    system = PartitionedSystem(scenario.model, {int(j): Locked(float(q)) for j, q in zip(driven, pose)})
    return linearised(scenario, system, 0.0)


def linearised(scenario: Scenario, system: PartitionedSystem, t: float) -> FinalPose:
    """The :class:`FinalPose` of `system` at time `t` (its drives at rest then), observed as `scenario` says."""
    nf = system.free.size
    linear = linearize(system, t)
    Minv = np.linalg.inv(linear.M)
    A = np.block([[np.zeros((nf, nf)), np.eye(nf)], [-Minv @ linear.K, -Minv @ linear.C]])
    B = np.vstack([np.zeros((nf, linear.M_fd.shape[1])), -Minv @ linear.M_fd])
    lam, V = np.linalg.eig(A)
    row = observation_rows(scenario.model, linear.q, system.free, scenario.tip_frame, scenario.vertical, ())[0]
    z_eq = np.concatenate([linear.q[system.free], np.zeros(nf)])
    window = (WINDOW_DELAY, scenario.t_end - scenario.t_stop)
    return FinalPose(z_eq, lam, V, np.linalg.solve(V, B), linear.M, linear.K, row, window)


def response_matrix(pose: FinalPose, basis: StopBasis) -> np.ndarray:
    """(2nf, k·nb) G: δz at the stop's end per coefficient, joint-major (c = [c_1; ...; c_k])."""
    return _inputs(pose.V, pose.beta, _integrals(pose.lam, basis, basis.local))


def _integrals(lam: np.ndarray, basis: StopBasis, local: np.ndarray) -> np.ndarray:
    """(2nf, nb) R_mj = ∫₀^T e^{λ_m (T - s)} f_j(s) ds for f_j(s_l + τ) = Σ_k local[j, l, k] τ^k, exactly."""
    h, order = basis.step, local.shape[2]
    phis = phi_functions(lam * h, order)
    P = np.stack([math.factorial(k) * h ** (k + 1) * phis[k] for k in range(order)], axis=1)  # (2nf, K)
    E = np.exp(np.outer(lam, basis.duration - (basis.starts + h)))  # (2nf, L)
    return np.einsum("ml,mk,jlk->mj", E, P, local)


def _inputs(V: np.ndarray, beta: np.ndarray, R: np.ndarray) -> np.ndarray:
    """(2nf, k·nb) Re(V (β_:i R_:j)), joint-major."""
    modal = beta[:, :, None] * R[:, None, :]
    return (V @ modal.reshape(R.shape[0], -1)).real


def weights(pose: FinalPose, objective: str) -> np.ndarray:
    """(2nf, 2nf) symmetric W: the residual measure of an end state is δzᵀ W δz.

    "energy": ½ δq_fᵀ K δq_f + ½ δq'_fᵀ M δq'_f, J.  "tip": (1/(τ1 - τ0)) ∫ y(τ)² dτ over the window,
    m², y the tip's vertical deviation in the exact linear tail.
    """
    nf = pose.M.shape[0]
    if objective == "energy":
        W = np.zeros((2 * nf, 2 * nf))
        W[:nf, :nf], W[nf:, nf:] = 0.5 * pose.K, 0.5 * pose.M
        return 0.5 * (W + W.T)
    t0, t1 = pose.window
    g = pose.tip_row @ pose.V  # y(τ) = Σ_m g_m e^{λ_m τ} u_m, u = V⁻¹ δz
    s = np.conj(pose.lam)[:, None] + pose.lam[None, :]
    H = (np.exp(s * t1) - np.exp(s * t0)) / s / (t1 - t0)  # ∫ e^{(λ̄_n + λ_m) τ} dτ / length
    Vinv = np.linalg.inv(pose.V)
    W = (np.conj(Vinv).T @ (np.conj(g)[:, None] * H * g[None, :]) @ Vinv).real
    return 0.5 * (W + W.T)


def free_response(pose: FinalPose, duration: float) -> np.ndarray:
    """(2nf, 2nf) Re(V e^{ΛT} V⁻¹): δz(T) of the beam left alone for T s from δz(0)."""
    return (pose.V @ (np.exp(pose.lam * duration)[:, None] * np.linalg.inv(pose.V))).real
