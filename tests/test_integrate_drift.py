"""The near-copies of the partitioned dynamics stay equal: Python path vs compiled path.

* ``PartitionedSystem.accelerations`` (NumPy, what SciPy's integrators call) and
  ``rfemb.integrate._free_dynamics.free_accelerations`` (compiled, what the modal
  integrators call) give the same q, q' and q''_f.
* ``SimulationResult._samples_python`` (any drive) and ``SimulationResult._samples_compiled``
  (polynomial drives, the articulated-body pass and its inverse dynamics) give the same q, q', q'',
  Q = M q'' + F and Eq. 5 joint loads.

On random states (q_f ~ 1e-2 rad, q'_f ~ 1 rad/s) at random times of the planar and spatial
scenarios and of random trees (revolute and prismatic joints, three of them driven by
Braking and Locked drives). Error measure: ``max|got - ref| / max|ref|`` per array.

q and q' are copied and the drives evaluated by the same operations: equal bit for bit.
The rest agrees to round-off: both paths take M and F from the same compiled kernel (the
loads: the Python path from the NumPy reference tables), then solve with M_ff by
different backward-stable methods (LU, Cholesky), whose forward difference is bounded by
cond(M_ff)·ε ≈ 1e-11 for the scenarios (cond 6.3e4 planar, 2.6e4 spatial) and carries
into Q and the loads through the mass matrix and the lever arms. Measured worst over 600
random samples with the Cholesky solve: 2.4e-13 (q''), 8.6e-13 (Q), 8.2e-13 (force), 2.3e-12
(torque at the planar gripper); the samples' articulated-body pass (a third method, no M_ff
formed) reaches 6.4e-12 (a spatial joint's torque), hence SCENARIO_RTOL = 2e-11, twice the
bound; the random trees are well conditioned (cond ≤ 110) and
agree to 2.6e-15, hence TREE_RTOL. A real drift, a term changed in one copy, is caught
far above either (`test_the_comparison_sees_a_small_drift`).
"""

from __future__ import annotations

import numpy as np
import pytest

from conftest import random_tree  # tests/ is on sys.path under pytest
from rfemb.dynamics import PartitionedSystem
from rfemb.integrate import SimulationResult, Status
from rfemb.integrate._free_dynamics import (
    empty_samples,
    free_accelerations,
    free_problem,
    make_stage_workspace,
    sample_partitioned,
)
from rfemb.model import Braking, Locked

SCENARIO_RTOL = 2e-11
TREE_RTOL = 1e-13
SAMPLES = 60


def rel(got, ref) -> float:
    """max |got - ref| / max |ref| (an identically zero reference is judged absolutely)."""
    got, ref = np.asarray(got, dtype=float), np.asarray(ref, dtype=float)
    scale = np.abs(ref).max()
    return float(np.abs(got - ref).max() / (scale if scale > 0.0 else 1.0))


def _tree_case(seed: int):
    """(system, load joints, t_end, tolerance) of a random 9-joint tree with 3 driven joints."""
    model = random_tree(np.random.default_rng(seed), 9)
    drives = {0: Braking(0.8, 0.3, 0.2, 0.1), 3: Locked(0.2), 5: Braking(-1.1, 0.1, 0.4)}
    return PartitionedSystem(model, drives), (0, 4, 8), 1.0, TREE_RTOL


def _scenario_case(scenario):
    system = PartitionedSystem(scenario.model, scenario.drives)
    return system, (0, scenario.gripper_joint, scenario.model.n - 1), scenario.t_end, SCENARIO_RTOL


@pytest.fixture(params=["planar", "spatial", "tree0", "tree1", "tree2"])
def case(request, planar_scenario, spatial_scenario):
    if request.param == "planar":
        return _scenario_case(planar_scenario)
    if request.param == "spatial":
        return _scenario_case(spatial_scenario)
    return _tree_case(int(request.param[4:]))


def _random_states(system, t_end: float, seed: int = 3):
    """Times (N,) s across every drive phase and free states (N, 2nf)."""
    rng = np.random.default_rng(seed)
    nf = system.free.size
    t = np.sort(rng.uniform(0.0, t_end, SAMPLES))
    return t, np.hstack([rng.normal(size=(t.size, nf)) * 1e-2, rng.normal(size=(t.size, nf))])


def _result(system, loads_at) -> SimulationResult:
    """A result around `system` for its sampling methods (no dense solution is needed)."""
    return SimulationResult(
        system=system,
        segments=((0.0, 1.0),),
        dense=(),
        status=Status.SUCCESS,
        nfev=0,
        njev=0,
        nlu=0,
        n_steps=0,
        method="modal",
        rtol=None,
        atol=None,
        max_step=1.0,
        sample_dt=1.0,
        loads_at=tuple(loads_at),
    )


def test_accelerations_equal_compiled_free_accelerations(case):
    system, _, t_end, tol = case
    nf = system.free.size
    problem = free_problem(system)
    ws = make_stage_workspace(problem)
    acc = np.empty(nf)
    t, y = _random_states(system, t_end)
    for ti, yi in zip(t, y):
        free_accelerations(problem, ti, ti, yi[:nf], yi[nf:], acc, ws)
        q, qd, qdd, _ = system.accelerations(ti, yi[:nf], yi[nf:], ti)
        np.testing.assert_array_equal(ws.state[0], q)
        np.testing.assert_array_equal(ws.state[1], qd)
        assert rel(acc, qdd[system.free]) <= tol, f"t = {ti}: q''_f differs by {rel(acc, qdd[system.free]):.3g}"


def test_python_samples_equal_compiled_samples(case):
    system, loads_at, t_end, tol = case
    t, y = _random_states(system, t_end, seed=5)
    result = _result(system, loads_at)
    python, python_loads = result._samples_python(t, t, y)
    compiled, compiled_loads = result._samples_compiled(t, t, y)
    assert python.keys() == compiled.keys() == {"q", "qd", "qdd", "Q"}
    np.testing.assert_array_equal(compiled["q"], python["q"])
    np.testing.assert_array_equal(compiled["qd"], python["qd"])
    for key in ("qdd", "Q"):
        assert rel(compiled[key], python[key]) <= tol, f"{key}: {rel(compiled[key], python[key]):.3g}"
    assert python_loads.keys() == compiled_loads.keys() == set(loads_at)
    for j in loads_at:
        for what, got, ref in zip(("force", "torque"), compiled_loads[j], python_loads[j]):
            assert rel(got, ref) <= tol, f"joint {j} {what}: {rel(got, ref):.3g}"


def test_the_comparison_sees_a_small_drift(planar_scenario):
    """Non-vacuous: one copy with its damping off by 1e-6 relative differs far beyond SCENARIO_RTOL."""
    system, loads_at, t_end, _ = _scenario_case(planar_scenario)
    t, y = _random_states(system, t_end, seed=5)
    python, _ = _result(system, loads_at)._samples_python(t, t, y)
    problem = free_problem(system)
    drifted = problem._replace(damping=problem.damping * (1.0 + 1e-6))
    out = empty_samples(t.size, system.model.n, len(loads_at))
    sample_partitioned(drifted, t, t, y, np.array(loads_at, dtype=np.int64), out)
    assert rel(out.qdd, python["qdd"]) > 100 * SCENARIO_RTOL
