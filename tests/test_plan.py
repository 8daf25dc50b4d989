"""Planned stops (`rfemb.analysis._plan*`).

* The basis: the acceleration's integrals and jerk against SciPy's own B-spline calculus (to
  1e-12), the coefficient hulls bounding each quantity everywhere, and the drive made from it
  an exact polynomial with the stop's boundary conditions.
* The linear response G (the exact Jacobian of the linearised beam's end state): against an
  independent exact propagation (the augmented matrix exponential of each interval, Van Loan),
  to 1e-9 relative; the objective's gradient 2 Gᵀ W (G c + d) against central differences.
* Against the full nonlinear simulation: G's directional derivative differs from finite
  differences of `simulate`'s end state by the linearisation alone (measured ≈ 1 %, bounded 5 %).
* The planar stop at the tuned braking's duration: the simulated residual ≤ 1/100 of the tuned
  braking's, limits kept at the controller's rate; `rfemb plan` writes a model file that
  `rfemb simulate` brings to the same residual, a controller table, and one-line errors.
* `rfemb plan --to`: a rest-to-rest motion of the panda-strip model's held joints.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from scipy.interpolate import BSpline
from scipy.linalg import expm

from conftest import assert_one_line_error
from rfemb._errors import ModelError
from rfemb.analysis import Limits, controller_samples, plan_stop
from rfemb.analysis._plan import VERIFY, _Beam, _Evaluation, _Problem
from rfemb.analysis._plan_basis import StopBasis
from rfemb.analysis._plan_linear import final_pose, response_matrix, weights
from rfemb.cli import main
from rfemb.dynamics import frame_position
from rfemb.io import load_scenario, read_robot_log
from rfemb.model import Locked
from rfemb.paper import planar

TUNED = 0.4767  # s, the constant braking's optimum nearest the paper's 0.509 s (docs/shaping.md)


@pytest.fixture(scope="module")
def tuned():
    return planar(braking_time=TUNED)


@pytest.fixture(scope="module")
def linear(tuned):
    problem = _Problem(tuned, TUNED, 6, "fixed")
    pose = final_pose(problem.scenario_of(problem.particular, tuned))
    return problem, pose


def test_basis_calculus_matches_scipy():
    basis = StopBasis(0.5, 7)
    c = np.random.default_rng(3).normal(size=basis.size)
    spline = BSpline(basis.knots, c, 3)
    tau = np.linspace(0.0, 0.5, 57)
    first, second = spline.antiderivative(1), spline.antiderivative(2)
    expected = {
        "acceleration": spline(tau),
        "jerk": spline.derivative()(tau),
        "velocity": first(tau) - first(0.0),
        "position": second(tau) - second(0.0) - tau * (first(0.0)),
    }
    for quantity, values in expected.items():
        assert np.abs(basis.matrix(tau, quantity) @ c - values).max() <= 1e-12 * np.abs(values).max(), quantity
    assert basis.end("velocity") @ c == pytest.approx(expected["velocity"][-1], rel=1e-13)


def test_hulls_bound_each_quantity_everywhere():
    basis = StopBasis(0.4, 5)
    c = np.random.default_rng(4).normal(size=basis.size)
    tau = np.linspace(0.0, 0.4, 4001)
    for quantity in ("acceleration", "jerk", "velocity", "position"):
        values, hull = basis.matrix(tau, quantity) @ c, basis.hull(quantity) @ c
        assert hull.min() - 1e-12 <= values.min() and values.max() <= hull.max() + 1e-12, quantity
        assert values[-1] == pytest.approx(hull[-1], rel=1e-12)  # clamped: the end values are coefficients
    # the position's coefficients are a degree-5 spline's, on the Greville abscissae (exact for a line)
    t5 = np.concatenate([[0.0, 0.0], basis.knots, [0.4] * 2])
    spline = BSpline(t5, basis.hull("position") @ c, 5)
    assert np.abs(spline(tau) - values).max() <= 1e-12 * np.abs(values).max()
    assert BSpline(t5, basis.greville(), 5)(tau) == pytest.approx(tau, abs=1e-12)


def test_drive_is_the_basis_motion_and_ends_at_rest(tuned):
    problem = _Problem(tuned, TUNED, 6, "fixed")
    c = problem.coefficients(np.random.default_rng(5).normal(size=problem.size))
    case = problem.scenario_of(c, tuned)
    nb = problem.basis.size
    tau = np.linspace(0.0, TUNED, 301)[1:-1]
    for i, j in enumerate(problem.joints):
        q, qd, qdd = case.drives[j](problem.t_brake + tau)
        a = problem.basis.matrix(tau, "acceleration") @ c[i * nb : (i + 1) * nb]
        assert np.abs(qdd - a).max() <= 1e-12 * np.abs(a).max()
        end = case.drives[j](case.t_stop + 0.1)
        w = problem.speeds[i]
        assert end == pytest.approx((w * tuned.equivalent_time, 0.0, 0.0), abs=1e-12)  # the scenario's final pose
        assert case.drives[j](problem.t_brake - 0.1)[1] == w


def _propagated(pose, basis: StopBasis, c: np.ndarray, joints: int) -> np.ndarray:
    """δz(T) by exact propagation of [x; a; a'; a''; a'''] with expm on each interval (Van Loan)."""
    V, lam = pose.V, pose.lam
    A = (V @ np.diag(lam) @ np.linalg.inv(V)).real
    B = (V @ pose.beta).real
    m = A.shape[0]
    nb = basis.size
    x = np.zeros(m)
    for l in range(basis.intervals):
        big = np.zeros((m + 4 * joints, m + 4 * joints))
        big[:m, :m] = A
        state = [x]
        for i in range(joints):
            base = m + 4 * i
            big[:m, base] = B[:, i]
            big[base : base + 3, base + 1 : base + 4] = np.eye(3)
            b = basis.local[:, l, :].T @ c[i * nb : (i + 1) * nb]  # a(τ) = Σ b_k τ^k
            state.append(b * np.array([1.0, 1.0, 2.0, 6.0]))  # a, a', a'', a''' at the start
        x = (expm(big * basis.step) @ np.concatenate(state))[:m]
    return x


def test_response_matrix_is_the_linear_models_exact_end_state(linear):
    problem, pose = linear
    G = response_matrix(pose, problem.basis)
    c = problem.coefficients(np.random.default_rng(6).normal(size=problem.size))
    exact = _propagated(pose, problem.basis, c, len(problem.joints))
    assert np.abs(G @ c - exact).max() <= 1e-9 * np.abs(exact).max()


def test_objective_gradient_against_central_differences(linear):
    problem, pose = linear
    G, W = response_matrix(pose, problem.basis), weights(pose, "tip")
    rng = np.random.default_rng(7)
    c, d, v = rng.normal(size=G.shape[1]), 1e-4 * rng.normal(size=G.shape[0]), rng.normal(size=G.shape[1])
    J = lambda c: (G @ c + d) @ W @ (G @ c + d)
    gradient = 2.0 * G.T @ W @ (G @ c + d)
    step = 1e-4
    fd = (J(c + step * v) - J(c - step * v)) / (2 * step)  # J is quadratic: exact up to round-off
    assert gradient @ v == pytest.approx(fd, rel=1e-8)


@pytest.mark.slow
def test_linear_sensitivity_against_the_nonlinear_simulation(tuned, linear):
    """G's directional derivative of δz(T) against central differences of the full simulation."""
    problem, pose = linear
    G = response_matrix(pose, problem.basis)
    beam = _Beam(tuned, pose, G, weights(pose, "tip"), 1.0, None)
    c = problem.coefficients(np.zeros(problem.size))
    v = problem.null @ np.random.default_rng(8).normal(size=problem.size)
    v *= 0.3 * np.abs(c).max() / np.abs(v).max()
    step = 1e-3
    plus, minus = (_Evaluation(problem, beam, c + s * v).delta for s in (step, -step))
    fd = (plus - minus) / (2 * step)
    assert np.linalg.norm(G @ v - fd) <= 0.05 * np.linalg.norm(fd)


@pytest.mark.slow
def test_planar_stop_at_the_tuned_duration(tuned):
    plan = plan_stop(tuned, TUNED, limits=Limits(acceleration=[2.5, 2.5, 5.0], jerk=150.0))
    braking = tuned.residual(tuned.simulate()).tip_range  # 0.2464 mm
    assert plan.tip_range <= braking / 100.0
    check = plan.scenario.residual(plan.scenario.simulate(**VERIFY)).tip_range  # the plan simulated afresh
    assert check == pytest.approx(plan.tip_range, rel=1e-9)
    rows = controller_samples(plan, 1000.0)
    assert (np.abs(rows["qdd"]).max(axis=0) <= np.array([2.5, 2.5, 5.0]) * (1 + 1e-9)).all()
    jerk = np.diff(rows["qdd"], axis=0) / np.diff(rows["t"])[:, None]
    assert np.abs(jerk).max() <= 150.0 * (1 + 1e-6)
    assert rows["qd"][-1] == pytest.approx(np.zeros(3), abs=1e-12)


@pytest.mark.slow
def test_a_position_limit_holds_everywhere(tuned):
    """With the end pose free, an upper position bound at 90 % of each joint's free stop's travel: the bounded
    plan keeps it at 1 kHz (through the position's B-spline coefficients: measured 4.6-19 mrad inside it), where
    the free plan passes it."""
    T = 0.6
    free = controller_samples(plan_stop(tuned, T, final="free"), 1000.0)
    start = free["q"][free["t"] >= tuned.t_brake][0]
    upper = start + 0.9 * (free["q"][-1] - start)
    limits = Limits(position=np.stack([start - 1.0, upper], axis=1))
    bounded = controller_samples(plan_stop(tuned, T, final="free", limits=limits), 1000.0)
    assert (free["q"].max(axis=0) > upper).all()
    assert (bounded["q"].max(axis=0) <= upper).all()


def test_bad_requests(tuned):
    with pytest.raises(ModelError, match="no braking drive"):
        plan_stop(dataclasses.replace(tuned, drives={j: Locked(0.0) for j in tuned.drives}), TUNED)
    with pytest.raises(ModelError, match="objective"):
        plan_stop(tuned, TUNED, objective="speed")
    with pytest.raises(ModelError, match="duration"):
        plan_stop(tuned, 2.5)
    with pytest.raises(ModelError, match="acceleration"):
        plan_stop(tuned, TUNED, limits=Limits(acceleration=[1.0, 2.0]))


@pytest.mark.slow
def test_cli_plan_writes_a_model_file_that_simulates_to_the_plan(tmp_path, capsys):
    out = tmp_path / "plan.toml"
    limits = tmp_path / "limits.toml"
    limits.write_text("acceleration = { joint1 = 2.5, joint2 = 2.5, joint3 = 5.0 }\njerk = 150.0\n")
    assert main(["plan", "planar", "--duration", str(TUNED), "--limits", str(limits), "--out", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["residual_tip_range_mm"] <= summary["same_duration_reference_residual_tip_range_mm"] / 100.0
    written = load_scenario(out)  # the model file carries the tolerance the plan was verified at
    assert written.solver["step_tol"] == VERIFY["step_tol"]
    check = written.residual(written.simulate(), joints=()).tip_range
    assert check * 1e3 == pytest.approx(summary["residual_tip_range_mm"], rel=1e-9)
    table = tmp_path / "plan.csv"
    assert main(["plan", "planar", "--duration", str(TUNED), "--out", str(table), "--rate", "500"]) == 0
    rows = np.loadtxt(table, delimiter=",", skiprows=1)
    header = table.read_text().splitlines()[0].split(",")
    assert header[:4] == ["t", "q_joint1", "q_joint2", "q_joint3"] and len(header) == 10
    assert rows[-1, 0] == pytest.approx(summary["t_stop"]) and np.diff(rows[:-1, 0]) == pytest.approx(2e-3)
    assert rows[-1, 4:7] == pytest.approx(np.zeros(3), abs=1e-12)  # at rest at the end


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--target", "0.01"], "--target needs --min-time"),
        (["--robust", "60"], "--robust must be"),
        (["--damping-range", "0", "1"], "--damping-range needs --robust"),
        (["--out", "plan.npz"], "expected a .toml, .csv or .log.csv"),
    ],
)
def test_cli_plan_bad_input(argv, message, capsys):
    assert_one_line_error(["plan", "planar", *argv], message, capsys)


def test_cli_plan_bad_limits_file(tmp_path, capsys):
    path = tmp_path / "limits.toml"
    path.write_text("accel = 2.0\n")
    assert_one_line_error(["plan", "planar", "--limits", str(path)], "unknown key 'accel'", capsys)
    path.write_text("jerk = { joint9 = 2.0 }\n")
    assert_one_line_error(["plan", "planar", "--limits", str(path)], "'joint9' is not a joint of the model", capsys)


@pytest.mark.slow
def test_tip_measure_is_the_simulated_tails_mean_square(tuned, linear):
    """δz(T)ᵀ W δz(T) against the mean square of the simulated tip's vertical deviation from its
    equilibrium over the window (the simulation's own tail, sampled every 15 µs): the map from the
    stop's end state to the measure is exact (measured 3e-7: the tip's second-order kinematics)."""
    problem, pose = linear
    beam = _Beam(tuned, pose, response_matrix(pose, problem.basis), weights(pose, "tip"), 1.0, None)
    evaluation = _Evaluation(problem, beam, problem.particular)
    case, result = evaluation.case, evaluation.result
    t = np.linspace(*case.window, 100_001)
    q_eq = result.state([case.t_end])[0][0]
    q_eq[result.free] = pose.z_eq[: result.free.size]
    y = result.frame_positions("tip", t)[:, case.vertical] - frame_position(case.model, q_eq, "tip")[case.vertical]
    mean_square = (np.sum(y**2) - 0.5 * (y[0] ** 2 + y[-1] ** 2)) / (t.size - 1)  # trapezoidal rule
    assert mean_square == pytest.approx(evaluation.measure, rel=1e-6)


@pytest.mark.slow
def test_cli_plan_to_a_pose_on_the_panda_strip(tmp_path, capsys):
    """Rest-to-rest motion of two held Panda joints in 0.5 s: the written model file (its first-mode
    damping ratio fixed as the loss time the plan used) simulates to the plan's residual, the joints
    end at their targets, and the minimum-jerk motion of the same length leaves ≥ 100× more."""
    out = tmp_path / "motion.toml"
    argv = ["plan", "panda-strip", "--to", "panda_joint4=-1.8944", "panda_joint2=-0.4236", "--duration", "0.5"]
    assert main([*argv, "--out", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["task"] == "motion" and summary["t_stop"] == pytest.approx(0.5)
    assert summary["residual_tip_range_mm"] <= summary["same_duration_reference_residual_tip_range_mm"] / 100.0
    log = tmp_path / "motion.log.csv"
    assert main([*argv, "--out", str(log)]) == 0
    capsys.readouterr()
    record = read_robot_log(log)  # rfemb replay's reader: the seven Panda joints, the clamp left out
    assert record.joints == 7 and record.t[-1] >= 0.5 + 5.1
    moved = load_scenario(out)
    robot = [moved.model.names.index(f"panda_joint{i}") for i in range(1, 8)]
    expected = np.stack([moved.drives[j](record.t)[0] * np.ones_like(record.t) for j in robot], axis=1)
    assert np.abs(record.q_d - expected).max() <= 1e-12
    check = moved.residual(moved.simulate(**VERIFY), joints=()).tip_range
    assert check * 1e3 == pytest.approx(summary["residual_tip_range_mm"], rel=1e-9)
    for name, end in (("panda_joint4", -1.8944), ("panda_joint2", -0.4236)):
        assert moved.drives[moved.model.names.index(name)](1.0) == pytest.approx((end, 0.0, 0.0), abs=1e-12)


def test_cli_plan_to_bad_input(capsys):
    assert_one_line_error(["plan", "panda-strip", "--to", "panda_joint4=-1.9"], "--to needs --duration", capsys)
    assert_one_line_error(
        ["plan", "panda-strip", "--to", "joint9=1", "--duration", "0.5"], "--to: expected JOINT=VALUE", capsys
    )
