"""RFE beams (rfemb.model._beams): convergence to Euler-Bernoulli, element data, bad input.

The reference beam is the paper's planar one: L = 1 m, d = 0.02 m, E = 2.02e11 Pa,
density 10027 kg/m³, so that k = EI/Δ = 1.5865e4 N·m/rad and a 0.1 m element weighs
0.315 kg at 10 sections (DESIGN §3).

Every beam here is clamped to a base body "clamp" (a revolute joint at the origin that is
treated as locked, i.e. removed from the free coordinates) with ``root="merge"``, so the
free coordinates are exactly the SDE joints ``AttachedBeam.sde_joints``.

Measured (inertia="thin-rod"), relative error of the first three natural frequencies
against Euler-Bernoulli (all positive: the RFE chain is slightly too stiff):

    sections   mode 1      mode 2      mode 3
       5       9.253e-3    3.274e-2    5.084e-2
      10       2.299e-3    8.017e-3    1.303e-2
      20       5.738e-4    1.995e-3    3.267e-3
      40       1.434e-4    4.982e-4    8.174e-4

i.e. error·m² ≈ 0.229, 0.80, 1.31: O(1/m²). Static tip load: the RFE deflection is exactly
P L³/(3EI)·(1 - 1/(4m²)) (error -1.0e-2, -2.5e-3, -6.25e-4, -1.5625e-4 at 5/10/20/40
sections). Own weight, nonlinear solve: within 5e-6 of w L⁴/(8EI)·(1 - 1/(2m²)),
errors -2.0e-2, -5.0e-3, -1.25e-3 against w L⁴/(8EI) at 5/10/20 sections.

Thin-rod elements are line masses (no lengthwise moment), so they stay physical however
short they get; "solid" elements carry the section's own moments.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import scipy.linalg
import scipy.optimize

import rfemb
from rfemb.dynamics import frame_position, kinematics, mass_matrix_and_bias
from rfemb.paper import planar, spatial

L = 1.0  # m
D = 0.02  # m
E = 2.02e11  # Pa
RHO = 10027.0  # kg/m³
AREA = math.pi * D**2 / 4.0
EI = E * math.pi * D**4 / 64.0
BETA_L = np.array([1.8751040687, 4.6940911330, 7.8547574382])  # cantilever roots of cos·cosh = -1
F_EB = BETA_L**2 / (2.0 * math.pi * L**2) * math.sqrt(EI / (RHO * AREA))  # Hz, ≈ 12.558, 78.70, 220.37
SECTIONS = (5, 10, 20, 40)


# -- helpers ------------------------------------------------------------------------------
def paper_beam(sections: int, **kw) -> rfemb.model.RFEBeam:
    return rfemb.model.beam_from_physics(L, sections, E=E, density=RHO, diameter=D, **kw)


def clamped(
    beam: rfemb.model.RFEBeam, *, variant="planar", axis="x", bending_axis="z", gravity=(0.0, 0.0, 0.0), clamp_mass=0.0
):
    """Model with the beam merged into a base body "clamp" (joint 0, to be held locked)."""
    b = rfemb.model.TreeBuilder(gravity=gravity)
    clamp = b.revolute("clamp", parent=None, axis="z")
    if clamp_mass:
        b.add_mass(clamp, mass=clamp_mass)
    attached = rfemb.model.add_beam(
        b, beam, parent=clamp, axis=axis, bending_axis=bending_axis, variant=variant, root="merge"
    )
    return b.compile(), attached


def bending_problem(model: rfemb.model.Model, attached: rfemb.model.AttachedBeam):
    """M_ff, K_ff at q = 0 restricted to the SDE joints (the clamp joint is locked)."""
    free = attached.sde_joints.ravel()
    zero = np.zeros(model.n)
    M, _ = mass_matrix_and_bias(model, zero, zero)
    return M[np.ix_(free, free)], np.diag(model.stiffness[free]), free


def eigenvalues(model, attached) -> np.ndarray:
    """ω² (rad²/s²), ascending, of K_ff x = ω² M_ff x."""
    M_ff, K_ff, _ = bending_problem(model, attached)
    return scipy.linalg.eigh(K_ff, M_ff, eigvals_only=True)


def frequencies(model, attached, count=3) -> np.ndarray:
    return np.sqrt(eigenvalues(model, attached)[:count]) / (2.0 * math.pi)


def tip_jacobian(model: rfemb.model.Model, q: np.ndarray, frame: str = "tip") -> np.ndarray:
    """(3, n) translational Jacobian of a frame from the kinematics tables:
    v_tip = A1[b] q' + (A2[b] q') x (tip - x_b) for the frame's body b."""
    kin = kinematics(model, q, np.zeros(model.n))
    body, _ = model.frames[frame]
    lever = frame_position(model, q, frame) - kin.com[body]
    return kin.A1[body] + np.cross(kin.A2[body].T, lever).T


# -- 1. natural frequencies ---------------------------------------------------------------
@pytest.fixture(scope="module")
def frequency_errors() -> dict[int, np.ndarray]:
    """Relative error of the first three frequencies per section count."""
    out = {}
    for m in SECTIONS:
        model, attached = clamped(paper_beam(m), clamp_mass=0.1)
        out[m] = frequencies(model, attached) / F_EB - 1.0
    return out


def test_cantilever_frequencies_converge_to_euler_bernoulli(frequency_errors):
    errs = np.array([frequency_errors[m] for m in SECTIONS])  # (sections, mode)
    report = "relative errors (rows 5/10/20/40 sections, columns modes 1-3):\n" + np.array2string(errs, precision=4)
    # |error| decreases strictly with every refinement, for every mode
    assert np.all(np.diff(np.abs(errs), axis=0) < 0.0), report
    # first mode at 10 sections: 0.23 % measured, the bound is 0.5 % (DESIGN §5: convergence to Euler–Bernoulli)
    assert abs(frequency_errors[10][0]) < 5e-3, report
    # O(1/m²): doubling the sections divides the error by 4 (measured 4.00, 4.00, 4.00 from
    # 20 to 40 sections, 3.99-4.02 from 10 to 20); the band allows the higher-order terms.
    for coarse, fine in ((10, 20), (20, 40)):
        ratio = frequency_errors[coarse] / frequency_errors[fine]
        assert np.all((ratio > 3.9) & (ratio < 4.1)), f"{coarse}->{fine}: ratios {ratio}\n{report}"
    # at 40 sections: error ≈ c_i/m² with c = (0.229, 0.797, 1.308) (fitted at 20 sections),
    # i.e. 1.43e-4, 4.98e-4, 8.17e-4 (measured 1.434e-4, 4.982e-4, 8.174e-4); bounds with ~4 % margin
    assert np.all(np.abs(frequency_errors[40]) < [1.5e-4, 5.2e-4, 8.5e-4]), report


def test_axial_moment_does_not_enter_bending_modes():
    """The lengthwise moment is about the beam axis, which no bending coordinate turns about
    at q = 0: thin-rod (none) and solid-style lengthwise moments give identical modes."""
    for m in (10, 20):
        beam = paper_beam(m)
        with_axial = dataclasses.replace(
            beam,
            elements=tuple(
                dataclasses.replace(el, moments=(el.mass * (D / 2) ** 2 / 2,) + el.moments[1:]) for el in beam.elements
            ),
        )
        # identical problems up to round-off of the parallel-axis sums (~1e-15 relative)
        np.testing.assert_allclose(eigenvalues(*clamped(with_axial)), eigenvalues(*clamped(beam)), rtol=1e-12)


@pytest.mark.parametrize("inertia", ["thin-rod", "solid"])
def test_short_elements_stay_physical(inertia):
    # 160 sections: RFE_0 is 3.1 mm long, far below the rod's radius of 10 mm
    model, attached = clamped(paper_beam(160, inertia=inertia))
    assert attached.sde_joints.shape == (160, 1)
    assert np.all(np.linalg.eigvalsh(model.inertia) >= -1e-18)


def test_tip_jacobian_tables_match_finite_differences():
    model, attached = clamped(paper_beam(10))
    q0 = np.zeros(model.n)
    J = tip_jacobian(model, q0)
    h = 1e-6
    J_fd = np.column_stack(
        [
            (frame_position(model, q0 + h * e, "tip") - frame_position(model, q0 - h * e, "tip")) / (2 * h)
            for e in np.eye(model.n)
        ]
    )
    # central differences: truncation O(h²) ~ 1e-12, round-off ~ eps/h ~ 2e-10 (entries ~ 1 m)
    np.testing.assert_allclose(J, J_fd, rtol=0, atol=1e-8)
    # at q = 0 an SDE at s_j moves the tip by (L - s_j) along y per rad
    free = attached.sde_joints[:, 0]
    s = paper_beam(10).sde_positions
    np.testing.assert_allclose(J[1, free], L - s, rtol=1e-12)  # exact geometry, round-off only


@pytest.mark.parametrize("m", SECTIONS)
def test_static_tip_load_matches_discrete_closed_form(m):
    """δ = Σ_j P (L - s_j)² / k with s_j = (j - ½)Δ, k = EI/Δ:
    Σ_{j=1..m} (j - ½)² = m(4m² - 1)/12, so δ = P Δ³ m(4m² - 1)/(12 EI) = P L³/(3EI)·(1 - 1/(4m²))."""
    P = 10.0  # N, along -y
    beam = paper_beam(m)
    model, attached = clamped(beam)
    free = attached.sde_joints.ravel()
    J = tip_jacobian(model, np.zeros(model.n))[:, free]
    q = np.linalg.solve(np.diag(model.stiffness[free]), J.T @ np.array([0.0, -P, 0.0]))
    deflection = -(J @ q)[1]
    eb = P * L**3 / (3.0 * EI)
    # a linear solve of a diagonal system: round-off only (measured ≤ 4e-16)
    assert deflection == pytest.approx(eb * (1.0 - 1.0 / (4 * m * m)), rel=1e-9)
    if m >= 20:
        # error -1/(4m²) = -6.25e-4 at 20 sections, within the 0.1 % asked for
        assert abs(deflection / eb - 1.0) < 1e-3, f"{m} sections: error {deflection / eb - 1.0:.3e}"


def test_own_weight_nonlinear_static_deflection_converges():
    """Horizontal beam, gravity -y; K q + F(q, 0) = 0 on the SDE joints, solved nonlinearly.

    Linear RFE result: the moment at SDE j is exactly w (L - s_j)²/2 (the outboard RFEs are
    exactly [s_j, L]), so δ = Σ w (L - s_j)³ Δ/(2EI) = w L⁴/(8EI)·(1 - 1/(2m²))."""
    w = RHO * AREA * 9.81  # N/m
    eb = w * L**4 / (8.0 * EI)  # ≈ 2.434 mm
    errors = []
    for m in (5, 10, 20):
        model, attached = clamped(paper_beam(m), gravity=(0.0, -9.81, 0.0))
        free = attached.sde_joints.ravel()

        def residual(qf):
            q = np.zeros(model.n)
            q[free] = qf
            _, F = mass_matrix_and_bias(model, q, np.zeros(model.n))
            return (model.stiffness * q + F)[free]

        sol = scipy.optimize.root(residual, np.zeros(free.size), tol=1e-14)
        assert sol.success, sol.message
        q = np.zeros(model.n)
        q[free] = sol.x
        deflection = -frame_position(model, q, "tip")[1]
        # geometric nonlinearity: slopes θ ~ 3e-3 rad change lever arms by ~θ²/2; measured
        # -4.8e-6 relative to the linear closed form; bound 2e-5
        assert deflection == pytest.approx(eb * (1.0 - 1.0 / (2 * m * m)), rel=2e-5)
        errors.append(deflection / eb - 1.0)
    errors = np.array(errors)  # measured -2.00e-2, -5.00e-3, -1.25e-3
    assert np.all(np.diff(np.abs(errors)) < 0), errors
    # -1/(2m²) = -1.25e-3 at 20 sections plus the nonlinear part; bound 0.13 %
    assert abs(errors[-1]) < 1.3e-3, errors


# -- 3. spatial variant ------------------------------------------------------------------
@pytest.mark.parametrize("m", (10, 20))
def test_spatial_variant_has_paired_frequencies_equal_to_planar(m):
    beam = paper_beam(m)
    model_s, att_s = clamped(beam, variant="spatial", axis="x", bending_axis="y")
    model_p, att_p = clamped(beam, variant="planar", axis="x", bending_axis="z")
    assert att_s.sde_joints.shape == (m, 2)
    assert att_p.sde_joints.shape == (m, 1)
    # axis a bends about y, axis b about x × y = z
    np.testing.assert_allclose(model_s.axis[att_s.sde_joints[:, 0]], np.tile([0.0, 1.0, 0.0], (m, 1)), atol=1e-15)
    np.testing.assert_allclose(model_s.axis[att_s.sde_joints[:, 1]], np.tile([0.0, 0.0, 1.0], (m, 1)), atol=1e-15)
    lam_s = eigenvalues(model_s, att_s).reshape(m, 2)
    lam_p = eigenvalues(model_p, att_p)
    # circular section, I1 = I2: the two bending directions decouple at q = 0 into copies of the
    # planar problem; the degenerate pairs agree to round-off (measured ≤ 5e-11 for the
    # highest, worst-conditioned mode), bound 1e-9
    np.testing.assert_allclose(lam_s[:, 0], lam_p, rtol=1e-9)
    np.testing.assert_allclose(lam_s[:, 1], lam_p, rtol=1e-9)


# -- 4. element data -----------------------------------------------------------------------
def test_paper_beam_element_data():
    beam = paper_beam(10)
    assert beam.sections == 10
    np.testing.assert_allclose(beam.sde_positions, 0.05 + 0.1 * np.arange(10), rtol=0, atol=1e-15)
    masses = np.array([el.mass for el in beam.elements])
    perp = np.array([el.moments[1:] for el in beam.elements])
    printed_mass = np.array([0.1575] + [0.315] * 9 + [0.1575])
    printed_perp = np.array([3.28125e-5] + [0.0002625] * 9 + [3.28125e-5])
    # the paper's E and density are rounded: ρA·0.1 m = 0.315007 kg (2.2e-5 off),
    # EI/Δ = 15865.04 (2.5e-6 off); 1e-4 relative covers the rounding
    np.testing.assert_allclose(masses, printed_mass, rtol=1e-4)
    np.testing.assert_allclose(perp, np.column_stack([printed_perp, printed_perp]), rtol=1e-4)
    np.testing.assert_allclose(beam.stiffness, 1.5865e4, rtol=1e-4)
    np.testing.assert_array_equal(beam.damping, 0.0)
    # thin rod = line mass: no lengthwise moment (documented)
    np.testing.assert_array_equal([el.moments[0] for el in beam.elements], 0.0)


@pytest.mark.parametrize("m", (1, 3, 10))
def test_element_masses_and_centres(m):
    beam = paper_beam(m)
    delta = L / m
    bounds = beam.element_bounds()
    expected_bounds = np.concatenate([[0.0], (np.arange(m) + 0.5) * delta, [L]])
    np.testing.assert_allclose(bounds, expected_bounds, rtol=0, atol=1e-15)  # round-off of (j + ½)Δ
    centres = np.array([el.center for el in beam.elements])
    np.testing.assert_allclose(centres, 0.5 * (bounds[:-1] + bounds[1:]), rtol=0, atol=1e-15)
    np.testing.assert_allclose([el.mass for el in beam.elements], RHO * AREA * np.diff(bounds), rtol=1e-12)

    model, attached = clamped(beam)  # massless clamp: the model's mass is the beam's
    # sum of m + 1 products: round-off only
    assert model.mass.sum() == pytest.approx(RHO * AREA * L, rel=1e-12)
    kin = kinematics(model, np.zeros(model.n), np.zeros(model.n))
    bodies = list(attached.element_bodies)
    assert bodies[0] == 0  # RFE_0 merged into the clamp body
    np.testing.assert_array_equal(bodies[1:], attached.sde_joints[:, 0])
    # every RFE's mass centre at its geometric centre on the x axis (round-off of the sums)
    np.testing.assert_allclose(kin.com[bodies], np.column_stack([centres, np.zeros((m + 1, 2))]), rtol=0, atol=1e-14)
    # SDE joints at the section centres, tip at L
    np.testing.assert_allclose(kin.origin[bodies[1:], 0], beam.sde_positions, rtol=0, atol=1e-14)
    np.testing.assert_allclose(frame_position(model, np.zeros(model.n), "tip"), [L, 0.0, 0.0], atol=1e-14)


def test_solid_inertia_adds_quarter_r_squared():
    thin, solid = paper_beam(10, inertia="thin-rod"), paper_beam(10, inertia="solid")
    r = D / 2
    lengths = np.diff(thin.element_bounds())
    for a, b, l in zip(thin.elements, solid.elements, lengths):
        assert (b.mass, b.center) == (a.mass, a.center)
        assert a.moments[0] == 0.0 and b.moments[0] == pytest.approx(a.mass * r**2 / 2, rel=1e-12)  # m r²/2
        # thin rod: m l²/12 about both bending axes; solid adds ρ l I = m r²/4 (round-off only)
        np.testing.assert_allclose(a.moments[1:], [a.mass * l**2 / 12] * 2, rtol=1e-12)
        np.testing.assert_allclose(b.moments[1:], [a.mass * l**2 / 12 + a.mass * r**2 / 4] * 2, rtol=1e-12)


def test_planar_scenario_model():
    sc = planar()
    assert sc.model.n == 13
    assert sorted(sc.drives) == [0, 1, 2]
    # 0.63 + 0.95 arms + beam 2·0.1575 + 9·0.315 = 4.73 kg (sum of printed values: round-off)
    assert sc.model.mass.sum() == pytest.approx(0.63 + 0.95 + 2 * 0.1575 + 9 * 0.315, rel=1e-12)
    assert sc.model.mass.sum() == pytest.approx(4.73, rel=1e-12)
    np.testing.assert_array_equal(sc.model.stiffness[3:], 1.5865e4)
    np.testing.assert_array_equal(sc.model.stiffness[:3], 0.0)


def test_spatial_scenario_model():
    sc = spatial()
    assert sc.model.n == 21
    assert sorted(sc.drives) == [0, 1, 2, 3, 4]
    # column 35 + arms 2·20 + wrist 0.5 (with the clamped RFE) + 7·0.49071 + 0.245355 kg
    expected = 35.0 + 20.0 + 20.0 + 0.5 + 7 * 0.49071 + 0.245355
    assert sc.model.mass.sum() == pytest.approx(expected, rel=1e-12)  # round-off only
    assert expected == pytest.approx(79.180325, rel=1e-12)
    np.testing.assert_array_equal(sc.model.stiffness[5:], 7.93252e3)
    np.testing.assert_array_equal(sc.model.stiffness[:5], 0.0)


# -- 5. bad input --------------------------------------------------------------------------
@pytest.mark.parametrize("sections", [0, 1.5, -3, True, "10"])
def test_bad_sections(sections):
    with pytest.raises(rfemb.ModelError, match="`sections`"):
        rfemb.model.beam_from_physics(L, sections, E=E, density=RHO, diameter=D)


@pytest.mark.parametrize("arg", ["length", "E", "density", "diameter"])
@pytest.mark.parametrize("value", [0.0, -1.0, float("nan"), float("inf")])
def test_bad_physical_parameters(arg, value):
    kw = dict(length=L, E=E, density=RHO, diameter=D)
    kw[arg] = value
    length = kw.pop("length")
    with pytest.raises(rfemb.ModelError, match=f"`{arg}`"):
        rfemb.model.beam_from_physics(length, 10, **kw)


def test_bending_axis_must_be_perpendicular():
    b = rfemb.model.TreeBuilder(gravity=(0.0, 0.0, 0.0))
    clamp = b.revolute("clamp", parent=None, axis="z")
    for bad in ("x", (1.0, 1.0, 0.0), (0.0, 0.0, 0.0)):
        with pytest.raises(rfemb.ModelError, match="`bending_axis`"):
            rfemb.model.add_beam(b, paper_beam(3), parent=clamp, axis="x", bending_axis=bad)
    assert b.n == 1  # nothing was added by the failed calls


@pytest.mark.parametrize("variant", ["cardan", "Planar", "", None])
def test_unknown_variant(variant):
    b = rfemb.model.TreeBuilder(gravity=(0.0, 0.0, 0.0))
    clamp = b.revolute("clamp", parent=None, axis="z")
    with pytest.raises(rfemb.ModelError, match="`variant`"):
        rfemb.model.add_beam(b, paper_beam(3), parent=clamp, variant=variant)
    assert b.n == 1
