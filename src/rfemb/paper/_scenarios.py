"""The paper's two scenarios, exactly as DESIGN §3 defines them, and what the paper reports.

Both use the paper's printed element data (not a beam rebuilt from steel's density), the
paper's joint numbering in every output (joint number = index + 1), phase-A speeds
w = (π/4, π/4, π/2) rad/s for joints 1-3, and the braking profile of DESIGN §3: braking
starts at t_bo = T_eq - Δt_b/2 and stops at t_bf = T_eq + Δt_b/2, so the final pose is the
same for every Δt_b; the simulation runs to t_bf + 1.5 s.
"""

from __future__ import annotations

import math

import numpy as np

from rfemb._errors import ModelError
from rfemb._validate import number
from rfemb.analysis import Scenario
from rfemb.analysis._scenario import braking_timing
from rfemb.model import Locked, TreeBuilder, add_beam, axis_symmetric_inertia, beam_from_elements, beam_from_physics

__all__ = ["PAPER", "PLANAR_BEAM", "SDE_STIFFNESS", "SPEEDS", "planar", "spatial"]

SPEEDS = (math.pi / 4.0, math.pi / 4.0, math.pi / 2.0)
"""Phase-A speeds of joints 1, 2, 3, rad/s."""

SDE_STIFFNESS = 1.5865e4
"""k of every planar SDE, N·m/rad, as printed."""

PLANAR_BEAM = {
    "length": 1.0,
    "diameter": 0.02,
    "EI": 1586.5,
    "mass_per_length": 3.15,
    "sections": 10,
    "G_over_E": 1.0 / 2.6,
}
"""The planar beam's physics as the printed element data imply it (DESIGN §3): EI = k·Δ =
1.5865e4 N·m/rad · 0.1 m, ρA = 0.315 kg / 0.1 m, d = 0.02 m, and G = E/2.6 (ν = 0.3);
used when :func:`planar` builds the beam from physics."""

PAPER = {
    "planar_c1_pair": (0.509, 0.469),
    "planar_c5_pair": (0.507, 0.466),
    "spatial_pair": (2.0, 1.9),
    "planar_c1_tip_mm": (0.12, 3.0),
    "planar_c1_ratio": 25.0,
}
"""What the paper reports: the braking pairs (s, the first one being the paper's choice)
and, for the planar c = 1 pair, the residual tip ranges (mm, "about") and their ratio."""


def _rod(mass, length, direction, lengthwise=None, perpendicular=None, radius=0.01):
    """Inertia tensor of an arm; printed moments, or thin-rod values, with m·r²/2 lengthwise."""
    perp = mass * length**2 / 12.0 if perpendicular is None else perpendicular
    axial = mass * radius**2 / 2.0 if lengthwise is None else lengthwise
    return axis_symmetric_inertia(perp, axial, direction)


def planar(
    braking_time: float = 0.509,
    damping: float = 1.0,
    *,
    t_end: float | None = None,
    rfe: str = "modified",
    sections: int | None = None,
    inertia: str | None = None,
) -> Scenario:
    """The paper's planar RRR robot with a 1 m elastic beam (paper section 4, DESIGN §3).

    * Vertical plane, gravity 9.81 m/s² along -y; all joints revolute about +z (CCW > 0).
    * Joint 1 at the origin; arm 1: 0.2 m, 0.63 kg, I_c = 0.00061 kg·m², COM at mid-length,
      pointing +y at q = 0. Joint 2 at its tip; arm 2: 0.3 m, 0.95 kg, I_c = 0.001781 kg·m²,
      pointing +y. Joint 3 at its tip (0, 0.5, 0); the beam points +x.
    * Beam (modified RFE, planar variant): 1 m, 10 sections of 0.1 m, SDE j at
      0.05 + 0.1(j - 1) m from joint 3; RFE_0 and RFE_10: 0.05 m, 0.1575 kg,
      3.28125e-5 kg·m²; RFE_1..RFE_9: 0.1 m, 0.315 kg, 0.0002625 kg·m² (printed thin-rod
      values); RFE_0 is the body moved by joint 3. k = 1.5865e4 N·m/rad, c per SDE.
    * Full tensors: both axes across a body get the printed value, the lengthwise axis
      m·r²/2 with r = 0.01 m (only I_zz matters in the plane).
    * 13 coordinates: q1..q3 driven (braking profile, T_eq = 1 s), q4..q13 free.
    * Tip = far end of RFE_10. The printed data imply ρ ≈ 10,030 kg/m³ and E ≈ 2.02e11 Pa
      (k = EI/Δ); a steel beam built from physics would have its first mode near 14.2 Hz
      rather than 12.6 Hz. The scenario uses the printed data.

    Beam from physics (`sections` or `inertia` given, or ``rfe="classical"``): the beam of
    :data:`PLANAR_BEAM` (EI = 1586.5 N·m², ρA = 3.15 kg/m, d = 0.02 m, so E = EI/I ≈
    2.02e11 Pa and ρ ≈ 10,027 kg/m³; G = E/2.6, κ = 0.886) cut into `sections` sections
    (default 10) by :func:`rfemb.model.beam_from_physics`. The SDE damping is scaled with
    the section count, c_SDE = `damping`·sections/10: Kelvin-Voigt material damping gives
    c_SDE = η·I/Δ, proportional to 1/Δ like k = EI/Δ, so c/k (the loss time) stays the
    paper's, and `damping` keeps meaning the paper's c of a 0.1 m section.

    * ``rfe="modified"`` (default): planar variant, one bending joint per SDE; thin-rod
      inertia (the printed values; with `sections` = 10 the printed data to round-off).
    * ``rfe="classical"``: classical RFE, every SDE six joints (axial, shear in the plane
      and across it, torsion, bending about z (in the plane) and about the beam's second
      bending axis x × z = -y), stiffnesses EA/Δ, κGA/Δ, κGA/Δ, GJ/Δ, EI/Δ, EI/Δ;
      the axial, shear and torsion DOFs damped with the bending SDE's loss time c/k
      (stiffness-proportional); "solid" inertia (torsion needs the lengthwise moment
      m·r²/2; it also adds m·r²/4 to the bending moments). 3 + 6·sections coordinates
      (63 for 10 sections); the reported residual joint is SDE 1's in-plane bending.

    Args:
      braking_time: Δt_b, s, 0 < Δt_b ≤ 2 s.  damping: c of every SDE, N·m·s/rad, ≥ 0
        (of a 0.1 m section when the beam is built from physics, see above).
      t_end: s, default t_bf + 1.5 s.
      rfe: "modified" or "classical".
      sections: None (the printed 10-element data; 10 for "classical") or the number of
        sections of the beam built from physics.
      inertia: RFE inertia of a beam from physics, "thin-rod" or "solid"; default
        "thin-rod" (modified), "solid" (classical, which refuses "thin-rod").
    """
    c = number("damping", damping, low=0.0)
    if rfe not in ("modified", "classical"):
        raise ModelError(f"`rfe` must be 'modified' or 'classical', got {rfe!r}")
    if sections is not None and (
        not isinstance(sections, (int, np.integer)) or isinstance(sections, bool) or sections < 1
    ):
        raise ModelError(f"`sections` must be None or an integer ≥ 1, got {sections!r}")
    profile, t_brake, t_stop, end = braking_timing(braking_time, 1.0, t_end, SPEEDS)
    b = TreeBuilder(gravity=(0.0, -9.81, 0.0))
    joints = _planar_arms(b)
    if sections is None and inertia is None and rfe == "modified":
        beam = _printed_planar_beam(c)
    else:
        beam = _planar_beam(
            PLANAR_BEAM["sections"] if sections is None else int(sections),
            c,
            inertia=inertia or ("solid" if rfe == "classical" else "thin-rod"),
        )
    variant = "classical" if rfe == "classical" else "planar"
    attached = add_beam(b, beam, parent=joints[-1], axis="x", bending_axis="z", variant=variant, root="merge")
    model = b.compile()
    return Scenario(
        "planar",
        model,
        dict(zip(joints, profile)),
        float(braking_time),
        c,
        t_brake,
        t_stop,
        end,
        1,
        (int(attached.joints_of("bend1")[0]),),
        attached.tip_frame,
        joints[-1],
        1.0,
        rfe=rfe,
        beam=attached,
    )


def _planar_arms(b: TreeBuilder) -> tuple[int, int, int]:
    """Joints 1-3 of the planar robot and its two arms (the beam goes on joint 3); their indices."""
    j1 = b.revolute("joint1", parent=None, axis="z")
    b.add_mass(j1, mass=0.63, com=(0.0, 0.1, 0.0), inertia=_rod(0.63, 0.2, "y", perpendicular=0.00061))
    j2 = b.revolute("joint2", parent=j1, axis="z", origin=(0.0, 0.2, 0.0))
    b.add_mass(j2, mass=0.95, com=(0.0, 0.15, 0.0), inertia=_rod(0.95, 0.3, "y", perpendicular=0.001781))
    j3 = b.revolute("joint3", parent=j2, axis="z", origin=(0.0, 0.3, 0.0))
    return j1, j2, j3


def _printed_planar_beam(damping: float):
    """The planar beam of the printed element data (11 RFEs, 10 SDEs), SDE damping c."""
    half = np.isin(np.arange(11), [0, 10])  # RFE_0 and RFE_10 are half elements
    masses = np.where(half, 0.1575, 0.315)
    perp = np.where(half, 3.28125e-5, 0.0002625)
    return beam_from_elements(
        length=1.0,
        sde_positions=0.05 + 0.1 * np.arange(10),
        masses=masses,
        perpendicular=perp,
        axial=masses * 0.01**2 / 2.0,
        stiffness=SDE_STIFFNESS,
        damping=damping,
    )


def _planar_beam(sections: int, damping: float, *, inertia: str):
    """The planar beam of :data:`PLANAR_BEAM` from physics, c scaled by sections/10."""
    p = PLANAR_BEAM
    d = p["diameter"]
    second_moment = math.pi * d**4 / 64.0
    E = p["EI"] / second_moment
    density = p["mass_per_length"] / (math.pi * d**2 / 4.0)
    return beam_from_physics(
        p["length"],
        sections,
        E=E,
        density=density,
        diameter=d,
        G=E * p["G_over_E"],
        damping=damping * sections / p["sections"],
        inertia=inertia,
    )


def spatial(braking_time: float = 2.0, damping: float = 10.0, *, t_end: float | None = None) -> Scenario:
    """The paper's spatial robot with an elastic beam (paper section 5, DESIGN §3).

    * x1 = x, x2 = y, x3 = z vertical up; gravity 9.81 m/s² along -z. q = 0 is the initial
      pose; all body frames are parallel to the world there, so the tilted arms' tensors
      have off-diagonal terms.
    * Joint 1 about z at the origin; column 0.7 m, 35 kg, I_c = diag(1.5412, 1.5412, 0.224).
    * Joint 2 at the column top, axis x; arm 2: 1.5 m, 20 kg, I_c 3.766 (across), 0.032
      (lengthwise), pointing up at +45° in the y-z plane (+y side). Joint 3 at its tip,
      axis x; arm 3 identical, pointing down at -45°.
    * Joints 4 (z) and 5 (y) at arm 3's tip: the wrist, locked at zero, a massless
      connector between them. Wrist body (first clamped RFE merged in): 0.08 m along +y,
      COM at its middle, 0.5 kg, I_c 0.00026667 (across), 0.00013333 (lengthwise).
    * Beam (modified RFE, spatial variant) at the wrist's far end along +x: 8 Cardan SDEs
      (joints 6..21) at 0.1 + 0.2(j - 1) m, first about local y (vertical bending), then
      z. RFEs between SDEs: 0.2 m, 0.49071 kg, I_c 0.0016357 / 2.45355e-5 (the paper's
      "10^5" is a misprint); the last RFE is half: 0.1 m, 0.245355 kg, 2.044625e-4 /
      1.226775e-5. This follows the paper's joint numbering and 0.2 m element data (1.6 m
      beyond the clamp), although its text says 2 m and nine segments (inconsistent).
      k = 7.93252e3 N·m/rad both ways.
    * 21 coordinates: q1..q5 driven (braking profile, T_eq = 2 s; wrist locked), q6..q21 free.
      The beam is parallel to the axes of joints 2 and 3, which roll it about its own
      axis during the motion (3π/2 in total), a consequence of the paper's layout.

    Args:
      braking_time: Δt_b, s, 0 < Δt_b ≤ 4 s.  damping: c of every SDE, N·m·s/rad, ≥ 0.
      t_end: s, default t_bf + 1.5 s.
    """
    c = number("damping", damping, low=0.0)
    profile, t_brake, t_stop, end = braking_timing(braking_time, 2.0, t_end, SPEEDS)
    b = TreeBuilder(gravity=(0.0, 0.0, -9.81))
    j1, j2, j3, j4, j5 = _spatial_arms(b)
    attached = add_beam(
        b,
        _spatial_beam(c),
        parent=j5,
        origin=(0.0, 0.08, 0.0),
        axis="x",
        bending_axis="y",
        variant="spatial",
        root="omit",
    )
    model = b.compile()
    drives = dict(zip((j1, j2, j3), profile)) | {j4: Locked(0.0), j5: Locked(0.0)}
    sde1 = attached.sde_joints[0]
    return Scenario(
        "spatial",
        model,
        drives,
        float(braking_time),
        c,
        t_brake,
        t_stop,
        end,
        2,
        (int(sde1[0]), int(sde1[1])),
        attached.tip_frame,
        j5,
        2.0,
        beam=attached,
    )


def _spatial_arms(b: TreeBuilder) -> tuple[int, int, int, int, int]:
    """Joints 1-5 of the spatial robot: column, two tilted arms, the wrist (the beam goes on joint 5)."""
    up = np.array([0.0, math.sqrt(0.5), math.sqrt(0.5)])
    down = np.array([0.0, math.sqrt(0.5), -math.sqrt(0.5)])
    j1 = b.revolute("joint1", parent=None, axis="z")
    b.add_mass(j1, mass=35.0, com=(0.0, 0.0, 0.35), inertia=np.diag([1.5412, 1.5412, 0.224]))
    j2 = b.revolute("joint2", parent=j1, axis="x", origin=(0.0, 0.0, 0.7))
    b.add_mass(j2, mass=20.0, com=0.75 * up, inertia=_rod(20.0, 1.5, up, lengthwise=0.032, perpendicular=3.766))
    j3 = b.revolute("joint3", parent=j2, axis="x", origin=1.5 * up)
    b.add_mass(j3, mass=20.0, com=0.75 * down, inertia=_rod(20.0, 1.5, down, lengthwise=0.032, perpendicular=3.766))
    j4 = b.revolute("joint4", parent=j3, axis="z", origin=1.5 * down)
    j5 = b.revolute("joint5", parent=j4, axis="y")
    b.add_mass(
        j5,
        mass=0.5,
        com=(0.0, 0.04, 0.0),
        inertia=_rod(0.5, 0.08, "y", lengthwise=0.00013333, perpendicular=0.00026667),
    )
    return j1, j2, j3, j4, j5


def _spatial_beam(damping: float):
    """The spatial beam of the printed element data (RFE_0 in the wrist .. RFE_8, 8 Cardan SDEs), damping c."""
    n_rfe = 9  # RFE_0 (in the wrist) .. RFE_8
    masses = np.array([0.245355] + [0.49071] * 7 + [0.245355])
    perp = np.array([2.044625e-4] + [0.0016357] * 7 + [2.044625e-4])
    axial = np.array([1.226775e-5] + [2.45355e-5] * 7 + [1.226775e-5])
    return beam_from_elements(
        length=1.6,
        sde_positions=0.1 + 0.2 * np.arange(n_rfe - 1),
        masses=masses,
        perpendicular=perp,
        axial=axial,
        stiffness=7.93252e3,
        damping=damping,
    )
