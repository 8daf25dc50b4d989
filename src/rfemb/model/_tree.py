"""Tree-shaped multibody model in joint coordinates (paper, section 3).

A system is a tree of rigid bodies B^1..B^n. Joint J^i connects B^i to its direct
predecessor (its *parent*); bodies are numbered so that every predecessor has a lower
number than its successors. Every joint has one degree of freedom, revolute (unit axis
e^i) or prismatic (unit axis a^i); multi-DOF connections such as the elastic Cardan joint
of a spatial beam are chains of 1-DOF joints with massless, dimensionless connector bodies
between them.

In the *assembling configuration* q = 0 every body frame is parallel to the base frame,
so every vector given to the builder (joint placements, axes, centres of mass, inertia
tensors) is written in base-frame directions; no Denavit-Hartenberg parameters are used.
The origin of body i's frame is the location of its joint J^i (after the slide, for a
prismatic joint).

The editable :class:`TreeBuilder` compiles into a frozen, validated array
:class:`Model`; algorithms are free functions in :mod:`rfemb.dynamics._kinematics` and
:mod:`rfemb.dynamics._newton_euler`.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from rfemb._errors import ModelError
from rfemb._validate import check_inertia, unit_vector, vector3

__all__ = ["JointKind", "Model", "TreeBuilder", "rod_inertia"]


class JointKind(enum.IntEnum):
    """Kind of a 1-DOF joint; the coordinate is an angle (rad) or a slide (m)."""

    REVOLUTE = 0
    PRISMATIC = 1


def rod_inertia(mass: float, length: float, direction, *, radius: float = 0.0, thin: bool = True) -> np.ndarray:
    """Inertia tensor (3, 3), kg·m², of a uniform rod about its centre of mass.

    Args:
      mass: kg.  length: m.  direction: unit vector (or 'x'/'y'/'z') along the rod.
      radius: m, of a circular cross-section.
      thin: if True the perpendicular moments are m·l²/12 (the paper's values); otherwise
        those of a solid cylinder, m·l²/12 + m·r²/4. The lengthwise moment is m·r²/2.
    """
    d = unit_vector("direction", direction, where="rod_inertia")
    perp = mass * length**2 / 12.0 + (0.0 if thin else mass * radius**2 / 4.0)
    axial = mass * radius**2 / 2.0
    return axis_symmetric_inertia(perp, axial, d)


def axis_symmetric_inertia(perpendicular: float, lengthwise: float, direction) -> np.ndarray:
    """Inertia tensor (3, 3) with moment `lengthwise` about unit `direction` and
    `perpendicular` about every axis normal to it (kg·m²)."""
    d = unit_vector("direction", direction, where="axis_symmetric_inertia")
    dd = np.outer(d, d)
    return perpendicular * (np.eye(3) - dd) + lengthwise * dd


@dataclass
class _JointSpec:
    name: str
    parent: int
    kind: JointKind
    axis: np.ndarray
    origin: np.ndarray
    stiffness: float
    damping: float
    rest: float
    mass: float = 0.0
    com: np.ndarray = field(default_factory=lambda: np.zeros(3))
    inertia: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))


class TreeBuilder:
    """Editable description of a tree; :meth:`compile` returns the frozen :class:`Model`.

    Each joint creates the body it moves; the body is referred to by the joint's name or
    index. Bodies start massless (a connector); :meth:`add_mass` adds rigid parts to them.

    Example::

        b = TreeBuilder(gravity=(0, -9.81, 0))
        j1 = b.revolute("shoulder", parent=None, axis="z", origin=(0, 0, 0))
        b.add_mass(j1, mass=0.63, com=(0, 0.1, 0), inertia=rod_inertia(0.63, 0.2, "y"))
        model = b.compile()
    """

    def __init__(self, *, gravity=(0.0, 0.0, -9.81)):
        self.gravity = vector3("gravity", gravity, where="TreeBuilder")
        self._joints: list[_JointSpec] = []
        self._index: dict[str, int] = {}  # joint name -> body index
        self._frames: dict[str, tuple[int, np.ndarray]] = {}

    # -- topology ---------------------------------------------------------------------
    def body_index(self, body: int | str | None) -> int:
        """Index of a body given by index or joint name; None (the base) gives -1."""
        if body is None:
            return -1
        if isinstance(body, str):
            if body in self._index:
                return self._index[body]
            names = ", ".join(j.name for j in self._joints) or "none yet"
            raise ModelError(f"unknown body {body!r}; known bodies: {names}")
        if isinstance(body, (int, np.integer)) and -1 <= int(body) < len(self._joints):
            return int(body)
        raise ModelError(f"body index {body!r} out of range: {len(self._joints)} bodies defined so far")

    def _add_joint(self, kind, name, parent, axis, origin, stiffness, damping, rest) -> int:
        where = f"joint {name!r}"
        if not isinstance(name, str) or not name:
            raise ModelError(f"joint name must be a non-empty string, got {name!r}")
        if name in self._index:
            raise ModelError(f"{where}: a joint of that name already exists")
        p = self.body_index(parent)
        for key, val in (("stiffness", stiffness), ("damping", damping)):
            if not _finite(val) or val < 0.0:
                raise ModelError(f"{where}: `{key}` must be a finite number ≥ 0, got {val}")
        if not _finite(rest):
            raise ModelError(f"{where}: `rest` must be finite, got {rest}")
        self._joints.append(
            _JointSpec(
                name=name,
                parent=p,
                kind=kind,
                axis=unit_vector("axis", axis, where=where),
                origin=vector3("origin", origin, where=where),
                stiffness=float(stiffness),
                damping=float(damping),
                rest=float(rest),
            )
        )
        self._index[name] = len(self._joints) - 1
        return len(self._joints) - 1

    def revolute(
        self,
        name: str,
        *,
        parent,
        axis,
        origin=(0.0, 0.0, 0.0),
        stiffness: float = 0.0,
        damping: float = 0.0,
        rest: float = 0.0,
    ) -> int:
        """Add a revolute joint and the body it moves; returns the body index.

        Args:
          name: unique joint (and body) name.
          parent: parent body (index or name), None for the base B^0.
          axis: rotation axis e (3,), or 'x'/'y'/'z', in the parent frame (= base frame at q = 0).
          origin: joint location (3,), m, in the parent frame relative to the parent's origin.
          stiffness, damping: spring-damper acting in the joint, N·m/rad and N·m·s/rad
            (Q = -stiffness·(q - rest) - damping·q'), e.g. an SDE of a beam.
        """
        return self._add_joint(JointKind.REVOLUTE, name, parent, axis, origin, stiffness, damping, rest)

    def prismatic(
        self,
        name: str,
        *,
        parent,
        axis,
        origin=(0.0, 0.0, 0.0),
        stiffness: float = 0.0,
        damping: float = 0.0,
        rest: float = 0.0,
    ) -> int:
        """Add a prismatic joint (slide along unit `axis`, m) and its body; see :meth:`revolute`."""
        return self._add_joint(JointKind.PRISMATIC, name, parent, axis, origin, stiffness, damping, rest)

    def add_mass(self, body, *, mass: float, com=(0.0, 0.0, 0.0), inertia=None) -> None:
        """Rigidly merge a part into `body` (parallel-axis theorem).

        Args:
          mass: kg, ≥ 0.  com: (3,) m, the part's centre of mass in the body frame.
          inertia: (3, 3) kg·m² about the part's own centre of mass (default zero).
        """
        i = self.body_index(body)
        if i < 0:
            raise ModelError("cannot add mass to the base body")
        spec = self._joints[i]
        where = f"body {spec.name!r}"
        c = vector3("com", com, where=where)
        I = np.zeros((3, 3)) if inertia is None else np.asarray(inertia, dtype=float)
        check_inertia(mass, I, where=where)
        total = spec.mass + mass
        if total == 0.0:
            return
        new_com = (spec.mass * spec.com + mass * c) / total
        part = _shift_inertia(I, mass, c - new_com)
        # a body without mass yet has a zero tensor; its shift would add +0.0 entries, as 0.0 + part does
        held = _shift_inertia(spec.inertia, spec.mass, spec.com - new_com) if spec.mass else 0.0
        spec.inertia = held + part
        spec.mass, spec.com = total, new_com

    def add_frame(self, name: str, body, position=(0.0, 0.0, 0.0)) -> None:
        """Name a point (marker) fixed to `body`, at `position` (3,) m in the body frame."""
        if name in self._frames:
            raise ModelError(f"frame {name!r} already exists")
        i = self.body_index(body)
        self._frames[name] = (i, vector3("position", position, where=f"frame {name!r}"))

    def name_of(self, body: int) -> str:
        """Joint (and body) name of body index `body`."""
        return self._joints[self.body_index(body)].name

    def frame_location(self, name: str) -> tuple[int, np.ndarray]:
        """(body index, position (3,) m in the body frame) of frame `name`."""
        if name not in self._frames:
            raise ModelError(f"unknown frame {name!r}; known frames: {', '.join(self._frames) or 'none yet'}")
        body, position = self._frames[name]
        return body, position.copy()

    @property
    def n(self) -> int:
        """Number of joints (= bodies) defined so far."""
        return len(self._joints)

    def joint_position(self, body) -> np.ndarray:
        """Location (3,) m of `body`'s joint in the base frame at q = 0."""
        i = self.body_index(body)
        pos = np.zeros(3)
        while i >= 0:
            pos += self._joints[i].origin
            i = self._joints[i].parent
        return pos

    def compile(self) -> Model:
        """Validate and freeze into a :class:`Model`.

        The bodies must be numbered with predecessors first and every joint must move some mass
        (paper, section 3); every array of the model is read-only.
        """
        if not self._joints:
            raise ModelError("the model has no joints")
        parent = _parent_array(self._joints)
        ancestors = _ancestor_table(parent)
        chain_next = _chain_next_table(parent)
        arrays = _joint_arrays(self._joints)
        _check_moved_mass(arrays["names"], ancestors, arrays["mass"])
        model = Model(
            parent=parent,
            **arrays,
            gravity=self.gravity.copy(),
            frames={k: (b, p.copy()) for k, (b, p) in self._frames.items()},
            ancestors=ancestors,
            chain_next=chain_next,
        )
        _freeze_arrays(model)
        return model


def _finite(value) -> bool:
    """np.isfinite(value), by math.isfinite for a Python float (a fraction of the cost)."""
    return math.isfinite(value) if type(value) is float else bool(np.isfinite(value))


def _parent_array(joints: list[_JointSpec]) -> np.ndarray:
    """(n,) int, the direct predecessor of every body, -1 for the base; ModelError unless parent[i] < i.

    Args:
      joints: the builder's n joint specifications, in body order.
    """
    parent = np.array([j.parent for j in joints], dtype=np.intp)
    if any(j.parent >= i for i, j in enumerate(joints)):
        raise ModelError("bodies must be numbered with predecessors before successors")
    return parent


def _ancestor_table(parent: np.ndarray) -> np.ndarray:
    """(n, n) bool, [i, k] True when B^k is on the reference chain of B^i (k = i included).

    Args:
      parent: (n,) int, direct predecessors, parent[i] < i (-1 for the base).
    """
    n = parent.size
    ancestors = np.eye(n, dtype=bool)
    for i, p in enumerate(parent.tolist()):  # Python ints: no NumPy scalar per step
        if p >= 0:
            ancestors[i] |= ancestors[p]
    return ancestors


def _chain_next_table(parent: np.ndarray) -> np.ndarray:
    """(n, n) int, [i, k] the body after strict ancestor k on the chain from the base to i, else -1.

    Args:
      parent: (n,) int, direct predecessors, parent[i] < i (-1 for the base).
    """
    n = parent.size
    up = parent.tolist()  # Python ints: no NumPy scalar per step
    chain_next = np.full((n, n), -1, dtype=np.intp)
    for i in range(n):
        k = i
        while up[k] >= 0:
            chain_next[i, up[k]] = k
            k = up[k]
    return chain_next


def _joint_arrays(joints: list[_JointSpec]) -> dict:
    """The per-joint fields of :class:`Model`, stacked over the n joints.

    Args:
      joints: the builder's n joint specifications, in body order.

    Returns:
      names (n,) str; kind (n,) int; axis, origin (n, 3) (unit; m); mass (n,) kg; com (n, 3) m;
      inertia (n, 3, 3) kg·m²; stiffness, damping, rest (n,) (N·m/rad, N·m·s/rad, rad, or N/m,
      N·s/m, m for prismatic joints).
    """
    return dict(
        names=tuple(j.name for j in joints),
        kind=np.array([int(j.kind) for j in joints], dtype=np.intp),
        axis=np.array([j.axis for j in joints]),
        origin=np.array([j.origin for j in joints]),
        mass=np.array([j.mass for j in joints]),
        com=np.array([j.com for j in joints]),
        inertia=np.array([j.inertia for j in joints]),
        stiffness=np.array([j.stiffness for j in joints]),
        damping=np.array([j.damping for j in joints]),
        rest=np.array([j.rest for j in joints]),
    )


def _check_moved_mass(names: tuple[str, ...], ancestors: np.ndarray, mass: np.ndarray) -> None:
    """ModelError naming the first joint whose subtree has no mass (the mass matrix would be singular).

    Args:
      names: (n,) joint names.
      ancestors: (n, n) bool, see :func:`_ancestor_table`.
      mass: (n,) kg of every body.
    """
    moved = ancestors.T.astype(float) @ mass  # (n,) kg, mass of every body's subtree
    massless = np.flatnonzero(moved <= 0.0)
    if massless.size:
        raise ModelError(f"joint {names[massless[0]]!r} moves no mass: the mass matrix would be singular")


def _freeze_arrays(model: Model) -> None:
    """Make every array field of `model` read-only (the frames' positions stay the model's own copies)."""
    for f in dataclasses.fields(model):
        value = getattr(model, f.name)
        if isinstance(value, np.ndarray):
            value.setflags(write=False)


def _frozen(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


_EYE3 = _frozen(np.eye(3))


def _shift_inertia(inertia: np.ndarray, mass: float, offset: np.ndarray) -> np.ndarray:
    """Inertia about a point displaced by -offset from the COM (parallel-axis theorem)."""
    return inertia + mass * (offset @ offset * _EYE3 - offset[:, None] * offset[None, :])


@dataclass(frozen=True, eq=False)
class Model:
    """Frozen tree model; body i is moved by joint i (paper numbering is i + 1).

    Attributes:
      n: number of joints = bodies = coordinates.
      names: (n,) joint/body names.
      parent: (n,) int, index of the direct predecessor, -1 for the base; parent[i] < i.
      kind: (n,) :class:`JointKind`.
      axis: (n, 3) unit joint axis (e^i or a^i) in the parent frame.
      origin: (n, 3) m, joint location in the parent frame, relative to the parent's origin.
      mass: (n,) kg.  com: (n, 3) m, in the body frame.  inertia: (n, 3, 3) kg·m² about the COM.
      stiffness, damping, rest: (n,) joint spring-dampers, Q = -k·(q - rest) - c·q'.
      gravity: (3,) m/s² in the base frame.
      frames: name -> (body index, position (3,) m in the body frame).
      ancestors: (n, n) bool, ancestors[i, k] is True when B^k is on the reference chain
        of B^i (k ≤ i in the paper's notation, k = i included).
      chain_next: (n, n) int, for k a strict ancestor of i the body after k on the chain
        to i, else -1.
    """

    names: tuple[str, ...]
    parent: np.ndarray
    kind: np.ndarray
    axis: np.ndarray
    origin: np.ndarray
    mass: np.ndarray
    com: np.ndarray
    inertia: np.ndarray
    stiffness: np.ndarray
    damping: np.ndarray
    rest: np.ndarray
    gravity: np.ndarray
    frames: dict
    ancestors: np.ndarray
    chain_next: np.ndarray

    @property
    def n(self) -> int:
        return len(self.names)

    # derived, read-only tables used by every evaluation
    @cached_property
    def is_revolute(self) -> np.ndarray:
        """(n,) bool."""
        return _frozen(self.kind == JointKind.REVOLUTE)

    @cached_property
    def chain(self) -> np.ndarray:
        """(n, n) float, ancestors as 0/1 (sums along reference chains)."""
        return _frozen(self.ancestors.astype(float))

    @cached_property
    def subtree(self) -> np.ndarray:
        """(n, n) float, subtree[i, k] = 1 when B^k is B^i or one of its successors."""
        return _frozen(self.ancestors.T.astype(float))

    def joint_index(self, joint: int | str) -> int:
        """Index of a joint given by name or 0-based index."""
        if isinstance(joint, str):
            try:
                return self.names.index(joint)
            except ValueError:
                raise ModelError(f"unknown joint {joint!r}; the model has {self.n} joints") from None
        if isinstance(joint, (int, np.integer)) and 0 <= joint < self.n:
            return int(joint)
        raise ModelError(f"joint index {joint!r} out of range 0..{self.n - 1}")

    def state_vector(self, name: str, value) -> np.ndarray:
        """`value` as a finite float array of shape (n,), or a ModelError naming `name`."""
        try:
            v = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise ModelError(f"`{name}` must be a vector of {self.n} numbers, got {value!r}") from None
        if v.shape != (self.n,):
            raise ModelError(f"`{name}` must have shape ({self.n},), got shape {v.shape}")
        if not np.isfinite(v).all():
            raise ModelError(f"`{name}` must be finite, got {v.tolist()}")
        return v

    def with_spring_dampers(self, *, stiffness=None, damping=None) -> Model:
        """The same tree with other joint stiffnesses and/or dampings, (n,) each (N·m/rad,
        N·m·s/rad; N/m, N·s/m for prismatic joints); both must be finite and ≥ 0."""
        values = {}
        for key, given in (("stiffness", stiffness), ("damping", damping)):
            if given is None:
                continue
            v = self.state_vector(key, given).copy()
            if (v < 0.0).any():
                raise ModelError(f"`{key}` must be ≥ 0, got {v.min():g} at joint {self.names[int(v.argmin())]!r}")
            values[key] = _frozen(v)
        return dataclasses.replace(self, **values)

    def spring_damper_forces(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Joint forces of the spring-dampers, Q = -k (q - rest) - c q', shape (n,)."""
        return -self.stiffness * (q - self.rest) - self.damping * qd
