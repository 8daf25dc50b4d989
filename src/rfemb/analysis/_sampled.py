"""A modal result's loads and joint coordinates at many times, in one compiled call each (the report's samples).

:class:`DensePieces` holds every piece of a result of the modal integrator in one set of arrays: a piece of ETDRK4
steps (:class:`rfemb.integrate._modal.ModalPiece`) by its steps, an exact linear piece
(:class:`rfemb.integrate._modal.LinearResponse`) as one "step" from its start with the modes' amplitudes B,
y = z_eq + Re(B e^{λ τ}). :func:`piece_loads` gives the loads the report's peaks are of (Q_d of every driven joint and
at the gripper joint its Eq. 5 force, torque τ and a × τ; :func:`state_loads` for given states),
:func:`piece_coordinates` the joint coordinates. The dense solution is :class:`ModalPiece`'s (its compiled
interpolant and end-of-step miss, the miss once per run of samples in one step), summed over one mode of each
conjugate pair, doubled; the loads are those of :func:`rfemb.integrate._free_dynamics.sample_partitioned` (the hybrid
articulated-body pass and its inverse dynamics, O(n) per sample); both to round-off (tests/test_peaks.py). (At a
step's end q''_f could come from w' = Λ w + N, N being stored there, leaving only the inverse dynamics: measured, that
saves 5 % of a sample, the forward pass's kinematics and inertias being most of its cost.)
"""

from __future__ import annotations

import weakref
from typing import NamedTuple

import numpy as np
from numba import njit

from rfemb.dynamics._articulated import hybrid_loads
from rfemb.dynamics._compiled import _T
from rfemb.integrate._free_dynamics import driven_motion, hybrid_free_accelerations, make_stage_workspace
from rfemb.integrate._modal import LinearResponse, ModalPiece, _interpolant, _real_map
from rfemb.integrate._remainder import conjugate_pairs

__all__ = ["DensePieces", "dense_pieces", "piece_loads", "state_loads", "piece_coordinates"]


class DensePieces(NamedTuple):
    """The pieces of a modal result (S pieces, R stored rows in all, m modes, 2nf free states).

    Attributes:
      linear: (S,) int64, 1 for an exact linear piece, 0 for a piece of steps.
      modes: (S,) int64, the modes each piece sums: one of each conjugate pair (as
        :func:`rfemb.integrate._remainder.conjugate_pairs` finds them), its column of V doubled.
      first: (S + 1,) int64, piece s's rows are first[s] .. first[s + 1] - 1 (one row for a linear piece).
      T: (R,) s, the steps' times (a linear piece's start).
      W: (R, m) complex, the modal states there (a linear piece's: zeros), padded with zeros beyond `modes`.
      N: (R, m) complex, the remainders there (zeros), padded so.
      lam: (S, m) complex, 1/s, each piece's modal rates, padded so.
      V: (S, 2nf, m) complex, its modes (a linear piece's amplitudes B), padded so.
      offset: (S, 2nf), its reference state (z_ref, or the equilibrium z_eq).
      middle: (S,) s, the middle of each piece (selecting its drives' polynomials).
    """

    linear: np.ndarray
    modes: np.ndarray
    first: np.ndarray
    T: np.ndarray
    W: np.ndarray
    N: np.ndarray
    lam: np.ndarray
    V: np.ndarray
    offset: np.ndarray
    middle: np.ndarray


def dense_pieces(result) -> DensePieces | None:
    """The :class:`DensePieces` of a :class:`rfemb.integrate.SimulationResult` (built once per result), or None
    unless every piece is a modal one and the drives are compiled."""
    if result not in _CACHE:
        _CACHE[result] = _pack(result)
    return _CACHE[result]


_CACHE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _pack(result) -> DensePieces | None:
    """:func:`dense_pieces`, built."""
    if result._problem is None or not all(isinstance(p, (ModalPiece, LinearResponse)) for p in result.dense):
        return None
    m = 2 * result.free.size
    S = len(result.dense)
    rows = [p.T.size if isinstance(p, ModalPiece) else 1 for p in result.dense]
    first = np.concatenate([[0], np.cumsum(rows)]).astype(np.int64)
    T = np.empty(first[-1])
    W, N = np.zeros((first[-1], m), complex), np.zeros((first[-1], m), complex)
    lam, V = np.zeros((S, m), complex), np.zeros((S, m, m), complex)
    offset, linear, modes = np.empty((S, m)), np.zeros(S, dtype=np.int64), np.full(S, m, dtype=np.int64)
    for s, piece in enumerate(result.dense):
        a, b = first[s], first[s + 1]
        if isinstance(piece, ModalPiece):  # one mode of each conjugate pair, doubled (the state is real)
            kept, weight, _ = conjugate_pairs(piece.lam, piece.V)
            p = modes[s] = kept.size
            T[a:b], W[a:b, :p], N[a:b, :p] = piece.T, piece.W[:, kept], piece.N[:, kept]
            lam[s, :p], V[s, :, :p], offset[s] = piece.lam[kept], piece.V[:, kept] * weight, piece.z_ref
        else:
            rates, B = piece._terms
            T[a], linear[s], modes[s], offset[s] = piece.t0, 1, rates.size, piece.z_eq
            lam[s, : rates.size], V[s, :, : rates.size] = rates, B
    return DensePieces(linear, modes, first, T, W, N, lam, V, offset, result._middles)


@njit(cache=True, inline="always")
def _free_state(pieces, s, t, y, w, miss, last):
    """Fill y (2nf, 1) with the free state at t (s) on piece s (:class:`ModalPiece`'s dense solution, or the linear
    piece's modal sum; on a linear piece only y's rows, which may be the coordinates' nf); w, miss (m,) complex
    scratch; last (2,) int64 the (piece, step) whose miss is in `miss`, updated."""
    a, b = pieces.first[s], pieces.first[s + 1]
    lam, V, offset = pieces.lam[s], pieces.V[s], pieces.offset[s]
    if pieces.linear[s]:
        tau = t - pieces.T[a]
        p = pieces.modes[s]
        for i in range(p):
            w[i] = np.exp(lam[i] * tau)
        for r in range(y.shape[0]):
            acc = offset[r]
            for i in range(p):
                acc += V[r, i].real * w[i].real - V[r, i].imag * w[i].imag
            y[r, 0] = acc
        return
    p = pieces.modes[s]
    T, W, N, lam, V, w, miss = pieces.T[a:b], pieces.W[a:b, :p], pieces.N[a:b, :p], lam[:p], V[:, :p], w[:p], miss[:p]
    k = min(max(np.searchsorted(T, t, side="right") - 1, 0), T.size - 2)
    tau, h = t - T[k], T[k + 1] - T[k]
    if tau == 0.0 or tau == h:
        _real_map(V, W[k + (tau != 0.0)], offset, y, 0)
        return
    if last[0] != s or last[1] != k:
        last[0], last[1] = s, k
        _interpolant(lam, W, N, k, h, h, miss)
        for i in range(lam.size):
            miss[i] = W[k + 1, i] - miss[i]
    _interpolant(lam, W, N, k, tau, h, w)
    r = (tau / h) ** 2
    for i in range(lam.size):
        w[i] += r * miss[i]
    _real_map(V, w, offset, y, 0)


@njit(cache=True)
def piece_loads(problem, pieces, t, which, gripper, axis, out):
    """out (M, k + 9): the raw load components of :class:`rfemb.analysis._peaks._Loads` at times t (M,) s on pieces
    `which` (M,) (a time at a piece's end: its one-sided limit): Q_d of the k driven joints and at the gripper joint
    its Eq. 5 force, torque τ (about the joint) and a × τ (a = T axis, the beam's direction in the base frame); zeros
    for the last nine without a gripper.

    Args:
      problem: the result's :class:`rfemb.integrate._free_dynamics.FreeProblem`.
      pieces: its :class:`DensePieces`.
      t: (M,) s.  which: (M,) int64.  gripper: joint index or -1.  axis: (3,) the beam's direction in the
        gripper body's frame.  out: (M, k + 9) output, N·m (N).
    """
    nf = problem.free.size
    ws = make_stage_workspace(problem)
    m = pieces.lam.shape[1]
    y, w, miss = np.empty((2 * nf, 1)), np.empty(m, np.complex128), np.empty(m, np.complex128)
    last = np.array([-1, -1])
    scratch = _scratch(problem, gripper)
    for j in range(t.size):
        s = which[j]
        _free_state(pieces, s, t[j], y, w, miss, last)
        _raw_loads(problem, ws, t[j], pieces.middle[s], y[:nf, 0], y[nf:, 0], gripper, axis, out[j], scratch)


@njit(cache=True)
def state_loads(problem, t, piece, y, gripper, axis, out):
    """out (M, k + 9): :func:`piece_loads` for given free states y (M, 2nf) at times t (M,) s, each on the drives'
    piece containing piece (M,) s."""
    nf = problem.free.size
    ws = make_stage_workspace(problem)
    scratch = _scratch(problem, gripper)
    for j in range(t.size):
        _raw_loads(problem, ws, t[j], piece[j], y[j, :nf], y[j, nf:], gripper, axis, out[j], scratch)


@njit(cache=True, inline="always")
def _scratch(problem, gripper):
    """Scratch of :func:`_raw_loads`: q''_f (nf,), Q (n,), the load joint (1,) and its force and torque (1, 3)."""
    one = np.array([max(gripper, 0)])
    return np.empty(problem.free.size), np.empty(problem.tree.parent.size), one, np.empty((1, 3)), np.empty((1, 3))


@njit(cache=True, inline="always")
def _raw_loads(problem, ws, t, piece, qf, vf, gripper, axis, row, scratch):
    """row (k + 9,): the raw load components (:func:`piece_loads`) at t (s) for the free state (qf, vf) (nf,) each,
    by the hybrid pass and its inverse dynamics; ws a StageWorkspace, scratch :func:`_scratch`."""
    acc, Q, loads, force, torque = scratch
    k = problem.driven.size
    hybrid_free_accelerations(problem, t, piece, qf, vf, acc, ws)
    hybrid_loads(problem.tree.body, ws.kernel.bodies, ws.articulated, Q, loads, force, torque)
    for c in range(k):
        row[c] = Q[problem.driven[c]]
    if gripper < 0:
        row[k:] = 0.0
        return
    R = ws.kernel.bodies[gripper, _T : _T + 9]
    a0 = R[0] * axis[0] + R[1] * axis[1] + R[2] * axis[2]
    a1 = R[3] * axis[0] + R[4] * axis[1] + R[5] * axis[2]
    a2 = R[6] * axis[0] + R[7] * axis[1] + R[8] * axis[2]
    f, m = force[0], torque[0]
    row[k : k + 3] = f
    row[k + 3 : k + 6] = m
    row[k + 6], row[k + 7], row[k + 8] = a1 * m[2] - a2 * m[1], a2 * m[0] - a0 * m[2], a0 * m[1] - a1 * m[0]


@njit(cache=True)
def piece_coordinates(problem, pieces, t, which, out):
    """out (M, n): the joint coordinates at times t (M,) s on pieces `which` (M,) int64 (:func:`piece_loads`)."""
    nf = problem.free.size
    m = pieces.lam.shape[1]
    y, w, miss = np.empty((2 * nf, 1)), np.empty(m, np.complex128), np.empty(m, np.complex128)
    last = np.array([-1, -1])
    motion = np.empty((3, problem.driven.size))
    for j in range(t.size):
        s = which[j]
        _free_state(pieces, s, t[j], y[:nf] if pieces.linear[s] else y, w, miss, last)  # the rates are not needed
        driven_motion(problem.table, t[j], pieces.middle[s], motion[0], motion[1], motion[2])
        for c in range(nf):
            out[j, problem.free[c]] = y[c, 0]
        for c in range(problem.driven.size):
            out[j, problem.driven[c]] = motion[0, c]
