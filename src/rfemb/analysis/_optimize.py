"""The braking length that leaves the beam (nearly) still: modal estimate, then the true minimum.

1. Estimate: with the robot braked at constant deceleration, a single undamped mode is left
   still when the braking lasts a whole number of its periods, Δt_b = n·T₁ (the
   excitations at the start and at the end of braking cancel). T₁ is the first mode's
   period at the final pose (:mod:`rfemb.analysis._modes`); n is chosen so that n·T₁ is nearest the
   requested duration, inside the allowed interval.
2. Limits: a largest deceleration A gives Δt_b ≥ max|w_i|/A; a largest driving torque T
   gives the smallest Δt_b whose simulated peak driving torque (every driven joint, the
   whole motion) is ≤ T, found by root bracketing (the peak torque grows as Δt_b shrinks).
3. Minimisation: the residual (DESIGN §3, from :func:`rfemb.analysis._sweep.braking_sweep`) is
   sampled by one batched sweep over the estimate ± T₁/2 (the local minimum nearest the
   estimate lies in there: the residual repeats with a period of about T₁), and the best
   sample's neighbourhood is searched by bounded Brent to `xtol` in Δt_b; the answer is then
   checked against its neighbours at ± `xtol` and moved until neither is lower.
4. Why the optimum is not exactly n·T₁ (:class:`Diagnosis`): the same residual is computed for
   the model linearised at the final pose and driven only by the constant deceleration
   (the estimate's assumptions, but with damping and every mode); its minimum separates
   what damping and the other modes shift from what the real, time-varying system adds
   (above all the load of the speed itself, centrifugal and gyroscopic, which fades with the
   speed² during braking; the modes shifting with the pose; gravity turning with the arm).
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass

import numpy as np

from rfemb._errors import ModelError
from rfemb.analysis._metrics import modal_ranges, peak_driving_torques
from rfemb.analysis._modes import frame_jacobian
from rfemb.analysis._scenario import Scenario
from rfemb.analysis._sweep import LinearTail, Sweeper
from rfemb.dynamics import PartitionedSystem, frame_position, initial_equilibrium, linearize
from rfemb.integrate import simulate
from rfemb.model import Braking, Locked

__all__ = ["BrakingOptimum", "Diagnosis", "optimize_braking", "linear_residual", "peak_torque"]

GRID = 21
"""Samples of the coarse batched sweep over the estimate ± T₁/2."""


@dataclass(frozen=True)
class Diagnosis:
    """What separates the optimum from n·T₁, computed.

    Attributes:
      linear_optimum: s, minimum near the estimate of the residual of the model linearised
        at the final pose and driven only by the constant deceleration (:func:`linear_residual`).
      linear_value: that model's residual there (m or rad).
      damping_ratio: ζ₁.  decay_during_braking: exp(-ζ₁ω₁Δt_b), what is left of the
        first-mode vibration excited when braking starts by the time it stops.
      frequency_start_hz: f₁ linearised at the braking start (robot at speed, centrifugal
        effects included).  frequency_stop_hz: f₁ at the final pose.
      speed_deflection: m, tip deflection that the robot's speed itself causes at the braking
        start (equilibrium at speed minus the static one at the same pose): a load that
        falls with the speed² during braking instead of stepping with the deceleration.
      decel_deflection: m, quasi-static tip deflection under the braking deceleration,
        |J K⁻¹ M_fd q''_d| at the braking start: the load the estimate accounts for.
    """

    linear_optimum: float
    linear_value: float
    damping_ratio: float
    decay_during_braking: float
    frequency_start_hz: float
    frequency_stop_hz: float
    speed_deflection: float
    decel_deflection: float


@dataclass(frozen=True)
class BrakingOptimum:
    """Result of :func:`optimize_braking`; lengths in s, residuals in m (tip) or rad (joint).

    Attributes:
      braking_time: the local minimum found.  value: the objective there.
      tip_range: residual tip range there (= value for the tip objective).
      objective: "tip" or "joint:N" (paper numbering).
      estimate: n·T₁.  mode_number: n.  period: T₁.  estimate_value, estimate_tip_range: the
        objective and the tip range at the estimate.
      baseline: the length asked about.  baseline_value, baseline_tip_range: its residuals.
      bounds: (lo, hi) the allowed interval.  at_bound: the optimum sits on a limit.
      peak_torque: N·m, peak driving torque at the optimum (only with `max_torque`, else None).
      n_simulations: simulated braking lengths (batched cases count one each).
      diagnosis: :class:`Diagnosis` (in words: :func:`rfemb.paper.explain`).  wall_time_s.
    """

    braking_time: float
    value: float
    tip_range: float
    objective: str
    estimate: float
    mode_number: int
    period: float
    estimate_value: float
    estimate_tip_range: float
    baseline: float
    baseline_value: float
    baseline_tip_range: float
    bounds: tuple[float, float]
    at_bound: bool
    peak_torque: float | None
    n_simulations: int
    diagnosis: Diagnosis
    wall_time_s: float

    @property
    def reduction_factor(self) -> float:
        """Baseline residual / optimal residual (of the objective)."""
        return self.baseline_value / self.value if self.value > 0 else math.inf


class _Objective:
    """Residual (tip range, or one joint's range) per braking length, memoised, counted."""

    def __init__(self, scenario: Scenario, joint: int | None):
        self.scenario = dataclasses.replace(scenario, residual_joints=() if joint is None else (joint,))  # no more
        self.joint, self.sweep = joint, Sweeper(self.scenario)
        self.cache: dict[float, tuple[float, float]] = {}
        self.count = 0

    def many(self, times) -> np.ndarray:
        """(N,) objective values; new lengths are simulated in one batched sweep."""
        times = [float(b) for b in times]
        new = sorted({b for b in times if b not in self.cache})
        if new:
            res = self.sweep(new)
            for b, tip, joint in zip(new, res.tip_range, res.joint_range):
                self.cache[b] = (float(tip), float(joint[0]) if self.joint is not None else float(tip))
            self.count += len(new)
        return np.array([self.cache[b][1] for b in times])

    def __call__(self, b: float) -> float:
        return float(self.many([b])[0])

    def tip(self, b: float) -> float:
        self.many([b])
        return self.cache[float(b)][0]


def _speeds(system: PartitionedSystem) -> np.ndarray:
    """(k,) phase-A speeds of the driven joints (0 for the locked ones)."""
    return np.array([d.speed if isinstance(d, Braking) else 0.0 for d in system.drives])


def peak_torque(scenario: Scenario) -> float:
    """N·m (N), largest |driving torque| of any driven joint over the whole motion."""
    result = simulate(scenario.model, scenario.drives, scenario.t_end)
    return float(peak_driving_torques(result)[0].max())


def linear_residual(scenario: Scenario, braking_times, *, joint: int | None = None) -> np.ndarray:
    """Residual (N,) of the model linearised at the final pose, driven by the deceleration only.

    x' = A x + B u with u = -w/Δt_b on [0, Δt_b] from rest (:func:`rfemb.analysis._modes.state_space`):
    x(Δt_b) = V diag((e^{λΔt_b} - 1)/λ) V⁻¹ B u, then free decay, observed as the tip's
    vertical coordinate (or `joint`) over the scenario's window, extrema exact
    (:func:`rfemb.analysis._metrics.modal_ranges`). The estimate's assumptions, but with damping and
    every mode.
    """
    return _LinearModel(scenario, joint)(braking_times)


class _LinearModel:
    """:func:`linear_residual` of one scenario and objective: the final pose's modes and observation row
    (:class:`rfemb.analysis._sweep.LinearTail`) and the braking's modal forcing, computed once."""

    def __init__(self, scenario: Scenario, joint: int | None):
        tail = LinearTail(dataclasses.replace(scenario, residual_joints=() if joint is None else (joint,)))
        linear, nf = tail.linear, scenario.system.free.size
        velocity = -np.linalg.solve(linear.M, linear.M_fd @ -_speeds(scenario.system))  # B u's q'_f rows
        self.lam, self.modal_row, self.window = tail.lam, tail.modal_rows[-1], tail.window
        self.forcing = tail.Vinv[:, nf:] @ velocity  # per unit 1/Δt_b

    def __call__(self, braking_times) -> np.ndarray:
        """(N,) residuals of the braking lengths (N,) s."""
        b = np.atleast_1d(np.asarray(braking_times, dtype=float))
        coeff = (np.expm1(np.outer(b, self.lam)) / self.lam) * self.forcing / b[:, None]  # (N, 2nf) at the stop
        return modal_ranges(self.modal_row[None, :] * coeff, self.lam, *self.window)


def _quasi_static(case: Scenario) -> tuple[float, float]:
    """(speed, deceleration) tip deflections, m, at the braking start of `case` (see :class:`Diagnosis`)."""
    system = case.system
    t, before = case.t_brake, case.t_brake - 1e-9 * max(1.0, case.t_brake)
    nf = system.free.size
    moving = initial_equilibrium(system, t)
    q, _, _ = system.full_state(t, moving, np.zeros(nf), before)
    held = PartitionedSystem(case.model, {int(j): Locked(float(q[j])) for j in system.driven})
    still = q.copy()
    still[system.free] = initial_equilibrium(held, 0.0)
    speed = frame_position(case.model, q, case.tip_frame) - frame_position(case.model, still, case.tip_frame)
    linear = linearize(system, t)
    deflection = -np.linalg.solve(linear.K, linear.M_fd @ (-_speeds(system) / case.braking_time))
    decel = frame_jacobian(case.model, q, system.free, case.tip_frame) @ deflection
    return float(np.linalg.norm(speed)), float(np.linalg.norm(decel))


def _limits(scenario: Scenario, bounds, max_decel, max_torque, period):
    """(lo, hi, torque simulations) of the allowed braking lengths."""
    longest = 2.0 * scenario.equivalent_time
    lo, hi = (0.0, longest) if bounds is None else bounds
    if max_decel is not None:
        lo = max(lo, float(np.abs(_speeds(scenario.system)).max()) / max_decel)
    runs = 0
    if max_torque is not None:
        low = max(lo, 0.5 * period)

        def excess(b):
            nonlocal runs
            runs += 1
            return peak_torque(scenario.with_braking(b)) - max_torque

        if excess(low) > 0:
            if excess(hi) > 0:
                raise ModelError(
                    f"no braking length in [{low:.4g}, {hi:.4g}] s keeps the peak driving torque ≤ {max_torque:g} N·m"
                )
            from scipy.optimize import brentq  # imported here: scipy.optimize costs ~0.2 s at start-up

            root = brentq(excess, low, hi, xtol=1e-5)
            lo = min(hi, root + 1e-5)
            while excess(lo) > 0:  # brentq brackets the root to xtol; step past it
                lo = min(hi, lo + 1e-5)
    if not lo < hi:
        raise ModelError(f"the limits leave no braking length: need {lo:.6g} s ≤ Δt_b ≤ {hi:.6g} s")
    return lo, hi, runs


def _estimate(target: float, period: float, lo: float, hi: float) -> tuple[float, int]:
    """(n·T₁, n): the multiple of T₁ in [lo, hi] nearest `target` (clipped if none fits)."""
    first, last = math.ceil(lo / period - 1e-12), math.floor(hi / period + 1e-12)
    first = max(first, 1)
    if first > last:
        n = max(1, round(target / period))
        return float(np.clip(n * period, lo, hi)), n
    n = int(np.clip(round(target / period), first, last))
    return n * period, n


def _polish(objective: _Objective, b: float, lo: float, hi: float, xtol: float) -> float:
    """Move b by xtol until neither neighbour is lower (a guard against a kink fooling Brent)."""
    for _ in range(1000):
        left, mid, right = objective.many([max(lo, b - xtol), b, min(hi, b + xtol)])
        if left < mid and left <= right:
            b = max(lo, b - xtol)
        elif right < mid:
            b = min(hi, b + xtol)
        else:
            return b
    return b


def _checked_request(
    scenario: Scenario, near, bounds, joint, max_decel, max_torque, xtol
) -> tuple[float, tuple | None]:
    """(baseline s, bounds s or None) of :func:`optimize_braking`'s arguments, validated (ModelError)."""
    longest = 2.0 * scenario.equivalent_time
    if near is not None and bounds is not None:
        raise ModelError("give either `near` or `bounds`, not both")
    baseline = scenario.braking_time if near is None else float(near)
    if not 0 < baseline <= longest:
        raise ModelError(f"the braking length must be in (0, {longest:g}] s, got {baseline}")
    if bounds is not None:
        bounds = (float(bounds[0]), float(bounds[1]))
        if not 0 < bounds[0] < bounds[1] <= longest:
            raise ModelError(f"the range must satisfy 0 < A < B ≤ {longest:g} s, got {bounds[0]}..{bounds[1]}")
    for name, value in (("max_decel", max_decel), ("max_torque", max_torque), ("xtol", xtol)):
        if value is not None and not (math.isfinite(value) and value > 0):
            raise ModelError(f"`{name}` must be a finite number > 0, got {value}")
    free = scenario.system.free
    if joint is not None and joint not in set(free.tolist()):
        raise ModelError(f"joint {joint + 1} is not a free (SDE) joint; free joints are {free[0] + 1}..{free[-1] + 1}")
    return baseline, bounds


def _minimum(
    objective: _Objective, estimate: float, baseline: float, period: float, lo: float, hi: float, xtol: float
) -> float:
    """The objective's local minimum near `estimate` (s): a batched sweep over estimate ± T₁/2
    (`baseline` simulated with it), bounded Brent around the best sample, then :func:`_polish`."""
    a, b = max(lo, estimate - 0.5 * period), min(hi, estimate + 0.5 * period)
    grid = np.linspace(a, b, GRID)
    values = objective.many(list(grid) + [estimate, baseline])[:GRID]
    k = int(values.argmin())
    left, right = grid[max(k - 1, 0)], grid[min(k + 1, GRID - 1)]
    from scipy.optimize import minimize_scalar  # imported here: scipy.optimize costs ~0.2 s at start-up

    found = minimize_scalar(objective, bounds=(left, right), method="bounded", options={"xatol": xtol})
    return _polish(objective, float(found.x) if found.fun <= values[k] else float(grid[k]), lo, hi, xtol)


def optimize_braking(
    scenario: Scenario,
    *,
    near: float | None = None,
    bounds: tuple[float, float] | None = None,
    joint: int | None = None,
    max_decel: float | None = None,
    max_torque: float | None = None,
    xtol: float = 1e-5,
) -> BrakingOptimum:
    """The braking length nearest the requested one that minimises the residual vibration.

    Args:
      scenario: its model, damping and robot are kept; only Δt_b changes.
      near: s, the requested braking length (the baseline); default `scenario.braking_time`.
      bounds: (lo, hi) s, search only there (0 < lo < hi ≤ 2·T_eq); exclusive with `near`.
      joint: 0-based free joint whose residual range is minimised; None: the tip range.
      max_decel: rad/s² (m/s²), largest allowed deceleration |w_i|/Δt_b of any driven joint.
      max_torque: N·m (N), largest allowed peak driving torque of any driven joint.
      xtol: s, tolerance on Δt_b (1e-5 s: well inside the 1 ms asked for).
    """
    start = time.perf_counter()
    baseline, bounds = _checked_request(scenario, near, bounds, joint, max_decel, max_torque, xtol)
    modes = scenario.modes()
    period = float(modes.periods_s[0])
    objective = _Objective(scenario, joint)
    lo, hi, torque_runs = _limits(scenario, bounds, max_decel, max_torque, period)
    target = float(np.clip(baseline, lo, hi))
    estimate, n = _estimate(target, period, lo, hi)
    best = _minimum(objective, estimate, baseline, period, lo, hi, xtol)
    diagnosis = _diagnose(scenario.with_braking(best), joint, estimate, best, modes, period)
    return BrakingOptimum(
        braking_time=best,
        value=objective(best),
        tip_range=objective.tip(best),
        objective="tip" if joint is None else f"joint:{joint + 1}",
        estimate=estimate,
        mode_number=n,
        period=period,
        estimate_value=objective(estimate),
        estimate_tip_range=objective.tip(estimate),
        baseline=baseline,
        baseline_value=objective(baseline),
        baseline_tip_range=objective.tip(baseline),
        bounds=(lo, hi),
        at_bound=min(best - lo, hi - best) <= xtol,
        peak_torque=None if max_torque is None else peak_torque(scenario.with_braking(best)),
        n_simulations=objective.count + torque_runs + (max_torque is not None),
        diagnosis=diagnosis,
        wall_time_s=time.perf_counter() - start,
    )


def _diagnose(case: Scenario, joint, estimate, best, modes, period) -> Diagnosis:
    """The linear model's optimum near the estimate and the loads it leaves out."""
    a = max(estimate - 0.5 * period, 1e-3 * period)
    b = min(estimate + 0.5 * period, 2.0 * case.equivalent_time)
    grid = np.linspace(a, b, 201)
    model = _LinearModel(case, joint)
    k = int(model(grid).argmin())
    from scipy.optimize import minimize_scalar  # imported here: scipy.optimize costs ~0.2 s at start-up

    found = minimize_scalar(
        lambda x: float(model([x])[0]),
        method="bounded",
        bounds=(grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)]),
        options={"xatol": 1e-7},
    )
    zeta, omega = float(modes.damping_ratios[0]), 2 * math.pi * float(modes.frequencies_hz[0])
    moving = case.modes(case.t_brake).frequencies_hz[0]
    speed, decel = _quasi_static(case)
    return Diagnosis(
        linear_optimum=float(found.x),
        linear_value=float(found.fun),
        damping_ratio=zeta,
        decay_during_braking=math.exp(-zeta * omega * best),
        frequency_start_hz=float(moving),
        frequency_stop_hz=float(modes.frequencies_hz[0]),
        speed_deflection=speed,
        decel_deflection=decel,
    )
