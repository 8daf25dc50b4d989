"""The modal exponential integrator (the default `simulate(method="modal")`).

* Accuracy: the residual vibration of the paper's cases (tip range and SDE ranges after
  the stop) within 0.1 % of a tight Radau reference (rtol 1e-9, atol 1e-11): planar at
  Δt_b = 0.509 s and 0.469 s, at a near-minimum braking time found by a scan, and the
  spatial case.
* Convergence in the step: the residual and the dense free state during the motion.
* The exact linear solution after the stop (`modal.LinearResponse`) and the fast metric
  on it, against the generic sampled metric.
* Fallback to Radau with a message and a warning (unsupported drive, large deflection).
* Energy: conserved by a free undamped oscillation, dissipated with damping.
* The initial state: equilibrium, and the result's state at t = 0.
* The compiled dense output against its formula in NumPy.

Module-scoped fixtures compute each Radau reference once (~25-35 s per planar case, ~12 s
spatial on this machine; a modal run takes ~20-150 ms). "Default" below means
`simulate`'s default step rule (`rfemb.integrate._modal.TOLERANCE`); tests about the step take
fixed steps (:data:`FIXED` with `max_step`).
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from scipy.integrate import simpson

import rfemb
from rfemb.analysis import natural_modes, residual_vibration
from rfemb.dynamics import (
    PartitionedSystem,
    fast_mass_matrix_and_bias,
    frame_position,
    initial_equilibrium,
    linearize,
    mechanical_energy,
)
from rfemb.integrate import _modal as modal
from rfemb.integrate import simulate
from rfemb.integrate._etd import phi123, steps_of
from rfemb.integrate._remainder import make_remainder_workspace, modal_setup, proportional_eigenbasis, remainder
from rfemb.model import Locked, Prescribed, add_beam, beam_from_elements
from rfemb.paper import planar, spatial

REFERENCE = dict(method="Radau", rtol=1e-9, atol=1e-11)
"""The tight reference integration."""
FIXED = dict(step_tol=1e30)
"""A step-rule tolerance no step fails: every step is `max_step` (but where a piece ends: a last step up to 1 %
longer, or two equal ones instead of a sliver)."""

# Residual vibration, modal vs the Radau reference: within 0.1 %. Measured (tip,
# SDE ranges): 0.509 s: 7.0e-6, 1.3e-6; 0.469 s: 6.2e-7, 2.5e-6; near minimum
# (Δt_b ≈ 0.4765 s, a residual 20x smaller): 1.8e-5, 4.6e-5; spatial: 9.5e-6, 5.6e-6 /
# 9.5e-6. Part of these differences is the metric itself: on the modal result the
# extrema are located exactly on the linear tail, on the Radau result they are sampled
# every 1e-4 s (misses peaks by up to (2π f dt)²/8 ≈ 8e-6 relative at 12.6 Hz).
RESIDUAL_RTOL = 1e-3


def residual(result, sc):
    return residual_vibration(result, sc.window, frame=sc.tip_frame, vertical=sc.vertical, joints=sc.residual_joints)


def residual_errors(got, ref):
    """Relative errors of the tip range and of every joint range: dict name -> error."""
    out = {"tip": abs(got.tip_range / ref.tip_range - 1.0)}
    out |= {f"joint {j + 1}": abs(got.joint_range[j] / ref.joint_range[j] - 1.0) for j in ref.joint_range}
    return out


class Case:
    """A scenario with its modal (default) result and its Radau reference."""

    def __init__(self, sc):
        self.sc = sc
        self.modal = sc.simulate()
        self.reference = sc.simulate(**REFERENCE)


@pytest.fixture(scope="module")
def planar_509():
    return Case(planar(0.509, 1.0))


@pytest.fixture(scope="module")
def planar_469():
    return Case(planar(0.469, 1.0))


@pytest.fixture(scope="module")
def spatial_case():
    return Case(spatial(2.0, 10.0))


@pytest.fixture(scope="module")
def near_minimum():
    """Scan Δt_b with the modal method near 6·T1 and return the best one's Case.

    The residual nearly cancels when the braking lasts a whole number of first-mode
    periods (the braking impulse's spectrum has a zero at 1/Δt_b); coarse scan 0.4625 ..
    0.4900 s every 2.5 ms, then every 0.5 ms around the best.
    """

    def tip(dt):
        sc = planar(float(dt), 1.0)
        return residual(sc.simulate(), sc).tip_range

    coarse = {round(float(dt), 4): tip(dt) for dt in np.arange(0.4625, 0.4901, 0.0025)}
    best = min(coarse, key=coarse.get)
    fine = {round(float(dt), 4): tip(dt) for dt in best + np.arange(-0.002, 0.00201, 0.0005)}
    best = min(fine, key=fine.get)
    case = Case(planar(best, 1.0))
    case.scan = coarse | fine
    return case


# --------------------------------------------------------------------------------------
# 1. Accuracy against the tight Radau reference
# --------------------------------------------------------------------------------------


def _check_case(case, tol=RESIDUAL_RTOL):
    assert case.modal.method == "modal" and case.modal.fallback is None
    assert case.reference.method == "Radau" and case.reference.success
    got, ref = residual(case.modal, case.sc), residual(case.reference, case.sc)
    errors = residual_errors(got, ref)
    assert max(errors.values()) <= tol, f"{case.sc.name} Δt_b={case.sc.braking_time}: {errors}"
    # the final tip position (static deflection included) agrees as well: 1e-6 m is
    # 1e-6 of the reach; measured 2e-8 m
    np.testing.assert_allclose(got.tip_final, ref.tip_final, rtol=0, atol=1e-6)
    return got, ref


@pytest.mark.slow
@pytest.mark.parametrize("which", ["planar_509", "planar_469"])
def test_planar_residual_matches_radau(which, request):
    case = request.getfixturevalue(which)
    got, ref = _check_case(case)
    # the residual is a real, mm-sized vibration (5.0 mm and 1.7 mm peak to peak)
    assert 1e-3 < ref.tip_range < 1e-2


@pytest.mark.slow
def test_near_minimum_residual_matches_radau(near_minimum, planar_509):
    case = near_minimum
    dt = case.sc.braking_time
    # the scan found a genuine near-cancellation: an interior minimum, 20x below 0.509 s
    assert min(case.scan) < dt < max(case.scan)
    assert case.scan[dt] == min(case.scan.values())
    assert case.scan[dt] < 0.1 * residual(planar_509.modal, planar_509.sc).tip_range
    # ... at six first-mode periods of the stopped robot: T1 = 0.07944 s, 6·T1 = 0.4767 s,
    # scan minimum 0.4765 s (the 0.5 ms grid; the residual curve is flat within ±0.5 ms)
    system = PartitionedSystem(case.sc.model, case.sc.drives)
    T1 = natural_modes(linearize(system, case.sc.t_stop)).periods_s[0]
    assert abs(T1 - 0.0794) < 5e-4
    assert abs(dt - 6 * T1) < 2e-3
    # the relative error stays within 0.1 % even though the residual nearly cancels
    # (measured at Δt_b = 0.4765 s: tip 1.8e-5, joint 4 4.6e-5)
    _check_case(case)


@pytest.mark.slow
def test_spatial_residual_matches_radau(spatial_case):
    got, ref = _check_case(spatial_case)
    assert set(ref.joint_range) == {5, 6} and 1e-3 < ref.tip_range < 1e-2


# --------------------------------------------------------------------------------------
# 2. Convergence in the step
# --------------------------------------------------------------------------------------


@pytest.mark.slow
def test_residual_converges_when_halving_the_step(planar_509):
    sc = planar_509.sc
    tips = [residual(sc.simulate(max_step=h, **FIXED), sc).tip_range for h in (20e-3, 10e-3, 5e-3, 2.5e-3)]
    changes = np.abs(np.diff(tips))
    # measured changes: 7.2e-9, 3.2e-9, 2.2e-10 m (the residual is 5.05e-3 m)
    assert changes[0] > changes[1] > changes[2], changes
    # all of them far below the 0.1 % accuracy asked for: even 20 ms steps are accurate
    assert changes.max() < 1e-5 * tips[-1]
    # and the sequence converges to the reference, up to the metric's sampling and the
    # linearised tail (see RESIDUAL_RTOL; measured 7.6e-6)
    ref = residual(planar_509.reference, sc).tip_range
    assert abs(tips[-1] / ref - 1) < 3e-5


@pytest.mark.slow
def test_dense_state_during_motion_matches_reference(planar_509):
    """res.state(t) in phases A and B (the ETDRK4 pieces) against the Radau reference.

    Within a step the dense output integrates the modal equations exactly with the
    remainder N interpolated *linearly* in time between its step values (second order in
    N, local error O(h³)), corrected to pass through the ETDRK4 step values. Measured, of
    max|q_f| and max|q'_f| over 400 random times, for h = 20, 10, 5, 2.5 ms:
    q_f 2.5e-5, 6.7e-6, 4.5e-7, 5.2e-8 (~h³: ratios 3.7, 15, 8.7);
    q'_f 4.7e-4, 1.7e-4, 2.8e-5, 5.7e-6 (~h²: ratios 2.8, 6.1, 4.8).
    The Radau reference (rtol 1e-9) is far more accurate than that.
    """
    sc, ref = planar_509.sc, planar_509.reference
    t = np.random.default_rng(5).uniform(0.0, sc.t_stop, 400)
    assert (t < sc.t_brake).sum() > 100 and (t > sc.t_brake).sum() > 100  # both phases
    y_ref = ref.free_state(t)
    nf = ref.free.size
    scale_q, scale_v = np.abs(y_ref[:, :nf]).max(), np.abs(y_ref[:, nf:]).max()
    errors = {}
    for h in (10e-3, 5e-3, 2.5e-3):
        res = sc.simulate(max_step=h, **FIXED)
        assert isinstance(res.dense[0], modal.ModalPiece) and isinstance(res.dense[1], modal.ModalPiece)
        q, qd = res.state(t)
        q_ref, qd_ref = ref.state(t)
        # the driven joints are prescribed exactly in both (same Python drives): identical
        np.testing.assert_array_equal(q[:, res.driven], q_ref[:, res.driven])
        np.testing.assert_array_equal(qd[:, res.driven], qd_ref[:, res.driven])
        errors[h] = (
            np.abs(q[:, res.free] - q_ref[:, res.free]).max() / scale_q,
            np.abs(qd[:, res.free] - qd_ref[:, res.free]).max() / scale_v,
        )
    # at 5 ms: q_f within 2e-6, q'_f within 1e-4 of their magnitudes (measured 4.5e-7
    # and 2.8e-5: >= 3.6x margin); at 10 ms within 2e-5 and 5e-4 (6.7e-6, 1.7e-4)
    assert errors[5e-3][0] <= 2e-6 and errors[5e-3][1] <= 1e-4, errors
    assert errors[10e-3][0] <= 2e-5 and errors[10e-3][1] <= 5e-4, errors
    # orders: halving h divides the q_f error by ~8 or more (O(h³)), the q'_f error by ~4
    # or more (O(h²)); asserted >= 5 and >= 3
    for coarse, fine in ((10e-3, 5e-3), (5e-3, 2.5e-3)):
        assert errors[coarse][0] >= 5 * errors[fine][0], errors
        assert errors[coarse][1] >= 3 * errors[fine][1], errors


@pytest.mark.slow
def test_step_values_and_dense_output_agree(planar_509):
    """The ETDRK4 step values z_k = Re(V w_k) against the reference, and the dense output
    through them. Measured node errors (of max|q_f|): 7.4e-7, 1.05e-7, 7.6e-9 at 10, 5,
    2.5 ms (ratios 7 and 14, ~4th order), 4x better than between the nodes."""
    ref = planar_509.reference
    nf = ref.free.size
    worst = {}
    for h in (5e-3, 2.5e-3):
        res = planar_509.sc.simulate(max_step=h, **FIXED)
        err, scale = 0.0, 0.0
        for piece in res.dense[:2]:
            times = piece.T
            nodes = (piece.V @ piece.W.T).real.T + piece.z_ref
            y_ref = ref.free_state(times)
            err = max(err, np.abs(nodes[:, :nf] - y_ref[:, :nf]).max())
            scale = max(scale, np.abs(y_ref[:, :nf]).max())
            # the dense output passes through the step values (interior nodes; round-off
            # of V·w and of the (τ/h)² correction, measured ~1e-19 rad)
            inner = times[1:-1]
            np.testing.assert_allclose(piece(inner).T, nodes[1:-1], rtol=0, atol=1e-12 * np.abs(nodes).max())
        worst[h] = err / scale
        # continuous across the breakpoint t_bo between the two pieces
        t_bo = planar_509.sc.t_brake
        np.testing.assert_allclose(
            res.dense[0](np.array([t_bo]))[:, 0], res.dense[1](np.array([t_bo]))[:, 0], rtol=0, atol=1e-12 * scale
        )
    assert worst[5e-3] <= 1e-6, worst  # measured 1.05e-7
    assert worst[5e-3] >= 6 * worst[2.5e-3], worst  # measured ratio 14


# --------------------------------------------------------------------------------------
# 3. The exact linear solution after the stop
# --------------------------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("which", ["planar_509", "spatial_case"])
def test_post_stop_linear_solution(which, request):
    case = request.getfixturevalue(which)
    sc, res, ref = case.sc, case.modal, case.reference
    nf = res.free.size
    tail = res.dense[-1]
    assert isinstance(tail, modal.LinearResponse)
    assert tail.t0 == pytest.approx(sc.t_stop, abs=1e-12) and res.segments[-1] == (tail.t0, sc.t_end)
    # it starts from the ETDRK4 state at the stop (continuity across the switch, round-off)
    before = res.dense[-2](np.array([tail.t0]))[:, 0]
    np.testing.assert_allclose(tail(np.array([tail.t0]))[:, 0], before, rtol=0, atol=1e-12 * np.abs(before).max())
    # z_eq is the static equilibrium of the stopped robot: zero rates, zero free accelerations
    assert np.all(tail.z_eq[nf:] == 0.0)
    system = PartitionedSystem(sc.model, sc.drives)
    _, _, qdd, _ = system.accelerations(sc.t_end, tail.z_eq[:nf], np.zeros(nf), sc.t_end)
    assert np.abs(qdd[res.free]).max() <= 1e-6  # rad/s², vs 158 (planar) / 79 undeflected
    # the linear solution decays to z_eq (damped modes only)
    assert np.all(tail.lam.real < 0)
    # end state against Radau. The linearisation about z_eq errs by the square of the
    # deviation δ from it (|δ| = 3.2e-4 rad planar, 1.3e-4 spatial at the end), and the state at
    # the stop carries the step rule's error (default tolerance); measured: q_f error up to 1.3e-4
    # of max|q_f - z_eq| at the end, q'_f error up to 1.25e-4 of max|q'_f| (spatial; the planar case
    # 1.8e-5 and 4.3e-6 with fixed 10 ms steps); 3e-4 gives a 2x margin at least.
    y, y_ref = res.free_state([sc.t_end])[0], ref.free_state([sc.t_end])[0]
    deviation = np.abs(y_ref[:nf] - tail.z_eq[:nf]).max()
    assert np.abs(y[:nf] - y_ref[:nf]).max() <= 3e-4 * deviation
    assert np.abs(y[nf:] - y_ref[nf:]).max() <= 3e-4 * np.abs(y_ref[nf:]).max()


@pytest.mark.slow
@pytest.mark.parametrize("which", ["planar_509", "spatial_case"])
def test_fast_residual_metric_equals_generic_path(which, request):
    """residual_vibration on the linear tail (fast path) vs sampling res.state(t) every 1e-4 s.

    Two differences, both small: (1) the fast path maps the SDE deviations to the tip
    through the tip's Jacobian at the equilibrium, neglecting the second-order term
    ~θ_eq·δθ relative (~1e-5 here); (2) the generic path samples every 1e-4 s and so
    misses each peak by up to (2π f dt)²/8 ≈ 8e-6 relative (12.6 Hz), while the fast
    path locates the extrema on the modal sum. Joint ranges are linear in the state, so
    only (2) applies to them. Measured: tip 8.6e-6 (planar) / 7.8e-7 (spatial), joints
    2.7e-6 / 9.1e-7.
    """
    case = request.getfixturevalue(which)
    sc, res = case.sc, case.modal
    assert isinstance(res.dense[-1], modal.LinearResponse) and sc.window[0] >= res.dense[-1].t0
    fast = residual(res, sc)
    lo, hi = sc.window
    t = np.linspace(lo, hi, int(round((hi - lo) / 1e-4)) + 1)
    q, _ = res.state(t)
    tip = frame_position(sc.model, q, sc.tip_frame)[:, sc.vertical]
    assert abs(fast.tip_range / np.ptp(tip) - 1) <= 3e-5
    for j in sc.residual_joints:
        generic = np.ptp(q[:, j])
        # exact extrema >= sampled extrema; the gap is the sampling loss only
        assert generic * (1 - 1e-9) <= fast.joint_range[j] <= generic * (1 + 2e-5), (j, fast.joint_range[j], generic)
    np.testing.assert_allclose(fast.tip_final, frame_position(sc.model, q[-1], sc.tip_frame), rtol=0, atol=1e-12)
    # the generic path on the Radau reference (no linear tail) agrees just as well
    ref = residual(case.reference, sc)
    assert abs(ref.tip_range / np.ptp(tip) - 1) <= 3e-5


# --------------------------------------------------------------------------------------
# 4. Fallback to Radau, with a message
# --------------------------------------------------------------------------------------


def small_beam(*, gravity=(0.0, -9.81, 0.0), damping=0.05, stiffness=200.0):
    """A 3-section planar beam (k = 200 N·m/rad) on a revolute root; 4 joints, root first.

    Lowest and highest free frequencies 10.1 Hz and 212 Hz (63 and 1331 rad/s).
    """
    b = rfemb.model.TreeBuilder(gravity=gravity)
    root = b.revolute("root", parent=None, axis="z")
    b.add_mass(root, mass=1.0, com=(0.0, 0.1, 0.0), inertia=np.eye(3) * 0.01)
    beam = beam_from_elements(
        length=0.6,
        sde_positions=[0.1, 0.3, 0.5],
        masses=[0.1, 0.2, 0.2, 0.1],
        perpendicular=[1e-4, 6e-4, 6e-4, 1e-4],
        axial=1e-6,
        stiffness=stiffness,
        damping=damping,
    )
    add_beam(b, beam, parent=root, axis="x", bending_axis="z", variant="planar", root="merge")
    return b.compile()


SHAPE = np.array([1.0, -0.6, 0.4])
"""Initial deflection pattern of the small beam's three SDEs (times an amplitude, rad)."""


def test_fallback_for_an_uncompiled_drive():
    model = small_beam()
    drives = {0: Prescribed(lambda t: (0.5 * t, 0.5, 0.0))}
    with pytest.warns(UserWarning, match=r"modal integrator not applicable .*Prescribed.*; using Radau"):
        res = simulate(model, drives, 0.2)
    assert res.method == "Radau" and res.success
    assert "Prescribed" in res.fallback and "not compiled" in res.fallback
    assert res.rtol == 1e-6 and res.atol == 1e-8  # the fallback uses the given SciPy tolerances
    # exactly the run Radau gives when asked directly (same deterministic integration)
    direct = simulate(model, drives, 0.2, method="Radau")
    t = np.linspace(0.0, 0.2, 21)
    np.testing.assert_array_equal(res.state(t)[0], direct.state(t)[0])
    assert direct.fallback is None
    # and a supported drive on the same model does not fall back (no warning)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ok = simulate(model, {0: Locked(0.0)}, 0.2)
    assert ok.method == "modal" and ok.fallback is None


def test_large_deflection_runs_modal_and_beyond_the_sanity_bound_falls_back():
    """The split is about the piece's start (here the locked beam's static equilibrium after the "stop" at t = 0),
    so a 0.2 rad vibration is integrated by the modal method (its step rule shortens the steps: the remainder holds
    the mass matrix's change times the stiff springs); only beyond MAX_DEFLECTION (0.5 rad from the reference) the
    modal coordinates are refused and Radau runs."""
    model = small_beam()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        res = simulate(model, {0: Locked(0.0)}, 0.1, q_free0=0.2 * SHAPE)
    assert res.method == "modal" and res.fallback is None
    np.testing.assert_allclose(res.free_state([0.0])[0][:3], 0.2 * SHAPE, rtol=0, atol=1e-15)
    q0 = 0.9 * SHAPE
    with pytest.warns(UserWarning, match="deflection"):
        res = simulate(model, {0: Locked(0.0)}, 0.1, q_free0=q0)
    assert res.method == "Radau" and res.success
    assert "deflection" in res.fallback and f"{modal.MAX_DEFLECTION}" in res.fallback
    # the Radau run starts from the requested state
    np.testing.assert_allclose(res.free_state([0.0])[0][:3], q0, rtol=0, atol=1e-15)


# --------------------------------------------------------------------------------------
# 5. Energy
# --------------------------------------------------------------------------------------


def _energy(model, res, t):
    q, qd = res.state(t)
    return np.array([mechanical_energy(model, a, b) for a, b in zip(q, qd)]), q, qd


def test_energy_conserved_by_the_linear_solution_when_everything_is_locked():
    """No gravity, no damping, robot locked: every drive is at rest from t = 0, so the
    whole run is "after the stop": a single exact linear solution (deflection 5e-3 rad is
    within its 0.01 rad limit).

    Its quadratic energy ½q'ᵀM0q' + ½qᵀKq is conserved to round-off (measured 6e-14). The
    full mechanical energy evaluated on it differs by the change of M(q) with the
    deflection, O(δ²) relative for a planar chain (M depends on cosines of the SDE
    angles): measured 2.1e-5 at δ = 5e-3 (3.3e-6 at 2e-3, scaling as δ²).
    """
    model = small_beam(gravity=(0.0, 0.0, 0.0), damping=0.0)
    res = simulate(model, {0: Locked(0.0)}, 1.0, q_free0=0.005 * SHAPE)
    assert res.method == "modal" and res.segments == ((0.0, 1.0),)
    assert len(res.dense) == 1 and isinstance(res.dense[0], modal.LinearResponse)
    assert np.allclose(res.dense[0].lam.real, 0.0, atol=1e-9)  # undamped: purely oscillating
    t = np.linspace(0.0, 1.0, 2001)
    E, q, qd = _energy(model, res, t)
    assert E[0] == pytest.approx(0.5 * model.stiffness[1:] @ (0.005 * SHAPE) ** 2, rel=1e-12)  # all in the springs
    assert np.ptp(E) <= 1e-4 * E[0]
    M0, _ = fast_mass_matrix_and_bias(model, np.zeros(4), np.zeros(4))
    quadratic = 0.5 * np.einsum("ti,ij,tj->t", qd[:, 1:], M0[1:, 1:], qd[:, 1:]) + 0.5 * np.einsum(
        "ti,i,ti->t", q[:, 1:], model.stiffness[1:], q[:, 1:]
    )
    assert np.ptp(quadratic) <= 1e-11 * quadratic[0]
    # and it really oscillates: most of the energy is kinetic at some time
    kinetic = 0.5 * np.einsum("ti,ij,tj->t", qd[:, 1:], M0[1:, 1:], qd[:, 1:])
    assert kinetic.max() > 0.5 * E[0]


def test_the_step_rule_converges_above_the_linear_limit():
    """δ = 0.02 rad, beyond the linear tail's 0.01 rad bound, integrated as one stepped piece: the energy error (of
    the dense output, ~10x that at the steps) is the integrator's and falls with the step rule's tolerance
    (measured over 1 s: 1.2e-3, 1.3e-7 at 1e-4, 1e-6, in 5661, 13129 evaluations; ETDRK4 alone 4.5e-7 at 1e-6 in
    29620). The remainder N holds the mass matrix's change times the stiff springs (ω up to 1331 rad/s), hence the
    short steps; `simulate(..., step_tol=1e-6)` keeps such an energy to 1e-6."""
    model = small_beam(gravity=(0.0, 0.0, 0.0), damping=0.0)
    system = PartitionedSystem(model, {0: Locked(0.0)})
    z0 = np.concatenate([0.02 * SHAPE, np.zeros(SHAPE.size)])
    setup = modal_setup(system, z0[: SHAPE.size])
    t = np.linspace(0.0, 1.0, 1001)
    drift = {}
    for tol in (1e-4, 1e-6):
        piece, _, _ = modal.integrate_piece(system, setup, 0.0, 1.0, z0, 0.1, tol=tol)
        y = piece(t).T
        E = [
            mechanical_energy(
                model, np.concatenate([[0.0], yi[: SHAPE.size]]), np.concatenate([[0.0], yi[SHAPE.size :]])
            )
            for yi in y
        ]
        drift[tol] = np.ptp(E) / E[0]
    assert drift[1e-6] <= 1e-6, drift
    assert drift[1e-4] >= 100 * drift[1e-6], drift  # it is the step rule's error (measured ratio 9000)


def test_energy_decreases_with_damping():
    """Same free oscillation with SDE damping 0.05 N·m·s/rad: the energy falls monotonically
    and obeys the power balance E(t) - E(0) = -∫ Σ c q'_f² dt. The balance is checked with
    Simpson's rule on a 5e-5 s grid (quadrature error ~1e-8 here); measured 3.4e-8 of E(0),
    the rest being the O(δ²) mismatch of the nonlinear energy on the linear solution."""
    model = small_beam(gravity=(0.0, 0.0, 0.0), damping=0.05)
    res = simulate(model, {0: Locked(0.0)}, 1.0, q_free0=0.005 * SHAPE)
    assert isinstance(res.dense[0], modal.LinearResponse)
    assert np.all(res.dense[0].lam.real < 0)
    t = np.linspace(0.0, 1.0, 20001)
    q, qd = res.state(t)
    E = np.array([mechanical_energy(model, q[i], qd[i]) for i in range(0, t.size, 20)])  # every 1 ms
    assert np.all(np.diff(E) < 0), np.diff(E).max()
    assert E[-1] < 0.2 * E[0]  # measured 0.116
    dissipated = simpson((model.damping[1:] * qd[:, 1:] ** 2).sum(axis=1), x=t)
    assert abs(E[-1] - E[0] + dissipated) <= 1e-6 * E[0]


# --------------------------------------------------------------------------------------
# 6. The initial state
# --------------------------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("which", ["planar_509", "spatial_case"])
def test_initial_equilibrium(which, request):
    case = request.getfixturevalue(which)
    sc, res = case.sc, case.modal
    f = res.free
    assert res.t[0] == 0.0
    # the first free accelerations vanish: the default start is the initial equilibrium
    # (found to 1e-9 rad/s²; measured 2.5e-11), vs 144 (planar) / 121 rad/s² (spatial)
    # for the undeflected beam
    assert np.abs(res.qdd[0, f]).max() <= 1e-9
    system = PartitionedSystem(sc.model, sc.drives)
    _, _, qdd_flat, _ = system.accelerations(0.0, np.zeros(f.size), np.zeros(f.size), 0.0)
    assert np.abs(qdd_flat[f]).max() > 50.0
    # the state at t = 0 is that equilibrium at rest, to round-off of V·V⁻¹ (the modal
    # basis): measured 1e-19 rad on q_f ~ 1e-3 rad
    q0 = initial_equilibrium(system, 0.0)
    q, qd = res.state([0.0])
    np.testing.assert_allclose(q[0, f], q0, rtol=0, atol=1e-14 * np.abs(q0).max())
    # q'_f(0) = 0 up to the same round-off, amplified by the rate rows of V (|λ| up to
    # ~1e4 1/s): measured 1.1e-15 rad/s (spatial)
    assert np.abs(qd[0, f]).max() <= 1e-12
    np.testing.assert_array_equal(q[0, res.driven], [d(0.0)[0] for d in system.drives])


def test_initial_state_given_explicitly():
    # an explicit (q_free0, qd_free0) start away from equilibrium is honoured at t = 0
    # (weightless: this soft beam's own sag, ~0.009 rad, would leave the modal bounds)
    model = small_beam(gravity=(0.0, 0.0, 0.0))
    q0, v0 = 0.004 * SHAPE, np.array([0.3, -0.1, 0.2])
    for drives in ({0: Locked(0.0)}, {0: rfemb.model.Braking(0.8, 0.1, 0.2)}):
        res = simulate(model, drives, 0.5, q_free0=q0, qd_free0=v0)
        assert res.method == "modal"
        y = res.free_state([0.0])[0]
        np.testing.assert_allclose(y, np.concatenate([q0, v0]), rtol=0, atol=1e-15)


@pytest.mark.slow
def test_initial_state_is_q_free0_to_round_off(planar_509):
    """The modal state at t = 0 is Re(V (V⁻¹ z0)): z0 up to the round-off of the modal
    transform (cond(V) · eps · |z0|, measured ~1e-19 rad on the planar 1e-3 rad)."""
    res = planar_509.modal
    system = PartitionedSystem(planar_509.sc.model, planar_509.sc.drives)
    q0 = initial_equilibrium(system, 0.0)
    q, qd = res.state([0.0])
    np.testing.assert_allclose(q[0, res.free], q0, rtol=0, atol=1e-14 * np.abs(q0).max())
    np.testing.assert_allclose(qd[0, res.free], 0.0, rtol=0, atol=1e-14)


# --------------------------------------------------------------------------------------
# 7. The compiled dense output
# --------------------------------------------------------------------------------------


def _dense_reference(piece, t):
    """ModalPiece's formula evaluated in NumPy (its former implementation), φ1 and φ2 by phi123 elementwise."""
    k, tau, h = steps_of(t, piece.T)

    def interpolant(tau):
        z = piece.lam[None, :] * tau
        phi1, phi2 = (np.vectorize(lambda x, p=p: phi123(x, np.exp(x))[p])(z) for p in (0, 1))
        slope = (piece.N[k + 1] - piece.N[k]) / h
        return np.exp(z) * piece.W[k] + tau * phi1 * piece.N[k] + tau**2 * phi2 * slope

    miss = piece.W[k + 1] - interpolant(h)
    return (piece.V @ (interpolant(tau) + (tau / h) ** 2 * miss).T).real + piece.z_ref[:, None]


@pytest.mark.parametrize("scenario", [planar(0.509, 1.0), spatial(2.0, 10.0)], ids=["planar", "spatial"])
def test_compiled_dense_output_equals_the_numpy_formula(scenario):
    """The compiled ModalPiece evaluation against the same formula in NumPy, on 1001 times per piece (unsorted, so
    that the per-step miss is recomputed as the step changes) and at the step times. Only round-off differs (the
    V·w sum, BLAS vs a loop, and the complex exponential): measured up to 3e-15 of the deviation from the reference
    (planar, first piece); 1e-13 bounds it. (The former NumPy evaluation took φ below |λτ| = 0.2 from an 8-term
    series, whose truncation, up to 0.2⁸/9! ≈ 7e-12 relative, is the only larger difference: 3e-10 of the
    deviation.)"""
    res = scenario.simulate()
    pieces = [(d, seg) for d, seg in zip(res.dense, res.segments) if isinstance(d, modal.ModalPiece)]
    assert len(pieces) >= 2
    rng = np.random.default_rng(0)
    for piece, (a, b) in pieces:
        t = np.concatenate([rng.permutation(np.linspace(a, b, 1001)), piece.T])
        ref = _dense_reference(piece, t)
        scale = np.abs(ref - piece.z_ref[:, None]).max()
        np.testing.assert_allclose(piece(t), ref, rtol=0, atol=1e-13 * scale)


@pytest.mark.parametrize("scenario", [planar(0.509, 1.0), spatial(2.0, 10.0)], ids=["planar", "spatial"])
def test_linear_tail_equals_the_full_modal_sum(scenario):
    """LinearResponse (one mode of each conjugate pair, doubled) against the full sum z_eq + Re(V diag(e^{λ dt}) c)
    on 3001 times over the tail. c pairs up only to round-off (a complex solve), so they differ by it: measured
    1.2e-14 (planar) and 2.6e-15 (spatial) of the deviation from z_eq; 1e-13 bounds it."""
    tail = scenario.simulate().dense[-1]
    assert isinstance(tail, modal.LinearResponse)
    assert tail._terms[0].size < tail.lam.size  # the modes paired up
    t = tail.t0 + np.linspace(0.0, 3.0, 3001)
    ref = tail.z_eq[:, None] + (tail.V @ (np.exp(np.outer(tail.lam, t - tail.t0)) * tail.c[:, None])).real
    scale = np.abs(ref - tail.z_eq[:, None]).max()
    np.testing.assert_allclose(tail(t), ref, rtol=0, atol=1e-13 * scale)


@pytest.mark.parametrize("beta", [0.0, 1e-4, 0.3])  # undamped, light, and with overdamped stiff pairs
def test_proportional_eigenbasis_diagonalises_the_linear_part(beta):
    # A random SPD mass matrix of condition ~1e6 and springs over three decades, c = βk: the closed-form basis
    # must diagonalise A = [[0, I], A_v] to round-off (relative 1e-12, against a general eigensolver's 1e-13 on
    # the same matrix), with A_v = -M0⁻¹ [K, C] to 1e-9 (M0⁻¹'s own round-off at that condition).
    rng = np.random.default_rng(3)
    nf = 12
    Q, _ = np.linalg.qr(rng.normal(size=(nf, nf)))
    M0 = (Q * np.logspace(-3, 3, nf)) @ Q.T
    k = np.logspace(2, 5, nf)
    lam, V, Vinv, A_v, (Phi_t, P_t, _) = proportional_eigenbasis(M0, k, beta * k)
    A = np.vstack([np.hstack([np.zeros((nf, nf)), np.eye(nf)]), A_v])
    assert np.abs(A @ V - V * lam).max() <= 1e-12 * np.abs(lam).max()
    assert np.abs(Vinv @ V - np.eye(2 * nf)).max() <= 1e-11
    M0inv = np.linalg.inv(M0)
    reference = np.hstack([-M0inv * k, -M0inv * (beta * k)])
    assert np.abs(A_v - reference).max() <= 1e-9 * np.abs(reference).max()
    general = np.linalg.eigvals(A)
    assert np.abs(lam[:, None] - general[None, :]).min(axis=1).max() <= 1e-9 * np.abs(lam).max()
    up = np.flatnonzero(lam.imag > 0)
    assert np.array_equal(lam[up + 1], lam[up].conj())  # pairs as conjugate_pairs reads them
    assert (beta < 0.2) == (up.size == nf)  # β = 0.3 leaves the stiffest pairs overdamped (real)
    # mass-normalised undamped modes, to eps·cond(M0) = 2.2e-10 (Cholesky's round-off; measured 5.5e-12)
    assert np.abs(Phi_t @ M0 @ Phi_t.T - np.eye(nf)).max() <= np.finfo(float).eps * 1e6
    assert np.abs(P_t.T @ Phi_t.T - np.eye(nf)).max() <= 1e-13


def test_proportional_eigenbasis_declines_other_damping():
    M0, k = np.diag([1.0, 2.0]), np.array([10.0, 20.0])
    assert proportional_eigenbasis(M0, k, np.array([1.0, 3.0])) is None  # c not ∝ k
    assert proportional_eigenbasis(M0, np.array([10.0, 0.0]), np.zeros(2)) is None  # a mode without a spring
    assert proportional_eigenbasis(M0, k, 2 / np.sqrt(10) * k) is None  # the first pair critically damped
    assert proportional_eigenbasis(np.diag([1.0, -1e-9]), k, 0.1 * k) is None  # M0 not positive definite


def test_pair_remainder_equals_the_conjugate_pair_products(planar_scenario):
    # The planar beam's damping is stiffness-proportional, so its split is in pair form; the general products on
    # the same basis must give the same remainder (relative 2e-10: the two forms' states differ by the basis's
    # round-off, cond V ~1e5 times eps, and the remainder is a small difference of the pass's accelerations;
    # measured 1.5e-12 to 9e-11 over five random states, this one 1.4e-11) and the same deflection.
    system = planar_scenario.system
    setup = modal_setup(system, np.asarray(initial_equilibrium(system, 0.0)))
    split = setup.split(system)
    assert split.Phi_t.shape == (system.free.size,) * 2
    none = np.zeros((0, 0))
    general = split._replace(Phi_t=none, P_t=none, pair=np.zeros((0, 0, 0)))
    rng = np.random.default_rng(1)
    nf = system.free.size
    w = setup.Vinv @ np.concatenate([rng.normal(size=nf) * 1e-3, rng.normal(size=nf) * 1e-1])
    ws = make_remainder_workspace(split)
    out = {}
    for name, form in (("pair", split), ("general", general)):
        out[name] = np.empty(2 * nf, dtype=complex)
        out[name + " deflection"] = remainder(form, 0.3, 0.3, w, out[name], ws)
    assert np.abs(out["pair"] - out["general"]).max() <= 2e-10 * np.abs(out["general"]).max()
    assert out["pair deflection"] == pytest.approx(out["general deflection"], rel=1e-12)
