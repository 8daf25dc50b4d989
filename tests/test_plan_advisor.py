"""The stop advisor (`rfemb.analysis._plan_advisor`), checked against the full simulation of its advice.

A small table on the planar scenario at the tuned braking (6 path states: three in phase A, both sides
of braking's start, one mid-braking; 4 durations): from states on it, between its states (phase A and
mid-braking, where the beam's vibration has a different phase), and off the path (speeds scaled 0.9×,
the beam deflected), the advice simulated at the planner's verification tolerance leaves ≥ 100× less
residual than the constant braking of the same length from the same state (measured 790–6600× here;
the full table of docs/planning.md, `examples/advisor.py`: 370–49000×). Every advice keeps the
velocity, acceleration and jerk limits at a controller's 1 kHz (the B-spline hulls bound them
everywhere), and a torque limit on its simulation.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from rfemb._errors import ModelError
from rfemb.analysis import Limits, StopAdvisor, StopState, residual_vibration
from rfemb.analysis._plan import GRID, VERIFY
from rfemb.analysis._plan_advisor import TORQUE_MARGIN
from rfemb.integrate import simulate
from rfemb.io import load_scenario
from rfemb.model import Braking
from rfemb.paper import planar

TUNED = 0.4767  # s, the constant braking's optimum nearest the paper's 0.509 s (docs/shaping.md)
LIMITS = Limits(acceleration=[2.5, 2.5, 5.0], jerk=150.0)


@pytest.fixture(scope="module")
def tuned():
    return planar(braking_time=TUNED)


@pytest.fixture(scope="module")
def advisor(tuned):
    t_b = tuned.t_brake  # 0.762 s
    return StopAdvisor(tuned, starts=[0.15, 0.30, 0.45, t_b, t_b, 0.90], durations=[0.40, 0.49, 0.583, 0.675])


@pytest.fixture(scope="module")
def path(tuned):
    return tuned.simulate(**GRID)  # the path the advisor learnt from


def state_at(scenario, path, t, speed=1.0, deflection=0.0) -> StopState:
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


def assert_within_limits(advice, limits: Limits, rate: float = 1000.0):
    """The advised motion sampled at `rate` keeps the velocity, acceleration and jerk limits."""
    drives = advice.drives()
    t = advice.state.t + np.arange(0.0, advice.duration, 1.0 / rate)
    for i, j in enumerate(advice.joints):
        q, qd, qdd = drives[j](t, t + 1e-12)
        jerk = np.gradient(qdd, t)  # the jerk is continuous inside the stop (a C² acceleration)
        for value, key in ((qd, "velocity"), (qdd, "acceleration"), (jerk[1:-1], "jerk")):
            bound = limits.values(key, 3)
            if bound is not None:
                assert np.abs(value).max() <= bound[i] * (1 + 1e-9) + (1e-3 if key == "jerk" else 0.0)


@pytest.mark.slow
@pytest.mark.parametrize(
    "t, speed, deflection",
    [
        (0.30, 1.0, 0.0),  # on the table
        (0.22, 1.0, 0.0),  # between table states, phase A
        (0.40, 1.0, 0.0),
        (0.84, 1.0, 0.0),  # mid-braking (a₀ ≠ 0), between table states
        (0.40, 0.9, 0.0),  # off the path: speeds 0.9×
        (0.30, 1.0, 1e-4),  # off the path: every beam joint deflected by 0.1 mrad
    ],
)
def test_advice_against_the_full_simulation(tuned, advisor, path, t, speed, deflection):
    state = state_at(tuned, path, t, speed, deflection)
    advice = advisor.plan_stop(state, LIMITS)
    assert_within_limits(advice, LIMITS)
    end = t + advice.duration
    left, _ = simulated(tuned, state, advice.drives(), end)
    braking = {
        j: Braking(float(w), t, advice.duration, float(q - w * t)) for j, q, w in zip(advice.joints, state.q, state.qd)
    }
    braked, _ = simulated(tuned, state, braking, end)
    assert left <= braked / 300.0  # measured 790-6600x on this small table


@pytest.mark.slow
def test_torque_limit_lengthens_the_stop_and_holds_in_simulation(tuned, advisor, path):
    """Mid-braking, a torque limit on joint 1 3 % below the advice's simulated peak: the advice takes a
    longer stop (its peak torque falls with the duration there) whose simulated peak keeps the limit.
    The linearised prediction is within 1.2 % of the simulation (measured; the check keeps TORQUE_MARGIN = 2 %)."""
    state = state_at(tuned, path, 0.84)
    free = advisor.plan_stop(state, LIMITS)
    _, peaks = simulated(tuned, state, free.drives(), 0.84 + free.duration)
    assert free.torque == pytest.approx(peaks, rel=TORQUE_MARGIN)
    bound = [0.97 * peaks[0], 1e3, 1e3]
    advice = advisor.plan_stop(state, dataclasses.replace(LIMITS, torque=bound))
    assert advice.duration > free.duration
    _, peaks = simulated(tuned, state, advice.drives(), 0.84 + advice.duration)
    assert peaks[0] <= bound[0]


@pytest.mark.slow
def test_no_stop_within_impossible_limits(tuned, advisor, path):
    with pytest.raises(ModelError, match="no candidate stop"):
        advisor.plan_stop(state_at(tuned, path, 0.30), Limits(acceleration=0.1))


def test_bad_starts(tuned):
    with pytest.raises(ModelError, match="non-decreasing"):
        StopAdvisor(tuned, starts=[0.3, 0.2])


@pytest.mark.slow
def test_a_bad_state_is_named(tuned, advisor, path):
    good = state_at(tuned, path, 0.30)
    for field, value in (("q", good.q[:2]), ("qd", [np.nan] * 3), ("z", good.z[:-1]), ("qdd", "x")):
        with pytest.raises(ModelError, match=f"StopState.{field}"):
            advisor.plan_stop(dataclasses.replace(good, **{field: value}))


def test_a_scenario_without_braking_is_refused():
    with pytest.raises(ModelError, match="no braking drive"):
        StopAdvisor(load_scenario("panda-strip"))
