"""The stop advisor's table of docs/planning.md (planar scenario, Δt_b = 0.4767 s, c = 1).

Usage: OPENBLAS_NUM_THREADS=1 python examples/advisor.py

Prints the precomputation's time and simulations, then one row per start state: on the table, between
its states (phase A, around braking's start and mid-braking), and off the path (speeds scaled 0.9×, the
beam deflected): the median time of 200 queries, the advised duration, the predicted residual (the tip's
range ≈ 2√2 × the predicted rms), the advice's residual tip range simulated in full at the planner's
verification tolerance, the constant braking's of the same duration from the same state, their ratio,
and the simulated (predicted) peak torque of joint 1. The last rows add a torque limit on joint 1.
"""

import dataclasses
import statistics
import time

import numpy as np

from rfemb._errors import ModelError
from rfemb.analysis import Limits, StopAdvisor, StopState, residual_vibration
from rfemb.analysis._plan import GRID, VERIFY
from rfemb.integrate import simulate, warm_up
from rfemb.model import Braking
from rfemb.paper import planar

LIMITS = Limits(acceleration=[2.5, 2.5, 5.0], jerk=150.0)


def state_at(scenario, path, t, speed=1.0, deflection=0.0):
    """The scenario's state at t, the speeds scaled by `speed`, every beam joint deflected by `deflection` rad."""
    motion = [scenario.drives[j](t) for j in (0, 1, 2)]
    q, qd, qdd = (np.array([m[i] for m in motion]) for i in range(3))
    z = path.free_state([t])[0].copy()
    z[: z.size // 2] += deflection
    return StopState(t, q, speed * qd, z, qdd)


def simulated(scenario, state, drives, end):
    """(residual tip range m over the 1.45 s after the stop, peak |driving torque| (k,) N·m during it)."""
    nf = state.z.size // 2
    options = dict(t_start=state.t, q_free0=state.z[:nf], qd_free0=state.z[nf:], **VERIFY)
    run = simulate(scenario.model, drives, end + 1.5, **options)
    during = (run.t >= state.t) & (run.t <= end)
    left = residual_vibration(run, (end + 0.05, end + 1.5), frame="tip", vertical=1).tip_range
    return left, np.abs(run.driving_torques[during]).max(axis=0)


def row(scenario, advisor, path, t, kind, limits, speed=1.0, deflection=0.0) -> str:
    state = state_at(scenario, path, t, speed, deflection)
    try:
        advice = advisor.plan_stop(state, limits)
    except ModelError as error:
        return f"| {t:.4f} | {kind} | {error} |"
    times = []
    for _ in range(200):
        start = time.perf_counter()
        advisor.plan_stop(state, limits)
        times.append(time.perf_counter() - start)
    end = t + advice.duration
    left, torque = simulated(scenario, state, advice.drives(), end)
    braking = {
        j: Braking(float(w), t, advice.duration, float(q - w * t)) for j, q, w in zip(advice.joints, state.q, state.qd)
    }
    braked, _ = simulated(scenario, state, braking, end)
    predicted = 2.0 * np.sqrt(2.0 * advice.measure) * 1e3
    return (
        f"| {t:.4f} | {kind} | {statistics.median(times) * 1e3:.2f} ms | {advice.duration:.3f} | {predicted:.2g} |"
        f" {left * 1e3:.2g} | {braked * 1e3:.3f} | {braked / left:.0f} | {torque[0]:.1f} ({advice.torque[0]:.1f}) |"
    )


def main():
    warm_up()
    scenario = planar(braking_time=0.4767)
    cpu = time.process_time()
    advisor = StopAdvisor(scenario)
    cpu = time.process_time() - cpu
    print(f"precomputation {advisor.precompute_s:.1f} s wall, {cpu:.1f} s CPU, {advisor.n_simulations} simulations")
    print(
        f"table states at t = {advisor.starts.round(4).tolist()} s; durations {advisor.durations.round(3).tolist()} s"
    )
    path = scenario.simulate(**GRID)  # the path the advisor learnt from
    cases = [(float(t), "table") for t in advisor.starts[:-6]] + [(float(t), "table") for t in advisor.starts[-5:]]
    cases += [(t, "between") for t in (0.05, 0.22, 0.38, 0.53, 0.69, 0.80, 0.91, 1.01, 1.11)]
    print(
        "| abort at t (s) | state | query | advised T (s) | predicted (mm) | advice, simulated (mm) |"
        " constant braking (mm) | ratio | joint 1's peak torque, simulated (predicted) (N·m) |"
    )
    print("|---:|:---|---:|---:|---:|---:|---:|---:|---:|")
    for t, kind in cases:
        print(row(scenario, advisor, path, t, kind, LIMITS), flush=True)
    for t in (0.38, 0.91):
        print(row(scenario, advisor, path, t, "speeds 0.9×", LIMITS, speed=0.9), flush=True)
    for t in (0.38, 0.91):
        print(row(scenario, advisor, path, t, "beam deflected 0.1 mrad", LIMITS, deflection=1e-4), flush=True)
    limited = dataclasses.replace(LIMITS, torque=[55.0, 1e3, 1e3])
    for t in (0.69, 0.80, 0.91, 1.01):
        print(row(scenario, advisor, path, t, "torque ≤ 55 N·m (joint 1)", limited), flush=True)


if __name__ == "__main__":
    main()
