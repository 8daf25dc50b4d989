"""The numbers and figures of docs/planning.md (planar scenario, c = 1).

Usage: python examples/planning.py OUT_DIR   (writes planning.png, planning_gradient.png and
planning.json there, and prints the planned stops at 0.955 s; the stop advisor's table is
examples/advisor.py's). Every residual is simulated at the planner's verification tolerance
(rfemb.analysis._plan.VERIFY).
"""

import json
import sys
import time

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from rfemb.analysis import (
    Limits,
    min_time_stop,
    peak_driving_torques,
    perturbed_scenario,
    plan_stop,
    shaped_scenario,
)
from rfemb.analysis._plan import VERIFY, _Beam, _Evaluation, _Problem
from rfemb.analysis._plan_linear import final_pose, response_matrix, weights
from rfemb.integrate import warm_up
from rfemb.paper import planar

out = sys.argv[1]
warm_up()
T = 0.4767
sc = planar(braking_time=T)
w = np.array([d.speed for d in sc.drives.values()])
zvd_peak = w * 3.954 / (np.pi / 2)
LIMITS = Limits(acceleration=zvd_peak.tolist(), jerk=150.0)


def resid(case):
    return case.residual(case.simulate(**VERIFY), joints=()).tip_range


def row(name, case, duration):
    r = case.simulate(**VERIFY)
    nom = case.residual(r, joints=()).tip_range
    soft = resid(perturbed_scenario(case, 0.9))
    stiff = resid(perturbed_scenario(case, 1.1))
    t = np.linspace(case.t_brake, case.t_stop, 2001)
    qdd = np.array([[case.drives[j](ti)[2] for ti in t] for j in sorted(case.drives)])
    return dict(
        stop=name,
        duration=duration,
        nominal_mm=nom * 1e3,
        soft_mm=soft * 1e3,
        stiff_mm=stiff * 1e3,
        worst_mm=max(nom, soft, stiff) * 1e3,
        peak_decel_j3=float(np.abs(qdd[2]).max()),
        peak_torque_j1=float(peak_driving_torques(r)[0][0]),
    )


rows = []
cases = {}
for name, profile in (("constant (tuned)", "constant"), ("S-curve", "s-curve"), ("ZV", "zv"), ("ZVD", "zvd")):
    cases[name] = shaped_scenario(sc, profile, T) if profile != "constant" else sc
t0 = time.perf_counter()
nominal = plan_stop(sc, T, limits=LIMITS)
t_nom = time.perf_counter() - t0
t0 = time.perf_counter()
robust = plan_stop(sc, T, limits=LIMITS, stiffness_pct=10, intervals=20)
t_rob = time.perf_counter() - t0
cases["optimal"] = nominal.scenario
cases["optimal robust ±10 %"] = robust.scenario
for name, case in cases.items():
    rows.append(row(name, case, T))
best = {"constant": 0.47669, "s-curve": 0.955, "zv": 0.95912, "zvd": 0.95465}
rows_best = []
for name, profile in (("constant (tuned)", "constant"), ("S-curve", "s-curve"), ("ZV", "zv"), ("ZVD", "zvd")):
    b = best[profile]
    case = sc.with_braking(b) if profile == "constant" else shaped_scenario(sc, profile, b)
    rows_best.append(row(name, case, b))
untuned = resid(planar(braking_time=0.509))
t0 = time.perf_counter()
fast = min_time_stop(sc, 0.05 * untuned, bounds=(0.1, T), limits=LIMITS, xtol=2e-3)
t_min = time.perf_counter() - t0
rows_best.append(row("optimal, minimum time", fast.scenario, fast.duration))
t0 = time.perf_counter()
fast_r = min_time_stop(sc, 0.05 * untuned, bounds=(0.1, T), limits=LIMITS, xtol=2e-3, stiffness_pct=10, intervals=20)
t_minr = time.perf_counter() - t0
rows_best.append(row("optimal robust ±10 %, minimum time", fast_r.scenario, fast_r.duration))

# residual vs stiffness
scales = np.linspace(0.85, 1.15, 25)
curves = {name: [resid(perturbed_scenario(case, s)) * 1e3 for s in scales] for name, case in cases.items()}
fig, ax = plt.subplots(1, 2, figsize=(11, 4))
for name, v in curves.items():
    ax[0].semilogy(scales, np.maximum(v, 1e-7), label=name)
ax[0].axvspan(0.9, 1.1, color="0.9")
ax[0].set_xlabel("true SDE stiffness / design")
ax[0].set_ylabel("residual tip range, mm")
ax[0].legend(fontsize=7)
ax[0].set_title(f"stops of {T} s, planar scenario")
t = np.linspace(0, T, 1000)
for name, case in cases.items():
    ax[1].plot(t, [case.drives[2](case.t_brake + ti)[2] for ti in t], label=name)
ax[1].set_xlabel("time into the stop, s")
ax[1].set_ylabel("joint 3 acceleration, rad/s²")
ax[1].legend(fontsize=7)
fig.tight_layout()
fig.savefig(f"{out}/planning.png", dpi=120)

# gradient check: G v against central differences of simulate, several steps
problem = _Problem(sc, T, nominal.intervals, "fixed")
pose = final_pose(problem.scenario_of(problem.particular, sc))
G = response_matrix(pose, problem.basis)
beam = _Beam(sc, pose, G, weights(pose, "tip"), 1.0, None)
c = nominal.coefficients.ravel()
rng = np.random.default_rng(1)
checks = []
for trial in range(3):
    v = problem.null @ rng.normal(size=problem.size)
    v *= 0.3 * np.abs(c).max() / np.abs(v).max()
    for step in (1e-1, 1e-2, 1e-3, 1e-4, 1e-5):
        plus, minus = (_Evaluation(problem, beam, c + s * v).delta for s in (step, -step))
        fd = (plus - minus) / (2 * step)
        checks.append(dict(trial=trial, step=step, rel=float(np.linalg.norm(G @ v - fd) / np.linalg.norm(fd))))
# quadratic (linear model) check
W = beam.W
d = rng.normal(size=G.shape[0]) * 1e-4
J = lambda c: (G @ c + d) @ W @ (G @ c + d)
v = rng.normal(size=c.size)
fdj = (J(c + 1e-3 * v) - J(c - 1e-3 * v)) / 2e-3
lin_rel = abs(2 * (G.T @ W @ (G @ c + d)) @ v - fdj) / abs(fdj)
# costs
t0 = time.perf_counter()
[response_matrix(pose, problem.basis) for _ in range(20)]
t_G = (time.perf_counter() - t0) / 20
t0 = time.perf_counter()
[_Evaluation(problem, beam, c) for _ in range(5)]
t_sim = (time.perf_counter() - t0) / 5
fig, ax = plt.subplots(figsize=(5, 3.5))
for trial in range(3):
    sel = [k for k in checks if k["trial"] == trial]
    ax.loglog([k["step"] for k in sel], [k["rel"] for k in sel], "o-", label=f"direction {trial + 1}")
ax.set_xlabel("finite-difference step (× direction)")
ax.set_ylabel("|G v − FD| / |FD|")
ax.set_title("linear sensitivity vs nonlinear simulate")
ax.legend(fontsize=7)
fig.tight_layout()
fig.savefig(f"{out}/planning_gradient.png", dpi=120)
result = dict(
    rows=rows,
    rows_best=rows_best,
    untuned_mm=untuned * 1e3,
    nominal_plan_s=t_nom,
    robust_plan_s=t_rob,
    min_time_s=t_min,
    min_time_robust_s=t_minr,
    nominal_sims=nominal.n_simulations,
    robust_sims=robust.n_simulations,
    nominal_history=list(nominal.history),
    robust_history=list(robust.history),
    checks=checks,
    linear_rel=lin_rel,
    t_G=t_G,
    t_sim=t_sim,
    fast_duration=fast.duration,
    fast_r_duration=fast_r.duration,
    nominal_peaks={k: v.tolist() for k, v in nominal.peaks.items()},
    robust_peaks={k: v.tolist() for k, v in robust.peaks.items()},
    limits=dict(acceleration=zvd_peak.tolist(), jerk=150.0),
    intervals=[nominal.intervals, robust.intervals],
)
with open(f"{out}/planning.json", "w") as fh:
    json.dump(result, fh, indent=1)
print(json.dumps(result, indent=1))

# the planned stops at the shapes' best duration, and without limits
L = LIMITS
out_rows = []
for T, kw in ((0.955, {}), (0.955, dict(stiffness_pct=10, intervals=30)), (0.4767, dict(limits=None))):
    kw = {"limits": L} | kw
    t0 = time.perf_counter()
    p = plan_stop(sc, T, **kw)
    dt = time.perf_counter() - t0
    case = p.scenario
    r = case.simulate(**VERIFY)
    out_rows.append(
        dict(
            T=T,
            kw=str({k: v for k, v in kw.items() if k != "limits"}),
            limited=kw["limits"] is not None,
            nominal_mm=p.tip_range * 1e3,
            soft_mm=resid(perturbed_scenario(case, 0.9)) * 1e3,
            stiff_mm=resid(perturbed_scenario(case, 1.1)) * 1e3,
            peak_decel_j3=float(p.peaks["acceleration"][2]),
            peak_torque_j1=float(peak_driving_torques(r)[0][0]),
            wall=dt,
            sims=p.n_simulations,
            L=p.intervals,
        )
    )
    print(out_rows[-1], flush=True)
