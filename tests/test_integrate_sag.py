"""The modal method on large static sag, soft beams and large vibration (the fast path), against tight references.

The modal split is taken about the configuration where each piece starts (and about the static equilibrium after
the stop), so a large static sag is not a deflection the method has to refuse: the beam vibrates about it, and the
step rule measures that vibration. Cases, each on the fast path (``fallback="raise"``) and checked against SciPy's
Radau at rtol 1e-9, atol 1e-11:

* a steel strip 0.52 × 0.08 × 0.001 m (E = 200 GPa, ρ = 7900 kg/m³) clamped horizontally on a revolute joint in
  the vertical plane, 20 sections: it sags 0.108 rad at its tip (the sum of the SDE angles; the largest SDE angle is
  0.0155 rad) and vibrates at 3.0 Hz. The reference runs the last 2 s of a 10 s motion (from the equilibrium at the
  constant speed at t = 9 s: braking 9.5-10 s, window 10.05-11 s);
* the paper's planar robot with its beam 10 times softer (k = 1586.5 N·m/rad, static sag 0.015 rad per SDE);
* a free undamped vibration of 0.3 rad on a 3-section beam (everything locked, no gravity): energy drift ≤ 1e-6 over
  1 s at ``step_tol=1e-7`` with "modal" (the dense output's O(h³) between the steps dominates: measured 7.0e-7 on
  2001 samples in 38962 steps; ETDRK4 alone 4.9e-7 at 1e-6 in 31026 steps, 127990 evaluations), and with
  "modal-radau"'s energy step rule at ``energy_tol=1e-6`` (without it, at its fixed 2 ms, Radau's L-stable damping
  takes 28 % of the energy in that second).

The residual tolerance is the issue's 0.1 %; the measured errors are in each test.
"""

from __future__ import annotations

import numpy as np
import pytest

import rfemb
from rfemb.analysis import residual_vibration
from rfemb.dynamics import PartitionedSystem, initial_equilibrium, mechanical_energy
from rfemb.integrate import simulate
from rfemb.model import Braking, CrossSection, Locked, TreeBuilder, add_beam, beam_from_physics
from rfemb.paper import planar
from test_modal import small_beam as modal_small_beam  # tests/ is on sys.path under pytest

REFERENCE = dict(method="Radau", rtol=1e-9, atol=1e-11)
"""The tight reference integration."""
RESIDUAL_RTOL = 1e-3
"""The issue's bound on the residual vibration's relative error."""
STRIP_DRIVES = {0: Braking(0.3, 9.5, 0.5)}
"""0.3 rad/s for 9.5 s, then braking over 0.5 s: a 10 s motion."""
STRIP_WINDOW = (10.05, 11.0)


def strip(sections: int = 20):
    """A steel strip 0.52 × 0.08 × 0.001 m on a revolute joint about z (gravity -y), bending about its thin axis."""
    b = TreeBuilder(gravity=(0.0, -9.81, 0.0))
    root = b.revolute("root", parent=None, axis="z")
    b.add_mass(root, mass=1.0, com=(0.0, 0.0, 0.0), inertia=np.eye(3) * 0.01)
    width, thickness = 0.08, 0.001
    section = CrossSection(
        area=width * thickness, I1=width * thickness**3 / 12, I2=thickness * width**3 / 12, J=width * thickness**3 / 3
    )
    beam = beam_from_physics(0.52, sections, E=200e9, density=7900.0, section=section, damping=0.002)
    add_beam(b, beam, parent=root, axis="x", bending_axis="z", variant="planar", root="merge")
    return b.compile()


def _residual(result, window, vertical=1, joints=(1,)):
    return residual_vibration(result, window, frame="tip", vertical=vertical, joints=joints)


def _errors(got, ref):
    out = {"tip": abs(got.tip_range / ref.tip_range - 1.0)}
    return out | {j: abs(got.joint_range[j] / ref.joint_range[j] - 1.0) for j in ref.joint_range}


def test_strip_sags_about_a_tenth_of_a_radian_and_runs_on_the_fast_path():
    model = strip()
    system = PartitionedSystem(model, STRIP_DRIVES)
    q0 = initial_equilibrium(system, 0.0)
    assert 0.1 < -q0.sum() < 0.12 and 0.015 < np.abs(q0).max() < 0.016  # tip slope 0.108 rad, SDE 1 0.0155 rad
    res = simulate(model, STRIP_DRIVES, 11.0, fallback="raise")
    assert res.method == "modal" and res.fallback is None
    assert isinstance(res.dense[-1], rfemb.integrate._modal.LinearResponse)  # the exact tail about the final sag


@pytest.mark.slow
def test_strip_residual_matches_radau():
    model = strip()
    start = dict(t_start=9.0)
    got = _residual(simulate(model, STRIP_DRIVES, 11.0, fallback="raise", **start), STRIP_WINDOW)
    ref = _residual(simulate(model, STRIP_DRIVES, 11.0, **start, **REFERENCE), STRIP_WINDOW)
    errors = _errors(got, ref)
    # measured: tip 3.3e-4, SDE 1 6.8e-4 of a 4.1 mm tip range
    assert max(errors.values()) <= RESIDUAL_RTOL, errors
    # the tip at the window's end (mostly the vibration's phase): measured 7.6e-7 m, 1.9e-4 of the tip range
    np.testing.assert_allclose(got.tip_final, ref.tip_final, rtol=0, atol=2e-6)


@pytest.mark.slow
def test_soft_planar_beam_matches_radau():
    sc = planar(0.509, 1.0)
    model = sc.model.with_spring_dampers(stiffness=np.where(sc.model.stiffness > 0, 0.1 * sc.model.stiffness, 0.0))
    system = PartitionedSystem(model, sc.drives)
    q0 = initial_equilibrium(system, 0.0)
    assert 0.028 < -q0.sum() < 0.031 and 0.0075 < np.abs(q0).max() < 0.0085  # tip slope 0.029 rad, SDE 1 0.008
    window = sc.window
    got = _residual(simulate(model, sc.drives, sc.t_end, fallback="raise"), window, joints=sc.residual_joints)
    ref = _residual(simulate(model, sc.drives, sc.t_end, **REFERENCE), window, joints=sc.residual_joints)
    errors = _errors(got, ref)
    assert max(errors.values()) <= RESIDUAL_RTOL, errors  # measured: tip 1.0e-4, SDE 1 9.0e-5 of 4.9 mm


def small_beam():
    """A weightless, undamped 3-section planar beam (k = 200 N·m/rad) on a revolute root; 4 joints, root first."""
    return modal_small_beam(gravity=(0.0, 0.0, 0.0), damping=0.0)


def _energy_drift(method: str, tol: float | None) -> tuple[float, int]:
    """(relative energy range over 1 s, steps) of the 0.3 rad free vibration of the undamped 3-section beam, with
    "modal"'s `step_tol` or "modal-radau"'s `energy_tol`."""
    model = small_beam()
    q0 = 0.3 * np.array([1.0, -0.6, 0.4])
    key = "step_tol" if method == "modal" else "energy_tol"
    res = simulate(model, {0: Locked(0.0)}, 1.0, q_free0=q0, method=method, fallback="raise", **{key: tol})
    assert res.method == method
    t = np.linspace(0.0, 1.0, 2001)
    q, qd = res.state(t)
    E = np.array([mechanical_energy(model, a, b) for a, b in zip(q, qd)])
    return float(np.ptp(E) / E[0]), res.n_steps


@pytest.mark.slow
def test_large_vibration_keeps_its_energy():
    drift, _ = _energy_drift("modal", 1e-7)
    assert drift <= 1e-6, drift


@pytest.mark.slow
def test_modal_radau_keeps_the_energy_with_its_energy_step_rule():
    """ω_max = 1331 rad/s: at 1e-6/s the rule asks for h ≤ (3600e-6/1331⁶)^(1/5) = 58 µs (measured drift 2.3e-7 in
    17,291 steps); the fixed 2 ms loses 28 %, as ε(ωh) = (ωh)⁶/3600 per step predicts for the stiffest mode."""
    drift, steps = _energy_drift("modal-radau", 1e-6)
    assert drift <= 1e-6 and steps >= 17_000, (drift, steps)
    assert _energy_drift("modal-radau", None)[0] >= 0.2


def test_the_energy_step_rule_is_modal_radaus_alone():
    with pytest.raises(rfemb.ModelError, match="energy_tol.*modal-radau"):
        simulate(small_beam(), {0: Locked(0.0)}, 0.1, method="modal", energy_tol=1e-6)
