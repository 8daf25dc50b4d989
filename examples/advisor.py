"""The stop advisor's table of docs/planning.md (planar scenario, Δt_b = 0.4767 s, c = 1).

Usage: OPENBLAS_NUM_THREADS=1 python examples/advisor.py   (prints the precomputation time and, for
each start state, the median query time, the advised duration, its residual simulated in full at the
planner's verification tolerance, and the constant braking's of the same duration from the same state).
"""

import time

import numpy as np

from rfemb.analysis import Limits, StopAdvisor, StopState, residual_vibration
from rfemb.analysis._plan import GRID, VERIFY
from rfemb.integrate import simulate, warm_up
from rfemb.model import Braking
from rfemb.paper import planar

LIMITS = Limits(acceleration=[2.5, 2.5, 5.0], jerk=150.0, torque=[30.0, 14.0, 4.0])


def path_state(scenario, path, t, speed=1.0, deflection=0.0):
    """The scenario's state at t, its speeds scaled by `speed`, its beam deflected by `deflection` rad per joint."""
    motion = [scenario.drives[j](t) for j in (0, 1, 2)]
    q, qd, qdd = (np.array([m[i] for m in motion]) for i in range(3))
    z = path.free_state([t])[0].copy()
    z[:10] += deflection * np.linspace(0.1, 1.0, 10) ** 0 * (1.0 if deflection else 0.0)
    return StopState(t, q, speed * qd, z, qdd)


def simulated(scenario, state, drives, end):
    nf = state.z.size // 2
    run = simulate(scenario.model, drives, end + 1.5, t_start=state.t, q_free0=state.z[:nf], qd_free0=state.z[nf:], **VERIFY)
    left = residual_vibration(run, (end + 0.05, end + 1.5), frame="tip", vertical=1).tip_range
    window = (run.t >= state.t) & (run.t <= end)
    return left, np.abs(run.driving_torques[window]).max(axis=0)


def main():
    warm_up()
    scenario = planar(braking_time=0.4767)
    start = time.perf_counter()
    advisor = StopAdvisor(scenario)
    print(f"precomputation {time.perf_counter() - start:.1f} s; table states at t = {advisor.starts.round(4).tolist()}")
    path = scenario.simulate(**GRID)
    cases = [(float(t), "table", 1.0, 0.0) for t in advisor.starts]
    cases += [(t, "between", 1.0, 0.0) for t in (0.05, 0.2, 0.3, 0.5, 0.65, 0.8, 0.95, 1.1)]
    cases += [(0.3, "speeds 0.9x", 0.9, 0.0), (0.5, "speeds 0.9x", 0.9, 0.0), (0.3, "deflected 2e-4", 1.0, 2e-4)]
    print("| abort at t (s) | state | query | advised T (s) | predicted (mm) | advice, simulated (mm) | constant braking (mm) | ratio | peak torque (N·m) |")
    print("|---:|:---|---:|---:|---:|---:|---:|---:|:---|")
    for t, kind, speed, deflection in cases:
        state = path_state(scenario, path, t, speed, deflection)
        try:
            advice = advisor.plan_stop(state, LIMITS)
        except Exception as error:  # noqa: BLE001
            print(f"| {t:.4f} | {kind} | fails: {error} |")
            continue
        times = []
        for _ in range(200):
            s = time.perf_counter()
            advisor.plan_stop(state, LIMITS)
            times.append(time.perf_counter() - s)
        end = t + advice.duration
        left, torque = simulated(scenario, state, advice.drives(), end)
        braking = {j: Braking(float(w), t, advice.duration, float(q - w * t)) for j, q, w in zip(advisor.joints, state.q, state.qd)}
        braked, _ = simulated(scenario, state, braking, end)
        print(
            f"| {t:.4f} | {kind} | {np.median(times) * 1e3:.2f} ms | {advice.duration:.3f} | {2 * np.sqrt(advice.measure) * 1e3:.3g} | {left * 1e3:.3g} | {braked * 1e3:.4g} | {braked / left:.0f} | {np.round(torque, 2).tolist()} (pred {np.round(advice.torque, 2).tolist()}) |",
            flush=True,
        )


if __name__ == "__main__":
    main()
