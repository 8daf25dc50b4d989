"""The exact split of the free dynamics in the modal coordinates of its linear part.

    z' = A z + [0; N(t, z)],   z = (q_f, q'_f),   A = [[0, I], [-M0⁻¹K, -M0⁻¹C]],

with M0 the free mass matrix at the initial state and K, C the free springs and dampers;
in the eigenbasis A = V Λ V⁻¹ the state is w = V⁻¹ z and w' = Λ w + V⁻¹ [0; N]. Both
integrators in modal coordinates (:mod:`rfemb.integrate._modal`, :mod:`rfemb.integrate._radau`)
step this form: :func:`modal_setup` computes the split once, :func:`remainder` evaluates the
remainder exactly (compiled, from :func:`rfemb.integrate._free_dynamics.free_accelerations`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit

from rfemb.integrate._errors import ModalUnsupported
from rfemb.integrate._free_dynamics import (
    FreeProblem,
    StageWorkspace,
    free_accelerations,
    free_problem,
    make_stage_workspace,
)

__all__ = ["ModalSetup", "modal_setup", "ModalSplit", "RemainderWorkspace", "make_remainder_workspace", "remainder"]


class ModalSplit(NamedTuple):
    """The split as the compiled steppers take it (nf free joints, m = 2nf modes).

    Attributes:
      problem: the :class:`rfemb.integrate._free_dynamics.FreeProblem`.
      A_v: (nf, 2nf) lower rows of A, [-M0⁻¹K, -M0⁻¹C] (1/s², 1/s).
      V: (m, m) complex eigenvectors of A.
      Vinv_v: (m, nf) complex, the columns of V⁻¹ that act on the rates.
    """

    problem: FreeProblem
    A_v: np.ndarray
    V: np.ndarray
    Vinv_v: np.ndarray


class RemainderWorkspace(NamedTuple):
    """Scratch arrays of :func:`remainder` (:func:`make_remainder_workspace`).

    Attributes:
      stage: :class:`rfemb.integrate._free_dynamics.StageWorkspace` of the free accelerations.
      acc: (nf,) q''_f, then N_v, rad/s².
      q_free: (nf,) free coordinates z_q = Re(V w)[:nf], rad (m).
      v_free: (nf,) free rates z_v = Re(V w)[nf:], rad/s (m/s).
    """

    stage: StageWorkspace
    acc: np.ndarray
    q_free: np.ndarray
    v_free: np.ndarray


@dataclass(frozen=True, eq=False)
class ModalSetup:
    """What the modal integrators precompute for a partitioned system.

    Attributes:
      M0: (nf, nf) free mass matrix at the initial state.
      lam: (2nf,) complex eigenvalues of A, 1/s.
      V: (2nf, 2nf) complex eigenvectors of A.
      Vinv: (2nf, 2nf) complex, the inverse of V.
      A_v: (nf, 2nf) lower rows of A.
      table: (k, P, D + 2) compiled drives (:func:`rfemb.integrate._free_dynamics.drive_table`).
    """

    M0: np.ndarray
    lam: np.ndarray
    V: np.ndarray
    Vinv: np.ndarray
    A_v: np.ndarray
    table: np.ndarray

    def split(self, system) -> ModalSplit:
        """The :class:`ModalSplit` of `system` (a PartitionedSystem) with this setup's drive table."""
        nf = self.A_v.shape[0]
        return ModalSplit(free_problem(system, self.table), self.A_v, self.V, np.ascontiguousarray(self.Vinv[:, nf:]))


def modal_setup(system, q_free0: np.ndarray, *, max_condition: float = 1e8) -> ModalSetup:
    """Modal split of `system` about its initial free state.

    Args:
      system: a :class:`rfemb.dynamics.PartitionedSystem`.
      q_free0: (nf,) initial free coordinates, rad (m); the mass matrix M0 is taken there at t = 0.
      max_condition: largest accepted condition number of the eigenbasis V.

    Raises:
      ModalUnsupported: a drive is not polynomial, or V is ill-conditioned.
    """
    problem = free_problem(system)
    nf = system.free.size
    M0 = free_accelerations(
        problem, 0.0, 0.0, q_free0, np.zeros(nf), np.empty(nf), make_stage_workspace(problem)
    ).copy()
    M0inv = np.linalg.inv(M0)
    A_v = np.hstack([-M0inv * problem.stiffness[system.free], -M0inv * problem.damping[system.free]])
    A = np.vstack([np.hstack([np.zeros((nf, nf)), np.eye(nf)]), A_v])
    lam, V = np.linalg.eig(A)
    cond = np.linalg.cond(V)
    if not np.isfinite(cond) or cond > max_condition:
        raise ModalUnsupported(
            f"the linear part's eigenbasis is ill-conditioned (cond {cond:.2g} > {max_condition:.0e})"
        )
    return ModalSetup(
        M0,
        lam.astype(np.complex128),
        V.astype(np.complex128),
        np.linalg.inv(V).astype(np.complex128),
        A_v,
        problem.table,
    )


@njit(cache=True)
def make_remainder_workspace(split):
    """The :class:`RemainderWorkspace` of a :class:`ModalSplit` (once per integration)."""
    nf = split.problem.free.size
    return RemainderWorkspace(make_stage_workspace(split.problem), np.empty(nf), np.empty(nf), np.empty(nf))


@njit(cache=True)
def remainder(split, t, piece, w, out, ws):
    """N in modal coordinates: out = V⁻¹[0; q''_f - A_v z] with z = Re(V w); returns (max|q_f|, M_ff).

    Args:
      split: the :class:`ModalSplit`.
      t: s, time.
      piece: s, a time inside the drives' smooth piece.
      w: (m,) complex modal state.
      out: (m,) complex output, 1/s times the state's units.
      ws: :class:`RemainderWorkspace`; the returned M_ff (nf, nf) is its array.
    """
    problem, A_v, V, Vinv_v = split
    stage, acc, zq, zv = ws
    nf = problem.free.size
    m = w.size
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
    Mff = free_accelerations(problem, t, piece, zq, zv, acc, stage)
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
