"""Exact gradients through the planner's simulation (`rfemb.integrate._sensitivity`, `rfemb.analysis._plan_gradient`).

* The complex step of the compiled free dynamics (`motion_free_accelerations` on complex arrays) against
  central differences of the float kernel, along random directions of every input: ≤ 1e-7 relative (the
  differences' own error at a 1e-5 step, truncation ~1e-10 and round-off ~1e-11, sets the bound; the
  complex step itself is exact to round-off).
* The drive directions (∂table/∂c) against central differences of the drive tables (linear in c, so
  the differences are exact but for round-off): ≤ 1e-12 of the table's size.
* The sensitivity of δz(T) against central differences of the full GRID simulation, random directions, on
  the planar stop and a panda-strip point-to-point motion: ≤ 1e-6 relative at two steps a decade apart (a
  plateau: measured 4e-11 to 2e-9 from 1e-3 to 1e-2; the truncation error grows as the step², round-off as
  1/step, and 1e-6 leaves room for both on a loaded machine's unchanged arithmetic).
* The objective's gradient 2 J_yᵀ W δz against central differences of the simulated measure.
* The planner: a linear model that mispredicts hands over to the exact Jacobian, whose first step lands
  near the optimum (the planar stop: the measure 1.5e7 times lower after one step, against 6.4e4 with G).
"""

from __future__ import annotations

import numpy as np
import pytest

from rfemb._errors import ModelError
from rfemb.analysis import Limits, plan_stop
from rfemb.analysis._plan import GRID, _Beam, _default_intervals, _iterate, _Problem, _simulate
from rfemb.analysis._plan_gradient import drive_directions, end_state_jacobian
from rfemb.analysis._plan_linear import final_pose, response_matrix, weights
from rfemb.dynamics import initial_equilibrium
from rfemb.integrate import _remainder
from rfemb.integrate._errors import ModalUnsupported
from rfemb.integrate._free_dynamics import (
    drive_table,
    free_problem,
    make_stage_workspace,
    motion_free_accelerations,
)
from rfemb.integrate._sensitivity import state_sensitivity
from rfemb.io import load_scenario, shipped_models
from rfemb.paper import planar

TUNED = 0.4767  # s, the planar stop's duration (docs/planning.md)


@pytest.fixture(scope="module")
def stop():
    scenario = planar(braking_time=TUNED)
    return scenario, _Problem(scenario, TUNED, _default_intervals(scenario, TUNED), "fixed")


@pytest.fixture(scope="module")
def motion():
    scenario = load_scenario(shipped_models()["panda-strip"])
    names = scenario.model.names
    target = {names.index("panda_joint4"): -1.8944, names.index("panda_joint2"): -0.4236}
    return scenario, _Problem(scenario, 0.5, _default_intervals(scenario, 0.5), "fixed", target)


def _accelerations(problem, qf, vf, motion):
    ws = make_stage_workspace(problem, qf.dtype)
    ws.motion[:] = motion
    out = np.empty(qf.size, dtype=qf.dtype)
    motion_free_accelerations(problem, qf, vf, out, ws)
    return out


@pytest.mark.slow
@pytest.mark.parametrize("which", ["stop", "motion"])
def test_complex_step_against_central_differences_of_the_float_kernel(which, request):
    scenario, _ = request.getfixturevalue(which)
    problem = free_problem(scenario.system)
    nf, nd = problem.free.size, problem.driven.size
    rng = np.random.default_rng(4)
    q = initial_equilibrium(scenario.system, 0.0)
    x = (
        q + 0.05 * rng.normal(size=nf),
        rng.normal(size=nf),
        scenario.system.driven_motion(0.0) + rng.normal(size=(3, nd)),
    )
    for _ in range(3):
        d = (rng.normal(size=nf), rng.normal(size=nf), rng.normal(size=(3, nd)))
        h = 1e-30
        exact = _accelerations(problem, *(a + 1j * h * b for a, b in zip(x, d))).imag / h
        eps = 1e-5
        plus, minus = (_accelerations(problem, *(a + s * eps * b for a, b in zip(x, d))) for s in (1, -1))
        fd = (plus - minus) / (2 * eps)
        assert np.linalg.norm(exact - fd) <= 1e-7 * np.linalg.norm(fd)


def test_drive_directions_are_the_tables_derivatives(stop):
    scenario, problem = stop
    c = problem.coefficients(np.zeros(problem.size))
    system = problem.scenario_of(c, scenario).system
    dirs = drive_directions(problem, system, problem.null)
    for j in (0, problem.size // 2, problem.size - 1):
        u = problem.null[:, j]
        plus, minus = (drive_table(problem.scenario_of(c + s * u, scenario).system.drives) for s in (1, -1))
        fd = (plus - minus) / 2
        assert np.abs(fd[..., 1:] - dirs[j][..., 1:]).max() <= 1e-12 * np.abs(plus).max()


def _end_state(problem, scenario, y):
    case = problem.scenario_of(problem.coefficients(y), scenario)
    return _simulate(case, False).free_state([case.t_stop])[0]


@pytest.mark.slow
@pytest.mark.parametrize("which", ["stop", "motion"])
def test_sensitivity_against_central_differences_of_the_simulation(which, request):
    scenario, problem = request.getfixturevalue(which)
    y = np.random.default_rng(1).normal(size=problem.size) * 0.1
    case = problem.scenario_of(problem.coefficients(y), scenario)
    result = _simulate(case, False)
    J = end_state_jacobian(problem, case, result) @ problem.null  # ∂δz/∂y
    rng = np.random.default_rng(5)
    for _ in range(2):
        v = rng.normal(size=problem.size)
        for step in (1e-2, 1e-3):
            fd = (_end_state(problem, scenario, y + step * v) - _end_state(problem, scenario, y - step * v)) / (
                2 * step
            )
            # the issue asks for 1e-6; measured 4.6e-11 to 4.5e-9 (docs/planning.md), so 2e-8 (4x margin)
            assert np.linalg.norm(J @ v - fd) <= 2e-8 * np.linalg.norm(fd)


@pytest.mark.slow
def test_objective_gradient_against_central_differences(stop):
    scenario, problem = stop
    y = np.random.default_rng(2).normal(size=problem.size) * 0.1
    case = problem.scenario_of(problem.coefficients(y), scenario)
    pose = final_pose(problem.scenario_of(problem.particular, scenario))
    W = weights(pose, "tip")

    def measure(y_):
        d = _end_state(problem, scenario, y_) - pose.z_eq
        return d @ W @ d

    result = _simulate(case, False)
    delta = result.free_state([case.t_stop])[0] - pose.z_eq
    gradient = 2.0 * (end_state_jacobian(problem, case, result) @ problem.null).T @ (W @ delta)  # ∇ δzᵀWδz
    v = np.random.default_rng(6).normal(size=problem.size)
    step = 1e-3
    fd = (measure(y + step * v) - measure(y - step * v)) / (2 * step)
    assert gradient @ v == pytest.approx(fd, rel=1e-6)


@pytest.mark.slow
def test_jacobian_columns_and_parameter_directions_agree(stop):
    """The two ways of taking ∂q''_f (one complex step per parameter, or the Jacobian's columns times the inputs)
    give the same sensitivity to round-off (measured 7e-13)."""
    scenario, problem = stop
    case = problem.scenario_of(problem.particular, scenario)
    result = _simulate(case, False)
    dirs = drive_directions(problem, case.system, problem.null)
    by = {m: state_sensitivity(result, dirs, case.t_stop, method=m) for m in ("directions", "columns")}
    assert np.abs(by["directions"] - by["columns"]).max() <= 1e-11 * np.abs(by["directions"]).max()


def test_sensitivity_refuses_what_it_cannot_differentiate(motion, monkeypatch):
    scenario, problem = motion
    case = problem.scenario_of(problem.particular, scenario)
    dirs = drive_directions(problem, case.system, problem.null[:, :2])
    with pytest.raises(ModelError, match="piece boundary"):
        state_sensitivity(_simulate(case, False), dirs, 0.123456)
    with pytest.raises(ModelError, match="shape"):
        state_sensitivity(_simulate(case, False), dirs[:, :1], case.t_stop)
    with pytest.raises(ModelError, match="method"):
        state_sensitivity(_simulate(case, False), dirs, case.t_stop, method="adjoint")
    radau = case.simulate(method="modal-radau")
    with pytest.raises(ModalUnsupported, match="not a modal ETDRK4 piece"):
        state_sensitivity(radau, dirs, case.t_stop)
    assert GRID["step_tol"] >= 1e300  # the sensitivity assumes steps that do not move with c
    monkeypatch.setattr(_remainder, "REUSE_MASS_CHANGE", 0.0)  # a new eigenbasis at every piece
    with pytest.raises(ModalUnsupported, match="decomposed anew"):
        state_sensitivity(_simulate(case, False), dirs, case.t_stop)


@pytest.mark.slow
def test_a_mispredicting_linear_model_hands_over_to_the_exact_jacobian(stop):
    """With G of the wrong sign every step of the linear model raises the measure: the first is refused, the exact
    Jacobian of the accepted (first) plan takes over, and its first step lowers the measure by > 1e5."""
    scenario, problem = stop
    nominal = problem.scenario_of(problem.particular, scenario)
    pose = final_pose(nominal)
    G = response_matrix(pose, problem.basis)[:, problem.columns(nominal.system.driven)]
    beam = _Beam(scenario, pose, -G, weights(pose, "tip"), 1.0, None)
    _, _, history, runs = _iterate(problem, [beam], Limits(), 8, 1e-2, "on-refusal")
    assert history[1] <= 1e-5 * history[0]
    assert runs <= 6


@pytest.mark.slow
def test_the_exact_jacobians_first_step_lands_near_the_optimum(stop):
    """The planar stop without limits: one step of the exact Jacobian lowers the measure by > 1e6 (measured 1.5e7),
    the linear model's first step by 6.4e4."""
    scenario, _ = stop
    exact = plan_stop(scenario, TUNED, jacobian="exact").history
    linear = plan_stop(scenario, TUNED, jacobian="linear").history
    assert exact[1] <= 1e-6 * exact[0] and linear[1] > 1e-6 * linear[0]
    assert exact[-1] == pytest.approx(linear[-1], rel=0.05)
