"""simulate's wall-time and evaluation budgets: finite by default, from the model file and
`--max-wall`, and a used-up budget is a SimulationError naming t and the state."""

from __future__ import annotations

import time

import numpy as np
import pytest

from conftest import assert_one_line_error
from rfemb._errors import ModelFileError, SimulationError
from rfemb.cli import main
from rfemb.integrate import simulate
from rfemb.integrate._simulate import MAX_EVALUATIONS, MAX_WALL, warm_up_model
from rfemb.io import load_scenario
from rfemb.model import Braking


def pendulum_beam():
    """A braked joint carrying a one-section beam (the model simulate's warm-up uses): (model, drives)."""
    return warm_up_model(), {0: Braking(1.0, 0.05, 0.05)}


def test_the_default_budget_is_finite():
    assert 0 < MAX_WALL < np.inf and 0 < MAX_EVALUATIONS < np.inf


@pytest.mark.parametrize("method, most", [("RK45", 20), ("modal", 1)])
def test_an_evaluation_budget_stops_with_t_and_state(method, most):
    """SciPy's methods are charged every evaluation, the modal ones each piece's (here the first)."""
    model, drives = pendulum_beam()
    with pytest.raises(SimulationError, match="evaluation budget used up") as info:
        simulate(model, drives, 0.5, method=method, max_evaluations=most)
    err = info.value
    assert 0.0 < err.t <= 0.5 and err.q.shape == (model.n,) and np.isfinite(err.q).all()
    assert " at t = " in str(err) and "q = [" in str(err)


def test_the_default_budget_suffices():
    model, drives = pendulum_beam()
    assert simulate(model, drives, 0.5).t[-1] == 0.5


def test_a_wall_time_budget_stops_a_creeping_integration():
    """RK45 at rtol 1e-13 on the stiff beam creeps (minutes); a 0.5 s budget stops it in about that."""
    model, drives = pendulum_beam()
    started = time.perf_counter()
    with pytest.raises(SimulationError, match=r"wall-time budget used up \(max_wall = 0.5 s\)") as info:
        simulate(model, drives, 10.0, method="RK45", rtol=1e-13, atol=1e-14, max_wall=0.5)
    assert time.perf_counter() - started < 5.0  # the budget plus one step and the error's state
    assert 0.0 <= info.value.t < 10.0


def test_budgets_from_the_model_file_and_the_command_line(tmp_path, capsys):
    scenario = load_scenario("planar", {"simulation.max_wall": "1200 s", "simulation.max_evaluations": 7})
    assert scenario.solver["max_wall"] == 1200.0 and scenario.solver["max_evaluations"] == 7
    with pytest.raises(SimulationError, match="evaluation budget used up"):
        scenario.simulate(method="RK45")
    for key, value, text in (
        ("simulation.max_wall", 0, "expected a number > 0"),
        ("simulation.max_evaluations", 0, "≥ 1"),
        ("simulation.max_evaluations", 1.5, "expected an integer"),
    ):
        with pytest.raises(ModelFileError, match=text):
            load_scenario("planar", {key: value})
    assert_one_line_error(["simulate", "planar", "--max-wall", "0"], "--max-wall must be > 0", capsys)
    argv = ["simulate", "planar", "--method", "RK45", "--rtol", "1e-13", "--max-wall", "0.2"]
    assert main(argv) == 1
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("rfemb: simulation failed: wall-time budget used up"), lines
