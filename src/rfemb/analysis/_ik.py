"""Inverse kinematics of a frame: the joint coordinates that put it at a position and an orientation.

A frame is a named frame of the model (its position, its body's orientation) or a body, by the name
of its joint (its origin and orientation). For a redundant arm the least change of the joint
coordinates is taken: min ½|q - q₀|² subject to the frame's position and orientation errors being
zero and the joints within their position bounds (SciPy's SLSQP), then polished by SciPy's bounded
least squares on the errors alone (the Jacobian e_k × (p - p_k) and e_k for a revolute joint k on the
frame's chain, a_k and 0 for a prismatic one: the position's exact, the orientation's exact at the
solution, where the rotation vector's error vanishes, which is where the polish ends). The orientation error is the
rotation vector of R(q) R_targetᵀ (rad), the position error the distance (m).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rfemb._errors import ModelError
from rfemb.dynamics import kinematics, orientations, positions
from rfemb.model import Model

__all__ = ["FrameSolution", "frame_pose", "solve_frame", "TOLERANCE"]

TOLERANCE = 1e-9
"""m and rad: the largest position and orientation error :func:`solve_frame` accepts."""


@dataclass(frozen=True, eq=False)
class FrameSolution:
    """The joint coordinates that bring a frame to its target.

    Attributes:
      q: (n,) the solved coordinates (only `joints` differ from the start).  joints: (k,) the moved joints.
      position: (3,) m, the target position (base frame).  orientation: (3, 3) the target orientation.
      position_error: m.  orientation_error: rad.
    """

    q: np.ndarray
    joints: tuple
    position: np.ndarray
    orientation: np.ndarray
    position_error: float
    orientation_error: float


def _body_and_offset(model: Model, frame: str) -> tuple[int, np.ndarray]:
    """(body index, (3,) offset in the body frame) of a named frame or of a body by its joint's name."""
    if frame in model.frames:
        body, local = model.frames[frame]
        return int(body), np.asarray(local, dtype=float)
    if frame in model.names:
        return model.names.index(frame), np.zeros(3)
    known = ", ".join([*model.frames, *model.names])
    raise ModelError(f"unknown frame {frame!r}; expected a frame or a body of the model ({known})")


def frame_pose(model: Model, q: np.ndarray, frame: str) -> tuple[np.ndarray, np.ndarray]:
    """((3,) m position, (3, 3) orientation) of `frame` (a named frame or a body) at coordinates q (n,)."""
    body, local = _body_and_offset(model, frame)
    T, T_parent = orientations(model, np.asarray(q, dtype=float))
    _, origin, _ = positions(model, q, T, T_parent)
    return origin[body] + T[body] @ local, T[body]


def _rotation_vector(R: np.ndarray) -> np.ndarray:
    """(3,) rad, the rotation vector of a rotation matrix."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(R).as_rotvec()


def solve_frame(
    model: Model,
    q_start: np.ndarray,
    frame: str,
    position: np.ndarray,
    orientation: np.ndarray,
    joints,
    bounds: np.ndarray | None = None,
) -> FrameSolution:
    """The least change of `joints` from `q_start` that puts `frame` at `position` with `orientation`.

    Args:
      model: the tree.  q_start: (n,) the start coordinates.  frame: a named frame or a body.
      position: (3,) m, base frame.  orientation: (3, 3) rotation matrix, base frame.
      joints: (k,) indices of the joints allowed to move.
      bounds: (k, 2) lower and upper position bounds of `joints` (default none).

    Raises:
      ModelError: bad input, a start outside the bounds, or a target out of reach (error > :data:`TOLERANCE`).
    """
    from scipy.optimize import least_squares, minimize

    body, local = _body_and_offset(model, frame)
    joints = tuple(int(j) for j in joints)
    q_start = np.asarray(q_start, dtype=float)
    target_p = np.asarray(position, dtype=float)
    target_R = np.asarray(orientation, dtype=float)
    if target_p.shape != (3,) or not np.isfinite(target_p).all():
        raise ModelError(f"target position must be 3 finite numbers (m), got {position!r}")
    if target_R.shape != (3, 3) or np.abs(target_R @ target_R.T - np.eye(3)).max() > 1e-9:
        raise ModelError("target orientation must be a 3 × 3 rotation matrix")
    on_chain = [j for j in joints if model.ancestors[body, j]]
    if not on_chain:
        raise ModelError(f"none of the joints to move is on the chain of frame {frame!r}")
    k = len(joints)
    lo, hi = (np.full(k, -np.inf), np.full(k, np.inf)) if bounds is None else np.asarray(bounds, dtype=float).T
    x0 = q_start[list(joints)]
    if ((x0 < lo) | (x0 > hi)).any():
        bad = int(np.argmax((x0 < lo) | (x0 > hi)))
        raise ModelError(
            f"joint {model.names[joints[bad]]!r} starts at {x0[bad]:.6g}, outside its bounds [{lo[bad]:g}, {hi[bad]:g}]"
        )

    def full(x):
        q = q_start.copy()
        q[list(joints)] = x
        return q

    def errors(x):
        p, R = frame_pose(model, full(x), frame)
        return np.concatenate([p - target_p, _rotation_vector(R @ target_R.T)])

    def jacobian(x):
        kin = kinematics(model, full(x), np.zeros(model.n))
        p = kin.origin[body] + kin.T[body] @ local
        J = np.zeros((6, k))
        for col, j in enumerate(joints):
            if model.ancestors[body, j]:
                J[:3, col] = np.cross(kin.e[j], p - kin.joint_point[j]) + kin.a[j]
                J[3:, col] = kin.e[j]
        return J

    try:
        with np.errstate(invalid="ignore", over="ignore"):
            x = _least_change(minimize, x0, lo, hi, errors, jacobian)
    except (ValueError, np.linalg.LinAlgError):  # SLSQP may diverge on a target out of reach
        x = x0
    x = least_squares(errors, x, jac=jacobian, bounds=(lo, hi), xtol=1e-15, ftol=1e-15, gtol=1e-15).x
    e = errors(x)
    solution = FrameSolution(
        full(x), joints, target_p, target_R, float(np.linalg.norm(e[:3])), float(np.linalg.norm(e[3:]))
    )
    if not max(solution.position_error, solution.orientation_error) <= TOLERANCE:
        why = "within the joints' bounds" if np.isfinite([lo, hi]).any() else "(no bounds)"
        if len(on_chain) < 6:  # joints off the frame's chain do not move it
            why += f" with {len(on_chain)} joints on its chain for its 6 position and orientation equations"
        raise ModelError(
            f"frame {frame!r} cannot reach the target {why}: left "
            f"{solution.position_error:.3g} m and {math.degrees(solution.orientation_error):.3g}°"
        )
    return solution


def _least_change(minimize, x0, lo, hi, errors, jacobian) -> np.ndarray:
    """(k,) SLSQP's min ½|x - x0|² subject to errors(x) = 0 within [lo, hi] (x0 if it diverges)."""
    found = minimize(
        lambda x: 0.5 * float((x - x0) @ (x - x0)),
        x0,
        jac=lambda x: x - x0,
        bounds=list(zip(np.where(np.isfinite(lo), lo, None), np.where(np.isfinite(hi), hi, None))),
        constraints=[{"type": "eq", "fun": errors, "jac": jacobian}],
        method="SLSQP",
        options={"maxiter": 200, "ftol": 1e-14},
    )
    return np.clip(found.x, lo, hi) if np.isfinite(found.x).all() else x0
