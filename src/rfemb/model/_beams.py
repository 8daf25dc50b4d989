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
from typing import NamedTuple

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

_VARIANT_DOFS = {"planar": ("bend1",), "spatial": ("bend1", "bend2"), "classical": CLASSICAL_DOFS}
"""The SDE joints of every variant of :func:`add_beam`, in chain order."""

_JOINT_SUFFIXES = {"planar": ("",), "spatial": ("a", "b"), "classical": tuple(f".{dof}" for dof in CLASSICAL_DOFS)}
"""What follows ``{name}.sde{j}`` in the names of the SDE joints of every variant, in chain order."""

_CLASSICAL_FIELDS = (
    "axial_stiffness",
    "shear_stiffness",
    "torsion_stiffness",
    "axial_damping",
    "shear_damping",
    "torsion_damping",
)
"""The optional classical-RFE fields of :class:`RFEBeam`."""


def _nonnegative(where: str, name: str, arr: np.ndarray) -> np.ndarray:
    """`arr` made read-only if finite and ≥ 0; else ModelError."""
    if not np.isfinite(arr).all() or (arr < 0).any():
        raise ModelError(f"{where}: `{name}` must be finite and ≥ 0, got {arr.tolist()}")
    arr.setflags(write=False)
    return arr


def _check_no_free_hinge(where: str, stiffness: np.ndarray) -> None:
    """ModelError unless every SDE bending stiffness (m, 2) N·m/rad is > 0 (docs/limits.md).

    A zero-stiffness SDE is a free hinge: under gravity or a moving robot the beam has no
    static equilibrium to start from, and at rest it has a zero-frequency mode; rfemb
    refuses it rather than simulate a mechanism. Model a real hinge as a robot joint.
    """
    zero = np.argwhere(stiffness <= 0)
    if zero.size:
        j, axis = zero[0]
        raise ModelError(
            f"{where}: SDE {j + 1} has bending stiffness {stiffness[j, axis]:g} N·m/rad about axis {axis + 1}; "
            "expected > 0 at every SDE (a zero-stiffness SDE is a free hinge, which rfemb does not simulate)"
        )


def _broadcast(where: str, name: str, value, shape) -> np.ndarray:
    """`value` broadcast to `shape`, finite and ≥ 0, read-only; else ModelError."""
    try:
        arr = np.broadcast_to(np.asarray(value, dtype=float), shape).copy()
    except (TypeError, ValueError):
        raise ModelError(f"{where}: `{name}` must broadcast to shape {shape}, got {value!r}") from None
    return _nonnegative(where, name, arr)


def _element_bounds(sde_positions: np.ndarray, length: float) -> np.ndarray:
    """(m + 2,) m: 0, the SDE positions, L; RFE_j spans bounds[j]..bounds[j + 1] (paper, §2 RFE division).

    Args:
      sde_positions: (m,) m, arc length of every SDE from the attachment point.
      length: m, L.
    """
    return np.concatenate([[0.0], sde_positions, [length]])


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
      stiffness: (m, 2) N·m/rad, bending stiffness of every SDE about axes 1 and 2, each > 0
        (a zero one would be a free hinge, refused).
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
        s = _checked_layout(where, self.length, self.sde_positions, self.elements)
        m = s.size
        for key in ("stiffness", "damping"):
            arr = np.broadcast_to(np.asarray(getattr(self, key), dtype=float), (m, 2)).copy()
            object.__setattr__(self, key, _nonnegative(where, key, arr))
        _check_no_free_hinge(where, self.stiffness)
        given = {key: getattr(self, key) for key in _CLASSICAL_FIELDS}
        for key, arr in _checked_classical(where, m, given).items():
            object.__setattr__(self, key, arr)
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
        return _element_bounds(self.sde_positions, self.length)


def _checked_layout(where: str, length, sde_positions, elements) -> np.ndarray:
    """(m,) m, the SDE positions as floats (writable), checked against the beam's length and elements.

    Args:
      where: the caller, for the messages.
      length: m, L > 0.
      sde_positions: m ≥ 1 arc lengths, m, strictly increasing inside (0, L).
      elements: m + 1 :class:`RigidElement`, each of mass > 0 and moments ≥ 0.
    """
    number("length", length, where=where, low=0.0, strict=True)
    s = np.asarray(sde_positions, dtype=float)
    m = s.size
    if m < 1 or s.ndim != 1:
        raise ModelError(f"{where}: a beam needs at least 1 SDE (section), got {m}")
    if not (np.all(np.diff(s) > 0) and s[0] > 0 and s[-1] < length):
        raise ModelError(f"{where}: `sde_positions` must increase strictly inside (0, {length}), got {s.tolist()}")
    if len(elements) != m + 1:
        raise ModelError(f"{where}: {m} SDEs need {m + 1} elements (RFE_0..RFE_{m}), got {len(elements)}")
    for j, el in enumerate(elements):
        if not (math.isfinite(el.mass) and el.mass > 0) or min(el.moments) < 0:
            raise ModelError(f"{where}: RFE_{j} needs mass > 0 and moments ≥ 0, got {el}")
    return s


def _checked_classical(where: str, sections: int, given: dict) -> dict[str, np.ndarray]:
    """The classical-RFE springs and dampings of :class:`RFEBeam`, read-only; {} when there are none.

    Args:
      where: the caller, for the messages.
      sections: m, the number of SDEs.
      given: the six values of :data:`_CLASSICAL_FIELDS` as given (None, a scalar or an array
        broadcasting to (m,) or (m, 2)): axial, shear, torsion stiffness (N/m, N/m, N·m/rad; all
        or none, each > 0) and their dampings (N·s/m, N·s/m, N·m·s/rad; ≥ 0, zero when None).
    """
    shapes = {"axial_stiffness": (sections,), "shear_stiffness": (sections, 2), "torsion_stiffness": (sections,)}
    stiffnesses = [key for key in shapes if given[key] is not None]
    if stiffnesses and len(stiffnesses) != len(shapes):
        missing = ", ".join(f"`{k}`" for k in shapes if k not in stiffnesses)
        raise ModelError(
            f"{where}: classical-RFE data need all of `axial_stiffness`, `shear_stiffness` and "
            f"`torsion_stiffness`; missing {missing}"
        )
    arrays = {}
    for key, shape in shapes.items():
        damp = key.replace("stiffness", "damping")
        if not stiffnesses:
            if given[damp] is not None:
                raise ModelError(f"{where}: `{damp}` given without classical-RFE stiffnesses")
            continue
        arrays[key] = _broadcast(where, key, given[key], shape)
        if (arrays[key] <= 0).any():
            raise ModelError(
                f"{where}: `{key}` must be > 0 (a zero spring would leave a free mechanism; "
                f"use a modified-RFE variant to lock that DOF), got {arrays[key].tolist()}"
            )
        arrays[damp] = _broadcast(where, damp, 0.0 if given[damp] is None else given[damp], shape)
    return arrays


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
    """Classical RFE discretisation (Kruszewski) of a uniform beam (paper, §2 RFE division).

    Sections of length Δ = L/m; SDE j at (j - 1/2)Δ; RFE masses ρAl of their pieces; SDE
    stiffnesses E·I1/Δ and E·I2/Δ (bending), and, for the classical variant of
    :func:`add_beam`, E·A/Δ (axial), κ·G·A/Δ (shear, along both bending axes) and G·J/Δ
    (torsion). The modified variants use only the bending ones.

    Damping of the axial, shear and torsion DOFs (used only by the classical variant):
    Kelvin-Voigt material damping, one loss time τ = c/k for every DOF, i.e. stiffness
    proportional, c_i = k_i·damping/(E·I1/Δ) (a zero `damping` leaves them undamped).

    Args:
      length: m, L.
      sections: number m ≥ 1 of sections (= SDEs).
      E: Pa, Young's modulus.
      density: kg/m³.
      section: a :class:`CrossSection`, or give `diameter`.
      diameter: m, of a solid circle (instead of `section`).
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
    L, E, rho, sec = _checked_physics(
        where,
        length=length,
        sections=sections,
        E=E,
        density=density,
        section=section,
        diameter=diameter,
        inertia=inertia,
        damping=damping,
    )
    G, nu = _shear_modulus(where, E=E, G=G, poisson=poisson)
    kappa = (
        timoshenko_shear_coefficient(nu)
        if shear_coefficient is None
        else number("shear_coefficient", shear_coefficient, where=where, low=0.0, strict=True)
    )
    dx = L / sections  # m, Δ
    sde = (np.arange(sections) + 0.5) * dx  # m, SDE j at the centre (j - 1/2)Δ of section j
    elements = _uniform_elements(_element_bounds(sde, L), density=rho, section=sec, inertia=inertia)
    springs = _uniform_springs(sections, dx, E=E, G=G, kappa=kappa, section=sec, damping=damping)
    return RFEBeam(L, sde, elements, **springs)


def _checked_physics(
    where: str,
    *,
    length,
    sections,
    E,
    density,
    section: CrossSection | None,
    diameter,
    inertia,
    damping,
) -> tuple[float, float, float, CrossSection]:
    """The validated arguments of :func:`beam_from_physics`: (L m, E Pa, ρ kg/m³, cross-section).

    Args:
      where: the caller, for the messages.
      length: m, > 0.
      sections: an integer ≥ 1 (not a bool).
      E: Pa, > 0.
      density: kg/m³, > 0.
      section: a :class:`CrossSection`, or None to make a circle of `diameter`.
      diameter: m, > 0, exactly when `section` is None.
      inertia: "thin-rod" or "solid" (checked only).
      damping: N·m·s/rad, a finite number ≥ 0 (checked only).
    """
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
    return L, E, rho, sec


def _shear_modulus(where: str, *, E: float, G, poisson) -> tuple[float, float]:
    """(G Pa, ν): the shear modulus and Poisson's ratio from those given, checked consistent.

    Args:
      where: the caller, for the messages.
      E: Pa, Young's modulus.
      G: Pa, > 0, or None for E/(2(1 + ν)).
      poisson: ν in (-1, 0.5], or None for :data:`POISSON` (without `G`) or E/(2G) - 1 (with `G`).
    """
    nu = None if poisson is None else float(poisson)
    if nu is not None and not (math.isfinite(nu) and -1.0 < nu <= 0.5):
        raise ModelError(f"{where}: `poisson` must lie in (-1, 0.5], got {poisson!r}")
    if G is None:
        nu = POISSON if nu is None else nu
        return E / (2.0 * (1.0 + nu)), nu
    G = number("G", G, where=where, low=0.0, strict=True)
    implied = E / (2.0 * G) - 1.0
    if nu is not None and abs(implied - nu) > 1e-9:
        raise ModelError(
            f"{where}: `G` = {G:.6g} Pa implies ν = E/(2G) - 1 = {implied:.6g}, "
            f"inconsistent with `poisson` = {nu}; give one of them"
        )
    if not -1.0 < implied <= 0.5:
        raise ModelError(f"{where}: `G` = {G:.6g} Pa implies ν = E/(2G) - 1 = {implied:.6g} outside (-1, 0.5]")
    return G, implied


def _uniform_elements(
    bounds: np.ndarray,
    *,
    density: float,
    section: CrossSection,
    inertia: str,
) -> tuple[RigidElement, ...]:
    """The m + 1 RFEs of a uniform beam, each the piece between two bounds (paper, §2 RFE division).

    A piece of length l has mass ρAl at its centre and moments about its centre (kg·m²) of
    m·l²/12 across it ("thin-rod"), plus the section's own ρ·l·I1, ρ·l·I2 across and
    ρ·l·(I1 + I2) along it ("solid").

    Args:
      bounds: (m + 2,) m, see :func:`_element_bounds`.
      density: kg/m³, ρ.
      section: the cross-section (A m², I1 and I2 m⁴).
      inertia: "thin-rod" or "solid".
    """
    elements = []
    for lo, hi in zip(bounds[:-1], bounds[1:]):
        l = hi - lo
        mass = density * section.area * l
        perp = mass * l**2 / 12.0
        if inertia == "solid":
            along = density * l * (section.I1 + section.I2)
            moments = (along, perp + density * l * section.I1, perp + density * l * section.I2)
        else:
            moments = (0.0, perp, perp)
        elements.append(RigidElement(mass, 0.5 * (lo + hi), moments))
    return tuple(elements)


def _uniform_springs(
    sections: int,
    dx: float,
    *,
    E: float,
    G: float,
    kappa: float,
    section: CrossSection,
    damping: float,
) -> dict[str, np.ndarray]:
    """The SDE stiffnesses and dampings of a uniform beam, the spring fields of :class:`RFEBeam`.

    Bending E·I/Δ (N·m/rad) with the given damping; axial E·A/Δ and shear κ·G·A/Δ (N/m),
    torsion G·J/Δ (N·m/rad), damped with the bending loss time τ = c/(E·I1/Δ) (Kelvin-Voigt).

    Args:
      sections: m, the number of SDEs.
      dx: m, the section length Δ.
      E: Pa, Young's modulus.
      G: Pa, shear modulus.
      kappa: κ, shear coefficient.
      section: the cross-section (A m², I1, I2 and J m⁴).
      damping: N·m·s/rad, of every bending SDE.

    Returns:
      stiffness, damping, shear_stiffness, shear_damping: (m, 2); axial_stiffness, axial_damping,
      torsion_stiffness, torsion_damping: (m,).
    """
    k_bend = np.array([E * section.I1 / dx, E * section.I2 / dx])
    tau = float(damping) / k_bend[0]  # s, Kelvin-Voigt loss time
    k_axial, k_shear, k_torsion = E * section.area / dx, kappa * G * section.area / dx, G * section.J / dx
    ones = np.ones(sections)
    return dict(
        stiffness=np.tile(k_bend, (sections, 1)),
        damping=np.full((sections, 2), float(damping)),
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
      length: m.
      sde_positions: (m,) m from the attachment point.
      masses: (m + 1,) kg of RFE_0..RFE_m.
      perpendicular: (m + 1,) kg·m², moment about both bending axes, or (m + 1, 2).
      axial: (m + 1,) kg·m², lengthwise moment.
      stiffness: scalar, (m,) or (m, 2) per SDE, N·m/rad.
      damping: scalar, (m,) or (m, 2) per SDE, N·m·s/rad.
      axial_stiffness: optional classical-RFE spring (with the next two, all or none), scalar or (m,), N/m.
      shear_stiffness: scalar, (m,) or (m, 2), N/m.
      torsion_stiffness: scalar or (m,), N·m/rad.
      axial_damping: N·s/m, default zero.
      shear_damping: N·s/m, default zero.
      torsion_damping: N·m·s/rad, default zero. See :class:`RFEBeam`.
    """
    s = np.atleast_1d(np.asarray(sde_positions, dtype=float))
    m = s.size
    bounds = _element_bounds(s, float(length))
    mass = _per_element("masses", masses, m + 1)
    perp = _per_element("perpendicular", perpendicular, m + 1, pair=True)
    ax = _per_element("axial", axial, m + 1)
    k = _per_element("stiffness", stiffness, m, pair=True)
    c = _per_element("damping", damping, m, pair=True)
    classical = dict(
        axial_stiffness=axial_stiffness,
        shear_stiffness=shear_stiffness,
        torsion_stiffness=torsion_stiffness,
        axial_damping=axial_damping,
        shear_damping=shear_damping,
        torsion_damping=torsion_damping,
    )
    extra = {key: _per_element(key, value, m, pair=key.startswith("shear")) for key, value in classical.items()}
    return RFEBeam(float(length), s, _explicit_elements(bounds, mass, perp, ax), k, c, **extra)


def _per_element(name: str, value, count: int, *, pair: bool = False) -> np.ndarray | None:
    """`value` broadcast to (count,) or, for `pair`, to (count, 2) (a (count,) input fills both
    columns); None stays None. A read-only broadcast view; ModelError if it does not broadcast.

    Args:
      name: the argument of :func:`beam_from_elements`, for the message.
      value: None, a scalar or an array.
      count: m + 1 for element data, m for SDE data.
      pair: one value per bending axis (two columns).
    """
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


def _explicit_elements(
    bounds: np.ndarray,
    mass: np.ndarray,
    perpendicular: np.ndarray,
    axial: np.ndarray,
) -> tuple[RigidElement, ...]:
    """The m + 1 RFEs of :func:`beam_from_elements`, mass centres at the middle of their pieces.

    Args:
      bounds: (m + 2,) m, see :func:`_element_bounds`.
      mass: (m + 1,) kg.
      perpendicular: (m + 1, 2) kg·m², about bending axes 1 and 2.
      axial: (m + 1,) kg·m², lengthwise.
    """
    centers = 0.5 * (bounds[:-1] + bounds[1:])
    return tuple(
        RigidElement(
            float(mass[j]), float(centers[j]), (float(axial[j]), float(perpendicular[j, 0]), float(perpendicular[j, 1]))
        )
        for j in range(centers.size)
    )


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


class _BeamAxes(NamedTuple):
    """The beam's directions in the parent frame (= base frame at q = 0)."""

    along: np.ndarray
    """(3,) unit, the beam's axis."""
    bend1: np.ndarray
    """(3,) unit, bending axis 1, perpendicular to `along`."""
    bend2: np.ndarray
    """(3,) unit, bending axis 2 = along × bend1."""
    frame: np.ndarray
    """(3, 3), columns along, bend1, bend2: beam coordinates to parent coordinates."""


class _SdeJoint(NamedTuple):
    """One 1-DOF joint of an SDE."""

    dof: str
    """Its name in :data:`CLASSICAL_DOFS`."""
    kind: str
    """The :class:`TreeBuilder` method that adds it, "revolute" or "prismatic"."""
    axis: np.ndarray
    """(3,) unit, in the parent frame."""
    stiffness: float
    """N·m/rad (revolute) or N/m (prismatic)."""
    damping: float
    """N·m·s/rad or N·s/m."""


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
    """Attach an RFE beam to body `parent` of `builder` (paper, §2: modified RFE, or classical RFE).

    Args:
      builder: the tree to add the SDE joints, the RFE masses and the tip frame to.
      beam: the discretised beam.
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
    axes = _attachment_axes(where, variant=variant, root=root, axis=axis, bending_axis=bending_axis)
    if variant == "classical":
        _check_classical_beam(where, beam)
    parent_body = builder.body_index(parent)
    base = np.asarray(origin, dtype=float)
    bodies = [-1]
    if root == "merge":
        _merge_element(builder, parent_body, beam.elements[0], axes, start=base, start_s=0.0)
        bodies = [parent_body]
    joints = _add_sdes(builder, beam, axes, variant=variant, name=name, parent=parent_body, origin=base)
    bodies += [row[-1] for row in joints]
    builder.add_frame(tip_frame, bodies[-1], (beam.length - beam.sde_positions[-1]) * axes.along)
    return AttachedBeam(np.array(joints, dtype=np.intp), tuple(bodies), tip_frame, _VARIANT_DOFS[variant])


def _attachment_axes(where: str, *, variant: str, root: str, axis, bending_axis) -> _BeamAxes:
    """The beam's axes from the arguments of :func:`add_beam`, after checking `variant` and `root`.

    Args:
      where: the caller, for the messages.
      variant: one of :data:`VARIANTS`.
      root: "merge" or "omit".
      axis: the beam's direction, a 3-vector or an axis name.
      bending_axis: bending axis 1, a 3-vector or an axis name perpendicular to `axis`.
    """
    if variant not in VARIANTS:
        raise ModelError(f"{where}: `variant` must be one of {', '.join(map(repr, VARIANTS))}, got {variant!r}")
    if root not in ("merge", "omit"):
        raise ModelError(f"{where}: `root` must be 'merge' or 'omit', got {root!r}")
    d = unit_vector("axis", axis, where=where)
    b1 = unit_vector("bending_axis", bending_axis, where=where)
    if abs(d @ b1) > 1e-9:
        raise ModelError(f"{where}: `bending_axis` must be perpendicular to `axis`, got {b1.tolist()} vs {d.tolist()}")
    b2 = np.cross(d, b1)
    return _BeamAxes(d, b1, b2, np.column_stack([d, b1, b2]))


def _check_classical_beam(where: str, beam: RFEBeam) -> None:
    """ModelError unless `beam` suits the classical variant: classical-RFE springs, and a lengthwise
    moment > 0 in RFE_1..RFE_m (else the torsion joints move no inertia).

    Args:
      where: the caller, for the messages.
      beam: the beam to attach.
    """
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


def _merge_element(
    builder: TreeBuilder,
    body: int,
    element: RigidElement,
    axes: _BeamAxes,
    *,
    start: np.ndarray,
    start_s: float,
) -> None:
    """Add an RFE's mass, mass centre and inertia tensor (turned into parent axes) to `body`.

    Args:
      builder: the tree.
      body: the body that carries the RFE.
      element: the RFE, in beam coordinates.
      axes: the beam's axes.
      start: (3,) m, the point of the beam at arc length `start_s`, in `body`'s frame.
      start_s: m, arc length of `start`.
    """
    inertia = axes.frame @ np.diag(element.moments) @ axes.frame.T
    builder.add_mass(body, mass=element.mass, com=start + (element.center - start_s) * axes.along, inertia=inertia)


def _add_sdes(
    builder: TreeBuilder,
    beam: RFEBeam,
    axes: _BeamAxes,
    *,
    variant: str,
    name: str,
    parent: int,
    origin: np.ndarray,
) -> list[list[int]]:
    """SDE 1..m, each a chain of joints on the previous RFE, and RFE_1..RFE_m on the last body of
    every chain (paper, §2 RFE division). Returns the (m, k) body (= joint) indices, rows SDE 1..m,
    columns :data:`_VARIANT_DOFS`.

    Args:
      builder: the tree.
      beam: the beam.
      axes: the beam's axes.
      variant: one of :data:`VARIANTS`.
      name: prefix of the joint names.
      parent: the body clamping the beam.
      origin: (3,) m, the attachment point in `parent`'s frame.
    """
    joints = []
    prev, prev_s, offset = parent, 0.0, origin
    for j, s in enumerate(beam.sde_positions):
        names = [f"{name}.sde{j + 1}{suffix}" for suffix in _JOINT_SUFFIXES[variant]]
        location = offset + (s - prev_s) * axes.along  # (3,) m, SDE j + 1 in the frame of body `prev`
        row = _add_sde(builder, _sde_joints(variant, beam, j, axes), names, parent=prev, origin=location)
        _merge_element(builder, row[-1], beam.elements[j + 1], axes, start=np.zeros(3), start_s=s)
        joints.append(row)
        prev, prev_s, offset = row[-1], s, np.zeros(3)
    return joints


def _sde_joints(variant: str, beam: RFEBeam, j: int, axes: _BeamAxes) -> tuple[_SdeJoint, ...]:
    """The joints of SDE j + 1 in chain order: modified RFE (paper, §2) "planar" bend1, "spatial"
    bend1 and bend2 (a Cardan joint); classical RFE all of :data:`CLASSICAL_DOFS`.

    Args:
      variant: one of :data:`VARIANTS`.
      beam: the beam (with classical data for "classical").
      j: 0-based SDE index.
      axes: the beam's axes.
    """
    k, c = beam.stiffness[j], beam.damping[j]
    bending = (
        _SdeJoint("bend1", "revolute", axes.bend1, k[0], c[0]),
        _SdeJoint("bend2", "revolute", axes.bend2, k[1], c[1]),
    )
    if variant == "planar":
        return bending[:1]
    if variant == "spatial":
        return bending
    return (
        _SdeJoint("axial", "prismatic", axes.along, beam.axial_stiffness[j], beam.axial_damping[j]),
        _SdeJoint("shear1", "prismatic", axes.bend1, beam.shear_stiffness[j, 0], beam.shear_damping[j, 0]),
        _SdeJoint("shear2", "prismatic", axes.bend2, beam.shear_stiffness[j, 1], beam.shear_damping[j, 1]),
        _SdeJoint("torsion", "revolute", axes.along, beam.torsion_stiffness[j], beam.torsion_damping[j]),
        *bending,
    )


def _add_sde(
    builder: TreeBuilder,
    joints: tuple[_SdeJoint, ...],
    names: list[str],
    *,
    parent: int,
    origin: np.ndarray,
) -> list[int]:
    """One SDE: its joints chained through massless, dimensionless connectors, the first at
    `origin`; returns their body indices (the last carries the next RFE).

    Args:
      builder: the tree.
      joints: the SDE's joints, in chain order.
      names: one joint name per joint.
      parent: the body of the previous RFE.
      origin: (3,) m, the SDE's location in `parent`'s frame.
    """
    body, row = parent, []
    for joint, joint_name in zip(joints, names):
        add = getattr(builder, joint.kind)
        body = add(
            joint_name,
            parent=body,
            axis=joint.axis,
            origin=origin if not row else (0.0, 0.0, 0.0),
            stiffness=joint.stiffness,
            damping=joint.damping,
        )
        row.append(body)
    return row
