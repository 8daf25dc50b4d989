"""Compiled O(n) hybrid dynamics: the free joints' accelerations with the driven joints' prescribed, in one pass.

The partitioned system of Eq. 6, M_ff q''_f = Q_f - F_f - M_fd q''_d (Q_f the free joints' spring-damper
loads), is solved without forming M: Featherstone's articulated-body algorithm in its hybrid form (*Rigid Body
Dynamics Algorithms*, 2008, ch. 7.3 and 9.2), in the base-frame spatial vectors of :mod:`rfemb.dynamics._compiled`
(moments about the base origin: no transform between bodies). The forward pass of the RNEA
(:func:`rfemb.dynamics._compiled._forward_pass`, Eqs. 1-2 and Eq. 4) already gives every body's load f⁰_i at
q'' = 0, velocity products and gravity included; what q'' adds is linear: body i accelerates by
ΔA_i = Σ_{k on i's chain} S_k q''_k more and carries I_i ΔA_i more. So, leaves first, the load that joint i
passes to its subtree is I^A_i ΔA_p + p^A_i, ΔA_p its predecessor's extra acceleration, with

    I^A_i = I_i + Σ_c I^a_c,   p^A_i = f⁰_i + Σ_c p^a_c                     (c: i's successors),
    free i:    U = I^A_i S_i, D = S_i·U, u = Q_i - S_i·p^A_i,
               I^a_i = I^A_i - U Uᵀ/D,  p^a_i = p^A_i + U u/D,
    driven i:  I^a_i = I^A_i,           p^a_i = p^A_i + I^A_i S_i q''_i,

and then, predecessors first, q''_i = (u - Uᵀ ΔA_p)/D for a free joint and ΔA_i = ΔA_p + S_i q''_i.
:func:`hybrid_loads` then completes the inverse dynamics in O(n) as well: each body carries f_i = f⁰_i + I_i ΔA_i,
the subtree sums give every joint's Eq. 5 load and Q_i = S_i · (subtree load) (Eq. 6): the driving torques, and
at the free joints their applied loads again (a check of the pass).
Cost O(n) (a 6x6 symmetric update per body) against O(n d + n_f³) for the mass matrix's CRBA and a Cholesky
solve: it is the hot path of long beams (tests/test_articulated.py: equal to that solve to round-off).
"""

from __future__ import annotations

from numba import njit

from rfemb.dynamics._compiled import (
    _FA,
    _H,
    _J,
    _MASS,
    _O,
    _SA,
    _cross,
    _forward_pass,
    _get3,
    _inertia_times,
    _motion_times,
    _parent,
    _set3,
)

__all__ = ["ARTICULATED_COLUMNS", "hybrid_accelerations", "hybrid_loads"]

# Columns of a row of the articulated scratch: I^A (symmetric 6x6, its upper triangle row by row: 21), p^A (6),
# U (6), D, u, ΔA (6).
_PA, _U, _D, _UU, _DA = 21, 27, 33, 34, 35
ARTICULATED_COLUMNS = 41
"""Columns of the articulated scratch array, one row per body and one for the base."""


@njit(cache=True)
def hybrid_accelerations(body, q, qd, qdd, load, driven, bodies, scratch):
    """q'' of the free joints, given those of the driven joints, by the articulated-body recursion.

    Args:
      body: (n + 1, 23) float64, :attr:`rfemb.dynamics._compiled.KernelArrays.body`.
      q: (n,) joint coordinates, rad or m.
      qd: (n,) joint rates, rad/s or m/s.
      qdd: (n,) rad/s² or m/s²: read at the driven joints, written at the free ones.
      load: (n,) N·m or N, the free joints' applied loads Q_i (spring-dampers); the driven joints' are not read.
      driven: (n,) int64, 1 for a driven joint, 0 for a free one.
      bodies: (n + 1, 49) float64 scratch of the forward pass (:attr:`rfemb.dynamics._compiled.KernelWorkspace.bodies`).
      scratch: (n + 1, ARTICULATED_COLUMNS) float64 scratch.
    """
    n = q.size
    _forward_pass(body, q, qd, bodies)
    for i in range(n):
        _own_inertia(bodies, i, scratch)
    for i in range(n - 1, -1, -1):
        _articulate(body, bodies, scratch, i, driven[i] != 0, qdd[i], load[i])
    for i in range(n):
        p = _parent(body, i)
        _accelerate(bodies, scratch, i, p, driven[i] != 0, qdd)


@njit(cache=True, inline="always")
def _own_inertia(B, i, A):
    """Row i of the scratch: I^A = body i's spatial inertia about the base origin, p^A = its load f⁰_i.

    The inertia maps a motion (angular ua, linear ul) to the force (J ua + h x ul, m ul - h x ua) (as
    :func:`rfemb.dynamics._compiled._inertia_times`): blocks [[J, [h]x], [-[h]x, m 1]], upper triangle.
    """
    h0, h1, h2 = B[i, _H], B[i, _H + 1], B[i, _H + 2]
    m = B[i, _MASS]
    j00, j01, j02 = _get3(B, i, _J)
    j11, j12, j22 = B[i, _J + 4], B[i, _J + 5], B[i, _J + 8]
    A[i, 0], A[i, 1], A[i, 2], A[i, 3], A[i, 4], A[i, 5] = j00, j01, j02, 0.0, -h2, h1  # row 0, columns 0..5
    A[i, 6], A[i, 7], A[i, 8], A[i, 9], A[i, 10] = j11, j12, h2, 0.0, -h0  # row 1, columns 1..5
    A[i, 11], A[i, 12], A[i, 13], A[i, 14] = j22, -h1, h0, 0.0
    A[i, 15], A[i, 16], A[i, 17] = m, 0.0, 0.0
    A[i, 18], A[i, 19] = m, 0.0
    A[i, 20] = m
    for c in range(6):
        A[i, _PA + c] = B[i, _FA + c]


@njit(cache=True, inline="always")
def _inertia_on_motion(A, i, B):
    """U_i = I^A_i S_i into row i's U columns, I^A_i the symmetric 6x6 in A[i, 0:21], S_i from B[i, SA:SA + 6]."""
    s0, s1, s2 = _get3(B, i, _SA)
    s3, s4, s5 = _get3(B, i, _SA + 3)
    A[i, _U] = A[i, 0] * s0 + A[i, 1] * s1 + A[i, 2] * s2 + A[i, 3] * s3 + A[i, 4] * s4 + A[i, 5] * s5
    A[i, _U + 1] = A[i, 1] * s0 + A[i, 6] * s1 + A[i, 7] * s2 + A[i, 8] * s3 + A[i, 9] * s4 + A[i, 10] * s5
    A[i, _U + 2] = A[i, 2] * s0 + A[i, 7] * s1 + A[i, 11] * s2 + A[i, 12] * s3 + A[i, 13] * s4 + A[i, 14] * s5
    A[i, _U + 3] = A[i, 3] * s0 + A[i, 8] * s1 + A[i, 12] * s2 + A[i, 15] * s3 + A[i, 16] * s4 + A[i, 17] * s5
    A[i, _U + 4] = A[i, 4] * s0 + A[i, 9] * s1 + A[i, 13] * s2 + A[i, 16] * s3 + A[i, 18] * s4 + A[i, 19] * s5
    A[i, _U + 5] = A[i, 5] * s0 + A[i, 10] * s1 + A[i, 14] * s2 + A[i, 17] * s3 + A[i, 19] * s4 + A[i, 20] * s5


@njit(cache=True, inline="always")
def _articulate(body, B, A, i, is_driven, qdd_i, load_i):
    """Leaves first: complete row i's I^A, p^A (its successors were added), form U, D, u and add I^a_i, p^a_i
    into the predecessor's row."""
    _inertia_on_motion(A, i, B)  # S_i: B[i, SA:SA + 6] (its linear part SL follows SA)
    p = _parent(body, i)
    if is_driven:
        if p >= 0:
            for k in range(21):
                A[p, k] += A[i, k]
            for c in range(6):
                A[p, _PA + c] += A[i, _PA + c] + A[i, _U + c] * qdd_i
        return
    D, u = 0.0, load_i
    for c in range(6):
        D += B[i, _SA + c] * A[i, _U + c]
        u -= B[i, _SA + c] * A[i, _PA + c]
    A[i, _D], A[i, _UU] = D, u
    if p < 0:
        return
    k = 0
    for r in range(6):
        Ur = A[i, _U + r] / D
        for c in range(r, 6):
            A[p, k] += A[i, k] - Ur * A[i, _U + c]
            k += 1
        A[p, _PA + r] += A[i, _PA + r] + Ur * u


@njit(cache=True, inline="always")
def _accelerate(B, A, i, p, is_driven, qdd):
    """Predecessors first: q''_i of a free joint from its predecessor's extra acceleration ΔA_p, and ΔA_i."""
    if not is_driven:
        v = A[i, _UU]
        if p >= 0:
            for c in range(6):
                v -= A[i, _U + c] * A[p, _DA + c]
        qdd[i] = v / A[i, _D]
    a = qdd[i]
    for c in range(6):
        A[i, _DA + c] = (A[p, _DA + c] if p >= 0 else 0.0) + B[i, _SA + c] * a


@njit(cache=True)
def hybrid_loads(body, bodies, scratch, Q, loads, force, moment):
    """After :func:`hybrid_accelerations`: Q (Eq. 6) of every joint and the Eq. 5 loads of the `loads` joints.

    Args:
      body: (n + 1, 23) float64, :attr:`rfemb.dynamics._compiled.KernelArrays.body`.
      bodies: (n + 1, 49) the forward pass's scratch of that evaluation.
      scratch: (n + 1, ARTICULATED_COLUMNS) its articulated scratch; its p^A columns are overwritten by the
        subtree loads (moment about the base origin, N·m; force, N).
      Q: (n,) output, N·m (N): S_i · subtree load.
      loads: (L,) int64, joints whose loads are wanted.
      force: (L, 3) output, N, base frame.
      moment: (L, 3) output, N·m, about the joint's location o^i, base frame.
    """
    n = Q.size
    for i in range(n):  # f_i = f⁰_i + I_i ΔA_i
        u0, u1, u2 = _get3(scratch, i, _DA)
        u3, u4, u5 = _get3(scratch, i, _DA + 3)
        g0, g1, g2, g3, g4, g5 = _inertia_times(bodies, i, u0, u1, u2, u3, u4, u5)
        _set3(scratch, i, _PA, bodies[i, _FA] + g0, bodies[i, _FA + 1] + g1, bodies[i, _FA + 2] + g2)
        _set3(scratch, i, _PA + 3, bodies[i, _FA + 3] + g3, bodies[i, _FA + 4] + g4, bodies[i, _FA + 5] + g5)
    for i in range(n - 1, -1, -1):  # subtree sums (Eq. 5), leaves first
        f0, f1, f2 = _get3(scratch, i, _PA)
        f3, f4, f5 = _get3(scratch, i, _PA + 3)
        Q[i] = _motion_times(bodies, i, f0, f1, f2, f3, f4, f5)
        p = _parent(body, i)
        if p >= 0:
            for c in range(6):
                scratch[p, _PA + c] += scratch[i, _PA + c]
    for k in range(loads.size):  # the moment about o^i: about the base origin less o^i x f
        i = loads[k]
        f0, f1, f2 = _get3(scratch, i, _PA + 3)
        c0, c1, c2 = _cross(bodies[i, _O], bodies[i, _O + 1], bodies[i, _O + 2], f0, f1, f2)
        _set3(force, k, 0, f0, f1, f2)
        _set3(moment, k, 0, scratch[i, _PA] - c0, scratch[i, _PA + 1] - c1, scratch[i, _PA + 2] - c2)
