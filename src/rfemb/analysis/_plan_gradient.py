"""Exact gradients of a planned stop's objective through the planner's own simulation.

The planner simulates each trial stop with the modal integrator on a fixed grid
(:data:`rfemb.analysis._plan.GRID`) and measures the beam's state at the stop, δz(T) = z(t_stop) - z_eq
(the objective δz(T)ᵀ W δz(T), :func:`rfemb.analysis._plan_linear.weights`, exact given δz(T): the
simulation's tail after the stop is the exact linear solution about z_eq). The plan's coefficients
are c = c₀ + N y (:class:`rfemb.analysis._plan._Problem`: N the null space of the end conditions, y the
optimiser's variables), and each planned joint's drive is a piecewise quintic whose table rows are
linear in its coefficients (:meth:`rfemb.analysis._plan_basis.StopBasis.drive`): on stop interval l,

    [q, q', a₀/2, a₁/6, a₂/12, a₃/20] = [P2_l·c, P1_l·c, (b_l0·c)/2, (b_l1·c)/6, (b_l2·c)/12, (b_l3·c)/20]
                                          + (the start's and the phase-A speed's terms, constant in c),

with P1, P2 the basis' integrals and b the B-splines' local power coefficients, the held row after
the stop [P2_L·c] and phase A independent of c. :func:`drive_directions` builds these derivative
tables for every column of N (exact: the same formulas without the constants), and
:func:`rfemb.integrate._sensitivity.state_sensitivity` differentiates the simulation along them, so

    J_y = ∂δz(T)/∂y (2nf, p),   ∇_y (δzᵀ W δz) = 2 J_yᵀ W δz,

are exact derivatives of the simulated objective (to round-off; tests/test_plan_gradient.py checks
them against central differences of the simulation). In coefficient space the planner takes
J = J_y Nᵀ (N has orthonormal columns, so J N = J_y; J is the derivative along the equalities'
null space, the only directions the planner moves).
"""

from __future__ import annotations

import numpy as np

from rfemb.integrate._free_dynamics import drive_table
from rfemb.integrate._sensitivity import state_sensitivity

__all__ = ["drive_directions", "end_state_jacobian"]


def drive_directions(problem, system, directions: np.ndarray) -> np.ndarray:
    """(p, k, P, D + 2) ∂table/∂(coefficients along each column of `directions`): the derivative of the drives'
    piece table (:func:`rfemb.integrate._free_dynamics.drive_table`, `system`'s driven joints, k of them).

    Args:
      problem: the planned stop (:class:`rfemb.analysis._plan._Problem`: its basis, joints and t_brake).
      system: the planned case's :class:`rfemb.dynamics.PartitionedSystem`.
      directions: (k_plan·nb, p) coefficient directions, joint-major (the planned joints' order).
    """
    table = drive_table(system.drives)
    basis, nb = problem.basis, problem.basis.size
    p = directions.shape[1]
    out = np.zeros((p,) + table.shape)
    P1, P2 = basis._integrals
    powers = np.array([2.0, 6.0, 12.0, 20.0])
    first = 1 if problem.t_brake > 0.0 else 0  # phase A's row: no dependence on c
    driven = list(system.driven)
    for i, joint in enumerate(problem.joints):
        U = directions[i * nb : (i + 1) * nb]  # (nb, p)
        rows = np.zeros((p, basis.intervals + 1, 6))
        rows[:, :-1, 0] = U.T @ P2[:, :-1]
        rows[:, :-1, 1] = U.T @ P1[:, :-1]
        rows[:, :-1, 2:] = np.einsum("jp,jlk->plk", U, basis.local) / powers
        rows[:, -1, 0] = U.T @ P2[:, -1]  # held at the stop's end
        out[:, driven.index(joint), first : first + rows.shape[1], 1:7] = rows
    out[..., 0] = table[..., 0]
    return out


def end_state_jacobian(problem, case, result) -> np.ndarray:
    """(2nf, k_plan·nb) J = J_y Nᵀ, J_y = ∂δz(T)/∂y the exact derivative of `result`'s state at `case`'s stop.

    Args:
      problem: the :class:`rfemb.analysis._plan._Problem` (its null space N, (k_plan·nb, p)).
      case: the planned scenario (``problem.scenario_of(c, ...)``).
      result: its simulation on the planner's grid.

    Raises:
      rfemb.integrate._errors.ModalUnsupported: the simulation is not one the sensitivity applies to.
    """
    return state_sensitivity(result, drive_directions(problem, case.system, problem.null), case.t_stop) @ problem.null.T
