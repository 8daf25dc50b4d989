"""Compiled (Numba) kernels of the paper's formulation, for the hot loops.

`fill_mass_matrix_and_bias` evaluates exactly the quantities of :mod:`rfemb.dynamics._newton_euler`
(Eqs. 1-6) in recursive form: a forward pass along the chains (Eqs. 1-2: orientations,
origins, angular velocities, acceleration remainders), the Jacobian tables A¹, A² built
column by column (Eq. 3), and a backward pass that accumulates each body's Newton-Euler
terms into its predecessor (Eq. 5, the kinetostatic principle, with the moment shifted
to each joint's location), followed by the projection on the joint axes (Eq. 6). It
agrees with the NumPy reference to round-off (tests/test_compiled.py).

The kernels take the tree as one :class:`KernelArrays` and their scratch arrays as one
:class:`KernelWorkspace` (NamedTuples of arrays, which Numba passes as typed structs).
Compiled functions are cached on disk (``cache=True``): only the first run ever compiles.
"""

from __future__ import annotations

import weakref
from typing import NamedTuple

import numpy as np
from numba import njit

from rfemb.model import Model

__all__ = [
    "KernelArrays",
    "KernelWorkspace",
    "KernelModel",
    "kernel_model",
    "make_workspace",
    "fill_mass_matrix_and_bias",
    "mass_matrix_and_bias_into",
    "mass_matrix_and_bias_ws",
    "fast_mass_matrix_and_bias",
]


class KernelArrays(NamedTuple):
    """A tree of n bodies in the layout the kernels take (contiguous int64/bool/float64).

    Attributes:
      parent: (n,) int64, index of the direct predecessor, -1 for the base.
      revolute: (n,) bool, True for a revolute joint, False for a prismatic one.
      axis: (n, 3) unit joint axes in the parent frame.
      origin: (n, 3) m, joint locations in the parent frame.
      com: (n, 3) m, mass centres in the body frame.
      mass: (n,) kg.
      inertia: (n, 3, 3) kg·m² about the mass centre, body frame.
      gravity: (3,) m/s², base frame.
    """

    parent: np.ndarray
    revolute: np.ndarray
    axis: np.ndarray
    origin: np.ndarray
    com: np.ndarray
    mass: np.ndarray
    inertia: np.ndarray
    gravity: np.ndarray


class KernelWorkspace(NamedTuple):
    """Scratch arrays of :func:`fill_mass_matrix_and_bias` for n bodies (:func:`make_workspace`).

    Attributes:
      rotation: (n, 3, 3) body orientations in the base frame (Eq. 1a).
      vectors: (8, n, 3) per body: origin (m), mass centre (m), rotation axis, slide axis,
        angular velocity (rad/s), and the angular (rad/s²), origin and mass-centre (m/s²)
        acceleration remainders (Eqs. 1b-2d).
      tables: (2, n, 3, n + 1) the subtree's force (N) and its moment about the joint's location
        (N·m) per unit q''_j in column j, the bias in column n (Eq. 5).
      mat3: (3, 3, 3) 3x3 scratch.
      vec3: (6, 3) 3-vector scratch.
    """

    rotation: np.ndarray
    vectors: np.ndarray
    tables: np.ndarray
    mat3: np.ndarray
    vec3: np.ndarray


class KernelModel:
    """A model's arrays in the layout the kernels take, built once per model (:func:`kernel_model`).

    Attributes:
      stiffness: (n,) float64, joint spring stiffnesses (N·m/rad; N/m for prismatic joints).
      damping: (n,) float64, joint damping (N·m·s/rad; N·s/m).
      rest: (n,) float64, spring rest positions (rad; m).
      n: number of bodies.
    """

    __slots__ = ("_tree", "stiffness", "damping", "rest", "n")

    def __init__(self, model: Model):
        f = np.ascontiguousarray
        floats = (model.axis, model.origin, model.com, model.mass, model.inertia, model.gravity)
        self._tree = KernelArrays(
            f(model.parent, dtype=np.int64),
            f(model.is_revolute, dtype=np.bool_),
            *(f(a, dtype=np.float64) for a in floats),
        )
        self.stiffness, self.damping, self.rest = (
            f(a, dtype=np.float64) for a in (model.stiffness, model.damping, model.rest)
        )
        self.n = model.n

    def arrays(self) -> KernelArrays:
        """The tree's :class:`KernelArrays`."""
        return self._tree


_CACHE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def kernel_model(model: Model) -> KernelModel:
    """The :class:`KernelModel` of a model, cached for as long as the model lives."""
    km = _CACHE.get(model)
    if km is None:
        km = _CACHE[model] = KernelModel(model)
    return km


@njit(cache=True)
def _cross(a, b, out):
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


@njit(cache=True)
def _rotation(axis, angle, R):
    """Rodrigues: rotation by `angle` about unit `axis`."""
    c, s = np.cos(angle), np.sin(angle)
    x, y, z = axis[0], axis[1], axis[2]
    C = 1.0 - c
    R[0, 0] = c + x * x * C
    R[0, 1] = x * y * C - z * s
    R[0, 2] = x * z * C + y * s
    R[1, 0] = y * x * C + z * s
    R[1, 1] = c + y * y * C
    R[1, 2] = y * z * C - x * s
    R[2, 0] = z * x * C - y * s
    R[2, 1] = z * y * C + x * s
    R[2, 2] = c + z * z * C


@njit(cache=True)
def _matvec(A, v, out):
    for r in range(3):
        out[r] = A[r, 0] * v[0] + A[r, 1] * v[1] + A[r, 2] * v[2]


@njit(cache=True)
def _matmul(A, B, out):
    for r in range(3):
        for c in range(3):
            out[r, c] = A[r, 0] * B[0, c] + A[r, 1] * B[1, c] + A[r, 2] * B[2, c]


@njit(cache=True)
def _accumulate_cross(out, a, b, scale):
    """out += scale · (a x b)."""
    out[0] += scale * (a[1] * b[2] - a[2] * b[1])
    out[1] += scale * (a[2] * b[0] - a[0] * b[2])
    out[2] += scale * (a[0] * b[1] - a[1] * b[0])


@njit(cache=True)
def make_workspace(n: int) -> KernelWorkspace:
    """The :class:`KernelWorkspace` of n bodies (allocate once, reuse per call)."""
    return KernelWorkspace(
        np.empty((n, 3, 3)), np.empty((8, n, 3)), np.empty((2, n, 3, n + 1)), np.empty((3, 3, 3)), np.empty((6, 3))
    )


@njit(cache=True)
def mass_matrix_and_bias_into(parent, revolute, axis, origin, com, mass, inertia, gravity, q, qd, M, F):
    """:func:`fill_mass_matrix_and_bias` with the tree's arrays one by one (``*tree``) and its own scratch arrays.

    The flat form is the cheapest call from Python (each array is typed directly; a workspace
    returned to Python costs as much as the evaluation) and suits compiled code that holds the
    arrays separately.
    """
    tree = KernelArrays(parent, revolute, axis, origin, com, mass, inertia, gravity)
    fill_mass_matrix_and_bias(tree, q, qd, M, F, make_workspace(q.size))


@njit(cache=True)
def mass_matrix_and_bias_ws(parent, revolute, axis, origin, com, mass, inertia, gravity, q, qd, M, F, ws):
    """:func:`fill_mass_matrix_and_bias` with the tree's arrays one by one (e.g. ``*km.arrays()``)."""
    tree = KernelArrays(parent, revolute, axis, origin, com, mass, inertia, gravity)
    fill_mass_matrix_and_bias(tree, q, qd, M, F, ws)


@njit(cache=True)
def fill_mass_matrix_and_bias(tree, q, qd, M, F, ws):
    """Fill M (n, n) and F (n,) of Eq. 6 (gravity included, no spring-dampers) at (q, q').

    The stages: :func:`_forward_pass` (Eqs. 1-2), :func:`_backward_pass` (Eqs. 3-5), :func:`_project_on_axes`
    (Eq. 6) and :func:`_symmetrise`.

    Args:
      tree: the model's :class:`KernelArrays`.
      q: (n,) joint coordinates, rad or m.
      qd: (n,) joint rates, rad/s or m/s.
      M: (n, n) output, the mass matrix (kg·m², kg, kg·m).
      F: (n,) output, the bias forces (N·m or N).
      ws: :class:`KernelWorkspace` of n bodies (:func:`make_workspace`).
    """
    _forward_pass(tree, q, qd, ws)
    _backward_pass(tree, ws)
    _project_on_axes(ws.vectors[2], ws.vectors[3], ws.tables, M, F)
    _symmetrise(M)


# The stages are inlined (inline="always"). The per-body steps have no branch of their own: Numba's reference
# counting of the arrays they take is then pruned away, as in one function; the branches stay in the passes.

# -- forward pass: Eqs. 1-2 along each reference chain, predecessors first --------------------------------------


@njit(cache=True, inline="always")
def _forward_pass(tree, q, qd, ws):
    """Eqs. 1-2 for every body, predecessors first: orientations, origins, axes, velocities and remainders.

    Args:
      tree: the model's :class:`KernelArrays` (n bodies, predecessors first).
      q: (n,) joint coordinates, rad or m.
      qd: (n,) joint rates, rad/s or m/s.
      ws: :class:`KernelWorkspace`; fills `rotation` and `vectors` (all eight rows).
    """
    parent, revolute, axis, origin, com = tree.parent, tree.revolute, tree.axis, tree.origin, tree.com
    T, vec, R = ws.rotation, ws.vectors, ws.mat3[0]
    o, e, a, w, wR = vec[0], vec[2], vec[3], vec[4], vec[5]
    step, tmp, r = ws.vec3[0], ws.vec3[1], ws.vec3[2]
    vec[2:] = 0.0  # one of the two axes stays zero per joint; velocities and remainders accumulate
    for i in range(q.size):
        p = parent[i]
        if p < 0:  # Eq. 1b: the step l_i = o_i - o_p and the joint's axis, in the base frame
            for c in range(3):
                step[c] = origin[i, c]
                tmp[c] = axis[i, c]
        else:
            _matvec(T[p], origin[i], step)
            _matvec(T[p], axis[i], tmp)
        if revolute[i]:  # Eq. 1a: T_i = T_p R(axis_i, q_i)
            e[i] = tmp
            _rotation(axis[i], q[i], R)
            if p < 0:
                T[i] = R
            else:
                _matmul(T[p], R, T[i])
        else:  # a slide: T_i = T_p (the identity on the base) and l_i += q_i a_i
            a[i] = tmp
            for c in range(3):
                step[c] += q[i] * tmp[c]
            for rr in range(3):
                for cc in range(3):
                    T[i, rr, cc] = (1.0 if rr == cc else 0.0) if p < 0 else T[p, rr, cc]
        if p < 0:  # Eqs. 1b, 2a on the base; the remainders stay zero
            for c in range(3):
                o[i, c] = step[c]
                w[i, c] = qd[i] * e[i, c]
        else:
            _follow_predecessor(p, i, qd[i], step, vec, tmp)
        _accumulate_cross(wR[i], w[i], e[i], qd[i])  # Eq. 2c: ω^R_i += q'_i ω_i x e_i
        _mass_centre_motion(i, T[i], com[i], vec, r, tmp)


@njit(cache=True, inline="always")
def _follow_predecessor(p, i, qd_i, step, vec, tmp):
    """Eqs. 1b, 2a, 2d and the start of 2c for body i from its predecessor p (not the base).

    o_i = o_p + l, ω_i = ω_p + e_i q'_i, ω^R_i = ω^R_p and
    o^R_i = o^R_p + ω^R_p x l + ω_p x (ω_p x l) + 2 q'_i ω_p x a_i (o_i moves with body p, plus the slide).

    Args:
      p: the predecessor, its motion known.
      i: the body.
      qd_i: rad/s or m/s, the joint rate.
      step: (3,) m, l = o_i - o_p in the base frame.
      vec: (8, n, 3) :attr:`KernelWorkspace.vectors`; reads the axes, writes row i of o, ω, ω^R, o^R.
      tmp: (3,) scratch.
    """
    o, e, a, w, wR, oR = vec[0], vec[2], vec[3], vec[4], vec[5], vec[6]
    for c in range(3):
        o[i, c] = o[p, c] + step[c]
        w[i, c] = w[p, c] + qd_i * e[i, c]
        wR[i, c] = wR[p, c]
        oR[i, c] = oR[p, c]
    _accumulate_cross(oR[i], wR[p], step, 1.0)
    _cross(w[p], step, tmp)
    _accumulate_cross(oR[i], w[p], tmp, 1.0)
    _accumulate_cross(oR[i], w[p], a[i], 2.0 * qd_i)


@njit(cache=True, inline="always")
def _mass_centre_motion(i, Ti, com_i, vec, r, tmp):
    """Body i's mass centre x_i = o_i + r and its remainder x^R_i = o^R_i + ω^R_i x r + ω_i x (ω_i x r), r = T_i c_i.

    Args:
      i: the body, its origin's motion known.
      Ti: (3, 3) its orientation in the base frame.
      com_i: (3,) m, its mass centre in the body frame.
      vec: (8, n, 3) :attr:`KernelWorkspace.vectors`; writes row i of x and x^R.
      r: (3,) output, m, x_i - o_i in the base frame.
      tmp: (3,) scratch.
    """
    o, x, w, wR, oR, xR = vec[0], vec[1], vec[4], vec[5], vec[6], vec[7]
    _matvec(Ti, com_i, r)
    for c in range(3):
        x[i, c] = o[i, c] + r[c]
        xR[i, c] = oR[i, c]
    _accumulate_cross(xR[i], wR[i], r, 1.0)
    _cross(w[i], r, tmp)
    _accumulate_cross(xR[i], w[i], tmp, 1.0)


# -- backward pass: Eq. 3 columns and Eq. 4 per body, Eq. 5 accumulated towards the base -------------------------


@njit(cache=True, inline="always")
def _backward_pass(tree, ws):
    """Eqs. 3-5 for every body, leaves first: its Newton-Euler load per unit q''_j and its bias, plus its subtree's.

    Args:
      tree: the model's :class:`KernelArrays`.
      ws: :class:`KernelWorkspace` after :func:`_forward_pass`; fills `tables` (columns 0..n-1: q''; n: bias).
    """
    parent, mass, inertia, gravity = tree.parent, tree.mass, tree.inertia, tree.gravity
    T, vec, C, TI, Iw, v3 = ws.rotation, ws.vectors, ws.tables, ws.mat3[1], ws.mat3[2], ws.vec3
    o, x, r, lever = vec[0], vec[1], v3[2], v3[5]
    C[:] = 0.0
    for k in range(parent.size - 1, -1, -1):
        _world_inertia(T[k], inertia[k], TI, Iw)
        for c in range(3):
            r[c] = x[k, c] - o[k, c]
        j = k
        while j >= 0:  # Eqs. 3-4: one column per joint, from k back to the base
            _chain_column(k, j, mass[k], Iw, r, vec, C, v3)
            j = parent[j]
        _bias_column(k, mass[k], gravity, Iw, r, vec, C, v3)
        if parent[k] >= 0:
            _shift_to_predecessor(C, k, parent[k], o, lever)


@njit(cache=True, inline="always")
def _world_inertia(Tk, Ik, TI, Iw):
    """Iw = T_k I_k T_kᵀ, the inertia about the mass centre in the base frame.

    Args:
      Tk: (3, 3) the body's orientation in the base frame.
      Ik: (3, 3) kg·m², its inertia about the mass centre in the body frame.
      TI: (3, 3) scratch, T_k I_k.
      Iw: (3, 3) output, kg·m².
    """
    _matmul(Tk, Ik, TI)
    for rr in range(3):
        for cc in range(3):
            Iw[rr, cc] = TI[rr, 0] * Tk[cc, 0] + TI[rr, 1] * Tk[cc, 1] + TI[rr, 2] * Tk[cc, 2]


@njit(cache=True, inline="always")
def _chain_column(k, j, mk, Iw, r, vec, C, v3):
    """Eqs. 3-4: body k's force and moment about o_k per unit q''_j, for a joint j on its chain, into column j.

    The Jacobian columns of B^k are A1[:, j] = a_j + e_j x (x_k - o_j) and A2[:, j] = e_j (Eq. 3); column j
    gets m_k A1[:, j] and Iw A2[:, j] + r x m_k A1[:, j] (Eq. 4).

    Args:
      k: the body.
      j: a joint from k back to the base.
      mk: kg, the body's mass.
      Iw: (3, 3) kg·m², its inertia about the mass centre in the base frame.
      r: (3,) m, x_k - o_k.
      vec: (8, n, 3) :attr:`KernelWorkspace.vectors` of the forward pass.
      C: (2, n, 3, n + 1) :attr:`KernelWorkspace.tables`; adds to row k, column j.
      v3: (6, 3) :attr:`KernelWorkspace.vec3`; rows 3-5 scratch.
    """
    o, x, e, a = vec[0], vec[1], vec[2], vec[3]
    lin, ang, lever = v3[3], v3[4], v3[5]
    for c in range(3):
        lever[c] = x[k, c] - o[j, c]
        lin[c] = mk * a[j, c]
    _accumulate_cross(lin, e[j], lever, mk)
    _matvec(Iw, e[j], ang)
    _accumulate_cross(ang, r, lin, 1.0)
    for c in range(3):
        C[0, k, c, j] += lin[c]
        C[1, k, c, j] += ang[c]


@njit(cache=True, inline="always")
def _bias_column(k, mk, gravity, Iw, r, vec, C, v3):
    """Eq. 4's remainder for body k: the force m_k (x^R_k - g) and its moment about o_k, Iw ω^R + ω x Iw ω + r x force.

    Args:
      k: the body.
      mk: kg, its mass.
      gravity: (3,) m/s², base frame.
      Iw: (3, 3) kg·m², its inertia about the mass centre in the base frame.
      r: (3,) m, x_k - o_k.
      vec: (8, n, 3) :attr:`KernelWorkspace.vectors` of the forward pass.
      C: (2, n, 3, n + 1) :attr:`KernelWorkspace.tables`; adds to row k, column n.
      v3: (6, 3) :attr:`KernelWorkspace.vec3`; rows 1, 3 and 4 scratch.
    """
    w, wR, xR = vec[4], vec[5], vec[7]
    tmp, lin, ang = v3[1], v3[3], v3[4]
    n = C.shape[3] - 1
    for c in range(3):
        lin[c] = mk * (xR[k, c] - gravity[c])
    _matvec(Iw, w[k], tmp)
    _matvec(Iw, wR[k], ang)
    _accumulate_cross(ang, w[k], tmp, 1.0)
    _accumulate_cross(ang, r, lin, 1.0)
    for c in range(3):
        C[0, k, c, n] += lin[c]
        C[1, k, c, n] += ang[c]


@njit(cache=True, inline="always")
def _shift_to_predecessor(C, k, p, o, lever):
    """Eq. 5: add body k's subtree load (every column) to its predecessor's, the moment shifted from o_k to o_p.

    Args:
      C: (2, n, 3, n + 1) :attr:`KernelWorkspace.tables`; reads row k, adds to row p.
      k: the body, its subtree complete.
      p: its predecessor (not the base).
      o: (n, 3) m, the origins in the base frame.
      lever: (3,) scratch, m, o_k - o_p.
    """
    for c in range(3):
        lever[c] = o[k, c] - o[p, c]
    for col in range(C.shape[3]):
        f0, f1, f2 = C[0, k, 0, col], C[0, k, 1, col], C[0, k, 2, col]
        m0, m1, m2 = C[1, k, 0, col], C[1, k, 1, col], C[1, k, 2, col]
        if f0 == 0.0 and f1 == 0.0 and f2 == 0.0 and m0 == 0.0 and m1 == 0.0 and m2 == 0.0:
            continue  # a joint on no chain of the subtree
        C[0, p, 0, col] += f0
        C[0, p, 1, col] += f1
        C[0, p, 2, col] += f2
        C[1, p, 0, col] += m0 + lever[1] * f2 - lever[2] * f1
        C[1, p, 1, col] += m1 + lever[2] * f0 - lever[0] * f2
        C[1, p, 2, col] += m2 + lever[0] * f1 - lever[1] * f0


# -- Eq. 6: projection on the joint axes -----------------------------------------------------------------------


@njit(cache=True, inline="always")
def _project_on_axes(e, a, C, M, F):
    """Eq. 6: M[i, j] and F[i], joint i's subtree load projected on its axis (force on a_i, moment on e_i).

    Args:
      e: (n, 3) rotation axes in the base frame (zero rows for prismatic joints).
      a: (n, 3) slide axes in the base frame (zero rows for revolute joints).
      C: (2, n, 3, n + 1) :attr:`KernelWorkspace.tables` after :func:`_backward_pass`.
      M: (n, n) output, the mass matrix (kg·m², kg, kg·m), before :func:`_symmetrise`.
      F: (n,) output, the bias forces (N·m or N).
    """
    n = F.size
    for i in range(n):
        for col in range(n + 1):
            v = (
                a[i, 0] * C[0, i, 0, col]
                + a[i, 1] * C[0, i, 1, col]
                + a[i, 2] * C[0, i, 2, col]
                + e[i, 0] * C[1, i, 0, col]
                + e[i, 1] * C[1, i, 1, col]
                + e[i, 2] * C[1, i, 2, col]
            )
            if col < n:
                M[i, col] = v
            else:
                F[i] = v


@njit(cache=True, inline="always")
def _symmetrise(M):
    """M = (M + Mᵀ)/2 in place: removes the round-off asymmetry of Eq. 6.

    Args:
      M: (n, n) the mass matrix (kg·m², kg, kg·m).
    """
    for i in range(M.shape[0]):
        for j in range(i):
            s = 0.5 * (M[i, j] + M[j, i])
            M[i, j] = s
            M[j, i] = s


def fast_mass_matrix_and_bias(model: Model, q, qd) -> tuple[np.ndarray, np.ndarray]:
    """Compiled M(q) (n, n) and F(q, q') (n,); same contract as
    :func:`rfemb.dynamics._newton_euler.mass_matrix_and_bias` without external loads."""
    km = kernel_model(model)
    M = np.empty((km.n, km.n))
    F = np.empty(km.n)
    mass_matrix_and_bias_into(*km.arrays(), np.asarray(q, dtype=np.float64), np.asarray(qd, dtype=np.float64), M, F)
    return M, F
