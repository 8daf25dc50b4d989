"""What the viewer draws of a model, independent of the motion: the beam's look and the robot's links.

The model carries no meshes, so the robot is drawn as links between joint origins and the beam as
its rigid finite elements, each a piece of the beam's cross-section: a round rod (a circle, or
element data whose lengthwise moments are those of a solid circle) or a rectangular strip (a
model file's ``section`` table with I1 ≠ I2). The cross-section comes from the model file's beam
table (``diameter`` or ``section``; element data: the lengthwise moment m·r²/2 of a solid circle),
else a rod of :data:`FALLBACK_SLENDERNESS`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rfemb._errors import ModelError
from rfemb.analysis import Scenario
from rfemb.dynamics import orientations, positions
from rfemb.io._schema import UNITS

__all__ = ["BeamLook", "Layout", "layout_of", "FALLBACK_SLENDERNESS"]

FALLBACK_SLENDERNESS = 80.0
"""Length / diameter of the rod drawn when the model gives no cross-section."""

SHORTEST_LINK = 1e-3
"""m; joint origins closer than this (massless connectors, wrists) get no link between them."""

WORLD = -1
"""Body index of the motionless base in a link end."""


@dataclass(frozen=True)
class BeamLook:
    """The drawn cross-section of a beam.

    Attributes:
      round: True for a circle (a tube of diameter `width1`), False for a rectangle.
      width1: m, the section's extent along bending axis 1 (the diameter for a circle).
      width2: m, its extent along bending axis 2.
      clamp: m, arc length s₁ from the clamp to SDE 1 (the length of RFE_0).
    """

    round: bool
    width1: float
    width2: float
    clamp: float


@dataclass(frozen=True, eq=False)
class Layout:
    """The static description of a scenario's drawing (q-independent).

    Attributes (m SDEs, L links, F named frames):
      look: the beam's :class:`BeamLook`, or None for a model without a beam.
      sde_bodies: (m,) body of the first joint of every SDE (its origin is the SDE's point).
      carriers: (m + 1,) body carrying RFE_0 (the clamping body) .. RFE_m.
      axes: (3, 3) columns: the beam's direction, bending axis 1, bending axis 2, in body
        coordinates (= base coordinates at q = 0).
      clamp_local: (3,) m, the clamp point in the clamping body's frame.
      tip_local: (3,) m, the tip in the frame of the body carrying RFE_m.
      link_bodies: (L, 2) int, the body of each end of every link (:data:`WORLD` for the base).
      link_points: (L, 2, 3) m, each end in its body's frame.
      frames: (F,) names of the model's named frames.
      sde_joints: (m·k,) every SDE joint (the coordinates the deflection magnification scales).
      size: m, the largest distance of a joint origin or the tip from the base at q = 0.
    """

    look: BeamLook | None
    sde_bodies: np.ndarray
    carriers: np.ndarray
    axes: np.ndarray
    clamp_local: np.ndarray
    tip_local: np.ndarray
    link_bodies: np.ndarray
    link_points: np.ndarray
    frames: tuple[str, ...]
    sde_joints: np.ndarray
    size: float


def layout_of(scenario: Scenario) -> Layout:
    """The :class:`Layout` of a scenario's model and beam (ModelError for a beam of one SDE
    without a tip frame)."""
    model, beam = scenario.model, scenario.beam
    T, T_parent = orientations(model, np.zeros(model.n))
    _, origin, _ = positions(model, np.zeros(model.n), T, T_parent)
    size = float(np.linalg.norm(origin, axis=1).max(initial=0.0))
    if beam is None:
        links = _links(model, origin, set(), None)
        return Layout(None, *_no_beam(), links[0], links[1], tuple(model.frames), np.zeros(0, int), max(size, 0.1))
    sde_bodies = beam.sde_joints[:, 0]
    carriers = np.concatenate([[model.parent[sde_bodies[0]]], beam.sde_joints[:, -1]])
    body, tip_local = model.frames[beam.tip_frame]
    tip = origin[body] + tip_local
    points = np.vstack([origin[sde_bodies], tip])
    along = _unit(points[-1] - points[-2])
    bend1 = model.axis[beam.sde_joints[0, beam.dofs.index("bend1")]]
    look = _look(scenario, float(np.linalg.norm(points[-1] - points[0])), np.diff(points, axis=0))
    clamp = points[0] - look.clamp * along - origin[carriers[0]]
    beam_joints = set(beam.sde_joints.ravel().tolist())
    link_bodies, link_points = _links(model, origin, beam_joints, (sde_bodies[0], clamp))
    return Layout(
        look,
        sde_bodies,
        carriers,
        np.column_stack([along, bend1, np.cross(along, bend1)]),
        clamp,
        np.asarray(tip_local, dtype=float),
        link_bodies,
        link_points,
        tuple(model.frames),
        np.sort(beam.sde_joints.ravel()),
        max(size, float(np.linalg.norm(tip))),
    )


def _no_beam() -> tuple:
    return np.zeros(0, int), np.zeros(0, int), np.eye(3), np.zeros(3), np.zeros(3)


def _unit(v: np.ndarray) -> np.ndarray:
    norm = np.linalg.norm(v)
    if norm == 0.0:
        raise ModelError("the beam's tip coincides with its last SDE; cannot tell the beam's direction")
    return v / norm


def _links(model, origin: np.ndarray, beam_joints: set, clamp) -> tuple[np.ndarray, np.ndarray]:
    """The robot's links: from every non-beam body's origin to each child's joint point (to the
    clamp for the beam's first SDE), from the base to every root joint; shorter ones dropped.

    Args:
      model: the tree.
      origin: (n, 3) m, body origins at q = 0.
      beam_joints: the beam's SDE joints (not drawn as links).
      clamp: (first SDE body, (3,) clamp point in its parent's frame), or None.
    Returns:
      ((L, 2) body of each end, (L, 2, 3) m each end in its body's frame).
    """
    bodies, points = [], []
    for child in range(model.n):
        parent = int(model.parent[child])
        if child in beam_joints and (clamp is None or child != clamp[0]):
            continue
        end = clamp[1] if clamp is not None and child == clamp[0] else model.origin[child]
        if np.linalg.norm(end) >= SHORTEST_LINK:
            bodies.append((parent, parent))
            points.append((np.zeros(3), np.asarray(end, dtype=float)))
    return np.array(bodies, dtype=int).reshape(-1, 2), np.array(points, dtype=float).reshape(-1, 2, 3)


def _look(scenario: Scenario, span: float, pieces: np.ndarray) -> BeamLook:
    """The beam's :class:`BeamLook` from its model-file table, else from its elements' spacing.

    Args:
      scenario: the scenario (its ``parameters["model"]`` is the model file's document, if any).
      span: m, distance from SDE 1 to the tip at q = 0.
      pieces: (m, 3) m, SDE 1 → SDE 2 → … → tip at q = 0.
    """
    table = _beam_table(scenario)
    spacing = float(np.linalg.norm(pieces[0])) if len(pieces) > 1 else span
    length = _length(table.get("length")) if table else None
    clamp = length - span if length is not None and length > span else 0.5 * spacing
    total = span + clamp
    section = _section_widths(table) if table else None
    if section is None:
        d = total / FALLBACK_SLENDERNESS
        return BeamLook(True, d, d, clamp)
    return BeamLook(section[0], section[1], section[2], clamp)


def _beam_table(scenario: Scenario) -> dict | None:
    """The model file's table of the scenario's beam (matched by its joints' name prefix), or None."""
    document = scenario.parameters.get("model") if isinstance(scenario.parameters, dict) else None
    if not isinstance(document, dict) or scenario.beam is None:
        return None
    name = scenario.model.names[scenario.beam.sde_joints[0, 0]].rsplit(".sde", 1)[0]
    for table in document.get("beams", []):
        if isinstance(table, dict) and table.get("name", "beam") == name:
            return table
    return None


def _section_widths(table: dict) -> tuple[bool, float, float] | None:
    """(round, extent along bending axis 1, along axis 2) m from a beam table, or None."""
    if "diameter" in table:
        d = _length(table["diameter"])
        return (True, d, d) if d else None
    if isinstance(table.get("section"), dict):
        s = table["section"]
        area, I1, I2, J = (float(s[k]) for k in ("area", "I1", "I2", "J"))
        if math.isclose(I1, I2, rel_tol=1e-6) and math.isclose(J, I1 + I2, rel_tol=1e-3):
            d = math.sqrt(4.0 * area / math.pi)
            return True, d, d
        # a rectangle: I1 = w1·w2³/12 (bending about axis 1 bends across the extent w2 along axis 2)
        return False, math.sqrt(12.0 * I2 / area), math.sqrt(12.0 * I1 / area)
    elements = table.get("elements")
    if isinstance(elements, dict) and "axial" in elements and "masses" in elements:
        axial, mass = np.asarray(elements["axial"], float), np.asarray(elements["masses"], float)
        if axial.size == mass.size and (axial > 0).all():
            d = 2.0 * math.sqrt(2.0 * float(np.median(axial / mass)))  # solid circle: m·r²/2
            return True, d, d
    return None


def _length(value) -> float | None:
    """m from a number or a string "VALUE UNIT" with a length unit; None when it is neither."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    if isinstance(value, str):
        number, _, unit = value.strip().partition(" ")
        try:
            return float(number) * UNITS["length"][unit.strip() or "m"]
        except (ValueError, KeyError):
            return None
    return None
