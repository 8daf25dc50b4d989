"""Beams as rigid finite elements (RFE) joined by spring-damper elements (SDE) (paper, section 2).

A beam of length L is cut into m sections; an SDE sits at the centre of every section and
the pieces between SDEs are rigid: RFE_0 runs from the clamp to SDE 1, RFE_j from SDE j
to SDE j+1, RFE_m from SDE m to the free end. The *modified* RFE method keeps only the
bending rotations of every SDE:

* planar variant: each SDE is one revolute joint about the bending axis;
* spatial variant: each SDE is an elastic Cardan joint, two revolute joints about the two
  bending axes (perpendicular to each other and to the beam) with a massless,
  dimensionless connector body between them.

A beam is described in its own frame (arc length s from the attachment point) by
:class:`RFEBeam`, built from physics (:func:`beam_from_physics`) or from explicit element
data (:func:`beam_from_elements`), and is then attached to any body of a robot with
:func:`add_beam`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import ModelError
from .model import TreeBuilder, _unit

__all__ = [
    "CrossSection",
    "RigidElement",
    "RFEBeam",
    "AttachedBeam",
    "beam_from_physics",
    "beam_from_elements",
    "add_beam",
]


def _positive(name: str, value, *, where: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ModelError(f"{where}: `{name}` must be a number, got {value!r}") from None
    if not math.isfinite(v) or v <= 0.0:
        raise ModelError(f"{where}: `{name}` must be a finite number > 0, got {value!r}")
    return v


@dataclass(frozen=True)
class CrossSection:
    """Beam cross-section.

    Attributes:
      area: m².  I1, I2: m⁴, second moments of area about the first and second bending
      axes.  J: m⁴, torsion constant (polar moment for a circle).
    """

    area: float
    I1: float
    I2: float
    J: float

    def __post_init__(self):
        for key in ("area", "I1", "I2", "J"):
            _positive(key, getattr(self, key), where="CrossSection")

    @classmethod
    def circular(cls, diameter: float) -> CrossSection:
        """Solid circle of `diameter` m."""
        d = _positive("diameter", diameter, where="CrossSection.circular")
        i = math.pi * d**4 / 64.0
        return cls(area=math.pi * d**2 / 4.0, I1=i, I2=i, J=2.0 * i)


@dataclass(frozen=True)
class RigidElement:
    """One RFE, in the beam frame.

    Attributes:
      mass: kg.  center: m, arc length of its mass centre from the attachment point.
      moments: (axial, about bending axis 1, about bending axis 2) principal moments of
        inertia about the mass centre, kg·m².
    """

    mass: float
    center: float
    moments: tuple[float, float, float]


@dataclass(frozen=True)
class RFEBeam:
    """A discretised beam, m SDEs and m + 1 RFEs, in its own frame.

    Attributes:
      length: m.
      sde_positions: (m,) m, arc length of every SDE from the attachment point, increasing.
      elements: m + 1 :class:`RigidElement`, RFE_0 (clamped) .. RFE_m (free end).
      stiffness: (m, 2) N·m/rad, bending stiffness of every SDE about axes 1 and 2.
      damping: (m, 2) N·m·s/rad.
    """

    length: float
    sde_positions: np.ndarray
    elements: tuple[RigidElement, ...]
    stiffness: np.ndarray
    damping: np.ndarray

    def __post_init__(self):
        where = "RFEBeam"
        _positive("length", self.length, where=where)
        s = np.asarray(self.sde_positions, dtype=float)
        m = s.size
        if m < 1 or s.ndim != 1:
            raise ModelError(f"{where}: a beam needs at least 1 SDE (section), got {m}")
        if not (np.all(np.diff(s) > 0) and s[0] > 0 and s[-1] < self.length):
            raise ModelError(f"{where}: `sde_positions` must increase strictly inside (0, {self.length}), got {s.tolist()}")
        if len(self.elements) != m + 1:
            raise ModelError(f"{where}: {m} SDEs need {m + 1} elements (RFE_0..RFE_{m}), got {len(self.elements)}")
        for j, el in enumerate(self.elements):
            if not (math.isfinite(el.mass) and el.mass > 0) or min(el.moments) < 0:
                raise ModelError(f"{where}: RFE_{j} needs mass > 0 and moments ≥ 0, got {el}")
        for key in ("stiffness", "damping"):
            arr = np.broadcast_to(np.asarray(getattr(self, key), dtype=float), (m, 2)).copy()
            if not np.isfinite(arr).all() or (arr < 0).any():
                raise ModelError(f"{where}: `{key}` must be finite and ≥ 0, got {arr.tolist()}")
            arr.setflags(write=False)
            object.__setattr__(self, key, arr)
        s.setflags(write=False)
        object.__setattr__(self, "sde_positions", s)

    @property
    def sections(self) -> int:
        """Number of SDEs m."""
        return self.sde_positions.size

    def element_bounds(self) -> np.ndarray:
        """(m + 2,) m: 0, the SDE positions, L; RFE_j spans bounds[j]..bounds[j + 1]."""
        return np.concatenate([[0.0], self.sde_positions, [self.length]])


def beam_from_physics(length: float, sections: int, *, E: float, density: float,
                      section: CrossSection | None = None, diameter: float | None = None,
                      damping: float = 0.0, inertia: str = "thin-rod") -> RFEBeam:
    """Classical RFE discretisation (Kruszewski) of a uniform beam, bending SDEs kept.

    Sections of length Δ = L/m; SDE j at (j - 1/2)Δ; RFE masses ρAl of their pieces; SDE
    bending stiffness E·I/Δ about each bending axis.

    Args:
      length: m.  sections: number m ≥ 1 of sections (= SDEs).
      E: Pa, Young's modulus.  density: kg/m³.
      section: a :class:`CrossSection`, or give `diameter` (m) of a solid circle.
      damping: N·m·s/rad, of every SDE (both axes).
      inertia: "thin-rod" (the paper's values: the rod as a line mass, moments m·l²/12
        across it and none along it) or "solid" (a solid piece of the section: adds the
        section's own term ρ·l·I across, m·r²/4 for a circle, and ρ·l·(I1 + I2) along,
        m·r²/2 for a circle). A thin-rod tensor with the lengthwise term kept would be
        unphysical (it violates the triangle inequality) for pieces shorter than √3·r.
    """
    where = "beam_from_physics"
    L = _positive("length", length, where=where)
    if not isinstance(sections, (int, np.integer)) or isinstance(sections, bool) or sections < 1:
        raise ModelError(f"{where}: `sections` must be an integer ≥ 1, got {sections!r}")
    E = _positive("E", E, where=where)
    rho = _positive("density", density, where=where)
    if (section is None) == (diameter is None):
        raise ModelError(f"{where}: give exactly one of `section` or `diameter`")
    sec = section if section is not None else CrossSection.circular(diameter)
    if inertia not in ("thin-rod", "solid"):
        raise ModelError(f"{where}: `inertia` must be 'thin-rod' or 'solid', got {inertia!r}")
    if not math.isfinite(damping) or damping < 0:
        raise ModelError(f"{where}: `damping` must be finite and ≥ 0, got {damping!r}")
    dx = L / sections
    sde = (np.arange(sections) + 0.5) * dx
    bounds = np.concatenate([[0.0], sde, [L]])
    elements = []
    for lo, hi in zip(bounds[:-1], bounds[1:]):
        l = hi - lo
        m = rho * sec.area * l
        perp = m * l**2 / 12.0
        if inertia == "solid":
            moments = (rho * l * (sec.I1 + sec.I2), perp + rho * l * sec.I1, perp + rho * l * sec.I2)
        else:
            moments = (0.0, perp, perp)
        elements.append(RigidElement(m, 0.5 * (lo + hi), moments))
    stiffness = np.array([[E * sec.I1 / dx, E * sec.I2 / dx]] * sections)
    return RFEBeam(L, sde, tuple(elements), stiffness, np.full((sections, 2), float(damping)))


def beam_from_elements(*, length: float, sde_positions, masses, perpendicular, axial,
                       stiffness, damping) -> RFEBeam:
    """A beam from explicit element data (e.g. the paper's printed numbers).

    Mass centres are at the geometric centres of the elements.

    Args:
      length: m.  sde_positions: (m,) m from the attachment point.
      masses: (m + 1,) kg of RFE_0..RFE_m.
      perpendicular: (m + 1,) kg·m², moment about both bending axes, or (m + 1, 2).
      axial: (m + 1,) kg·m², lengthwise moment.
      stiffness, damping: scalar, (m,) or (m, 2) per SDE, N·m/rad and N·m·s/rad.
    """
    s = np.atleast_1d(np.asarray(sde_positions, dtype=float))
    m = s.size
    bounds = np.concatenate([[0.0], s, [float(length)]])
    centers = 0.5 * (bounds[:-1] + bounds[1:])

    def per_element(name, value, count, pair=False):
        """Broadcast a scalar, (count,) or, for `pair`, (count, 2) input."""
        v = np.asarray(value, dtype=float)
        if pair and v.ndim == 1:
            v = v[:, None]
        shape = (count, 2) if pair else (count,)
        try:
            return np.broadcast_to(v, shape)
        except ValueError:
            raise ModelError(f"beam_from_elements: `{name}` must broadcast to shape {shape}, got {v.shape}") from None

    mass = per_element("masses", masses, m + 1)
    perp = per_element("perpendicular", perpendicular, m + 1, pair=True)
    ax = per_element("axial", axial, m + 1)
    k = per_element("stiffness", stiffness, m, pair=True)
    c = per_element("damping", damping, m, pair=True)
    elements = tuple(RigidElement(float(mass[j]), float(centers[j]), (float(ax[j]), float(perp[j, 0]), float(perp[j, 1])))
                     for j in range(m + 1))
    return RFEBeam(float(length), s, elements, k, c)


@dataclass(frozen=True)
class AttachedBeam:
    """Where a beam landed in a :class:`TreeBuilder`.

    Attributes:
      sde_joints: (m, k) joint indices of every SDE (k = 1 planar, 2 spatial: axis 1, axis 2).
      element_bodies: body index holding each RFE (RFE_0 merged into the parent, or -1 if omitted).
      tip_frame: name of the frame at the free end.
    """

    sde_joints: np.ndarray
    element_bodies: tuple[int, ...]
    tip_frame: str


def add_beam(builder: TreeBuilder, beam: RFEBeam, *, parent, origin=(0.0, 0.0, 0.0), axis="x",
             bending_axis="z", variant: str = "planar", root: str = "merge", name: str = "beam",
             tip_frame: str = "tip") -> AttachedBeam:
    """Attach a modified-RFE beam to body `parent` of `builder`.

    Args:
      parent: the body that clamps the beam (index or name).
      origin: (3,) m, attachment point in the parent frame.
      axis: beam direction (3,) in the parent frame (= base frame at q = 0).
      bending_axis: first bending axis, perpendicular to `axis`; the second is axis x bending_axis.
      variant: "planar" (one revolute SDE about `bending_axis`) or "spatial" (Cardan SDE:
        bending axis 1, a massless connector, then bending axis 2).
      root: "merge" adds RFE_0 to the parent body; "omit" drops it (when the parent's own
        data already include it, as the paper's spatial wrist does).
      name: prefix of the SDE joint names ``{name}.sde{j}`` (``.sde{j}a``/``b`` spatial).
      tip_frame: frame created at the free end.
    """
    where = f"add_beam({name!r})"
    if variant not in ("planar", "spatial"):
        raise ModelError(f"{where}: `variant` must be 'planar' or 'spatial', got {variant!r}")
    if root not in ("merge", "omit"):
        raise ModelError(f"{where}: `root` must be 'merge' or 'omit', got {root!r}")
    d = _unit("axis", axis, where=where)
    b1 = _unit("bending_axis", bending_axis, where=where)
    if abs(d @ b1) > 1e-9:
        raise ModelError(f"{where}: `bending_axis` must be perpendicular to `axis`, got {b1.tolist()} vs {d.tolist()}")
    b2 = np.cross(d, b1)
    frame = np.column_stack([d, b1, b2])  # beam axes in parent coordinates
    parent_body = builder.body_index(parent)
    base = np.asarray(origin, dtype=float)

    def merge(body: int, element: RigidElement, start: np.ndarray, start_s: float) -> None:
        """Add `element` to `body`, whose origin sits at arc length `start_s` (point `start`)."""
        inertia = frame @ np.diag(element.moments) @ frame.T
        builder.add_mass(body, mass=element.mass, com=start + (element.center - start_s) * d, inertia=inertia)

    bodies = [-1]
    if root == "merge":
        merge(parent_body, beam.elements[0], base, 0.0)
        bodies = [parent_body]
    joints = []
    prev, prev_s, offset = parent_body, 0.0, base
    for j, s in enumerate(beam.sde_positions):
        k, c = beam.stiffness[j], beam.damping[j]
        loc = offset + (s - prev_s) * d
        if variant == "planar":
            body = builder.revolute(f"{name}.sde{j + 1}", parent=prev, axis=b1, origin=loc, stiffness=k[0], damping=c[0])
            joints.append([body])
        else:
            first = builder.revolute(f"{name}.sde{j + 1}a", parent=prev, axis=b1, origin=loc, stiffness=k[0], damping=c[0])
            body = builder.revolute(f"{name}.sde{j + 1}b", parent=first, axis=b2, stiffness=k[1], damping=c[1])
            joints.append([first, body])
        merge(body, beam.elements[j + 1], np.zeros(3), s)
        bodies.append(body)
        prev, prev_s, offset = body, s, np.zeros(3)
    builder.add_frame(tip_frame, prev, (beam.length - prev_s) * d)
    return AttachedBeam(np.array(joints, dtype=np.intp), tuple(bodies), tip_frame)
