"""Chain kinematics of a tree in joint coordinates (paper, Eqs. 1-3).

All vectors are in the base (motionless) frame. Notation follows the paper: T^i is the
orientation of B^i, x^i the position of its mass centre, e^k / a^k the rotation /
translation unit vectors of joint J^k (zero for the other kind), l^{ki} the body vector of
B^k on the reference chain of B^i, A^{1,i} and A^{2,i} the Jacobian tables, x^{i,R} and
omega^{i,R} the acceleration remainders.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rfemb.model import Model

__all__ = ["Kinematics", "kinematics", "relative_rotations", "orientations", "positions", "frame_position"]


def _skew(v: np.ndarray) -> np.ndarray:
    """Cross-product matrices, (..., 3) -> (..., 3, 3), skew(v) @ w = v x w."""
    S = np.zeros(v.shape + (3,))
    S[..., 0, 1], S[..., 0, 2] = -v[..., 2], v[..., 1]
    S[..., 1, 0], S[..., 1, 2] = v[..., 2], -v[..., 0]
    S[..., 2, 0], S[..., 2, 1] = -v[..., 1], v[..., 0]
    return S


def _cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """u x v along the last axis, broadcasting (a lean np.cross for small arrays)."""
    u0, u1, u2 = u[..., 0], u[..., 1], u[..., 2]
    v0, v1, v2 = v[..., 0], v[..., 1], v[..., 2]
    return np.stack([u1 * v2 - u2 * v1, u2 * v0 - u0 * v2, u0 * v1 - u1 * v0], axis=-1)


def relative_rotations(model: Model, q: np.ndarray) -> np.ndarray:
    """Relative orientation matrices R^j of the joints (Rodrigues' formula).

    Args:
      q: (..., n) joint coordinates, rad or m.
    Returns:
      (..., n, 3, 3); identity for prismatic joints.
    """
    angle = np.where(model.is_revolute, q, 0.0)
    K = _skew(model.axis)
    s, c = np.sin(angle)[..., None, None], np.cos(angle)[..., None, None]
    return np.eye(3) + s * K + (1.0 - c) * (K @ K)


def orientations(model: Model, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 1a: T^i = product of R^j along the reference chain of B^i.

    Args:
      q: (..., n).
    Returns:
      T: (..., n, 3, 3) orientation of every body;
      T_parent: (..., n, 3, 3) orientation of every body's predecessor (identity for B^0).
    """
    R = relative_rotations(model, q)
    T_ext = np.empty(R.shape[:-3] + (model.n + 1, 3, 3))
    T_ext[..., 0, :, :] = np.eye(3)
    for i, p in enumerate(model.parent):
        T_ext[..., i + 1, :, :] = T_ext[..., p + 1, :, :] @ R[..., i, :, :]
    return T_ext[..., 1:, :, :], T_ext[..., model.parent + 1, :, :]


def positions(model: Model, q: np.ndarray, T: np.ndarray, T_parent: np.ndarray):
    """Eq. 1b: positions as sums of body vectors along the reference chains.

    Every joint adds the vector from its predecessor's origin to its own origin,
    T^{p} (origin + q·axis) (the slide only for prismatic joints); the ancestor table sums
    those vectors along each chain.

    Args:
      q: (..., n).  T, T_parent: (..., n, 3, 3) from :func:`orientations`.
    Returns:
      joint_point: (..., n, 3) m, point of J^i on its predecessor (start of l^{ii});
      origin: (..., n, 3) m, origin of B^i (= joint_point plus the slide);
      com: (..., n, 3) m, mass centres x^i.
    """
    slide = np.where(model.is_revolute, 0.0, q)[..., None] * model.axis
    slide_world = (T_parent @ slide[..., None])[..., 0]
    step = (T_parent @ model.origin[..., None])[..., 0] + slide_world
    origin = model.chain @ step
    joint_point = origin - slide_world
    com = origin + (T @ model.com[..., None])[..., 0]
    return joint_point, origin, com


def frame_position(model: Model, q: np.ndarray, frame: str) -> np.ndarray:
    """Position (..., 3), m, of a named frame for joint coordinates q (..., n)."""
    body, local = model.frames[frame]
    T, T_parent = orientations(model, q)
    _, origin, _ = positions(model, q, T, T_parent)
    return origin[..., body, :] + T[..., body, :, :] @ local


@dataclass(frozen=True, eq=False)
class Kinematics:
    """Kinematic state of every body at one (q, q'); shapes with n bodies/coordinates.

    Attributes:
      T: (n, 3, 3) orientations T^i (Eq. 1a).
      joint_point, origin, com: (n, 3) m; com holds x^i (Eq. 1b).
      e, a: (n, 3) rotation / translation unit vectors of the joints (zero for the other kind).
      omega: (n, 3) rad/s (Eq. 2a).  com_velocity: (n, 3) m/s (Eq. 2b).
      A1, A2: (n, 3, n) Jacobian tables A^{1,i}, A^{2,i}: x'^i = A1[i] q', omega^i = A2[i] q' (Eq. 3a-b).
      omega_R: (n, 3) rad/s², com_accel_R: (n, 3) m/s²: acceleration remainders (Eq. 3c-d).
    """

    T: np.ndarray
    joint_point: np.ndarray
    origin: np.ndarray
    com: np.ndarray
    e: np.ndarray
    a: np.ndarray
    omega: np.ndarray
    com_velocity: np.ndarray
    A1: np.ndarray
    A2: np.ndarray
    omega_R: np.ndarray
    com_accel_R: np.ndarray


def kinematics(model: Model, q: np.ndarray, qd: np.ndarray) -> Kinematics:
    """Positions, velocities, Jacobian tables and acceleration remainders (Eqs. 1-3).

    Args:
      q: (n,) joint coordinates.  qd: (n,) joint velocities.
    """
    T, T_parent = orientations(model, q)
    joint_point, origin, com = positions(model, q, T, T_parent)
    axis_world = np.einsum("kab,kb->ka", T_parent, model.axis)
    rev = model.is_revolute[:, None]
    e = np.where(rev, axis_world, 0.0)
    a = np.where(rev, 0.0, axis_world)
    chain = model.ancestors  # chain[i, k]: k <= i

    # Eq. 2a-2b grouped by joint rates give the tables of Eq. 3:
    #   omega^i = sum_k q'_k e^k,   x'^i = sum_k q'_k (a^k + e^k x (x^i - joint_point^k))
    lever = com[:, None, :] - joint_point[None, :, :]  # (i, k, 3)
    A1 = np.where(chain[:, :, None], a[None] + _cross(e[None], lever), 0.0).transpose(0, 2, 1)
    A2 = np.where(chain[:, :, None], e[None], 0.0).transpose(0, 2, 1)
    omega = A2 @ qd
    com_velocity = A1 @ qd

    # Eq. 2c remainder: omega^{i,R} = sum_k q'_k omega^k x e^k
    omega_R = chain.astype(float) @ (qd[:, None] * _cross(omega, e))

    # Eq. 2d remainder: x^{i,R} = sum_k [omega^{k,R} x l^{ki} + 2 p'_k omega^k x a^k
    #                                    + omega^k x (omega^k x l^{ki})]
    # l^{ki} runs from joint_point^k to the next joint point on the chain to i (or to x^i).
    nxt = model.chain_next
    end = np.where((nxt >= 0)[:, :, None], joint_point[np.maximum(nxt, 0)], com[:, None, :])
    l = end - joint_point[None, :, :]  # (i, k, 3)
    w = omega[None, :, :]
    terms = _cross(omega_R[None], l) + _cross(w, _cross(w, l)) + 2.0 * (qd[:, None] * _cross(omega, a))[None]
    com_accel_R = np.where(chain[:, :, None], terms, 0.0).sum(axis=1)

    return Kinematics(T, joint_point, origin, com, e, a, omega, com_velocity, A1, A2, omega_R, com_accel_R)
