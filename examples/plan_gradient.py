"""The gradient numbers and figure of docs/planning.md: exact sensitivities through the planner's simulation.

Usage: OPENBLAS_NUM_THREADS=1 python examples/plan_gradient.py OUT_DIR   (writes plan_gradient.png and
plan_gradient.json there and prints the tables). For the planar stop at 0.4767 s and the panda-strip
point-to-point motion of docs/planning.md:

* the exact sensitivity J v of δz(T) (rfemb.analysis._plan_gradient) and the final-pose linear model's
  G v against central differences of the planner's simulation (GRID), three random directions, steps
  1e-1 to 1e-5;
* the cost of one exact Jacobian against one simulation (same run, medians of 5);
* the planner with the exact Jacobian of the first plan (plan_stop(..., jacobian="exact")) against
  the planner with the linear model's G ("linear"; the default "on-refusal" is G on these problems, where
  no step of G is refused): accepted measures, simulations, time.
"""

import json
import os
import sys
import time

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from rfemb.analysis import Limits, _plan, plan_stop
from rfemb.analysis._plan import _default_intervals, _Problem, _simulate
from rfemb.analysis._plan_gradient import drive_directions
from rfemb.analysis._plan_linear import final_pose, response_matrix, weights
from rfemb.integrate import state_sensitivity
from rfemb.io import load_scenario, shipped_models
from rfemb.paper import planar

out = sys.argv[1] if len(sys.argv) > 1 else "."
os.makedirs(out, exist_ok=True)
T = 0.4767
stop = planar(braking_time=T)
panda = load_scenario(shipped_models()["panda-strip"])
names = panda.model.names
target = {names.index("panda_joint4"): -1.8944, names.index("panda_joint2"): -0.4236}
tasks = {
    "planar stop, 0.4767 s": (stop, T, None),
    "panda-strip point to point, 0.5 s": (panda, 0.5, target),
}


def end_state(problem, scenario, y):
    case = problem.scenario_of(problem.coefficients(y), scenario)
    return _simulate(case, False).free_state([case.t_stop])[0]


def median(fn, repeats=5):
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return float(np.median(times))


checks, costs = {}, {}
for name, (scenario, duration, goal) in tasks.items():
    problem = _Problem(scenario, duration, _default_intervals(scenario, duration), "fixed", goal)
    y = np.zeros(problem.size)
    case = problem.scenario_of(problem.coefficients(y), scenario)
    result = _simulate(case, False)
    directions = drive_directions(problem, case.system, problem.null)
    J = state_sensitivity(result, directions, case.t_stop)  # ∂δz/∂y, also compiles
    G = response_matrix(final_pose(case), problem.basis)[:, problem.columns(case.system.driven)] @ problem.null
    rng = np.random.default_rng(1)
    rows = []
    for trial in range(3):
        v = rng.normal(size=problem.size)
        for step in (1e-1, 1e-2, 1e-3, 1e-4, 1e-5):
            fd = (end_state(problem, scenario, y + step * v) - end_state(problem, scenario, y - step * v)) / (2 * step)
            size = np.linalg.norm(fd)
            rows.append(
                dict(
                    trial=trial,
                    step=step,
                    exact=float(np.linalg.norm(J @ v - fd) / size),
                    linear=float(np.linalg.norm(G @ v - fd) / size),
                )
            )
    checks[name] = rows
    simulation = median(lambda: _simulate(case, False).free_state([case.t_stop]))
    pose = final_pose(case)
    beam = _plan._Beam(scenario, pose, G @ problem.null.T, weights(pose, "tip"), 1.0, None)
    evaluation = median(lambda: _plan._Evaluation(problem, beam, problem.coefficients(y)))  # with the residual
    gradient = median(lambda: state_sensitivity(_simulate(case, False), directions, case.t_stop)) - simulation
    costs[name] = dict(parameters=problem.size, simulation_s=simulation, evaluation_s=evaluation, gradient_s=gradient)
    print(
        f"{name}: {problem.size} parameters; one simulation {simulation * 1e3:.1f} ms (with the residual "
        f"{evaluation * 1e3:.1f} ms), one exact Jacobian {gradient * 1e3:.0f} ms = {gradient / simulation:.1f} "
        f"simulations (central differences: {2 * problem.size})"
    )
    for step in (1e-1, 1e-2, 1e-3, 1e-4, 1e-5):
        sel = [r for r in rows if r["step"] == step]
        print(
            f"  step {step:g}: exact "
            + ", ".join(f"{r['exact']:.1e}" for r in sel)
            + "; linear G "
            + ", ".join(f"{r['linear']:.2%}" for r in sel)
        )

limits = Limits(acceleration=[1.977, 1.977, 3.954], jerk=150.0)
plans = {
    "planar, no limits": (stop, T, {}),
    "planar, ZVD peaks and 150 rad/s³": (stop, T, dict(limits=limits)),
    "panda-strip point to point": (panda, 0.5, dict(target=target)),
    "planar robust ±10 % (L = 20)": (stop, T, dict(limits=limits, stiffness_pct=10, intervals=20)),
}
planner = {}
plan_stop(stop, T)  # warm
for name, (scenario, duration, options) in plans.items():
    for label in ("exact", "linear"):
        plan = plan_stop(scenario, duration, jacobian=label, **options)
        planner[f"{name}, {label}"] = dict(
            history=list(plan.history), simulations=plan.n_simulations, wall_s=plan.wall_time_s, tip_m=plan.tip_range
        )
        print(
            f"{name}, {label}: measures {' → '.join(f'{h:.3g}' for h in plan.history)}; "
            f"{plan.n_simulations} simulations, {plan.wall_time_s:.2f} s, residual {plan.tip_range * 1e3:.6g} mm"
        )

fig, axes = plt.subplots(1, 2, figsize=(9, 3.5), sharey=True)
for ax, (name, rows) in zip(axes, checks.items()):
    for trial in range(3):
        sel = [r for r in rows if r["trial"] == trial]
        steps = [r["step"] for r in sel]
        ax.loglog(steps, [r["exact"] for r in sel], "o-", color=f"C{trial}", label=f"exact J, direction {trial + 1}")
        ax.loglog(steps, [r["linear"] for r in sel], "x--", color=f"C{trial}", label=f"linear G, direction {trial + 1}")
    ax.set_title(name, fontsize=9)
    ax.set_xlabel("finite-difference step")
axes[0].set_ylabel("|J v − FD| / |FD|")
axes[1].legend(fontsize=6)
fig.tight_layout()
fig.savefig(f"{out}/plan_gradient.png", dpi=120)
with open(f"{out}/plan_gradient.json", "w") as f:
    json.dump(dict(checks=checks, costs=costs, planner=planner), f, indent=1)
