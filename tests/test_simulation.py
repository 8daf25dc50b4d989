"""Partitioned simulation with exactly prescribed drives (rfemb.integrate._simulate, rfemb.model._drives).

* Energy: a free beam oscillation on a locked robot conserves the total mechanical energy
  (tight DOP853 reference); with damping the energy falls at every sample and the loss
  equals the dissipated work of the spring-dampers.
* The braking profile of DESIGN §3 (phases A/B/C, final pose independent of Δt_b,
  continuity at the breakpoints, the allowed range of Δt_b) and the scenario factories'
  input checks.
* The initial equilibrium (DESIGN §3) of both scenarios, also checked with Pinocchio.
* Driving torques and free-joint residuals of whole scenario runs against Pinocchio's
  RNEA; the gripper joint's full load projected on its axis.
* Convergence of the planar residual tip range under 100x tighter tolerances.
* Piecewise integration (segments = drive phases), drive formulas in the samples.
* Failure reporting (non-finite values, step-size collapse) and input validation.
* The result object (shapes, dense solution vs samples, counts).

Error measure: ``rel(got, ref) = max|got - ref| / max|ref|`` on the array's own scale.
Expensive runs (whole scenarios) are module-scoped fixtures, computed once.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pinocchio as pin  # a declared test dependency (PyPI `pin`): fail loudly, never skip
import pytest
from scipy.integrate import cumulative_simpson

import rfemb
from rfemb._errors import ModelError, SimulationError
from rfemb.analysis import residual_vibration
from rfemb.dynamics import kinematics, mechanical_energy
from rfemb.integrate import Status, simulate
from rfemb.integrate._simulate import PartitionedSystem, initial_equilibrium
from rfemb.io import to_pinocchio
from rfemb.model import Braking, Locked, Prescribed, add_beam, beam_from_physics, braking_profile
from rfemb.paper import planar, spatial


def rel(got, ref) -> float:
    """max |got - ref| / max |ref| (relative error on the array's own scale)."""
    got, ref = np.asarray(got, dtype=float), np.asarray(ref, dtype=float)
    scale = np.abs(ref).max()
    return float(np.abs(got - ref).max() / (scale if scale > 0.0 else 1.0))


# --------------------------------------------------------------------------------------
# A small model for generic checks: a locked revolute root carrying a 4-section beam.
# E = 2e7 Pa (a soft polymer) keeps the SDE modes at 0.3..11 Hz, so a tight explicit
# reference integration of 1 s costs ~5000 evaluations (~2 s) instead of ~600,000 for steel.

SMALL_Q0 = np.array([1e-3, -2e-3, 1.5e-3, 1e-3])  # rad, initial deflections of the 4 SDEs
SMALL_QD0 = np.array([0.0, 0.01, 0.0, -0.02])  # rad/s, to excite every mode


def small_beam(damping: float = 0.0, gravity=(0.0, 0.0, 0.0)):
    """(model, root joint index): root revolute about z with a 1 kg arm, beam 0.5 m along +x."""
    b = rfemb.model.TreeBuilder(gravity=gravity)
    root = b.revolute("root", parent=None, axis="z")
    b.add_mass(root, mass=1.0, com=(0.05, 0.0, 0.0), inertia=rfemb.model.rod_inertia(1.0, 0.1, "x"))
    beam = beam_from_physics(0.5, 4, E=2e7, density=7850.0, diameter=0.01, damping=damping)
    add_beam(b, beam, parent=root, origin=(0.1, 0.0, 0.0), axis="x", bending_axis="z")
    return b.compile(), root


def energies(model, result) -> np.ndarray:
    return np.array([mechanical_energy(model, q, qd) for q, qd in zip(result.q, result.qd)])


# --------------------------------------------------------------------------------------
# 1. Energy


@pytest.mark.parametrize("gravity", [(0.0, 0.0, 0.0), (9.81, 0.0, 0.0)], ids=["no-gravity", "hanging"])
def test_free_oscillation_conserves_energy(gravity):
    """Undamped beam on a locked robot: E = kinetic + gravity + spring is constant.

    "hanging": gravity along the beam (+x), so the straight beam (q = 0) is the stable
    equilibrium and gravity's potential takes part in the exchange. The drift is judged
    against the oscillation energy E - E_eq (the constant gravity potential of the
    equilibrium would otherwise hide any error).
    """
    model, root = small_beam(gravity=gravity)
    # reference integrator: DOP853 (explicit, order 8) at rtol 1e-12, atol 1e-14 rad
    r = simulate(
        model, {root: Locked()}, 1.0, method="DOP853", rtol=1e-12, atol=1e-14, q_free0=SMALL_Q0, qd_free0=SMALL_QD0
    )
    E = energies(model, r)
    E_eq = mechanical_energy(model, np.zeros(model.n), np.zeros(model.n))
    scale = E[0] - E_eq
    assert scale > 0.0
    drift = np.abs(E - E[0]).max() / scale
    # 1e-8 (DESIGN §5: energy conserved); measured 1.5e-12 (no gravity) and 5e-10 (hanging), the
    # integrator's error at rtol 1e-12 accumulated over ~10 periods of the fastest mode
    assert drift <= 1e-8, f"energy drift {drift:.3e}"
    # the test is not vacuous: the springs exchange a large part of the energy
    spring = 0.5 * (model.stiffness * r.q**2).sum(axis=1)
    assert np.ptp(spring) > 0.1 * scale
    assert np.ptp(r.q[:, r.free], axis=0).min() > 1e-3  # every SDE swings by > 1 mrad
    np.testing.assert_array_equal(r.q[:, root], 0.0)  # the robot held still


def test_damped_oscillation_loses_energy_as_dissipated_work():
    """With damping c: E falls at every sample, and E(0) - E(t) = ∫ Σ c q'_f² dt."""
    model, root = small_beam(damping=2e-3)
    # DOP853 at rtol 1e-10, atol 1e-12: integration error ~1e-10 of E, far below the
    # physical decrease per 1 ms sample (>= 4e-7 of E(0), measured)
    r = simulate(
        model, {root: Locked()}, 1.0, method="DOP853", rtol=1e-10, atol=1e-12, q_free0=SMALL_Q0, qd_free0=SMALL_QD0
    )
    E = energies(model, r)
    assert np.all(np.diff(E) < 0.0), f"energy rose by {np.diff(E).max():.3e} J at some sample"
    power = (model.damping[r.free] * r.qd[:, r.free] ** 2).sum(axis=1)
    dissipated = cumulative_simpson(power, x=r.t, initial=0.0)
    loss = E[0] - E
    assert loss[-1] > 0.2 * E[0]  # substantial damping over the second
    err = np.abs(loss - dissipated).max() / loss[-1]
    # 1e-5: Simpson's rule on 1 ms samples of a signal up to 22 Hz errs by
    # ~(2π·22·1e-3)⁴/180 ≈ 2e-6 (measured 6.5e-7); a wrong damping term errs by O(1)
    assert err <= 1e-5, f"energy balance error {err:.3e}"


# --------------------------------------------------------------------------------------
# 2. Braking profile

SPEEDS = (math.pi / 4.0, math.pi / 4.0, math.pi / 2.0)


def _pieces(drive: Braking):
    """A time strictly inside each phase (A, B, C) of a drive; A is None if t_bo = 0."""
    a = 0.5 * drive.t_brake if drive.t_brake > 0.0 else None
    return a, 0.5 * (drive.t_brake + drive.t_stop), drive.t_stop + 1.0


@pytest.mark.parametrize("T_eq", [1.0, 2.0])
@pytest.mark.parametrize("fraction", [0.025, 0.2345, 0.2545, 0.5, 0.999, 1.0])
def test_braking_profile(T_eq, fraction):
    """DESIGN §3: t_bo = T_eq - Δt_b/2, q'' = -w/Δt_b in B, stop at t_bf, final q = w·T_eq."""
    dt_b = fraction * 2.0 * T_eq  # 0.05 .. 2·T_eq (planar 0.469 s and 0.509 s included)
    starts = (0.0, 0.3, -1.0)
    profile = braking_profile(SPEEDS, dt_b, equivalent_time=T_eq, starts=starts)
    assert len(profile) == 3 and all(isinstance(d, Braking) for d in profile)
    for w, start, d in zip(SPEEDS, starts, profile):
        # timing: exact formulas up to one rounding (1e-15 s)
        assert d.t_brake == pytest.approx(T_eq - 0.5 * dt_b, abs=1e-15)
        assert d.t_stop == pytest.approx(T_eq + 0.5 * dt_b, abs=1e-15)
        assert d.breakpoints == ((d.t_brake, d.t_stop) if d.t_brake > 0.0 else (d.t_stop,))
        a, b, c = _pieces(d)

        # phase B: constant deceleration -w/Δt_b, exactly (the same expression)
        for t in np.linspace(d.t_brake, d.t_stop, 7)[1:-1]:
            q, qd, qdd = d(t)
            assert qdd == -w / dt_b
            assert qd == pytest.approx(w * (1.0 - (t - d.t_brake) / dt_b), rel=1e-14, abs=1e-14)
            # q' and q'' are the derivatives of q: central differences with h = 1e-6 s
            # are exact for this quadratic up to round-off, 1e-16 * |q| / h ≈ 1e-10
            h = 1e-6
            assert (d(t + h)[0] - d(t - h)[0]) / (2 * h) == pytest.approx(qd, abs=1e-8)
            assert (d(t + h)[1] - d(t - h)[1]) / (2 * h) == pytest.approx(qdd, rel=1e-8)
        # phase A: constant speed; phase C: at rest
        for t in np.linspace(0.0, d.t_brake, 5)[:-1] if a is not None else ():
            assert d(t) == (pytest.approx(start + w * t, abs=1e-15), w, 0.0)
        for t in (d.t_stop, d.t_stop + 0.1, d.t_stop + 10.0):
            q, qd, qdd = d(t)
            # final pose start + w·T_eq for every Δt_b: the algebra t_bo + Δt_b/2 = T_eq
            # is exact up to a few ulp of T_eq (1e-15 relative)
            assert q == pytest.approx(start + w * T_eq, rel=1e-15, abs=1e-15)
            assert (qd, qdd) == (0.0, 0.0)  # zero speed exactly from t_bf on

        # continuity at t_bo (A | B) and t_bf (B | C), evaluating both pieces at the
        # boundary: equal up to round-off of t_bf - t_bo (a few ulp of t_bf, divided by
        # Δt_b ≥ 0.05 s for the speed: 1e-13)
        if a is not None:
            left, right = d(d.t_brake, a), d(d.t_brake, b)
            assert right[0] == pytest.approx(left[0], rel=1e-15, abs=1e-15)
            assert right[1] == pytest.approx(left[1], rel=1e-15)
            assert (left[2], right[2]) == (0.0, -w / dt_b)  # the jump of q'' the integrator restarts at
        else:
            assert d(0.0, b)[:2] == (pytest.approx(start, abs=1e-15), pytest.approx(w, rel=1e-15))
        left, right = d(d.t_stop, b), d(d.t_stop, c)
        assert left[0] == pytest.approx(right[0], rel=1e-15, abs=1e-15)
        assert abs(left[1]) <= 1e-13 * w and right[1] == 0.0
        assert (left[2], right[2]) == (-w / dt_b, 0.0)


def test_final_pose_independent_of_braking_time():
    finals = [
        [d(d.t_stop + 1.0)[0] for d in braking_profile(SPEEDS, dt, equivalent_time=1.0)]
        for dt in (0.1, 0.469, 0.509, 1.7)
    ]
    # identical up to a few ulp (1e-15 rad), equal to w·T_eq
    np.testing.assert_allclose(finals, np.broadcast_to(SPEEDS, (4, 3)), rtol=1e-15, atol=0)


@pytest.mark.parametrize(
    "T_eq, dt_b", [(1.0, 0.0), (1.0, -0.1), (1.0, 2.0000001), (1.0, math.nan), (1.0, math.inf), (2.0, 4.1), (2.0, 0.0)]
)
def test_braking_time_out_of_range(T_eq, dt_b):
    limit = f"{2 * T_eq:g}"
    with pytest.raises(ModelError, match=re.escape(f"(0, {limit}]")) as info:
        braking_profile(SPEEDS, dt_b, equivalent_time=T_eq)
    assert "2·T_eq" in str(info.value)


def test_braking_drive_rejects_bad_parameters():
    with pytest.raises(ModelError, match="braking length must be > 0"):
        Braking(1.0, 0.5, 0.0)
    with pytest.raises(ModelError, match="before t = 0"):
        Braking(1.0, -0.1, 0.5)
    with pytest.raises(ModelError, match="`speed` must be finite"):
        Braking(math.nan, 0.5, 0.5)


@pytest.mark.parametrize(
    "factory, kwargs, match",
    [
        (planar, {"braking_time": 0.0}, r"\(0, 2\]"),
        (planar, {"braking_time": 2.01}, r"\(0, 2\]"),
        (planar, {"braking_time": math.nan}, r"\(0, 2\]"),
        (spatial, {"braking_time": 4.01}, r"\(0, 4\]"),
        (spatial, {"braking_time": -1.0}, r"\(0, 4\]"),
        (planar, {"damping": -1.0}, "`damping`"),
        (planar, {"damping": math.nan}, "`damping`"),
        (spatial, {"damping": -0.5}, "`damping`"),
        (planar, {"t_end": 1.25}, "`t_end`"),  # ≤ t_bf + 0.05 s = 1.3045 s
        (planar, {"t_end": -1.0}, "`t_end`"),
        (spatial, {"t_end": 3.0}, "`t_end`"),  # ≤ t_bf + 0.05 s = 3.05 s
    ],
)
def test_scenario_factories_reject_bad_input(factory, kwargs, match):
    with pytest.raises(ModelError, match=match):
        factory(**kwargs)


# --------------------------------------------------------------------------------------
# Module-scoped runs of the scenarios (default integrator) and of the tolerance study


@pytest.fixture(scope="module")
def planar_run(planar_scenario):
    return planar_scenario.simulate()


@pytest.fixture(scope="module")
def spatial_run(spatial_scenario):
    return spatial_scenario.simulate()


@pytest.fixture(params=["planar", "spatial"])
def scenario(request):
    return request.getfixturevalue(f"{request.param}_scenario")


@pytest.fixture(params=["planar", "spatial"])
def scenario_run(request):
    return request.getfixturevalue(f"{request.param}_scenario"), request.getfixturevalue(f"{request.param}_run")


# --------------------------------------------------------------------------------------
# 3. Initial equilibrium


def test_initial_equilibrium(scenario):
    """DESIGN §3: at t = 0, pose and speed of the drives, q''_d = 0, q'_f = 0: q''_f = 0."""
    system = PartitionedSystem(scenario.model, scenario.drives)
    q_f = initial_equilibrium(system, t=0.0)
    nf, k = system.free.size, system.driven.size
    q, qd, qdd, _ = system.accelerations(0.0, q_f, np.zeros(nf), qdd_d=np.zeros(k))
    # 1e-9 rad/s²: the solver's own acceptance bound (DESIGN §3); measured ≤ 4e-12
    assert np.abs(qdd[system.free]).max() <= 1e-9
    np.testing.assert_allclose(qd[system.driven], [d(0.0)[1] for d in system.drives], rtol=0, atol=0)
    np.testing.assert_allclose(qd[system.driven][:3], SPEEDS, rtol=1e-15)
    # not trivial: gravity (and the centrifugal effects of the motion) bend the beam
    assert np.abs(q_f).max() > 1e-4
    if scenario.name == "planar":
        assert np.all(q_f < 0.0)  # the horizontal beam sags (clockwise about +z)

    # independent check with Pinocchio: with q'' = 0 everywhere RNEA gives the bias F, and
    # on the free joints F_f must equal the spring-damper forces Q_f = -k q_f. The residual
    # M_ff q''_f ~ 1e-9 * M_ff is ~1e-10 of Q_f; 1e-8 leaves margin, while a missing term
    # (centrifugal, gravity) would show at >= 1e-3
    pm, order = to_pinocchio(scenario.model)
    tau = np.empty(scenario.model.n)
    tau[order] = pin.rnea(pm, pm.createData(), q[order], qd[order], np.zeros(scenario.model.n))
    spring = scenario.model.spring_damper_forces(q, qd)
    f = system.free
    assert rel(tau[f], spring[f]) <= 1e-8


def test_first_sample_is_at_equilibrium(planar_run):
    f = planar_run.free
    assert planar_run.t[0] == 0.0
    # SDEs start at rest; the modal dense solution returns the initial state through its
    # eigenbasis, so zero up to round-off (measured 4e-30 rad/s)
    np.testing.assert_allclose(planar_run.qd[0, f], 0.0, rtol=0, atol=1e-15)
    # phase A has q''_d = 0, so at t = 0 the free accelerations are the equilibrium
    # residual: ≤ 1e-9 rad/s² (measured 2.5e-11 after the dense solution's round-off)
    assert np.abs(planar_run.qdd[0, f]).max() <= 1e-9


# --------------------------------------------------------------------------------------
# 4. Driving torques against Pinocchio


def _rnea_along(result, rows):
    """Pinocchio's RNEA on the simulated (q, q', q'') at sample rows, in rfemb order."""
    pm, order = to_pinocchio(result.model)
    data = pm.createData()
    out = np.empty((rows.size, result.model.n))
    for m, i in enumerate(rows):
        out[m, order] = pin.rnea(pm, data, result.q[i, order], result.qd[i, order], result.qdd[i, order])
    return out


def test_driving_torques_match_pinocchio_rnea(scenario_run):
    """Q_d = M_dd q''_d + M_df q''_f + F_d (result) vs RNEA on the whole trajectory; on the
    free joints RNEA must return the spring-damper forces (the free dynamics' residual)."""
    scn, result = scenario_run
    # every 3rd sample (~900-1500 through all phases) plus both breakpoints
    rows = np.union1d(np.arange(0, result.t.size, 3), np.searchsorted(result.t, [scn.t_brake, scn.t_stop]))
    tau = _rnea_along(result, rows)
    d, f = result.driven, result.free
    # 1e-8: independent algorithms agree to round-off, measured ~1e-15 relative
    # to each joint's largest torque; a modelling error shows at >= 1e-3
    for col, j in enumerate(d):
        err = rel(tau[:, j], result.driving_torques[rows, col])
        assert err <= 1e-8, f"joint {j + 1}: relative error {err:.3e}"
    spring = -result.model.stiffness[f] * result.q[rows][:, f] - result.model.damping[f] * result.qd[rows][:, f]
    assert rel(tau[:, f], spring) <= 1e-8
    # the motors do work: torques are substantial (not a vacuous comparison)
    assert np.abs(result.driving_torques).max() > 1.0


def test_gripper_load_projects_on_driving_torque(scenario_run):
    """The full Eq. 5 load of the gripper joint, projected on its world axis, is Q_d."""
    scn, result = scenario_run
    j = scn.gripper_joint
    col = list(result.driven).index(j)
    force, torque = result.loads[j]
    rows = np.arange(0, result.t.size, 5)
    proj = np.empty(rows.size)
    for m, i in enumerate(rows):
        kin = kinematics(result.model, result.q[i], result.qd[i])
        proj[m] = kin.e[j] @ torque[i] + kin.a[j] @ force[i]
    ref = result.driving_torques[rows, col]
    # Eq. 6 is the projection of Eq. 5: the same sums, so round-off only (measured 2e-16
    # planar, 8e-16 spatial); a wrong axis or lever arm would show at >= 1e-3
    assert rel(proj, ref) <= 1e-8
    assert np.abs(torque).max() > 0.1  # the beam really loads the gripper (N·m)


# --------------------------------------------------------------------------------------
# 5. Tolerance convergence of the planar residual tip range


@pytest.fixture(scope="module")
def planar_radau(planar_scenario):
    """Planar run with SciPy Radau at the default tolerances (rtol 1e-6, atol 1e-8)."""
    return planar_scenario.simulate(method="Radau")


@pytest.fixture(scope="module")
def planar_radau_tight(planar_scenario):
    """Planar run with SciPy Radau, tolerances 100x tighter (rtol 1e-8, atol 1e-10)."""
    return planar_scenario.simulate(method="Radau", rtol=1e-8, atol=1e-10)


def _residual(scn, result):
    return residual_vibration(
        result, scn.window, frame=scn.tip_frame, vertical=scn.vertical, joints=scn.residual_joints
    )


@pytest.mark.slow
def test_planar_residual_tip_range_converged(planar_scenario, planar_radau, planar_radau_tight, planar_run):
    scn = planar_scenario
    assert (planar_radau.rtol, planar_radau.atol) == (1e-6, 1e-8)
    assert (planar_radau_tight.rtol, planar_radau_tight.atol) == (1e-8, 1e-10)
    base, tight = _residual(scn, planar_radau), _residual(scn, planar_radau_tight)
    assert tight.tip_range > 1e-4  # a measurable residual vibration (m)
    change = abs(base.tip_range - tight.tip_range) / tight.tip_range
    # 0.1 %; measured 8e-8 (SDE 1 range: 7e-8)
    assert change < 1e-3, f"tip range changed by {change:.3e}"
    j = scn.residual_joints[0]
    assert abs(base.joint_range[j] - tight.joint_range[j]) < 1e-3 * tight.joint_range[j]
    # the default integrator (the fixture's run) agrees with the tight reference too:
    # 0.1 %, measured 7e-6 (SDE 1 range: 1.3e-6)
    default = _residual(scn, planar_run)
    assert abs(default.tip_range - tight.tip_range) < 1e-3 * tight.tip_range
    assert abs(default.joint_range[j] - tight.joint_range[j]) < 1e-3 * tight.joint_range[j]


# --------------------------------------------------------------------------------------
# 6. Piecewise integration


def _expected_drive(t, w, t_bo, t_bf):
    """The braking profile written out independently: (q, q', q'') arrays, right-continuous."""
    dt = t_bf - t_bo
    tau = np.clip(t - t_bo, 0.0, dt)
    A, B = t < t_bo, (t >= t_bo) & (t < t_bf)
    q = np.where(A, w * t, np.where(B, w * t_bo + w * tau - 0.5 * w * tau**2 / dt, w * (t_bo + 0.5 * dt)))
    qd = np.where(A, w, np.where(B, w * (1.0 - tau / dt), 0.0))
    qdd = np.where(A, 0.0, np.where(B, -w / dt, 0.0))
    return q, qd, qdd


@pytest.mark.slow
@pytest.mark.parametrize("name", ["planar_run", "planar_radau"])
def test_segments_are_drive_phases(request, planar_scenario, name):
    scn, result = planar_scenario, request.getfixturevalue(name)
    assert result.segments == ((0.0, scn.t_brake), (scn.t_brake, scn.t_stop), (scn.t_stop, scn.t_end))
    assert scn.t_brake == pytest.approx(1.0 - 0.509 / 2, abs=1e-15)
    assert scn.t_stop == pytest.approx(1.0 + 0.509 / 2, abs=1e-15)
    assert scn.t_end == pytest.approx(scn.t_stop + 1.5, abs=1e-15)
    t = result.t
    assert np.isin([0.0, scn.t_brake, scn.t_stop, scn.t_end], t).all()
    assert np.all(np.diff(t) > 0.0) and np.diff(t).max() <= result.sample_dt * (1 + 1e-9)


def test_driven_joints_follow_the_drive_formulas(planar_scenario, planar_run):
    scn, r = planar_scenario, planar_run
    assert list(r.driven) == [0, 1, 2] and list(r.free) == list(range(3, 13))
    for col, w in enumerate(SPEEDS):
        q, qd, qdd = _expected_drive(r.t, w, scn.t_brake, scn.t_stop)
        # different but equivalent arithmetic: round-off of q ≤ π rad, 1e-14 absolute
        np.testing.assert_allclose(r.q[:, col], q, rtol=0, atol=1e-14)
        np.testing.assert_allclose(r.qd[:, col], qd, rtol=0, atol=1e-14)
        np.testing.assert_allclose(r.qdd[:, col], qdd, rtol=1e-15, atol=0)
    # at the breakpoints the samples take the piece that starts there
    i_bo, i_bf = np.searchsorted(r.t, [scn.t_brake, scn.t_stop])
    np.testing.assert_allclose(r.qdd[i_bo, :3], -np.array(SPEEDS) / scn.braking_time, rtol=1e-15)
    np.testing.assert_array_equal(r.qd[i_bf:, :3], 0.0)
    np.testing.assert_array_equal(r.qdd[i_bf:, :3], 0.0)
    np.testing.assert_allclose(r.q[-1, :3], SPEEDS, rtol=1e-15)  # final pose w·T_eq, T_eq = 1 s
    # the free coordinates are continuous across the breakpoints (no jump in the state):
    # the dense solution just before and at each breakpoint differ by O(h) = 1e-9 s of motion
    for tb in (scn.t_brake, scn.t_stop):
        before, at = r.free_state([tb - 1e-9])[0], r.free_state([tb])[0]
        assert np.abs(before - at).max() <= 1e-9 * 1e3  # |q''_f| ≲ 1e3 rad/s²


# --------------------------------------------------------------------------------------
# 7. Failure reporting


def _small_with(motion, breakpoints=()):
    model, root = small_beam()
    return model, {root: Prescribed(motion, breakpoints)}


def test_drive_returning_nan_is_reported_with_time():
    model, drives = _small_with(lambda t: (0.0, 0.0, math.nan if t > 0.1 else 0.0))
    with pytest.raises(ModelError, match="non-finite") as info:
        simulate(model, drives, 0.5, method="Radau")
    t = float(re.search(r"motion\(([^)]*)\)", str(info.value)).group(1))
    assert 0.1 < t < 0.5  # the first time at which the drive was evaluated past 0.1 s


@pytest.mark.parametrize("method", ["Radau", "RK45", "DOP853"])
def test_non_finite_accelerations_raise_simulation_error(method):
    """A finite but huge q''_d (1e308) overflows M_fd q''_d: non-finite free accelerations."""
    model, drives = _small_with(lambda t: (0.0, 0.0, 1e308 if t > 0.1 else 0.0))
    with np.errstate(over="ignore", invalid="ignore"), pytest.raises(SimulationError) as info:
        simulate(model, drives, 0.5, method=method)
    err = info.value
    assert 0.1 < err.t < 0.5
    assert err.q.shape == (model.n,) and err.qd.shape == (model.n,)
    msg = str(err)
    assert "non-finite" in msg
    reported = float(re.search(r"t = ([-+0-9.e]+) s", msg).group(1))
    assert reported == pytest.approx(err.t, rel=1e-8)  # printed with 9 significant digits


@pytest.mark.parametrize("method", ["Radau", "BDF"])
def test_step_size_collapse_raises_simulation_error(method):
    """A jump of q''_d (0 -> 1e30 rad/s² at 0.2 s) that the drive does not declare as a
    breakpoint: no step of ≥ 10 ulp can straddle it within tolerance, so the implicit
    methods' step size collapses at t = 0.2 s ("Required step size is less than spacing
    between numbers").

    Measured alternatives that do not work reliably, hence not used: the explicit RK45 and
    DOP853 accept a step across this jump and then blow up (the non-finite path above);
    with a finite-time singularity q''_d = (0.2 - t)⁻³ every method creeps towards 0.2 s
    with ever smaller accepted steps (RK45 collapsed in one version of the kernel, crept
    for > 5 min in the next); LSODA also creeps at the jump (> 60 s).
    """
    model, root = small_beam()
    drive = Prescribed(lambda t: (0.0, 0.0, 1e30 if t >= 0.2 else 0.0))
    with pytest.raises(SimulationError, match=f"{method} failed .*spacing between numbers.* at t = ") as info:
        simulate(model, {root: drive}, 0.5, method=method, q_free0=SMALL_Q0)
    err = info.value
    assert err.t == pytest.approx(0.2, abs=1e-9)  # stuck at the jump
    assert err.q.shape == err.qd.shape == (model.n,)
    # the reported state is the true state there: before 0.2 s the robot is at rest, so a
    # tight reference with a locked robot must reproduce it. Tolerances: the default
    # rtol 1e-6 / atol 1e-8 accumulated over ~60 steps of the fastest mode (measured
    # Radau 2e-11 rad, 6e-9 rad/s; BDF 5e-8 rad, 3e-6 rad/s, on states of ~2e-3 rad, 3e-2 rad/s)
    ref = simulate(model, {root: Locked()}, err.t, method="DOP853", rtol=1e-10, atol=1e-12, q_free0=SMALL_Q0)
    np.testing.assert_allclose(err.q, ref.q[-1], rtol=0, atol=1e-6)
    np.testing.assert_allclose(err.qd, ref.qd[-1], rtol=0, atol=3e-5)
    assert np.abs(err.q).max() > 5e-4  # a real (oscillating) state, not the trivial zero


def test_initial_equilibrium_failure_is_a_simulation_error():
    """No equilibrium: a free vertical slider without a spring falls at g whatever q."""
    b = rfemb.model.TreeBuilder(gravity=(0.0, -9.81, 0.0))
    arm = b.revolute("arm", parent=None, axis="z")
    b.add_mass(arm, mass=1.0, com=(0.5, 0.0, 0.0))
    b.add_mass(b.prismatic("slider", parent=arm, axis="y", origin=(1.0, 0.0, 0.0)), mass=1.0)
    model = b.compile()
    with pytest.raises(SimulationError, match="initial equilibrium not found") as info:
        initial_equilibrium(PartitionedSystem(model, {arm: Locked()}))
    assert info.value.t == 0.0 and info.value.q.shape == (2,)


# --------------------------------------------------------------------------------------
# 8. Input validation of simulate


class NotADrive:
    def __call__(self, t, piece=None):
        return 0.0, 0.0, 0.0


@pytest.mark.parametrize(
    "change, match",
    [
        ({"method": "Euler"}, "`method`"),
        ({"method": "radau"}, "`method`"),
        ({"t_end": 0.0}, "`t_end` must exceed `t_start`"),
        ({"t_end": 0.5, "t_start": 0.5}, "`t_end` must exceed `t_start`"),
        ({"t_end": math.nan}, "`t_end`"),
        ({"t_start": math.inf}, "`t_start`"),
        ({"rtol": -1e-6}, "`rtol`"),
        ({"rtol": math.nan}, "`rtol`"),
        ({"atol": 0.0}, "`atol`"),
        ({"sample_dt": 0.0}, "`sample_dt`"),
        ({"max_step": -1.0}, "`max_step`"),
        ({"drives": {"root": NotADrive()}}, "drive of joint 'root' must be an AbstractDrive"),
        ({"drives": {"root": 0.0}}, "AbstractDrive"),
        ({"drives": {"elbow": Locked()}}, "unknown joint 'elbow'"),
        ({"drives": {17: Locked()}}, "joint index 17 out of range"),
        ({"drives": [Locked()]}, "`drives`"),
        ({"q_free0": np.zeros(3)}, r"`q_free0`.*\(4,\)"),
        ({"q_free0": np.zeros((4, 1))}, r"`q_free0`.*\(4,\)"),
        ({"q_free0": [0.0, 0.0, math.nan, 0.0]}, "`q_free0`"),
        ({"qd_free0": np.zeros(5)}, r"`qd_free0`.*\(4,\)"),
        ({"loads_at": ("nope",)}, "unknown joint 'nope'"),
    ],
)
def test_simulate_rejects_bad_input(change, match):
    model, root = small_beam()
    kwargs = {"drives": {root: Locked()}, "t_end": 0.1, "method": "Radau"} | change
    with pytest.raises(ModelError, match=match):
        simulate(model, kwargs.pop("drives"), kwargs.pop("t_end"), **kwargs)


def test_simulate_rejects_all_joints_driven():
    model, _root = small_beam()
    with pytest.raises(ModelError, match="every joint is driven"):
        simulate(model, {j: Locked() for j in range(model.n)}, 0.1)


# --------------------------------------------------------------------------------------
# 9. The result object


def test_result_object(planar_scenario, planar_run):
    r, scn = planar_run, planar_scenario
    N, n, k = r.t.size, scn.model.n, 3
    assert (
        np.unique(np.concatenate([np.arange(0.0, scn.t_end, 1e-3), [0.0, scn.t_brake, scn.t_stop, scn.t_end]])).size
        == N
    )
    for a in (r.q, r.qd, r.qdd):
        assert a.shape == (N, n) and np.isfinite(a).all()
    assert r.driving_torques.shape == (N, k)
    assert set(r.frames) == set(scn.model.frames) and r.frames[scn.tip_frame].shape == (N, 3)
    assert scn.tip_frame == "tip"
    force, torque = r.loads[scn.gripper_joint]
    assert force.shape == torque.shape == (N, 3)
    assert r.success and r.status is Status.SUCCESS and r.message == Status.SUCCESS.value
    assert r.nfev > 0 and r.n_steps > 0
    assert r.model is scn.model and r.t_span == (0.0, scn.t_end)

    # the dense solution reproduces the samples at the sample times: the same callables
    # on the same times, so equal to round-off (1e-12 rad, rad/s)
    q, qd = r.state(r.t)
    np.testing.assert_allclose(q, r.q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(qd, r.qd, rtol=0, atol=1e-12)
    np.testing.assert_allclose(r.frame_positions("tip", r.t[::50]), r.frames["tip"][::50], rtol=0, atol=1e-12)
    # the tip starts near (1, 0.5) m: the beam's far end, sagging by less than 5 mm
    np.testing.assert_allclose(r.frames["tip"][0], [1.0, 0.5, 0.0], atol=5e-3)
    with pytest.raises(ModelError, match="simulated span"):
        r.state([scn.t_end + 0.1])
    with pytest.raises(ModelError, match="unknown frame"):
        r.frame_positions("nope", [0.0])


@pytest.mark.slow
def test_result_of_scipy_method_records_its_settings(planar_radau):
    r = planar_radau
    assert r.method == "Radau" and (r.rtol, r.atol) == (1e-6, 1e-8)
    assert r.nfev > 0 and r.njev > 0 and r.nlu > 0 and r.n_steps > 0
    assert r.success


@pytest.mark.slow
def test_fast_motion_after_a_very_short_stop_is_stepped_about_the_final_equilibrium():
    """Braking over 1 ns leaves the beam barely bent but moving fast at the stop: the linear
    tail's bound covers position and speed, so the default refuses it (the post-stop amplitude,
    ~24 mrad undamped, is beyond the 0.01 rad linearisation limit) and steps the vibration with
    ETDRK4 about the final equilibrium instead, against Radau (rtol 1e-8) within 1e-5 of the
    deviation from the equilibrium (measured 1.6e-6 against rtol 1e-9: 6e-8 rad on 0.038 rad)."""
    sc = planar(1e-9, damping=1.0, t_end=1.1)  # 0.1 s after the stop keeps the Radau run short
    res = sc.simulate(fallback="raise")
    assert res.method == "modal" and isinstance(res.dense[-1], rfemb.integrate._modal.ModalPiece)
    ref = sc.simulate(method="Radau", rtol=1e-8, atol=1e-10)
    t = np.linspace(sc.t_stop, sc.t_end, 501)
    y, y_ref = res.free_state(t), ref.free_state(t)
    nf = res.free.size
    deviation = np.abs(y_ref[:, :nf] - res.dense[-1].z_ref[:nf]).max()
    assert deviation > 0.01
    assert np.abs(y[:, :nf] - y_ref[:, :nf]).max() <= 1e-5 * deviation


def test_uncompiled_drive_falls_back_with_one_warning():
    """A drive the modal coordinates cannot compile: one FallbackWarning, SciPy's Radau runs."""
    sc = planar(t_end=1.5)
    drives = dict(sc.drives) | {0: rfemb.model.Prescribed(lambda t: sc.drives[0](t))}
    with pytest.warns(rfemb.FallbackWarning) as caught:
        res = rfemb.integrate.simulate(sc.model, drives, 0.2)
    assert len(caught) == 1 and "using Radau" in str(caught[0].message)
    assert res.method == "Radau" and "not compiled" in res.fallback


def test_the_energy_rule_methods_are_the_modal_methods_with_one():
    """`rfemb.integrate._methods.ENERGY_METHODS` (read by the model-file reader without loading the integrators)
    names exactly the modal methods whose stepper takes `energy_tol`."""
    from rfemb.integrate._methods import ENERGY_METHODS, energy_rule_error
    from rfemb.integrate._simulate import MODAL_METHODS

    assert tuple(name for name, m in MODAL_METHODS.items() if m.energy is not None) == ENERGY_METHODS
    assert energy_rule_error("modal-radau") is None
    assert energy_rule_error("modal") == "is the step rule of method 'modal-radau'; got method 'modal'"
