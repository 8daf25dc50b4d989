"""Classical RFE beams (six-DOF SDEs) against the modified ones (rfemb.model, DESIGN §2).

Reference beam: the paper's planar one from physics (rfemb.paper.PLANAR_BEAM):
L = 1 m, d = 0.02 m, EI = 1586.5 N·m², ρA = 3.15 kg/m, G = E/2.6 (ν = 0.3), κ = 0.886;
slenderness L/r = 100. Beams are clamped to a locked base joint "clamp" as in
tests/test_beams.py; the eigenproblems are those of q = 0 without gravity.

Measured (10 sections; classical with solid inertia, modified with thin-rod inertia as the
paper prints it; relative differences classical/modified - 1):

    first three in-plane bending frequencies  12.5844, 79.2050, 222.369 Hz (classical)
                                              12.5873, 79.3333, 223.240 Hz (modified)
    difference                                -2.3e-4, -1.6e-3, -3.9e-3
    of which the solid inertia (m r²/4)       -5.9e-5, -4.2e-4, -1.0e-3
    and shear/axial flexibility               -1.7e-4, -1.2e-3, -2.9e-3
    against Euler-Bernoulli                   +0.21 %, +0.64 %, +0.91 % (classical)
                                              +0.23 %, +0.80 %, +1.30 % (modified)
    at 20 sections                            +0.035 %, +0.040 %, -0.055 % (classical: the
                                              shear and rotary-inertia terms of Timoshenko
                                              theory, absent from E-B, start to show)
                                              +0.057 %, +0.20 %, +0.33 % (modified)

Planar scenario (c = 1, Δt_b = 0.509 s), residual tip range: modified (printed data)
5.04908 mm, modified with solid inertia 5.04760 mm, classical 5.04283 mm (-0.124 % against
the modified, modal integrator, no fallback; the modal integrator's own error on the
classical model is 1.5e-4 relative against Radau at rtol 1e-8: 5.04356 mm).
"""

from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np
import pytest
import scipy.linalg

import rfemb
from rfemb.dynamics import frame_position, mass_matrix_and_bias
from rfemb.model import JointKind, timoshenko_shear_coefficient
from rfemb.model._beams import CLASSICAL_DOFS
from rfemb.paper import PLANAR_BEAM, classical_vs_modified, discretisation_study, euler_bernoulli_frequencies, planar
from rfemb.paper._comparisons import inplane_bending_frequencies, mode_groups

D = PLANAR_BEAM["diameter"]
AREA = math.pi * D**2 / 4.0
I_AREA = math.pi * D**4 / 64.0
EI = PLANAR_BEAM["EI"]
E = EI / I_AREA  # ≈ 2.02e11 Pa
G = E / 2.6
RHO = PLANAR_BEAM["mass_per_length"] / AREA  # ≈ 10,027 kg/m³
KAPPA = 6 * 1.3 / (7 + 6 * 0.3)  # 0.886


def beam(sections=10, **kw) -> rfemb.model.RFEBeam:
    kw.setdefault("inertia", "solid")
    return rfemb.model.beam_from_physics(1.0, sections, E=E, density=RHO, diameter=D, G=G, **kw)


def clamped(b: rfemb.model.RFEBeam, variant: str, *, axis="x", bending_axis="z"):
    builder = rfemb.model.TreeBuilder(gravity=(0.0, 0.0, 0.0))
    clamp = builder.revolute("clamp", parent=None, axis="z")
    attached = rfemb.model.add_beam(builder, b, parent=clamp, axis=axis, bending_axis=bending_axis, variant=variant)
    return builder.compile(), attached


def bending_frequencies(model, attached, count=3) -> np.ndarray:
    """First in-plane (about bending axis 1) bending frequencies, Hz, at q = 0.

    Modified: every mode. Classical: the in-plane block (axial, shear along axis 2,
    bending about axis 1), which decouples exactly at q = 0, and among its modes those
    with > 50 % of their strain energy in the bending springs."""
    dofs = attached.dofs
    keep = [d for d in dofs if d in ("axial", "shear2", "bend1")]
    free = np.concatenate([attached.joints_of(d) for d in keep])
    zero = np.zeros(model.n)
    M, _ = mass_matrix_and_bias(model, zero, zero)
    if dofs != ("bend1",):  # the in-plane block really decouples from the rest
        other = np.setdiff1d(attached.sde_joints.ravel(), free)
        assert np.abs(M[np.ix_(free, other)]).max() <= 1e-12 * np.abs(M).max()
    k = model.stiffness[free]
    w2, shapes = scipy.linalg.eigh(np.diag(k), M[np.ix_(free, free)])
    bend = np.isin(free, attached.joints_of("bend1"))
    share = (k[bend, None] * shapes[bend] ** 2).sum(0) / (k[:, None] * shapes**2).sum(0)
    picked = np.flatnonzero(share > 0.5)[:count]
    assert picked.size == count
    return np.sqrt(w2[picked]) / (2 * math.pi)


# -- frequencies -------------------------------------------------------------------------
@pytest.mark.parametrize("m", (10, 20))
def test_classical_and_modified_agree_on_first_frequency(m):
    f_classical = bending_frequencies(*clamped(beam(m), "classical"))
    f_modified = bending_frequencies(*clamped(beam(m, inertia="thin-rod"), "planar"))
    f_eb = euler_bernoulli_frequencies(3)
    # the bound is 1 %; measured -2.30e-4 (10 sections), -2.29e-4 (20)
    assert abs(f_classical[0] / f_modified[0] - 1.0) < 1e-2
    assert abs(f_classical[0] / f_modified[0] - 1.0) < 5e-4  # what is measured, with margin
    # both within 0.25 % of Euler-Bernoulli at 10 sections (measured +0.21 %, +0.23 %)
    assert np.all(np.abs(np.array([f_classical[0], f_modified[0]]) / f_eb[0] - 1.0) < 2.5e-3)
    # shear flexibility lowers the higher modes more (Timoshenko): classical below modified
    assert np.all(np.diff(f_classical / f_modified) < 0)


def test_stiff_axial_shear_torsion_recover_the_modified_beam():
    """With EA, κGA, GJ multiplied the classical in-plane bending frequencies tend to the
    modified beam's of the same (solid) inertia; the shear correction falls like 1/factor."""
    reference = bending_frequencies(*clamped(beam(10), "planar"))
    gaps = []
    for factor in (1.0, 1e1, 1e2, 1e3):
        b = beam(10)
        stiff = dataclasses.replace(
            b,
            axial_stiffness=b.axial_stiffness * factor,
            shear_stiffness=b.shear_stiffness * factor,
            torsion_stiffness=b.torsion_stiffness * factor,
        )
        gaps.append(np.abs(bending_frequencies(*clamped(stiff, "classical")) / reference - 1.0))
    gaps = np.array(gaps)  # (factor, mode); measured mode 3: 2.9e-3, 2.9e-4, 2.9e-5, 2.9e-6
    assert np.all(np.diff(gaps, axis=0) < 0), gaps
    np.testing.assert_allclose(gaps[1:, 2] / gaps[:-1, 2], 0.1, rtol=0.05)
    assert gaps[-1].max() < 5e-6, gaps


def test_out_of_plane_bending_equals_in_plane_for_a_circle():
    model, attached = clamped(beam(10), "classical")
    free = attached.sde_joints.ravel()
    zero = np.zeros(model.n)
    M, _ = mass_matrix_and_bias(model, zero, zero)
    f = np.sqrt(scipy.linalg.eigh(np.diag(model.stiffness[free]), M[np.ix_(free, free)], eigvals_only=True))
    f /= 2 * math.pi
    inplane = bending_frequencies(model, attached)
    # the lowest modes are degenerate bending pairs (round-off apart): 12.6, 79.2, 222.4, 436.2 Hz
    np.testing.assert_allclose(f[:6].reshape(3, 2), np.column_stack([inplane, inplane]), rtol=1e-9)
    assert f[7] / f[6] - 1.0 < 1e-9
    # next: the first torsion mode ≈ √(G/ρ)/(4L) = 696 Hz (clamped-free shaft; RFE: 695.2),
    # below the fifth bending pair (720.1 Hz)
    assert f[8] == pytest.approx(math.sqrt(G / RHO) / 4.0, rel=2e-3)
    assert f[9] == pytest.approx(720.1, rel=1e-3)


# -- the chain -------------------------------------------------------------------------------
def test_classical_chain_joints_axes_kinds_stiffnesses():
    # an unequal section and a beam along +y bending first about x, so that every axis differs
    sec = rfemb.model.CrossSection(area=3e-4, I1=2e-9, I2=5e-9, J=4e-9)
    m, L, E_, G_, c = 4, 0.8, 2e11, 8e10, 3.0
    b = rfemb.model.beam_from_physics(
        L, m, E=E_, G=G_, density=7800.0, section=sec, damping=c, inertia="solid", shear_coefficient=0.8
    )
    builder = rfemb.model.TreeBuilder(gravity=(0.0, 0.0, 0.0))
    clamp = builder.revolute("clamp", parent=None, axis="z")
    att = rfemb.model.add_beam(
        builder, b, parent=clamp, origin=(0.1, 0.2, 0.3), axis="y", bending_axis="x", variant="classical", name="rod"
    )
    model = builder.compile()
    assert model.n == 1 + 6 * m
    assert att.dofs == CLASSICAL_DOFS == ("axial", "shear1", "shear2", "torsion", "bend1", "bend2")
    assert att.sde_joints.shape == (m, 6)
    np.testing.assert_array_equal(att.sde_joints.ravel(), np.arange(1, 1 + 6 * m))  # one chain after another
    d, b1 = np.array([0.0, 1.0, 0.0]), np.array([1.0, 0.0, 0.0])
    b2 = np.cross(d, b1)  # -z
    axes = [d, b1, b2, d, b1, b2]
    kinds = [JointKind.PRISMATIC] * 3 + [JointKind.REVOLUTE] * 3
    delta = L / m
    k_expected = [
        E_ * sec.area / delta,
        0.8 * G_ * sec.area / delta,
        0.8 * G_ * sec.area / delta,
        G_ * sec.J / delta,
        E_ * sec.I1 / delta,
        E_ * sec.I2 / delta,
    ]
    tau = c / (E_ * sec.I1 / delta)  # one loss time for every DOF (Kelvin-Voigt)
    c_expected = [tau * k for k in k_expected[:4]] + [c, c]
    for j, row in enumerate(att.sde_joints):
        for col, i in enumerate(row):
            assert model.names[i] == f"rod.sde{j + 1}.{CLASSICAL_DOFS[col]}"
            assert model.kind[i] == kinds[col]
            np.testing.assert_allclose(model.axis[i], axes[col], atol=1e-15)
            assert model.stiffness[i] == pytest.approx(k_expected[col], rel=1e-12)
            assert model.damping[i] == pytest.approx(c_expected[col], rel=1e-12)
            assert model.parent[i] == (row[col - 1] if col else (0 if j == 0 else att.sde_joints[j - 1, 5]))
            if col:  # massless, dimensionless connectors: no offset, no mass, except the RFE body
                np.testing.assert_array_equal(model.origin[i], 0.0)
            assert (model.mass[i] > 0) == (col == 5)
        # the first joint of the chain sits at the SDE
        start = np.array([0.1, 0.2, 0.3]) if j == 0 else np.zeros(3)
        s_prev = 0.0 if j == 0 else b.sde_positions[j - 1]
        np.testing.assert_allclose(model.origin[row[0]], start + (b.sde_positions[j] - s_prev) * d, atol=1e-15)
    np.testing.assert_array_equal(att.element_bodies[1:], att.sde_joints[:, 5])
    assert model.mass.sum() == pytest.approx(7800.0 * sec.area * L, rel=1e-12)
    np.testing.assert_allclose(frame_position(model, np.zeros(model.n), "tip"), [0.1, 0.2 + L, 0.3], atol=1e-15)
    # a slide of the axial joint moves the tip along the beam, shear1 along axis 1
    q = np.zeros(model.n)
    q[att.joints_of("axial")[0]] = 1e-3
    q[att.joints_of("shear1")[1]] = 2e-3
    np.testing.assert_allclose(frame_position(model, q, "tip"), [0.1 + 2e-3, 0.2 + L + 1e-3, 0.3], atol=1e-15)


def test_beam_from_physics_classical_data():
    b = beam(10, damping=2.0)
    delta = 0.1
    np.testing.assert_allclose(b.stiffness, EI / delta, rtol=1e-12)  # 15865
    np.testing.assert_allclose(b.axial_stiffness, E * AREA / delta, rtol=1e-12)
    np.testing.assert_allclose(b.shear_stiffness, KAPPA * G * AREA / delta, rtol=1e-12)
    np.testing.assert_allclose(b.torsion_stiffness, G * 2 * I_AREA / delta, rtol=1e-12)
    tau = 2.0 / (EI / delta)
    np.testing.assert_allclose(b.axial_damping, tau * b.axial_stiffness, rtol=1e-12)
    np.testing.assert_allclose(b.shear_damping, tau * b.shear_stiffness, rtol=1e-12)
    np.testing.assert_allclose(b.torsion_damping, tau * b.torsion_stiffness, rtol=1e-12)
    assert b.classical and b.shear_stiffness.shape == (10, 2)
    assert timoshenko_shear_coefficient(0.3) == pytest.approx(0.88636, abs=1e-5)
    # default G = E/(2(1 + 0.3)) = E/2.6, the same beam
    default = rfemb.model.beam_from_physics(1.0, 10, E=E, density=RHO, diameter=D, inertia="solid")
    np.testing.assert_allclose(default.torsion_stiffness, b.torsion_stiffness, rtol=1e-12)
    np.testing.assert_allclose(default.shear_stiffness, b.shear_stiffness, rtol=1e-12)
    # ν = 0.25 sets G and κ; an explicit κ wins
    other = rfemb.model.beam_from_physics(1.0, 10, E=E, density=RHO, diameter=D, poisson=0.25, shear_coefficient=0.9)
    np.testing.assert_allclose(other.shear_stiffness, 0.9 * E / 2.5 * AREA / delta, rtol=1e-12)


def test_beam_from_elements_classical_data():
    b = rfemb.model.beam_from_elements(
        length=1.0,
        sde_positions=[0.25, 0.75],
        masses=1.0,
        perpendicular=0.01,
        axial=1e-4,
        stiffness=100.0,
        damping=0.1,
        axial_stiffness=1e6,
        shear_stiffness=[[1e5, 2e5], [3e5, 4e5]],
        torsion_stiffness=50.0,
        torsion_damping=0.01,
    )
    assert b.classical
    np.testing.assert_array_equal(b.axial_stiffness, [1e6, 1e6])
    np.testing.assert_array_equal(b.shear_stiffness, [[1e5, 2e5], [3e5, 4e5]])
    np.testing.assert_array_equal(b.axial_damping, 0.0)
    np.testing.assert_array_equal(b.torsion_damping, 0.01)
    model, att = clamped(b, "classical")
    assert model.n == 13
    np.testing.assert_array_equal(model.stiffness[att.joints_of("shear2")], [2e5, 4e5])
    # a bending-only beam keeps working with the modified variants and has no classical data
    plain = dataclasses.replace(
        b,
        axial_stiffness=None,
        shear_stiffness=None,
        torsion_stiffness=None,
        axial_damping=None,
        shear_damping=None,
        torsion_damping=None,
    )
    assert not plain.classical
    assert clamped(plain, "spatial")[0].n == 5


# -- bad input -------------------------------------------------------------------------------
def _builder():
    b = rfemb.model.TreeBuilder(gravity=(0.0, 0.0, 0.0))
    return b, b.revolute("clamp", parent=None, axis="z")


def test_classical_refuses_thin_rod_elements():
    b, clamp = _builder()
    with pytest.raises(rfemb.ModelError, match=r"lengthwise moment.*RFE_1.*inertia='solid'"):
        rfemb.model.add_beam(b, beam(5, inertia="thin-rod"), parent=clamp, variant="classical")
    assert b.n == 1  # nothing added
    with pytest.raises(rfemb.ModelError, match="inertia='solid'"):
        planar(rfe="classical", inertia="thin-rod")


def test_classical_refuses_a_bending_only_beam():
    b, clamp = _builder()
    plain = rfemb.model.beam_from_elements(
        length=1.0, sde_positions=[0.5], masses=1.0, perpendicular=0.01, axial=1e-4, stiffness=100.0, damping=0.0
    )
    with pytest.raises(rfemb.ModelError, match="axial, shear and torsion stiffnesses"):
        rfemb.model.add_beam(b, plain, parent=clamp, variant="classical")
    assert b.n == 1


@pytest.mark.parametrize(
    "change, match",
    [
        (dict(torsion_stiffness=None), "missing `torsion_stiffness`"),
        (dict(axial_stiffness=0.0), "`axial_stiffness` must be > 0"),
        (dict(shear_stiffness=-1.0), "`shear_stiffness` must be finite and ≥ 0"),
        (dict(shear_damping=float("nan")), "`shear_damping` must be finite"),
        (dict(axial_stiffness=np.ones(3)), "`axial_stiffness` must broadcast to shape"),
    ],
)
def test_bad_classical_beam_data(change, match):
    with pytest.raises(rfemb.ModelError, match=match):
        dataclasses.replace(beam(5), **change)


def test_damping_without_classical_stiffness():
    plain = rfemb.model.beam_from_elements(
        length=1.0, sde_positions=[0.5], masses=1.0, perpendicular=0.01, axial=1e-4, stiffness=100.0, damping=0.0
    )
    with pytest.raises(rfemb.ModelError, match="`axial_damping` given without"):
        dataclasses.replace(plain, axial_damping=1.0)


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(G=0.0), "`G`"),
        (dict(G=E / 4.0), r"implies ν = E/\(2G\) - 1 = 1 outside"),  # G < E/3: ν > 0.5
        (dict(G=E / 2.6, poisson=0.25), "inconsistent"),
        (dict(poisson=0.6), "`poisson`"),
        (dict(poisson=-1.0), "`poisson`"),
        (dict(shear_coefficient=0.0), "`shear_coefficient`"),
        (dict(damping="1"), "`damping`"),
    ],
)
def test_bad_elastic_parameters(kw, match):
    with pytest.raises(rfemb.ModelError, match=match):
        rfemb.model.beam_from_physics(1.0, 5, E=E, density=RHO, diameter=D, **kw)


def test_explicit_G_sets_poisson_for_kappa():
    # G = E/2.6 is ν = 0.3 given both ways; G = E (ν = -0.5, auxetic) is admissible
    both = rfemb.model.beam_from_physics(1.0, 5, E=E, density=RHO, diameter=D, G=E / 2.6, poisson=0.3)
    np.testing.assert_allclose(both.shear_stiffness, KAPPA * G * AREA / 0.2, rtol=1e-12)
    aux = rfemb.model.beam_from_physics(1.0, 5, E=E, density=RHO, diameter=D, G=E)
    np.testing.assert_allclose(aux.shear_stiffness, timoshenko_shear_coefficient(-0.5) * E * AREA / 0.2, rtol=1e-12)


def test_bad_scenario_options():
    with pytest.raises(rfemb.ModelError, match="`rfe`"):
        planar(rfe="Classical")
    for bad in (0, 2.5, True, "10"):
        with pytest.raises(rfemb.ModelError, match="`sections`"):
            planar(sections=bad)
    with pytest.raises(rfemb.ModelError, match="no 'torsion' joints"):
        planar().beam.joints_of("torsion")


# -- scenarios ----------------------------------------------------------------------------------
def test_planar_from_physics_reproduces_the_printed_data():
    printed, physics = planar(), planar(sections=10)
    np.testing.assert_allclose(physics.model.stiffness, printed.model.stiffness, rtol=1e-12)
    np.testing.assert_allclose(physics.model.mass, printed.model.mass, rtol=1e-12)
    # only I_zz matters in the plane (the printed data add m r²/2 about the beam, thin rods none)
    np.testing.assert_allclose(physics.model.inertia[:, 2, 2], printed.model.inertia[:, 2, 2], rtol=1e-12)
    np.testing.assert_allclose(physics.model.origin, printed.model.origin, atol=1e-15)


def test_planar_sections_scale_damping_with_stiffness():
    sc = planar(damping=1.5, sections=20)
    sde = sc.beam.joints_of("bend1")
    assert sc.model.n == 23 and sc.residual_joints == (int(sde[0]),)
    np.testing.assert_allclose(sc.model.stiffness[sde], EI / 0.05, rtol=1e-12)
    np.testing.assert_allclose(sc.model.damping[sde], 1.5 * 20 / 10, rtol=1e-12)  # c/k kept


@pytest.mark.slow
def test_classical_planar_scenario_simulates_like_the_modified_one():
    modified, classical = planar(), planar(rfe="classical")
    assert classical.rfe == "classical" and modified.rfe == "modified"
    assert classical.model.n == 3 + 60
    assert sorted(classical.drives) == [0, 1, 2]
    assert classical.residual_joints == (3 + 4,)  # SDE 1's in-plane bending (paper numbering 8)
    np.testing.assert_allclose(classical.model.axis[classical.residual_joints[0]], [0.0, 0.0, 1.0])
    residuals = {}
    for sc in (modified, classical):
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # a modal fallback would warn
            res = sc.simulate()
        assert res.method == "modal" and res.fallback is None
        vib = sc.residual(res)
        residuals[sc.rfe] = (vib.tip_range, vib.joint_range[sc.residual_joints[0]])
        if sc.rfe == "classical":  # the planar motion leaves the out-of-plane DOFs at rest
            out = np.concatenate([sc.beam.joints_of(d) for d in ("shear1", "torsion", "bend2")])
            q, _ = res.state(np.linspace(0.0, sc.t_end, 50))
            assert np.abs(q[:, out]).max() < 1e-12
    tip = residuals["classical"][0] / residuals["modified"][0] - 1.0
    joint = residuals["classical"][1] / residuals["modified"][1] - 1.0
    # measured -1.24e-3 (tip, 5.0428 vs 5.0491 mm) and -1.4e-3 (joint); "a few %": bound 1 %
    assert abs(tip) < 1e-2 and abs(joint) < 1e-2, (residuals, tip, joint)
    assert -2e-3 < tip < -5e-4, tip  # measured, with margin


def test_inplane_bending_modes_of_the_classical_scenario():
    sc = planar(rfe="classical")
    f, share = inplane_bending_frequencies(sc)
    f_mod, _ = inplane_bending_frequencies(planar())
    # measured at the final pose (gravity included): 12.5844, 79.2050, 222.369 Hz; shares ≥ 0.994
    np.testing.assert_allclose(f, [12.5844, 79.2050, 222.369], rtol=2e-5)
    assert np.all(share > 0.99)
    np.testing.assert_allclose(f / f_mod - 1.0, [-2.3e-4, -1.6e-3, -3.9e-3], atol=1e-4)
    groups = mode_groups(sc, 14)
    # in- and out-of-plane bending pairs (split by gravity at the final pose by < 1e-6), then the
    # first torsion mode (695.2 Hz, the shaft's √(G/ρ)/(4L) = 696 Hz) and the first axial one
    # (1121.0 Hz, √(E/ρ)/(4L) = 1122 Hz); strain-energy shares ≥ 0.97
    assert [g for _, g, _ in groups] == ["bending"] * 8 + ["torsion"] + ["bending"] * 4 + ["axial"]
    assert groups[8][0] == pytest.approx(695.19, rel=1e-4) and groups[13][0] == pytest.approx(1120.96, rel=1e-4)
    assert min(share for _, _, share in groups) > 0.97


# -- studies (small, fast versions) ---------------------------------------------------------------
@pytest.mark.slow
def test_classical_vs_modified_study():
    r = classical_vs_modified(repeat=1)
    assert (r.modified.coordinates, r.classical.coordinates) == (13, 63)
    assert (r.modified.free_mass_matrix, r.classical.free_mass_matrix) == ((10, 10), (60, 60))
    assert r.classical.method == "modal" and r.classical.fallback is None
    np.testing.assert_allclose(r.euler_bernoulli_hz, [12.558, 78.702, 220.369], rtol=1e-4)
    assert np.all(np.abs(r.classical.eb_error) < 1e-2) and np.all(np.abs(r.modified.eb_error) < 1.5e-2)
    assert abs(r.residual_difference_rel) < 1e-2
    assert r.residual_difference_mm == pytest.approx(
        r.classical.residual_tip_range_mm - r.modified.residual_tip_range_mm
    )
    # the classical model costs more (measured ~40x the simulate time; timing: loose bound)
    assert r.time_ratio > 2.0
    table = r.table()
    for label in ("coordinates", "mass matrix", "f1 Hz", "f3 Hz", "simulate() s", "residual tip range"):
        assert label in table


@pytest.mark.parametrize("optimizer", ["sweep", "optimize"])
def test_discretisation_study_small(optimizer):
    (case,) = discretisation_study(sections=(10,), optimizer=optimizer, coarse=11, fine=11)
    assert case.sections == 10 and case.sde_damping == 1.0 and case.method == optimizer
    # 6·T₁ is the first-mode multiple nearest 0.509 s (T₁ = 79.4 ms)
    assert case.estimate_s == pytest.approx(6 * case.period_s)
    assert case.period_s == pytest.approx(1 / 12.5874, rel=1e-4)
    # the printed-data residual at 0.509 s (5.0491 mm measured)
    assert case.residual_tip_range_mm == pytest.approx(5.0491, rel=1e-4)
    # the minimum near 6·T₁: measured 0.476693 s, 0.24640 mm (optimiser); 0.47670 s, 0.24652 mm
    # (sweep, default grids); the small sweep here is coarser (0.8 ms)
    assert abs(case.optimal_braking_s - 0.476693) < (1e-4 if optimizer == "optimize" else 1e-3)
    assert case.optimal_residual_mm < 0.1 * case.residual_tip_range_mm
    assert case.sweep_fallbacks == 0
    if optimizer == "optimize":
        assert case.optimal_residual_mm == pytest.approx(0.24640, rel=1e-3)


def test_discretisation_study_bad_optimizer():
    with pytest.raises(rfemb.ModelError, match="`optimizer`"):
        discretisation_study(sections=(10,), optimizer="brent")
