"""Point-to-point tasks in Cartesian space: a frame moved by a displacement, its end pose by inverse kinematics.

:func:`frame_target` turns "move `frame` by Δp (base frame), its orientation kept or ending as it is
at a reference configuration" into the end positions of the scenario's held joints on the frame's
chain (:func:`rfemb.analysis._ik.solve_frame`: the least joint change, within position bounds),
which :func:`rfemb.analysis.plan_stop` (``target=``) plans in joint space. :func:`held_at` sets the
start pose.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from rfemb._errors import ModelError
from rfemb.analysis._ik import FrameSolution, _body_and_offset, frame_pose, solve_frame
from rfemb.analysis._modes import frame_jacobian
from rfemb.analysis._scenario import Scenario
from rfemb.model import Locked

__all__ = ["FrameTarget", "frame_target", "task_joints", "held_at", "along_bending"]


@dataclass(frozen=True, eq=False)
class FrameTarget:
    """A Cartesian task solved into joint targets.

    Attributes:
      frame: the moved frame.  displacement: (3,) m, base frame.
      target: {joint index: end position rad (m)}, every joint of :func:`task_joints`.
      start: (k,) their start positions.  solution: the :class:`rfemb.analysis._ik.FrameSolution`.
    """

    frame: str
    displacement: np.ndarray
    target: dict
    start: np.ndarray
    solution: FrameSolution

    @property
    def position_error(self) -> float:
        """m, the frame's distance from its target at the solved pose."""
        return self.solution.position_error

    @property
    def orientation_error(self) -> float:
        """rad, the angle between the frame's orientation at the solved pose and the target one."""
        return self.solution.orientation_error


def task_joints(scenario: Scenario, frame: str) -> tuple:
    """The joints a Cartesian task of `frame` moves: the held (:class:`rfemb.model.Locked`) joints on its
    chain but the gripper (a locked clamp holding the beam), in model order."""
    body, _ = _body_and_offset(scenario.model, frame)
    chain = scenario.model.ancestors[body]
    return tuple(
        j
        for j, drive in sorted(scenario.drives.items())
        if isinstance(drive, Locked) and chain[j] and j != scenario.gripper_joint
    )


def _held_pose(scenario: Scenario) -> np.ndarray:
    """(n,) the scenario's coordinates at t = 0: every driven joint where its drive starts (a held one at its
    value), the free ones undeflected."""
    q = np.zeros(scenario.model.n)
    for j, drive in scenario.drives.items():
        q[j] = float(np.asarray(drive(0.0)[0]))
    return q


def _check_chain_held(scenario: Scenario, frame: str) -> None:
    """ModelError when a driven joint on `frame`'s chain is not held: its motion would move the frame during the
    task, which the inverse kinematics (at t = 0) does not see."""
    body, _ = _body_and_offset(scenario.model, frame)
    chain = scenario.model.ancestors[body]
    for j, drive in sorted(scenario.drives.items()):
        if chain[j] and not isinstance(drive, Locked):
            raise ModelError(
                f"joint {scenario.model.names[j]!r} on frame {frame!r}'s chain is driven by {type(drive).__name__}: "
                "a Cartesian task needs every driven joint there held (Locked)"
            )


def held_at(scenario: Scenario, pose: dict) -> Scenario:
    """`scenario` with the held joints of `pose` ({joint index: position}) held there instead."""
    drives = dict(scenario.drives)
    for j, value in pose.items():
        if not isinstance(drives.get(j), Locked):
            raise ModelError(f"joint {scenario.model.names[j]!r} is not held by a Locked drive: cannot set its start")
        drives[j] = Locked(float(value))
    return dataclasses.replace(scenario, drives=drives)


def frame_target(
    scenario: Scenario,
    frame: str,
    displacement,
    *,
    orientation_at=None,
    bounds=None,
) -> FrameTarget:
    """The end positions of the held joints that move `frame` by `displacement` from the scenario's pose.

    Args:
      scenario: its held joints' values are the start pose.
      frame: a named frame of the model or a body (by its joint's name), e.g. the clamp.
      displacement: (3,) m, base frame.
      orientation_at: None (the frame's orientation kept), or (k,) positions of :func:`task_joints`
        at which the frame has the orientation it must end with.
      bounds: (k, 2) position bounds of :func:`task_joints` (default none).

    Raises:
      ModelError: bad input, or a target out of reach within the bounds.
    """
    joints = task_joints(scenario, frame)
    if not joints:
        raise ModelError(f"no held joint moves frame {frame!r}")
    _check_chain_held(scenario, frame)
    move = np.asarray(displacement, dtype=float)
    if move.shape != (3,) or not np.isfinite(move).all():
        raise ModelError(f"`displacement` must be 3 finite numbers (m), got {displacement!r}")
    q0 = _held_pose(scenario)
    p0, R0 = frame_pose(scenario.model, q0, frame)
    if orientation_at is not None:
        ref = np.asarray(orientation_at, dtype=float)
        if ref.shape != (len(joints),) or not np.isfinite(ref).all():
            names = ", ".join(scenario.model.names[j] for j in joints)
            raise ModelError(
                f"`orientation_at` must be {len(joints)} finite positions ({names}), got {orientation_at!r}"
            )
        q_ref = q0.copy()
        q_ref[list(joints)] = ref
        R0 = frame_pose(scenario.model, q_ref, frame)[1]
    solution = solve_frame(scenario.model, q0, frame, p0 + move, R0, joints, bounds)
    target = {j: float(solution.q[j]) for j in joints}
    return FrameTarget(frame, move, target, q0[list(joints)], solution)


def along_bending(scenario: Scenario, pose: dict) -> Scenario:
    """`scenario` with its tip range measured along the base axis the tip moves most along when the beam
    bends at `pose` ({joint index: position}, the held joints' end; the largest row of the tip's Jacobian
    with respect to the free joints): a hanging or upright strip bends horizontally."""
    q = _held_pose(scenario)
    for j, value in pose.items():
        q[j] = value
    J = frame_jacobian(scenario.model, q, scenario.system.free, scenario.tip_frame)
    return dataclasses.replace(scenario, vertical=int(np.argmax(np.linalg.norm(J, axis=1))))
