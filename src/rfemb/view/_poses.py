"""Poses of everything drawn, from joint coordinates, by rfemb's own compiled kinematics (paper, Eqs. 1a-1b).

The deflection is magnified by scaling the beam's SDE coordinates about the rigid
configuration (all SDE angles zero) before the kinematics: the robot's motion stays exact and
the beam's bending, static sag included, is drawn `magnification` times larger.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rfemb.dynamics._frames import poses as chain_poses
from rfemb.model import Model
from rfemb.view._layout import WORLD, Layout

__all__ = ["Poses", "poses", "quaternions", "magnified"]


@dataclass(frozen=True, eq=False)
class Poses:
    """Poses at N instants; m + 1 rigid elements, L links, F named frames.

    Attributes:
      element_start: (N, m + 1, 3) m, the clamp-side end of RFE_0 .. RFE_m.
      element_length: (N, m + 1) m.
      element_wxyz: (N, m + 1, 4) orientation of each element (columns: beam direction,
        bending axis 1, bending axis 2) as unit quaternions (w, x, y, z).
      link_start, link_end: (N, L, 3) m.
      frame_position: (N, F, 3) m.  frame_wxyz: (N, F, 4).
      tip: (N, 3) m, the beam's free end (zeros without a beam).
    """

    element_start: np.ndarray
    element_length: np.ndarray
    element_wxyz: np.ndarray
    link_start: np.ndarray
    link_end: np.ndarray
    frame_position: np.ndarray
    frame_wxyz: np.ndarray
    tip: np.ndarray


def magnified(layout: Layout, q: np.ndarray, magnification: float) -> np.ndarray:
    """(N, n) joint coordinates with the beam's SDE coordinates multiplied by `magnification`."""
    q = np.array(q, dtype=float, copy=True)
    q[..., layout.sde_joints] *= magnification
    return q


def poses(model: Model, layout: Layout, q: np.ndarray, magnification: float = 1.0) -> Poses:
    """The :class:`Poses` of every drawn part at joint coordinates q (N, n), rad (m)."""
    q = magnified(layout, np.atleast_2d(q), magnification)
    N, L, F = q.shape[0], len(layout.link_bodies), len(layout.frames)
    frame_bodies = [model.frames[f][0] for f in layout.frames]
    frame_local = [model.frames[f][1] for f in layout.frames]
    m1 = len(layout.carriers)
    beam_bodies = [*layout.carriers[:1], *layout.sde_bodies, *layout.carriers[-1:], *layout.carriers] if m1 else []
    beam_points = [layout.clamp_local, *np.zeros((len(layout.sde_bodies), 3)), layout.tip_local, *np.zeros((m1, 3))]
    bodies = [*layout.link_bodies.ravel(), *frame_bodies, *beam_bodies]
    points = [*layout.link_points.reshape(-1, 3), *frame_local, *(beam_points if m1 else [])]
    position, rotation = _points(model, q, np.array(bodies, dtype=int), np.array(points, dtype=float).reshape(-1, 3))
    links = position[:, : 2 * L].reshape(N, L, 2, 3)
    frames = slice(2 * L, 2 * L + F)
    beam = slice(2 * L + F, None)
    joints, carried = position[:, beam][:, : m1 + 1], rotation[:, beam][:, m1 + 1 :]  # (N, m + 2, 3), (N, m + 1, 3, 3)
    return Poses(
        joints[:, :-1],
        np.linalg.norm(np.diff(joints, axis=1), axis=-1),
        quaternions(carried @ layout.axes) if m1 else np.zeros((N, 0, 4)),
        links[:, :, 0],
        links[:, :, 1],
        position[:, frames],
        quaternions(rotation[:, frames]),
        joints[:, -1] if m1 else np.zeros((N, 3)),
    )


def _points(model: Model, q: np.ndarray, bodies: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Positions (N, P, 3) m and orientations (N, P, 3, 3) of P points fixed to bodies (:data:`WORLD` for
    the base) at q (N, n): the compiled chain kinematics (:mod:`rfemb.dynamics._frames`) for the moving ones."""
    N = q.shape[0]
    position = np.broadcast_to(points, (N,) + points.shape).copy()
    rotation = np.broadcast_to(np.eye(3), (N, len(bodies), 3, 3)).copy()
    moving = np.flatnonzero(bodies != WORLD)
    if moving.size:
        position[:, moving], rotation[:, moving] = chain_poses(model, q, bodies[moving], points[moving])
    return position, rotation


def quaternions(R: np.ndarray) -> np.ndarray:
    """Unit quaternions (w, x, y, z) (..., 4) of rotation matrices R (..., 3, 3), w ≥ 0
    (Shepperd's method: the largest of the four squared components picks the formula)."""
    R = np.asarray(R, dtype=float)
    m00, m11, m22 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]
    squares = np.stack([1 + m00 + m11 + m22, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22], -1)
    pick = np.argmax(squares, axis=-1)
    s = 2.0 * np.sqrt(np.maximum(np.take_along_axis(squares, pick[..., None], -1)[..., 0], 1e-300))
    d21, d02, d10 = R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]
    s21, s02, s10 = R[..., 2, 1] + R[..., 1, 2], R[..., 0, 2] + R[..., 2, 0], R[..., 1, 0] + R[..., 0, 1]
    candidates = np.stack(
        [
            np.stack([s / 4, d21 / s, d02 / s, d10 / s], -1),
            np.stack([d21 / s, s / 4, s10 / s, s02 / s], -1),
            np.stack([d02 / s, s10 / s, s / 4, s21 / s], -1),
            np.stack([d10 / s, s02 / s, s21 / s, s / 4], -1),
        ],
        -2,
    )
    quat = np.take_along_axis(candidates, pick[..., None, None], -2)[..., 0, :]
    quat = np.where(quat[..., :1] < 0, -quat, quat)
    return quat / np.linalg.norm(quat, axis=-1, keepdims=True)
