"""Modal analysis (rfemb.analysis._modes): the linearised free subsystem, its state space, and the
Euler–Bernoulli comparison, on beams clamped to a locked root and on the paper's scenarios.

The reference beam is the paper's planar one built from physics (L = 1 m, d = 0.02 m,
E = 2.02e11 Pa, ρ = 10027 kg/m³: EI = 1586.5 N·m², ρA = 3.15 kg/m), clamped to a root
joint held by a `Locked` drive, so that `linearize` sees exactly the SDE joints as free.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import rfemb
from rfemb.analysis import euler_bernoulli_hz, frame_jacobian, natural_modes, state_space, uniform_cantilever
from rfemb.dynamics import PartitionedSystem, frame_position, linearize
from rfemb.model import Locked
from rfemb.paper import planar, spatial

L, D, E, RHO = 1.0, 0.02, 2.02e11, 10027.0
EI = E * math.pi * D**4 / 64.0
RHO_A = RHO * math.pi * D**2 / 4.0


def clamped_system(sections: int, variant: str = "planar", gravity=(0.0, 0.0, 0.0)):
    """A beam on a locked root joint: (system, tip frame)."""
    b = rfemb.model.TreeBuilder(gravity=gravity)
    root = b.revolute("root", parent=None, axis="z")
    b.add_mass(root, mass=0.1)
    beam = rfemb.model.beam_from_physics(L, sections, E=E, density=RHO, diameter=D)
    attached = rfemb.model.add_beam(b, beam, parent=root, axis="x", bending_axis="z", variant=variant, root="merge")
    model = b.compile()
    return PartitionedSystem(model, {root: Locked(0.0)}), attached.tip_frame


def modal_errors(sections: int, variant: str = "planar", count: int = 3) -> np.ndarray:
    """Relative error of the lowest `count` frequencies against Euler–Bernoulli."""
    system, tip = clamped_system(sections, variant)
    modes = natural_modes(linearize(system, 0.0))
    beam = uniform_cantilever(system.model, system.free, tip)
    return modes.frequencies_hz[:count] / euler_bernoulli_hz(beam, count) - 1.0


def test_cantilever_properties_are_recovered():
    """EI = k·Δ and ρA from the element masses, exactly the physics the beam was built from."""
    for variant, planes in (("planar", 1), ("spatial", 2)):
        system, tip = clamped_system(10, variant)
        beam = uniform_cantilever(system.model, system.free, tip)
        assert beam is not None and beam.planes == planes and beam.sections == 10
        # sums and products of the builder's numbers: round-off only
        assert pytest.approx(EI, rel=1e-12) == beam.EI
        assert beam.mass_per_length == pytest.approx(RHO_A, rel=1e-12)
        assert beam.length == pytest.approx(L, rel=1e-12)


def test_euler_bernoulli_values():
    """f₁ = 1.8751²/(2π L²)·√(EI/ρA) = 12.5584 Hz for the reference beam; roots of cos·cosh = -1."""
    system, tip = clamped_system(10)
    beam = uniform_cantilever(system.model, system.free, tip)
    roots = np.array([1.8751040687, 4.6940911330, 7.8547574382, 10.9955407349])  # tabulated, 10 digits
    expected = roots**2 / (2 * math.pi * L**2) * math.sqrt(EI / RHO_A)
    np.testing.assert_allclose(euler_bernoulli_hz(beam, 4), expected, rtol=1e-9)
    system, tip = clamped_system(10, "spatial")
    spatial_beam = uniform_cantilever(system.model, system.free, tip)
    np.testing.assert_allclose(euler_bernoulli_hz(spatial_beam, 5), np.repeat(expected, 2)[:5], rtol=1e-9)


def test_modal_frequencies_converge_to_euler_bernoulli():
    """linearize + natural_modes on the clamped beam: the error falls as 1/m².

    Measured relative errors (modes 1-3): 5 sections 9.25e-3, 3.27e-2, 5.08e-2; 10: 2.30e-3,
    8.02e-3, 1.30e-2; 20: 5.74e-4, 2.00e-3, 3.27e-3; 40: 1.43e-4, 4.98e-4, 8.17e-4 (the
    direct eigenproblem of test_beams gives the same: the linearisation is exact here).
    """
    errors = np.array([modal_errors(m) for m in (5, 10, 20, 40)])
    assert np.all(errors > 0) and np.all(np.diff(errors, axis=0) < 0), errors
    # O(1/m²): the ratio for a doubling is 4 (measured 3.99-4.02); ±2.5 % band for the
    # higher-order terms and the finite-difference linearisation (~1e-9 relative)
    ratios = errors[1:] / errors[:-1]
    assert np.all(np.abs(ratios[1:] - 0.25) < 0.00625), ratios
    assert np.all(np.abs(errors[-1]) < [1.5e-4, 5.2e-4, 8.5e-4]), errors


def test_cardan_beam_modes_come_in_pairs():
    """Spatial (Cardan) SDEs, equal stiffness both ways, no gravity: every frequency twice,
    each pair on the planar beam's value (same mass matrix in both bending planes)."""
    system, tip = clamped_system(10, "spatial")
    f = natural_modes(linearize(system, 0.0)).frequencies_hz
    planar_f = natural_modes(linearize(clamped_system(10)[0], 0.0)).frequencies_hz
    # eigenvalues of identical blocks: the pair splits only by round-off of the solver
    np.testing.assert_allclose(f[0::2], f[1::2], rtol=1e-9)
    np.testing.assert_allclose(f[0::2], planar_f, rtol=1e-9)


def test_state_space_blocks():
    """A = [[0, I], [-M⁻¹K, -M⁻¹C]], B = [[0], [-M⁻¹M_fd]]: B is the free response to the
    driven accelerations, checked against the partitioned dynamics themselves."""
    sc = planar()
    system = PartitionedSystem(sc.model, sc.drives)
    linear = linearize(system, sc.t_stop)
    ss = state_space(linear, sc.model, sc.tip_frame)
    nf, k = linear.M_fd.shape
    Minv = np.linalg.inv(linear.M)
    np.testing.assert_array_equal(ss.A[:nf, :nf], 0.0)
    np.testing.assert_array_equal(ss.A[:nf, nf:], np.eye(nf))
    np.testing.assert_allclose(ss.A[nf:, :nf], -Minv @ linear.K, rtol=1e-12)
    np.testing.assert_allclose(ss.A[nf:, nf:], -Minv @ linear.C, rtol=1e-12)
    assert ss.B.shape == (2 * nf, k) and ss.C.shape == (3 + nf, 2 * nf) and ss.D.shape == (3 + nf, k)
    # at the static equilibrium with zero rates, q''_f = -M_ff⁻¹ M_fd u exactly (linear in u)
    u = np.array([0.3, -1.1, 2.0])
    q_f = linear.q[system.free]
    qdd = system.accelerations(sc.t_stop, q_f, np.zeros(nf), sc.t_stop + 1e-9, qdd_d=u)[2][system.free]
    # the equilibrium's own residual acceleration is ~1e-10 rad/s² (root tolerance)
    np.testing.assert_allclose(qdd, ss.B[nf:] @ u, rtol=1e-8, atol=1e-8)
    assert ss.inputs == ("qdd1", "qdd2", "qdd3") and ss.outputs[:4] == ("tip_x", "tip_y", "tip_z", "q4")


def test_tip_output_is_the_tip_jacobian():
    sc = spatial()
    system = PartitionedSystem(sc.model, sc.drives)
    linear = linearize(system, sc.t_stop)
    ss = state_space(linear, sc.model, sc.tip_frame)
    nf = system.free.size
    h = 1e-5
    dq = np.zeros(sc.model.n)
    dq[system.free] = np.linspace(-1, 1, nf) * h
    moved = frame_position(sc.model, linear.q + dq, sc.tip_frame) - frame_position(
        sc.model, linear.q - dq, sc.tip_frame
    )
    # central difference of a smooth map: O(h²)·|curvature| ~ 1e-10 m/rad
    np.testing.assert_allclose(moved / 2, ss.C[:3, :nf] @ dq[system.free], atol=1e-10)
    np.testing.assert_array_equal(ss.C[3:, :nf], np.eye(nf))
    np.testing.assert_allclose(frame_jacobian(sc.model, linear.q, system.free, sc.tip_frame), ss.C[:3, :nf])


def test_scenario_beams_are_cantilevers():
    """The scenarios' element data give EI = k·Δ = 1586.5 N·m² (both), ρA = 3.15 (planar)
    and 2.45355 kg/m (spatial), L = 1 m and 1.6 m; the RFE model is 0.23 % (planar, 10
    sections) and 0.36 % (spatial, 8) above Euler–Bernoulli in its first mode."""
    for factory, rho_a, length, first_error in ((planar, 3.15, 1.0, 2.3e-3), (spatial, 2.45355, 1.6, 3.6e-3)):
        sc = factory()
        system = PartitionedSystem(sc.model, sc.drives)
        beam = uniform_cantilever(sc.model, system.free, sc.tip_frame)
        assert pytest.approx(1586.5, rel=1e-5) == beam.EI and beam.mass_per_length == pytest.approx(rho_a, rel=1e-12)
        assert beam.length == pytest.approx(length, rel=1e-12)
        f = natural_modes(linearize(system, sc.t_stop)).frequencies_hz[0]
        # gravity and the scenario's mass layout shift it by < 0.03 % from the bare beam
        assert f / euler_bernoulli_hz(beam, 1)[0] - 1 == pytest.approx(first_error, abs=3e-4)


def test_non_uniform_chain_is_not_a_cantilever():
    """Stiffer last SDE: no Euler–Bernoulli comparison."""
    system, tip = clamped_system(5)
    model = system.model
    stiff = model.stiffness.copy()
    stiff[-1] *= 2
    changed = dataclasses.replace(model, stiffness=stiff)
    assert uniform_cantilever(changed, system.free, tip) is None
    assert uniform_cantilever(model, system.free[:-1], tip) is None  # tip not at the chain's end
