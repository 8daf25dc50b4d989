"""Compiled (Numba) kernels of the paper's formulation, for the hot loops: recursions over the tree.

`mass_matrix_and_bias_into` evaluates the M and F of :mod:`rfemb.dynamics._newton_euler`
(Eqs. 1-6) as the recursions of Featherstone, *Rigid Body Dynamics Algorithms* (2008): a
recursive Newton-Euler pass (RNEA, ch. 5.3) for the bias F and a composite-rigid-body pass
(CRBA, ch. 6.2) for M. Every quantity is a spatial vector in the base frame with its moment
about the base origin ("ground coordinates", ch. 2.8), so the passes need no transform between
bodies. The correspondence with the paper:

- forward pass, predecessors first (Eqs. 1-2): T^i = T^p R^i (Eq. 1a); the origin o^i and the mass
  centre x^i (Eq. 1b); the joint's motion S_i = (e^i, o^i x e^i + a^i), column i of the Jacobian
  tables A^{2,k}, A^{1,k} of Eq. 3 taken about the base origin; the spatial velocity
  V_i = V_p + S_i q'_i (Eqs. 2a-2b); the acceleration at q'' = 0, A_i = A_p + q'_i V_i x S_i with
  A_base = (0, -g): the remainders omega^{i,R}, x^{i,R} of Eqs. 2c-2d with gravity, the external
  force m^k g of Eq. 4, carried as a base acceleration.
- per body (Eq. 4): the Newton-Euler load at q'' = 0, I_i A_i + V_i x* I_i V_i with I_i the body's
  spatial inertia in the base frame (mass, first moment m x^i, inertia about the base origin),
  evaluated as in Eq. 4 about the mass centre: m^i x''^i and I^i omega'^i + omega^i x I^i omega^i.
- backward pass, leaves first (Eq. 5, the kinetostatic principle): each subtree's load and
  composite inertia I^c added into its predecessor's (all moments are about one point: no shift).
- Eq. 6: F_i = S_i . (subtree load of i) (the RNEA's projection) and M[k, i] = S_k . I^c_i S_i for
  every joint k on body i's chain (the CRBA: a unit q''_i moves i's subtree as one rigid body).

F costs O(n), M O(n d) (d the tree's depth: one 6-term product per nonzero of M), against
O(n²) for the tables of the reference. The kernels agree with the NumPy reference to round-off
(tests/test_compiled.py). The forward pass also serves the O(n) hybrid dynamics of
:mod:`rfemb.dynamics._articulated` (the free accelerations and, on samples, the Eq. 5 loads).

The tree is one :class:`KernelArrays` and the scratch one :class:`KernelWorkspace`
(NamedTuples of arrays, free to pass between compiled functions). From Python each array
argument costs ~0.07 µs to type and unbox and a NamedTuple several µs, so the passes read the
whole tree from one array (:attr:`KernelArrays.body`), :func:`mass_matrix_and_bias_into` takes
six arrays and :func:`fast_mass_matrix_and_bias` five (tree and scratch stacked in one,
:attr:`KernelModel.tables`) through a single compiled signature, which also stands for the type
check of its inputs. Compiled functions are cached on disk (``cache=True``): only the first run
ever compiles.
"""

from __future__ import annotations

import weakref
from typing import NamedTuple

import numpy as np
from numba import njit

from rfemb._errors import ModelError
from rfemb.model import Model

__all__ = [
    "FUSED",
    "KernelArrays",
    "KernelWorkspace",
    "KernelModel",
    "kernel_model",
    "kernel_arrays",
    "make_workspace",
    "mass_matrix_and_bias_into",
    "fast_mass_matrix_and_bias",
]

# Columns of a row of KernelArrays.body: the joint axis, its location, the mass centre, the mass, the inertia
# (row-major), the predecessor, the joint kind, the inertia's kind (below) and the first body of the run of direct
# predecessors that ends at this body (each body of the run the successor of the one before it); row n (the base)
# holds gravity in columns 0..2.
_AXIS, _ORIGIN, _COM, _M, _INERTIA, _PARENT, _REVOLUTE, _INERTIA_KIND, _RUN = 0, 3, 6, 9, 10, 19, 20, 21, 22
_BODY_COLUMNS = 23
# The entry points' floating-point flags: products and sums may fuse into one multiply-add (LLVM "contract": one
# rounding instead of two, about a third fewer instructions); no reassociation, NaN and infinity kept.
FUSED = {"contract"}

# Kinds of inertia: none at all (a connector: no mass either), diagonal in the body frame, any.
_NO_INERTIA, _DIAGONAL, _FULL = 0.0, 1.0, 2.0

# Columns of a row of KernelWorkspace.bodies. The subtree block FA .. MASS is contiguous, so that the backward
# pass adds it to the predecessor's in one loop; SA, SL (S_i), W, V (V_i), AA, AL (A_i) and FA, FL are spatial
# vectors of six contiguous columns (angular part first).
_T, _O, _SA, _SL, _W, _V, _AA, _AL = 0, 9, 12, 15, 18, 21, 24, 27
_FA, _FL, _H, _J, _MASS = 30, 33, 36, 39, 48
_SUBTREE = _MASS + 1 - _FA
_COLUMNS = 49


class KernelArrays(NamedTuple):
    """A tree of n bodies in the layout the kernels take (C-contiguous, :func:`kernel_arrays`).

    Attributes:
      parent: (n,) int64, index of the direct predecessor, -1 for the base.
      revolute: (n,) int64, 1 for a revolute joint, 0 for a prismatic one.
      body: (n + 1, 23) float64, per body: the unit joint axis and the joint's location (m) in the parent
        frame, the mass centre in the body frame (m), the mass (kg), the inertia about the mass centre in the
        body frame (9, row-major, kg·m²), `parent` and `revolute` again as floats (the kernels read the tree
        from this one array), and 1 for a body without mass and inertia (a connector), else 0; row n: gravity
        (m/s², base frame) in columns 0..2, zeros.
    """

    parent: np.ndarray
    revolute: np.ndarray
    body: np.ndarray


class KernelWorkspace(NamedTuple):
    """Scratch of :func:`mass_matrix_and_bias_into` for n bodies (:func:`make_workspace`).

    Attributes:
      bodies: (n + 1, 49) one row per body, base frame, moments about the base origin; row n is the base
        (identity, at rest, accelerating by -g). Columns: T^i (9, row-major, Eq. 1a), origin o^i (3, m),
        the joint's motion S_i (angular e^i, linear o^i x e^i + a^i), the spatial velocity (rad/s, m/s)
        and acceleration at q'' = 0 (rad/s², m/s²), then the body's (after the backward pass the subtree's)
        load at q'' = 0 (N·m, N), first moment (kg·m), inertia about the base origin (9, kg·m²) and mass (kg).
    """

    bodies: np.ndarray


def kernel_arrays(model: Model) -> KernelArrays:
    """A model's :class:`KernelArrays` (new arrays; :func:`kernel_model` caches them)."""
    n = model.n
    inertia = np.reshape(model.inertia, (n, 9))
    body = np.zeros((n + 1, _BODY_COLUMNS))
    body[:n, _AXIS : _AXIS + 3] = model.axis
    body[:n, _ORIGIN : _ORIGIN + 3] = model.origin
    body[:n, _COM : _COM + 3] = model.com
    body[:n, _M] = model.mass
    body[:n, _INERTIA : _INERTIA + 9] = inertia
    body[:n, _PARENT] = model.parent
    body[:n, _REVOLUTE] = model.is_revolute
    off_diagonal = inertia[:, [1, 2, 3, 5, 6, 7]].any(axis=1)
    body[:n, _INERTIA_KIND] = np.where(
        off_diagonal, _FULL, np.where(inertia.any(axis=1) | (model.mass != 0.0), _DIAGONAL, _NO_INERTIA)
    )
    for i in range(n):
        body[i, _RUN] = body[i - 1, _RUN] if i > 0 and model.parent[i] == i - 1 else i
    body[n, :3] = model.gravity
    ints = (np.array(a, dtype=np.int64) for a in (model.parent, model.is_revolute))
    return KernelArrays(*ints, body)


class KernelModel:
    """A model's arrays in the layout the kernels take, built once per model (:func:`kernel_model`).

    Attributes:
      tables: (2 (n + 1), 49) float64, what :func:`fast_mass_matrix_and_bias` hands its kernel as one array:
        rows 0..n the tree (:attr:`KernelArrays.body` in the first 23 columns), rows n + 1.. its scratch
        (:attr:`KernelWorkspace.bodies`).
      bodies: (n + 1, 49) float64, that scratch (a view of `tables`): its shape for other passes' workspaces.
      stiffness: (n,) float64, joint spring stiffnesses (N·m/rad; N/m for prismatic joints).
      damping: (n,) float64, joint damping (N·m·s/rad; N·s/m).
      rest: (n,) float64, spring rest positions (rad; m).
      n: number of bodies.
    """

    __slots__ = ("_tree", "tables", "bodies", "stiffness", "damping", "rest", "n")

    def __init__(self, model: Model):
        n = model.n
        self._tree = kernel_arrays(model)
        self.tables = np.zeros((2 * (n + 1), _COLUMNS))
        self.tables[: n + 1, :_BODY_COLUMNS] = self._tree.body
        self.bodies = self.tables[n + 1 :]
        f = np.ascontiguousarray
        self.stiffness, self.damping, self.rest = (
            f(a, dtype=np.float64) for a in (model.stiffness, model.damping, model.rest)
        )
        self.n = n

    def arrays(self) -> KernelArrays:
        """The tree's :class:`KernelArrays`."""
        return self._tree


_CACHE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
# The last model looked up and its KernelModel: a call repeated on one model skips the dictionary (a weak reference,
# so it keeps no model alive; the lambda stands for a dead one).
_last: tuple = (lambda: None, None)


def kernel_model(model: Model) -> KernelModel:
    """The :class:`KernelModel` of a model, cached for as long as the model lives."""
    global _last
    ref, km = _last
    if ref() is model:
        return km
    km = _CACHE.get(model)
    if km is None:
        km = _CACHE[model] = KernelModel(model)
    _last = (weakref.ref(model), km)
    return km


@njit(cache=True)
def make_workspace(n: int, dtype=np.float64) -> KernelWorkspace:
    """The :class:`KernelWorkspace` of n bodies (allocate once, reuse per call); `dtype` np.complex128 for the
    complex-step evaluations of :func:`mass_matrix_and_bias_into` (the passes are dtype-generic: arithmetic,
    cos and sin only, so q + i·h·dq gives the exact directional derivative h·(dM, dF) in the imaginary part)."""
    return KernelWorkspace(np.empty((n + 1, _COLUMNS), dtype))


@njit(cache=True, fastmath=FUSED)
def mass_matrix_and_bias_into(body, q, qd, M, F, bodies):
    """Fill M (n, n) and F (n,) of Eq. 6 (gravity included, no spring-dampers) at (q, q') from the tree's one
    array: :func:`_forward_pass` (Eqs. 1-2, and Eq. 4 per body), then :func:`_backward_pass` (Eqs. 5-6: F by
    the RNEA, M by the CRBA); the cheapest call from Python.

    Args:
      body: (n + 1, 23) float64, :attr:`KernelArrays.body`.
      q: (n,) joint coordinates, rad or m.
      qd: (n,) joint rates, rad/s or m/s.
      M: (n, n) output, the mass matrix (kg·m², kg, kg·m).
      F: (n,) output, the bias forces (N·m or N).
      bodies: (n + 1, 49) float64 scratch (:attr:`KernelWorkspace.bodies`).
    """
    _mass_matrix_and_bias(body, q, qd, M, F, bodies)


@njit(cache=True, inline="always")
def _mass_matrix_and_bias(body, q, qd, M, F, B):
    """M and F of :func:`mass_matrix_and_bias_into` from the tree's `body` (n + 1, 23) and the workspace's
    `bodies` B (n + 1, 49)."""
    _forward_pass(body, q, qd, B)
    _backward_pass(body, B, M, F)


# The steps work on whole arrays with explicit indices and on scalars (3-vectors as three floats): no array
# view is made per body, whose reference counting would cost more than the arithmetic. They are inlined.

# -- small steps on 3-vectors held as scalars -----------------------------------------------------------------


@njit(cache=True, inline="always")
def _parent(body, i):
    """Body i's predecessor (-1: the base), from its row of :attr:`KernelArrays.body`."""
    return int(body[i, _PARENT])


@njit(cache=True, inline="always")
def _cross(a0, a1, a2, b0, b1, b2):
    """a x b."""
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@njit(cache=True, inline="always")
def _get3(B, i, col):
    """B[i, col : col + 3] as three floats."""
    return B[i, col], B[i, col + 1], B[i, col + 2]


@njit(cache=True, inline="always")
def _set3(B, i, col, a0, a1, a2):
    """B[i, col : col + 3] = (a0, a1, a2)."""
    B[i, col], B[i, col + 1], B[i, col + 2] = a0, a1, a2


@njit(cache=True, inline="always")
def _matvec(B, i, col, v0, v1, v2):
    """A v with A (3, 3) stored row-major in B[i, col : col + 9]."""
    return (
        B[i, col] * v0 + B[i, col + 1] * v1 + B[i, col + 2] * v2,
        B[i, col + 3] * v0 + B[i, col + 4] * v1 + B[i, col + 5] * v2,
        B[i, col + 6] * v0 + B[i, col + 7] * v1 + B[i, col + 8] * v2,
    )


@njit(cache=True, inline="always")
def _inertia_times(B, i, u0, u1, u2, u3, u4, u5):
    """I^c_i u: the (subtree) inertia of row i of B (first moment h, inertia J about the base origin, mass m) on
    the motion u (angular u0..u2, then linear); returns the force (moment about the base origin, then force)
    J ua + h x ul, m ul - h x ua as six floats."""
    h0, h1, h2 = _get3(B, i, _H)
    m = B[i, _MASS]
    a0, a1, a2 = _matvec(B, i, _J, u0, u1, u2)
    c0, c1, c2 = _cross(h0, h1, h2, u3, u4, u5)
    d0, d1, d2 = _cross(h0, h1, h2, u0, u1, u2)
    return a0 + c0, a1 + c1, a2 + c2, m * u3 - d0, m * u4 - d1, m * u5 - d2


@njit(cache=True, inline="always")
def _motion_times(B, k, f0, f1, f2, f3, f4, f5):
    """S_k . f, the motion of joint k paired with the force f (moment about the base origin f0..f2, force f3..f5)."""
    return (
        B[k, _SA] * f0
        + B[k, _SA + 1] * f1
        + B[k, _SA + 2] * f2
        + B[k, _SL] * f3
        + B[k, _SL + 1] * f4
        + B[k, _SL + 2] * f5
    )


# -- forward pass: Eqs. 1-2 along each reference chain, predecessors first; Eq. 4 per body ----------------------


@njit(cache=True, inline="always")
def _forward_pass(body, q, qd, B):
    """Eqs. 1-2 and Eq. 4 (at q'' = 0) for every body, predecessors first.

    Args:
      body: (n + 1, 23) :attr:`KernelArrays.body` (predecessors first).
      q: (n,) joint coordinates, rad or m.
      qd: (n,) joint rates, rad/s or m/s.
      B: (n + 1, 49) :attr:`KernelWorkspace.bodies`; fills columns T .. AL and each body's own load and inertia
        in the subtree block (the backward pass adds the successors').
    """
    n = q.size
    _base_row(body, B, n)
    for i in range(n):
        p = _parent(body, i)
        _place_joint(body, i, n if p < 0 else p, q[i], B)
        _joint_motion(i, p, qd[i], B)
        _body_inertia_and_load(body, i, B)


@njit(cache=True, inline="always")
def _base_row(body, B, n):
    """The base's row n: identity orientation, at the origin, at rest, accelerating by -g (gravity as Eq. 4's
    external force m g, carried by every body as a base acceleration)."""
    for c in range(_FA):
        B[n, c] = 0.0
    B[n, _T], B[n, _T + 4], B[n, _T + 8] = 1.0, 1.0, 1.0
    _set3(B, n, _AL, -body[n, 0], -body[n, 1], -body[n, 2])


@njit(cache=True, inline="always")
def _place_joint(body, i, p, q_i, B):
    """Eq. 1: body i's orientation T^i, origin o^i and joint motion S_i from its predecessor's row p.

    T^i = T^p R(axis, q_i) and o^i = o^p + T^p origin for a revolute joint, S_i = (e, o^i x e) with
    e = T^p axis; T^i = T^p and o^i = o^p + T^p (origin + q_i axis) for a prismatic one, S_i = (0, a).
    """
    x0, x1, x2 = _get3(body, i, _AXIS)
    s0, s1, s2 = _matvec(B, p, _T, x0, x1, x2)
    g0, g1, g2 = _get3(body, i, _ORIGIN)
    l0, l1, l2 = _matvec(B, p, _T, g0, g1, g2)
    o0, o1, o2 = B[p, _O] + l0, B[p, _O + 1] + l1, B[p, _O + 2] + l2
    if body[i, _REVOLUTE] != 0.0:
        _rotate(B, p, i, x0, x1, x2, q_i)
        _set3(B, i, _SA, s0, s1, s2)
        c0, c1, c2 = _cross(o0, o1, o2, s0, s1, s2)
        _set3(B, i, _SL, c0, c1, c2)
    else:
        for c in range(9):
            B[i, _T + c] = B[p, _T + c]
        o0, o1, o2 = o0 + q_i * s0, o1 + q_i * s1, o2 + q_i * s2
        _set3(B, i, _SA, 0.0, 0.0, 0.0)
        _set3(B, i, _SL, s0, s1, s2)
    _set3(B, i, _O, o0, o1, o2)


@njit(cache=True, inline="always")
def _rotate(B, p, i, x, y, z, angle):
    """T^i = T^p R, R the rotation by `angle` (rad) about the unit axis (x, y, z) (Rodrigues)."""
    c, s = np.cos(angle), np.sin(angle)
    C = 1.0 - c
    r00, r01, r02 = c + x * x * C, x * y * C - z * s, x * z * C + y * s
    r10, r11, r12 = y * x * C + z * s, c + y * y * C, y * z * C - x * s
    r20, r21, r22 = z * x * C - y * s, z * y * C + x * s, c + z * z * C
    for r in range(3):
        t0, t1, t2 = B[p, _T + 3 * r], B[p, _T + 3 * r + 1], B[p, _T + 3 * r + 2]
        B[i, _T + 3 * r] = t0 * r00 + t1 * r10 + t2 * r20
        B[i, _T + 3 * r + 1] = t0 * r01 + t1 * r11 + t2 * r21
        B[i, _T + 3 * r + 2] = t0 * r02 + t1 * r12 + t2 * r22


@njit(cache=True, inline="always")
def _joint_motion(i, p, qd_i, B):
    """Eq. 2: V_i = V_p + S_i q'_i and, at q'' = 0, A_i = A_p + q'_i V_i x S_i (Featherstone's cross product
    of motions: (w, v) x (sa, sl) = (w x sa, w x sl + v x sa))."""
    a0, a1, a2 = _get3(B, i, _SA)
    l0, l1, l2 = _get3(B, i, _SL)
    w0, w1, w2 = B[p, _W] + qd_i * a0, B[p, _W + 1] + qd_i * a1, B[p, _W + 2] + qd_i * a2
    v0, v1, v2 = B[p, _V] + qd_i * l0, B[p, _V + 1] + qd_i * l1, B[p, _V + 2] + qd_i * l2
    _set3(B, i, _W, w0, w1, w2)
    _set3(B, i, _V, v0, v1, v2)
    c0, c1, c2 = _cross(w0, w1, w2, a0, a1, a2)
    _set3(B, i, _AA, B[p, _AA] + qd_i * c0, B[p, _AA + 1] + qd_i * c1, B[p, _AA + 2] + qd_i * c2)
    c0, c1, c2 = _cross(w0, w1, w2, l0, l1, l2)
    d0, d1, d2 = _cross(v0, v1, v2, a0, a1, a2)
    _set3(B, i, _AL, B[p, _AL] + qd_i * (c0 + d0), B[p, _AL + 1] + qd_i * (c1 + d1), B[p, _AL + 2] + qd_i * (c2 + d2))


@njit(cache=True, inline="always")
def _body_inertia_and_load(body, i, B):
    """Eq. 4 at q'' = 0 for body i, and its spatial inertia in the base frame for the composite of Eq. 5.

    With x = o^i + T^i c the mass centre (Eq. 1b), Ic = T^i I T^iᵀ its inertia about x in the base frame and
    a_x = a + alpha x x + w x (v + w x x) its acceleration at q'' = 0 (from the spatial acceleration (alpha, a)
    and velocity (w, v)): the force f = m a_x and the moment about the base origin x x f + Ic alpha + w x Ic w
    (Newton and Euler). The inertia: mass m, first moment m x and J = Ic + m (|x|² 1 - x xᵀ) about the base origin.
    """
    kind = body[i, _INERTIA_KIND]
    if kind == _NO_INERTIA:  # a connector: no load, no inertia
        for c in range(_FA, _FA + _SUBTREE):
            B[i, c] = 0.0
        return
    m = body[i, _M]
    c0, c1, c2 = _matvec(B, i, _T, body[i, _COM], body[i, _COM + 1], body[i, _COM + 2])
    x0, x1, x2 = B[i, _O] + c0, B[i, _O + 1] + c1, B[i, _O + 2] + c2
    if kind == _DIAGONAL:
        i00, i01, i02, i11, i12, i22 = _rotated_diagonal_inertia(body, i, B)
    else:
        i00, i01, i02, i11, i12, i22 = _rotated_inertia(body, i, B)
    w0, w1, w2 = _get3(B, i, _W)
    v0, v1, v2 = _get3(B, i, _V)
    e0, e1, e2 = _cross(w0, w1, w2, x0, x1, x2)
    e0, e1, e2 = _cross(w0, w1, w2, v0 + e0, v1 + e1, v2 + e2)  # w x (velocity of x)
    a0, a1, a2 = _get3(B, i, _AA)
    d0, d1, d2 = _cross(a0, a1, a2, x0, x1, x2)
    f0, f1, f2 = m * (B[i, _AL] + d0 + e0), m * (B[i, _AL + 1] + d1 + e1), m * (B[i, _AL + 2] + d2 + e2)
    p0, p1, p2 = i00 * w0 + i01 * w1 + i02 * w2, i01 * w0 + i11 * w1 + i12 * w2, i02 * w0 + i12 * w1 + i22 * w2
    g0, g1, g2 = _cross(w0, w1, w2, p0, p1, p2)
    n0, n1, n2 = _cross(x0, x1, x2, f0, f1, f2)
    n0 += g0 + i00 * a0 + i01 * a1 + i02 * a2
    n1 += g1 + i01 * a0 + i11 * a1 + i12 * a2
    n2 += g2 + i02 * a0 + i12 * a1 + i22 * a2
    _set3(B, i, _FA, n0, n1, n2)
    _set3(B, i, _FL, f0, f1, f2)
    _set3(B, i, _H, m * x0, m * x1, m * x2)
    B[i, _MASS] = m
    xx = x0 * x0 + x1 * x1 + x2 * x2
    _set_symmetric(
        B, i, _J, i00 + m * (xx - x0 * x0), i01 - m * x0 * x1, i02 - m * x0 * x2,
        i11 + m * (xx - x1 * x1), i12 - m * x1 * x2, i22 + m * (xx - x2 * x2),
    )  # fmt: skip


@njit(cache=True, inline="always")
def _rotated_inertia(body, i, B):
    """T^i I T^iᵀ (body i's inertia about its mass centre, base frame): its entries 00, 01, 02, 11, 12, 22."""
    k0, k1, k2 = _row_times(B, i, 0, body, i, _INERTIA)  # row 0 of T I
    l0, l1, l2 = _row_times(B, i, 1, body, i, _INERTIA)
    m0, m1, m2 = _row_times(B, i, 2, body, i, _INERTIA)
    return (
        k0 * B[i, _T] + k1 * B[i, _T + 1] + k2 * B[i, _T + 2],
        k0 * B[i, _T + 3] + k1 * B[i, _T + 4] + k2 * B[i, _T + 5],
        k0 * B[i, _T + 6] + k1 * B[i, _T + 7] + k2 * B[i, _T + 8],
        l0 * B[i, _T + 3] + l1 * B[i, _T + 4] + l2 * B[i, _T + 5],
        l0 * B[i, _T + 6] + l1 * B[i, _T + 7] + l2 * B[i, _T + 8],
        m0 * B[i, _T + 6] + m1 * B[i, _T + 7] + m2 * B[i, _T + 8],
    )


@njit(cache=True, inline="always")
def _rotated_diagonal_inertia(body, i, B):
    """:func:`_rotated_inertia` of a diagonal I = diag(d): (T^i I T^iᵀ)_rs = Σ_k d_k T_rk T_sk."""
    d0, d1, d2 = body[i, _INERTIA], body[i, _INERTIA + 4], body[i, _INERTIA + 8]
    t00, t01, t02 = _get3(B, i, _T)
    t10, t11, t12 = _get3(B, i, _T + 3)
    t20, t21, t22 = _get3(B, i, _T + 6)
    u00, u01, u02 = d0 * t00, d1 * t01, d2 * t02  # row 0 of T I
    u10, u11, u12 = d0 * t10, d1 * t11, d2 * t12
    return (
        u00 * t00 + u01 * t01 + u02 * t02,
        u00 * t10 + u01 * t11 + u02 * t12,
        u00 * t20 + u01 * t21 + u02 * t22,
        u10 * t10 + u11 * t11 + u12 * t12,
        u10 * t20 + u11 * t21 + u12 * t22,
        d0 * t20 * t20 + d1 * t21 * t21 + d2 * t22 * t22,
    )


@njit(cache=True, inline="always")
def _row_times(B, i, r, A, k, col):
    """Row r of T^i (in B[i, _T :]) times the 3x3 matrix stored row-major in A[k, col : col + 9]."""
    t0, t1, t2 = B[i, _T + 3 * r], B[i, _T + 3 * r + 1], B[i, _T + 3 * r + 2]
    return (
        t0 * A[k, col] + t1 * A[k, col + 3] + t2 * A[k, col + 6],
        t0 * A[k, col + 1] + t1 * A[k, col + 4] + t2 * A[k, col + 7],
        t0 * A[k, col + 2] + t1 * A[k, col + 5] + t2 * A[k, col + 8],
    )


@njit(cache=True, inline="always")
def _set_symmetric(B, i, col, a00, a01, a02, a11, a12, a22):
    """B[i, col : col + 9] = the symmetric 3x3 matrix with these entries, row-major."""
    B[i, col], B[i, col + 1], B[i, col + 2] = a00, a01, a02
    B[i, col + 3], B[i, col + 4], B[i, col + 5] = a01, a11, a12
    B[i, col + 6], B[i, col + 7], B[i, col + 8] = a02, a12, a22


# -- backward pass: Eq. 5 accumulated towards the base, Eq. 6 projected on the joints ---------------------------


@njit(cache=True, inline="always")
def _backward_pass(body, B, M, F):
    """Eqs. 5-6 for every body, leaves first: F_i = S_i . f_i (RNEA), M's column i above the diagonal,
    M[k, i] = S_k . I^c_i S_i for k on i's chain (CRBA), then the subtree's block added into the predecessor's.

    Args:
      body: (n + 1, 23) :attr:`KernelArrays.body`.
      B: (n + 1, 49) :attr:`KernelWorkspace.bodies` after :func:`_forward_pass`; completes the subtree block.
      M: (n, n) output, kg·m², kg, kg·m.
      F: (n,) output, N·m or N.
    """
    n = F.size
    M[:] = 0.0  # joints on no common chain; the others are set below
    for i in range(n - 1, -1, -1):
        f0, f1, f2 = _get3(B, i, _FA)
        f3, f4, f5 = _get3(B, i, _FL)
        F[i] = _motion_times(B, i, f0, f1, f2, f3, f4, f5)
        u0, u1, u2 = _get3(B, i, _SA)
        u3, u4, u5 = _get3(B, i, _SL)
        u0, u1, u2, u3, u4, u5 = _inertia_times(B, i, u0, u1, u2, u3, u4, u5)
        k = i
        while k >= 0:  # i itself and the joints on its chain, run by run (no wait for each predecessor's index)
            run = int(body[k, _RUN])
            for j in range(k, run - 1, -1):
                v = _motion_times(B, j, u0, u1, u2, u3, u4, u5)
                M[j, i] = v
                M[i, j] = v
            k = _parent(body, run)
        p = _parent(body, i)
        if p >= 0:
            for c in range(_FA, _FA + _SUBTREE):
                B[p, c] += B[i, c]


# The one signature :func:`fast_mass_matrix_and_bias` compiles: Numba's dispatcher refuses (TypeError, before any
# compilation) every other kind of q and q', which are then converted once.
_EVALUATE = "boolean(float64[:, ::1], float64[::1], float64[::1], float64[:, ::1], float64[::1])"


def _evaluate(tables, q, qd, M, F):
    """:func:`mass_matrix_and_bias_into` on :attr:`KernelModel.tables` of n = F.size bodies; False, with nothing
    done, when the tables are not of n bodies or q, q' or M not of n entries."""
    n = F.size
    if tables.shape[0] != 2 * (n + 1) or q.size != n or qd.size != n or M.shape[0] != n or M.shape[1] != n:
        return False
    _mass_matrix_and_bias(tables[: n + 1], q, qd, M, F, tables[n + 1 :])
    return True


_evaluate_compiled = None  # _evaluate compiled for _EVALUATE, on first use (a signature compiles at once)


def _compile_evaluate():
    """:data:`_evaluate_compiled`, compiled (or loaded from the disk cache) now if not yet."""
    global _evaluate_compiled
    if _evaluate_compiled is None:
        _evaluate_compiled = njit(_EVALUATE, cache=True, fastmath=FUSED)(_evaluate)
    return _evaluate_compiled


def fast_mass_matrix_and_bias(model: Model, q, qd, out: tuple | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Compiled M(q) (n, n) and F(q, q') (n,); same contract as
    :func:`rfemb.dynamics._newton_euler.mass_matrix_and_bias` without external loads.

    Args:
      model: the tree.
      q: (n,) joint coordinates, rad or m.
      qd: (n,) joint rates, rad/s or m/s.
      out: optional (M, F), float64 C-contiguous arrays (n, n) and (n,) to fill and return instead of new ones
        (a loop's evaluations without allocating, as Pinocchio's crba and rnea fill their `data`).

    The model's scratch is shared by the calls: the kernel holds the GIL, so threads take turns.

    Raises:
      ModelError: q or q' is not n numbers, or `out` not such arrays.
    """
    km = kernel_model(model)
    n = km.n
    M, F = (np.empty((n, n)), np.empty(n)) if out is None else out
    evaluate = _evaluate_compiled or _compile_evaluate()
    try:
        done = evaluate(km.tables, q, qd, M, F)
    except TypeError:  # not C-contiguous float64 arrays: the inputs are converted once, the outputs must be
        done = evaluate(km.tables, _vector(q, "q", n), _vector(qd, "qd", n), *_outputs(M, F))
    if not done:
        got = f"q {np.shape(q)}, qd {np.shape(qd)}" + ("" if out is None else f", M {M.shape}, F {F.shape}")
        raise ModelError(f"fast_mass_matrix_and_bias: expected q, qd ({n},) and M ({n}, {n}), F ({n},); got {got}")
    return M, F


def _vector(x, name: str, n: int) -> np.ndarray:
    """x as a C-contiguous float64 vector; ModelError if it is not one of numbers."""
    try:
        v = np.ascontiguousarray(x, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise ModelError(f"fast_mass_matrix_and_bias: {name} must be {n} numbers ({e})") from None
    if v.ndim != 1:
        raise ModelError(f"fast_mass_matrix_and_bias: {name} must have shape ({n},), got {v.shape}")
    return v


def _outputs(M, F) -> tuple[np.ndarray, np.ndarray]:
    """(M, F) if both are C-contiguous float64 arrays of 2 and 1 dimensions, else ModelError."""
    for name, a, ndim in (("M", M, 2), ("F", F, 1)):
        if not (isinstance(a, np.ndarray) and a.dtype == np.float64 and a.ndim == ndim and a.flags.c_contiguous):
            raise ModelError(
                f"fast_mass_matrix_and_bias: out's {name} must be a C-contiguous float64 array of {ndim} dimensions"
            )
    return M, F
