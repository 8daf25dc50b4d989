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

    Args:
      tree: the model's :class:`KernelArrays`.
      q: (n,) joint coordinates, rad or m.
      qd: (n,) joint rates, rad/s or m/s.
      M: (n, n) output, the mass matrix (kg·m², kg, kg·m).
      F: (n,) output, the bias forces (N·m or N).
      ws: :class:`KernelWorkspace` of n bodies (:func:`make_workspace`).
    """
    parent, revolute, axis, origin, com, mass, inertia, gravity = tree
    n = q.size
    T, vec, C, mat3, v3 = ws
    R, TI, Iw = mat3[0], mat3[1], mat3[2]
    vec[2:] = 0.0
    C[:] = 0.0
    o = vec[0]  # body origins (Eq. 1b)
    x = vec[1]  # mass centres
    e = vec[2]  # world rotation axes
    a = vec[3]  # world slide axes
    w = vec[4]  # angular velocities (Eq. 2a)
    wR = vec[5]  # angular-acceleration remainders (Eq. 2c)
    oR = vec[6]  # origin acceleration remainders (Eq. 2d)
    xR = vec[7]  # mass-centre acceleration remainders
    step, tmp, r, lin, ang, lever = v3[0], v3[1], v3[2], v3[3], v3[4], v3[5]
    # -- forward pass: Eqs. 1-2 along each reference chain --------------------------------
    for i in range(n):
        p = parent[i]
        if p < 0:
            for c in range(3):
                step[c] = origin[i, c]
                tmp[c] = axis[i, c]
        else:
            _matvec(T[p], origin[i], step)
            _matvec(T[p], axis[i], tmp)
        if revolute[i]:
            e[i] = tmp
            _rotation(axis[i], q[i], R)
            if p < 0:
                T[i] = R
            else:
                _matmul(T[p], R, T[i])
        else:
            a[i] = tmp
            for c in range(3):
                step[c] += q[i] * tmp[c]
            for rr in range(3):
                for cc in range(3):
                    T[i, rr, cc] = (1.0 if rr == cc else 0.0) if p < 0 else T[p, rr, cc]
        if p >= 0:
            for c in range(3):
                o[i, c] = o[p, c] + step[c]
                w[i, c] = w[p, c] + qd[i] * e[i, c]
                wR[i, c] = wR[p, c]
                oR[i, c] = oR[p, c]
            # o_i moves with body p plus the slide: ω^R_p x l + ω_p x (ω_p x l) + 2 p' ω_p x a
            _accumulate_cross(oR[i], wR[p], step, 1.0)
            _cross(w[p], step, tmp)
            _accumulate_cross(oR[i], w[p], tmp, 1.0)
            _accumulate_cross(oR[i], w[p], a[i], 2.0 * qd[i])
        else:
            for c in range(3):
                o[i, c] = step[c]
                w[i, c] = qd[i] * e[i, c]
        _accumulate_cross(wR[i], w[i], e[i], qd[i])
        _matvec(T[i], com[i], r)
        for c in range(3):
            x[i, c] = o[i, c] + r[c]
            xR[i, c] = oR[i, c]
        _accumulate_cross(xR[i], wR[i], r, 1.0)
        _cross(w[i], r, tmp)
        _accumulate_cross(xR[i], w[i], tmp, 1.0)
    # -- Eq. 4 per body, Eq. 5 accumulated backwards (columns 0..n-1: q''; n: bias) -----------
    C1, C2 = C[0], C[1]
    for k in range(n - 1, -1, -1):
        _matmul(T[k], inertia[k], TI)
        for rr in range(3):
            for cc in range(3):
                Iw[rr, cc] = TI[rr, 0] * T[k, cc, 0] + TI[rr, 1] * T[k, cc, 1] + TI[rr, 2] * T[k, cc, 2]
        mk = mass[k]
        for c in range(3):
            r[c] = x[k, c] - o[k, c]
        # Jacobian columns of B^k (Eq. 3): A1[:, j] = a_j + e_j x (x_k - o_j), A2[:, j] = e_j
        j = k
        while j >= 0:
            for c in range(3):
                lever[c] = x[k, c] - o[j, c]
                lin[c] = mk * a[j, c]
            _accumulate_cross(lin, e[j], lever, mk)
            _matvec(Iw, e[j], ang)
            _accumulate_cross(ang, r, lin, 1.0)
            for c in range(3):
                C1[k, c, j] += lin[c]
                C2[k, c, j] += ang[c]
            j = parent[j]
        # bias: m x^R - f_e (gravity), I ω^R + ω x I ω
        for c in range(3):
            lin[c] = mk * (xR[k, c] - gravity[c])
        _matvec(Iw, w[k], tmp)
        _matvec(Iw, wR[k], ang)
        _accumulate_cross(ang, w[k], tmp, 1.0)
        _accumulate_cross(ang, r, lin, 1.0)
        for c in range(3):
            C1[k, c, n] += lin[c]
            C2[k, c, n] += ang[c]
        # pass the subtree's load to the predecessor, moment shifted to its origin
        p = parent[k]
        if p >= 0:
            for c in range(3):
                lever[c] = o[k, c] - o[p, c]
            for col in range(n + 1):
                f0, f1, f2 = C1[k, 0, col], C1[k, 1, col], C1[k, 2, col]
                if (
                    f0 == 0.0
                    and f1 == 0.0
                    and f2 == 0.0
                    and C2[k, 0, col] == 0.0
                    and C2[k, 1, col] == 0.0
                    and C2[k, 2, col] == 0.0
                ):
                    continue
                C1[p, 0, col] += f0
                C1[p, 1, col] += f1
                C1[p, 2, col] += f2
                C2[p, 0, col] += C2[k, 0, col] + lever[1] * f2 - lever[2] * f1
                C2[p, 1, col] += C2[k, 1, col] + lever[2] * f0 - lever[0] * f2
                C2[p, 2, col] += C2[k, 2, col] + lever[0] * f1 - lever[1] * f0
    # -- Eq. 6: projection on the joint axes ------------------------------------------------
    for i in range(n):
        for col in range(n + 1):
            v = (
                a[i, 0] * C1[i, 0, col]
                + a[i, 1] * C1[i, 1, col]
                + a[i, 2] * C1[i, 2, col]
                + e[i, 0] * C2[i, 0, col]
                + e[i, 1] * C2[i, 1, col]
                + e[i, 2] * C2[i, 2, col]
            )
            if col < n:
                M[i, col] = v
            else:
                F[i] = v
    for i in range(n):  # symmetrise (round-off)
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
