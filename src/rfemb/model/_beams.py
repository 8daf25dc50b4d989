"""Beams as rigid finite elements (RFE) joined by spring-damper elements (SDE) (paper, section 2).

A beam of length L is cut into m sections; an SDE sits at the centre of every section and
the pieces between SDEs are rigid: RFE_0 runs from the clamp to SDE 1, RFE_j from SDE j
to SDE j+1, RFE_m from SDE m to the free end. The *modified* RFE method keeps only the
bending rotations of every SDE:

* planar variant: each SDE is one revolute joint about the bending axis;
* spatial variant: each SDE is an elastic Cardan joint, two revolute joints about the two
  bending axes (perpendicular to each other and to the beam) with a massless,
  dimensionless connector body between them.

The *classical* RFE method (Kruszewski) keeps all six relative DOFs of every SDE; here
(variant "classical") each SDE is a chain of six 1-DOF joints with massless,
dimensionless connectors between them: three prismatic (axial along the beam, shear along
bending axes 1 and 2) and three revolute (torsion about the beam, bending about axes 1 and
2), with stiffnesses EA/Δ, κGA/Δ, κGA/Δ, GJ/Δ, EI1/Δ, EI2/Δ.

A beam is described in its own frame (arc length s from the attachment point) by
:class:`RFEBeam`, built from physics (:func:`beam_from_physics`) or from explicit element
data (:func:`beam_from_elements`), and is then attached to any body of a robot with
:func:`add_beam`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rfemb._errors import ModelError
from rfemb._validate import number, unit_vector
from rfemb.model._tree import TreeBuilder

__all__ = [
    "CrossSection",
    "RigidElement",
    "RFEBeam",
    "AttachedBeam",
    "beam_from_physics",
    "beam_from_elements",
    "add_beam",
    "timoshenko_shear_coefficient",
    "VARIANTS",
    "CLASSICAL_DOFS",
]

VARIANTS = ("planar", "spatial", "classical")
"""Variants of :func:`add_beam`."""

CLASSICAL_DOFS = ("axial", "shear1", "shear2", "torsion", "bend1", "bend2")
"""The six joints of a classical SDE, in chain order (the columns of
:attr:`AttachedBeam.sde_joints`): prismatic along the beam, along bending axes 1 and 2;
revolute about the beam, about bending axes 1 and 2."""


def _broadcast(where: str, name: str, value, shape) -> np.ndarray:
    """`value` broadcast to `shape`, finite and ≥ 0, read-only; else ModelError."""
    try:
        arr = np.broadcast_to(np.asarray(value, dtype=float), shape).copy()
    except (TypeError, ValueError):
        raise ModelError(f"{where}: `{name}` must broadcast to shape {shape}, got {value!r}") from None
    if not np.isfinite(arr).all() or (arr < 0).any():
        raise ModelError(f"{where}: `{name}` must be finite and ≥ 0, got {arr.tolist()}")
    arr.setflags(write=False)
    return arr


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
            number(key, getattr(self, key), where="CrossSection", low=0.0, strict=True)

    @classmethod
    def circular(cls, diameter: float) -> CrossSection:
        """Solid circle of `diameter` m."""
        d = number("diameter", diameter, where="CrossSection.circular", low=0.0, strict=True)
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

    Classical-RFE data (optional; None for a bending-only beam; needed by
    ``add_beam(..., variant="classical")``; all three stiffnesses or none, each > 0):
      axial_stiffness: (m,) N/m, EA/Δ.  shear_stiffness: (m, 2) N/m, κGA/Δ along bending
        axes 1 and 2.  torsion_stiffness: (m,) N·m/rad, GJ/Δ.
      axial_damping: (m,) N·s/m.  shear_damping: (m, 2) N·s/m.  torsion_damping: (m,)
        N·m·s/rad (zero when not given).
    """

    length: float
    sde_positions: np.ndarray
    elements: tuple[RigidElement, ...]
    stiffness: np.ndarray
    damping: np.ndarray
    axial_stiffness: np.ndarray | None = None
    shear_stiffness: np.ndarray | None = None
    torsion_stiffness: np.ndarray | None = None
    axial_damping: np.ndarray | None = None
    shear_damping: np.ndarray | None = None
    torsion_damping: np.ndarray | None = None

    def __post_init__(self):
        where = "RFEBeam"
        number("length", self.length, where=where, low=0.0, strict=True)
        s = np.asarray(self.sde_positions, dtype=float)
        m = s.size
        if m < 1 or s.ndim != 1:
            raise ModelError(f"{where}: a beam needs at least 1 SDE (section), got {m}")
        if not (np.all(np.diff(s) > 0) and s[0] > 0 and s[-1] < self.length):
            raise ModelError(
                f"{where}: `sde_positions` must increase strictly inside (0, {self.length}), got {s.tolist()}"
            )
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
        extra = {"axial_stiffness": (m,), "shear_stiffness": (m, 2), "torsion_stiffness": (m,)}
        given = [key for key in extra if getattr(self, key) is not None]
        if given and len(given) != len(extra):
            missing = ", ".join(f"`{k}`" for k in extra if k not in given)
            raise ModelError(
                f"{where}: classical-RFE data need all of `axial_stiffness`, `shear_stiffness` and "
                f"`torsion_stiffness`; missing {missing}"
            )
        for key, shape in extra.items():
            damp = key.replace("stiffness", "damping")
            if not given:
                if getattr(self, damp) is not None:
                    raise ModelError(f"{where}: `{damp}` given without classical-RFE stiffnesses")
                continue
            arr = _broadcast(where, key, getattr(self, key), shape)
            if (arr <= 0).any():
                raise ModelError(
                    f"{where}: `{key}` must be > 0 (a zero spring would leave a free mechanism; "
                    f"use a modified-RFE variant to lock that DOF), got {arr.tolist()}"
                )
            object.__setattr__(self, key, arr)
            value = getattr(self, damp)
            object.__setattr__(self, damp, _broadcast(where, damp, 0.0 if value is None else value, shape))
        s.setflags(write=False)
        object.__setattr__(self, "sde_positions", s)

    @property
    def classical(self) -> bool:
        """True when the beam carries the axial, shear and torsion data of classical RFE."""
        return self.axial_stiffness is not None

    @property
    def sections(self) -> int:
        """Number of SDEs m."""
        return self.sde_positions.size

    def element_bounds(self) -> np.ndarray:
        """(m + 2,) m: 0, the SDE positions, L; RFE_j spans bounds[j]..bounds[j + 1]."""
        return np.concatenate([[0.0], self.sde_positions, [self.length]])


POISSON = 0.3
"""Default Poisson's ratio ν of :func:`beam_from_physics` (G = E/(2(1 + ν)) when G is not given)."""


def timoshenko_shear_coefficient(poisson: float) -> float:
    """Shear coefficient κ of a solid circular section, 6(1 + ν)/(7 + 6ν) (Cowper 1966);
    0.886 for ν = 0.3."""
    return 6.0 * (1.0 + poisson) / (7.0 + 6.0 * poisson)


def beam_from_physics(
    length: float,
    sections: int,
    *,
    E: float,
    density: float,
    section: CrossSection | None = None,
    diameter: float | None = None,
    damping: float = 0.0,
    inertia: str = "thin-rod",
    G: float | None = None,
    poisson: float | None = None,
    shear_coefficient: float | None = None,
) -> RFEBeam:
    """Classical RFE discretisation (Kruszewski) of a uniform beam.

    Sections of length Δ = L/m; SDE j at (j - 1/2)Δ; RFE masses ρAl of their pieces; SDE
    stiffnesses E·I1/Δ and E·I2/Δ (bending), and, for the classical variant of
    :func:`add_beam`, E·A/Δ (axial), κ·G·A/Δ (shear, along both bending axes) and G·J/Δ
    (torsion). The modified variants use only the bending ones.

    Damping of the axial, shear and torsion DOFs (used only by the classical variant):
    Kelvin-Voigt material damping, one loss time τ = c/k for every DOF, i.e. stiffness
    proportional, c_i = k_i·damping/(E·I1/Δ) (a zero `damping` leaves them undamped).

    Args:
      length: m.  sections: number m ≥ 1 of sections (= SDEs).
      E: Pa, Young's modulus.  density: kg/m³.
      section: a :class:`CrossSection`, or give `diameter` (m) of a solid circle.
      damping: N·m·s/rad, of every bending SDE (both axes).
      inertia: "thin-rod" (the paper's values: the rod as a line mass, moments m·l²/12
        across it and none along it) or "solid" (a solid piece of the section: adds the
        section's own term ρ·l·I across, m·r²/4 for a circle, and ρ·l·(I1 + I2) along,
        m·r²/2 for a circle). A thin-rod tensor with the lengthwise term kept would be
        unphysical (it violates the triangle inequality) for pieces shorter than √3·r.
        The classical variant needs "solid" (torsion has to move a lengthwise moment).
      G: Pa, shear modulus; default E/(2(1 + ν)).
      poisson: ν, default 0.3, or E/(2G) - 1 when G is given (giving both requires them
        consistent).
      shear_coefficient: κ, default 6(1 + ν)/(7 + 6ν) (Cowper's value for a solid circle,
        0.886 for ν = 0.3; give it for other sections).
    """
    where = "beam_from_physics"
    L = number("length", length, where=where, low=0.0, strict=True)
    if not isinstance(sections, (int, np.integer)) or isinstance(sections, bool) or sections < 1:
        raise ModelError(f"{where}: `sections` must be an integer ≥ 1, got {sections!r}")
    E = number("E", E, where=where, low=0.0, strict=True)
    rho = number("density", density, where=where, low=0.0, strict=True)
    if (section is None) == (diameter is None):
        raise ModelError(f"{where}: give exactly one of `section` or `diameter`")
    sec = section if section is not None else CrossSection.circular(diameter)
    if inertia not in ("thin-rod", "solid"):
        raise ModelError(f"{where}: `inertia` must be 'thin-rod' or 'solid', got {inertia!r}")
    if not isinstance(damping, (int, float, np.integer, np.floating)) or not math.isfinite(damping) or damping < 0:
        raise ModelError(f"{where}: `damping` must be finite and ≥ 0, got {damping!r}")
    nu = None if poisson is None else float(poisson)
    if nu is not None and not (math.isfinite(nu) and -1.0 < nu <= 0.5):
        raise ModelError(f"{where}: `poisson` must lie in (-1, 0.5], got {poisson!r}")
    if G is None:
        nu = POISSON if nu is None else nu
        G = E / (2.0 * (1.0 + nu))
    else:
        G = number("G", G, where=where, low=0.0, strict=True)
        implied = E / (2.0 * G) - 1.0
        if nu is not None and abs(implied - nu) > 1e-9:
            raise ModelError(
                f"{where}: `G` = {G:.6g} Pa implies ν = E/(2G) - 1 = {implied:.6g}, "
                f"inconsistent with `poisson` = {nu}; give one of them"
            )
        if not -1.0 < implied <= 0.5:
            raise ModelError(f"{where}: `G` = {G:.6g} Pa implies ν = E/(2G) - 1 = {implied:.6g} outside (-1, 0.5]")
        nu = implied
    kappa = (
        timoshenko_shear_coefficient(nu)
        if shear_coefficient is None
        else number("shear_coefficient", shear_coefficient, where=where, low=0.0, strict=True)
    )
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
    k_bend = np.array([E * sec.I1 / dx, E * sec.I2 / dx])
    tau = float(damping) / k_bend[0]  # s, Kelvin-Voigt loss time
    k_axial, k_shear, k_torsion = E * sec.area / dx, kappa * G * sec.area / dx, G * sec.J / dx
    ones = np.ones(sections)
    return RFEBeam(
        L,
        sde,
        tuple(elements),
        np.tile(k_bend, (sections, 1)),
        np.full((sections, 2), float(damping)),
        axial_stiffness=k_axial * ones,
        shear_stiffness=np.full((sections, 2), k_shear),
        torsion_stiffness=k_torsion * ones,
        axial_damping=tau * k_axial * ones,
        shear_damping=np.full((sections, 2), tau * k_shear),
        torsion_damping=tau * k_torsion * ones,
    )


def beam_from_elements(
    *,
    length: float,
    sde_positions,
    masses,
    perpendicular,
    axial,
    stiffness,
    damping,
    axial_stiffness=None,
    shear_stiffness=None,
    torsion_stiffness=None,
    axial_damping=None,
    shear_damping=None,
    torsion_damping=None,
) -> RFEBeam:
    """A beam from explicit element data (e.g. the paper's printed numbers).

    Mass centres are at the geometric centres of the elements.

    Args:
      length: m.  sde_positions: (m,) m from the attachment point.
      masses: (m + 1,) kg of RFE_0..RFE_m.
      perpendicular: (m + 1,) kg·m², moment about both bending axes, or (m + 1, 2).
      axial: (m + 1,) kg·m², lengthwise moment.
      stiffness, damping: scalar, (m,) or (m, 2) per SDE, N·m/rad and N·m·s/rad.
      axial_stiffness, shear_stiffness, torsion_stiffness: optional classical-RFE springs
        (all or none), N/m, N/m (scalar, (m,) or (m, 2)), N·m/rad; the matching
        ``*_damping`` default to zero. See :class:`RFEBeam`.
    """
    s = np.atleast_1d(np.asarray(sde_positions, dtype=float))
    m = s.size
    bounds = np.concatenate([[0.0], s, [float(length)]])
    centers = 0.5 * (bounds[:-1] + bounds[1:])

    def per_element(name, value, count, pair=False):
        """Broadcast a scalar, (count,) or, for `pair`, (count, 2) input."""
        if value is None:
            return None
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
    extra = {
        "axial_stiffness": per_element("axial_stiffness", axial_stiffness, m),
        "shear_stiffness": per_element("shear_stiffness", shear_stiffness, m, pair=True),
        "torsion_stiffness": per_element("torsion_stiffness", torsion_stiffness, m),
        "axial_damping": per_element("axial_damping", axial_damping, m),
        "shear_damping": per_element("shear_damping", shear_damping, m, pair=True),
        "torsion_damping": per_element("torsion_damping", torsion_damping, m),
    }
    elements = tuple(
        RigidElement(float(mass[j]), float(centers[j]), (float(ax[j]), float(perp[j, 0]), float(perp[j, 1])))
        for j in range(m + 1)
    )
    return RFEBeam(float(length), s, elements, k, c, **extra)


@dataclass(frozen=True)
class AttachedBeam:
    """Where a beam landed in a :class:`TreeBuilder`.

    Attributes:
      sde_joints: (m, k) joint indices of every SDE, columns named by `dofs`: k = 1
        planar (bend1), 2 spatial (bend1, bend2), 6 classical (:data:`CLASSICAL_DOFS`).
      element_bodies: body index holding each RFE (RFE_0 merged into the parent, or -1 if omitted).
      tip_frame: name of the frame at the free end.
      dofs: names of the columns of `sde_joints`.
    """

    sde_joints: np.ndarray
    element_bodies: tuple[int, ...]
    tip_frame: str
    dofs: tuple[str, ...] = ("bend1",)

    def joints_of(self, dof: str) -> np.ndarray:
        """(m,) joint indices of one kind of SDE joint (e.g. "bend1"), SDE 1..m."""
        if dof not in self.dofs:
            raise ModelError(f"this beam has no {dof!r} joints; its SDE joints are {', '.join(self.dofs)}")
        return self.sde_joints[:, self.dofs.index(dof)].copy()


def add_beam(
    builder: TreeBuilder,
    beam: RFEBeam,
    *,
    parent,
    origin=(0.0, 0.0, 0.0),
    axis="x",
    bending_axis="z",
    variant: str = "planar",
    root: str = "merge",
    name: str = "beam",
    tip_frame: str = "tip",
) -> AttachedBeam:
    """Attach an RFE beam to body `parent` of `builder`.

    Args:
      parent: the body that clamps the beam (index or name).
      origin: (3,) m, attachment point in the parent frame.
      axis: beam direction (3,) in the parent frame (= base frame at q = 0).
      bending_axis: first bending axis, perpendicular to `axis`; the second is axis x bending_axis.
      variant: modified RFE "planar" (one revolute SDE about `bending_axis`) or "spatial"
        (Cardan SDE: bending axis 1, a massless connector, then bending axis 2); or
        classical RFE "classical": every SDE a chain of six 1-DOF joints with massless,
        dimensionless connectors between them, in the order of :data:`CLASSICAL_DOFS` —
        prismatic along the beam (EA/Δ), along bending axis 1 and along axis 2 (κGA/Δ),
        revolute about the beam (GJ/Δ), about bending axis 1 and about axis 2 (EI/Δ),
        all at the SDE's location. It needs a beam with classical data
        (:func:`beam_from_physics` fills them) and a lengthwise moment of inertia > 0 in
        every RFE after the clamp (``inertia="solid"``), else the torsion joints would
        move no inertia and the mass matrix would be singular.
      root: "merge" adds RFE_0 to the parent body; "omit" drops it (when the parent's own
        data already include it, as the paper's spatial wrist does).
      name: prefix of the SDE joint names ``{name}.sde{j}`` (planar), ``.sde{j}a``/``b``
        (spatial), ``.sde{j}.{dof}`` (classical, dof in :data:`CLASSICAL_DOFS`).
      tip_frame: frame created at the free end.
    """
    where = f"add_beam({name!r})"
    if variant not in VARIANTS:
        raise ModelError(f"{where}: `variant` must be one of {', '.join(map(repr, VARIANTS))}, got {variant!r}")
    if root not in ("merge", "omit"):
        raise ModelError(f"{where}: `root` must be 'merge' or 'omit', got {root!r}")
    d = unit_vector("axis", axis, where=where)
    b1 = unit_vector("bending_axis", bending_axis, where=where)
    if abs(d @ b1) > 1e-9:
        raise ModelError(f"{where}: `bending_axis` must be perpendicular to `axis`, got {b1.tolist()} vs {d.tolist()}")
    if variant == "classical":
        if not beam.classical:
            raise ModelError(
                f"{where}: variant 'classical' needs the beam's axial, shear and torsion stiffnesses; "
                "build it with beam_from_physics (which fills them) or give `axial_stiffness`, "
                "`shear_stiffness` and `torsion_stiffness` to beam_from_elements"
            )
        flat = [j for j, el in enumerate(beam.elements[1:], start=1) if not el.moments[0] > 0.0]
        if flat:
            raise ModelError(
                f"{where}: variant 'classical' needs a lengthwise moment of inertia > 0 in every RFE "
                f"after the clamp (the torsion joints would move no inertia: singular mass matrix); "
                f"RFE_{flat[0]} has {beam.elements[flat[0]].moments[0]} kg·m² ({len(flat)} such). "
                "Use beam_from_physics(..., inertia='solid') or give `axial` moments to "
                "beam_from_elements"
            )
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
            body = builder.revolute(
                f"{name}.sde{j + 1}", parent=prev, axis=b1, origin=loc, stiffness=k[0], damping=c[0]
            )
            joints.append([body])
        elif variant == "spatial":
            first = builder.revolute(
                f"{name}.sde{j + 1}a", parent=prev, axis=b1, origin=loc, stiffness=k[0], damping=c[0]
            )
            body = builder.revolute(f"{name}.sde{j + 1}b", parent=first, axis=b2, stiffness=k[1], damping=c[1])
            joints.append([first, body])
        else:
            chain = (
                (builder.prismatic, d, beam.axial_stiffness[j], beam.axial_damping[j]),
                (builder.prismatic, b1, beam.shear_stiffness[j, 0], beam.shear_damping[j, 0]),
                (builder.prismatic, b2, beam.shear_stiffness[j, 1], beam.shear_damping[j, 1]),
                (builder.revolute, d, beam.torsion_stiffness[j], beam.torsion_damping[j]),
                (builder.revolute, b1, k[0], c[0]),
                (builder.revolute, b2, k[1], c[1]),
            )
            body, row = prev, []
            for (add, ax, kk, cc), dof in zip(chain, CLASSICAL_DOFS):
                body = add(
                    f"{name}.sde{j + 1}.{dof}",
                    parent=body,
                    axis=ax,
                    origin=loc if not row else (0.0, 0.0, 0.0),
                    stiffness=kk,
                    damping=cc,
                )
                row.append(body)
            joints.append(row)
        merge(body, beam.elements[j + 1], np.zeros(3), s)
        bodies.append(body)
        prev, prev_s, offset = body, s, np.zeros(3)
    builder.add_frame(tip_frame, prev, (beam.length - prev_s) * d)
    dofs = {"planar": ("bend1",), "spatial": ("bend1", "bend2"), "classical": CLASSICAL_DOFS}[variant]
    return AttachedBeam(np.array(joints, dtype=np.intp), tuple(bodies), tip_frame, dofs)
