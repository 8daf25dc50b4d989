"""Other vibration-reducing stops, compared with the paper's constant-deceleration braking.

Every stop here is one *deceleration shape* â(τ) ≥ 0 on [0, T] (1/s, ∫â dτ = 1, T the
stop's total duration), applied to each braked joint with its own phase-A speed w:
q''(t) = -w·â(t - t_bo) during the stop. The joint then stops after w·τ̄, τ̄ = ∫τ â dτ the
shape's mean time, so braking starts at t_bo = T_eq - τ̄ and every stop ends at the
scenario's own final pose (each joint moves w·T_eq in total). Against the paper's braking of
the same duration T (τ̄ = T/2) a shape keeps the speeds and the final pose, and its braking
starts T/2 - τ̄ later: the distance covered during the stop, w·τ̄, differs by w·(τ̄ - T/2)
(zero for the symmetric shapes, negative for ZV and ZVD). The shapes (:func:`shape`):

* ``"constant"``: the paper's, â = 1/T (τ̄ = T/2): the scenario's own Braking.
* ``"s-curve"``: jerk-limited trapezoidal deceleration. The deceleration ramps up linearly
  over a fraction r of the duration, stays constant, and ramps down over r·T again (r =
  :data:`JERK_FRACTION` = 1/4 by default: peak deceleration 4/3 of the constant stop's);
  q'' is continuous, the jerk piecewise constant.
* ``"zv"``, ``"zvd"``: the constant deceleration of length T_b convolved with the ZV or ZVD
  impulse sequence (Singer & Seering 1990) of the beam's damped first mode (ω, ζ from
  :func:`rfemb.analysis._modes.natural_modes` at the final pose, the same for every stop; ω_d =
  ω√(1-ζ²), K = exp(-ζπ/√(1-ζ²))): ZV amplitudes (1, K)/(1 + K) at (0, π/ω_d), ZVD
  (1, 2K, K²)/(1 + K)² at (0, π/ω_d, 2π/ω_d). T = T_b + the sequence's length, so ZV
  needs T > π/ω_d and ZVD T > 2π/ω_d. A linear oscillator with that mode is left exactly
  still by them, whatever T_b; ZVD also has zero derivative in ω (robust to a wrong mode).

:func:`stop_drive` turns a shape into a :class:`rfemb.model.Piecewise` (SciPy's PPoly
antiderivatives of the acceleration: exact polynomials), :func:`shaped_scenario` puts one
on every braked joint, and :func:`compare_stops` measures the residual tip range
(:func:`rfemb.analysis._metrics.residual_vibration` over the scenario's window) of each shape over
a range of durations, at the paper's optimum (the constant stop's local minimum nearest
the scenario's braking length) and at each shape's best duration, also when the true
beam stiffness is off the design by ±`stiffness_error` (every SDE joint, stiffness > 0;
the stop still designed with the nominal mode).
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from rfemb._errors import ModelError
from rfemb._validate import finite_number, finite_values
from rfemb.analysis._optimize import optimize_braking
from rfemb.analysis._robust import perturbed_scenario
from rfemb.analysis._scenario import Scenario
from rfemb.integrate import ModalNotApplicable
from rfemb.model import Braking, JointKind, Piecewise

if TYPE_CHECKING:
    from scipy.interpolate import PPoly

__all__ = [
    "PROFILES",
    "JERK_FRACTION",
    "STIFFNESS_ERROR",
    "Mode",
    "first_mode",
    "impulses",
    "shape",
    "minimum_duration",
    "peak",
    "mean_time",
    "stop_drive",
    "shaped_scenario",
    "residual",
    "peak_decelerations",
    "UNITS",
    "StopComparison",
    "compare_stops",
]

PROFILES = ("constant", "s-curve", "zv", "zvd")
"""The stop shapes, in the order of every table."""

JERK_FRACTION = 0.25
"""Fraction of the S-curve's duration spent in each of its two jerk phases."""

STIFFNESS_ERROR = 0.1
"""Relative error of the true beam stiffness in the robustness check (±10 %)."""

UNITS = {"revolute": "rad/s²", "prismatic": "m/s²"}
"""Unit of a deceleration per joint type (:class:`rfemb.model.JointKind`, lower case)."""

_BREAK_MERGE = 1e-12
"""s: shape breakpoints closer than this (ZV/ZVD boxes meeting) are one breakpoint."""


@dataclass(frozen=True)
class Mode:
    """A damped mode: ω (rad/s, undamped) and ζ (< 1)."""

    omega: float
    zeta: float

    @property
    def damped_half_period(self) -> float:
        """s, π/ω_d: the spacing of the ZV and ZVD impulses."""
        return math.pi / (self.omega * math.sqrt(1.0 - self.zeta**2))


def first_mode(scenario: Scenario) -> Mode:
    """The beam's first mode at the scenario's final pose (robot stopped)."""
    modes = scenario.modes()
    zeta = float(modes.damping_ratios[0])
    if not zeta < 1.0:
        raise ModelError(f"the first mode is overdamped (ζ = {zeta:.3g}): there is no vibration to shape")
    return Mode(2.0 * math.pi * float(modes.frequencies_hz[0]), zeta)


def impulses(kind: str, mode: Mode) -> tuple[np.ndarray, np.ndarray]:
    """(amplitudes (n,), times (n,) s) of the ZV or ZVD sequence for `mode`; amplitudes sum to 1."""
    K = math.exp(-mode.zeta * math.pi / math.sqrt(1.0 - mode.zeta**2))
    step = mode.damped_half_period
    if kind == "zv":
        return np.array([1.0, K]) / (1.0 + K), np.array([0.0, step])
    if kind == "zvd":
        return np.array([1.0, 2.0 * K, K * K]) / (1.0 + K) ** 2, np.array([0.0, step, 2.0 * step])
    raise ModelError(f"impulse sequence must be 'zv' or 'zvd', got {kind!r}")


def minimum_duration(profile: str, mode: Mode | None = None) -> float:
    """s, the duration a shape must exceed: the impulse sequence's length (0 for the others)."""
    _check_profile(profile, mode)
    return float(impulses(profile, mode)[1][-1]) if profile in ("zv", "zvd") else 0.0


def shape(profile: str, duration: float, *, mode: Mode | None = None, jerk_fraction: float = JERK_FRACTION) -> PPoly:
    """The deceleration shape â(τ) (1/s) on [0, duration] of one of :data:`PROFILES`, ∫â dτ = 1.

    `mode` is needed by "zv" and "zvd"; `jerk_fraction` r ∈ (0, 0.5] by "s-curve" (r = 0.5:
    triangular deceleration).
    """
    _check_profile(profile, mode)
    T = finite_number("duration", duration)
    shortest = minimum_duration(profile, mode)
    if not shortest < T:
        why = " (its impulse sequence's length)" if shortest > 0.0 else ""
        raise ModelError(f"a {profile!r} stop must last more than {shortest:.6g} s{why}, got {T!r}")
    from scipy.interpolate import PPoly  # imported here: scipy.interpolate costs ~0.2 s at start-up

    if profile == "constant":
        return PPoly([[1.0 / T]], [0.0, T])
    if profile == "s-curve":
        return _s_curve(T, jerk_fraction)
    amplitudes, times = impulses(profile, mode)
    return _boxes(amplitudes, times, T - times[-1])


def _s_curve(T: float, r: float) -> PPoly:
    from scipy.interpolate import PPoly  # imported here: scipy.interpolate costs ~0.2 s at start-up

    r = finite_number("jerk_fraction", r, "in (0, 0.5]", lambda v: 0.0 < v <= 0.5)
    peak = 1.0 / ((1.0 - r) * T)  # area: peak·(T - r·T)
    jerk = peak / (r * T)
    if r == 0.5:
        return PPoly([[jerk, -jerk], [0.0, peak]], [0.0, 0.5 * T, T])
    return PPoly([[jerk, 0.0, -jerk], [0.0, peak, peak]], [0.0, r * T, (1.0 - r) * T, T])


def _boxes(amplitudes: np.ndarray, times: np.ndarray, length: float) -> PPoly:
    """Σ_i amplitudes[i]/length on [times[i], times[i] + length): piecewise constant."""
    from scipy.interpolate import PPoly  # imported here: scipy.interpolate costs ~0.2 s at start-up

    edges = np.sort(np.concatenate([times, times + length]))
    edges = edges[np.concatenate([[True], np.diff(edges) > _BREAK_MERGE])]
    middle = 0.5 * (edges[:-1] + edges[1:])
    inside = (middle[None, :] >= times[:, None]) & (middle[None, :] < times[:, None] + length)
    return PPoly((amplitudes @ inside / length)[None, :], edges)


def peak(deceleration: PPoly) -> float:
    """1/s, the largest â of a piecewise-linear shape (at a breakpoint): × w, the peak deceleration."""
    return float(np.max(deceleration(deceleration.x)))


def mean_time(deceleration: PPoly) -> float:
    """s, τ̄ = ∫τ â dτ = T - ∫∫â of a shape on [0, T] (∫â = 1): the stop covers w·τ̄."""
    T = deceleration.x[-1]
    return float(T - deceleration.antiderivative(2)(T))


def stop_drive(deceleration: PPoly, speed: float, t_brake: float, start: float = 0.0) -> Piecewise:
    """One joint's motion: speed `speed` from q = `start` at t = 0, then q'' = -speed·â(t - t_brake).

    deceleration: â on [0, T] (:func:`shape`).  speed: rad/s (m/s).  t_brake: s, ≥ 0.
    start: rad (m).  The joint is at rest from t_brake + T on, at start + speed·(t_brake + τ̄).
    """
    from scipy.interpolate import PPoly  # imported here: scipy.interpolate costs ~0.2 s at start-up

    if not isinstance(deceleration, PPoly) or deceleration.c.ndim != 2 or deceleration.x[0] != 0.0:
        raise ModelError(
            f"`deceleration` must be a scalar PPoly starting at τ = 0 (rfemb.analysis._shaping.shape), "
            f"got {deceleration!r}"
        )
    speed, start = finite_number("speed", speed), finite_number("start", start)
    t_brake = finite_number("t_brake", t_brake, "a finite number ≥ 0 s", lambda v: v >= 0.0)
    acc_x = t_brake + deceleration.x
    acc_c = -speed * deceleration.c
    if t_brake > 0.0:  # phase A: q'' = 0
        acc_x = np.concatenate([[0.0], acc_x])
        acc_c = np.hstack([np.zeros((acc_c.shape[0], 1)), acc_c])
    velocity = PPoly(acc_c, acc_x).antiderivative()  # continuous, 0 at t = 0
    velocity.c[-1] += speed
    position = velocity.antiderivative()
    position.c[-1] += start
    return Piecewise.from_ppoly(position)


def shaped_scenario(
    scenario: Scenario, profile: str, duration: float, *, mode: Mode | None = None, jerk_fraction: float = JERK_FRACTION
) -> Scenario:
    """`scenario` with every braked joint stopping by `profile` in `duration` s, at the same pose.

    The braked joints are those with a :class:`rfemb.model.Braking` drive; they keep their
    phase-A speeds and total displacements. t_bo = T_eq - τ̄, t_bf = t_bo + duration, and
    the time simulated after the stop is the scenario's. `mode`: the design mode of "zv"
    and "zvd" (default :func:`first_mode` of `scenario`). `braking_time` becomes `duration`.
    """
    braked = _braked(scenario)
    if profile in ("zv", "zvd") and mode is None:
        mode = first_mode(scenario)
    deceleration = shape(profile, duration, mode=mode, jerk_fraction=jerk_fraction)
    t_brake = scenario.equivalent_time - mean_time(deceleration)
    if t_brake < 0.0:
        raise ModelError(
            f"a {profile!r} stop of {duration:g} s covers w·{mean_time(deceleration):.6g} s, more than "
            f"the scenario's w·T_eq (T_eq = {scenario.equivalent_time:g} s): it would start before t = 0"
        )
    drives = scenario.drives | {j: stop_drive(deceleration, d.speed, t_brake, d.start) for j, d in braked.items()}
    t_stop = float(t_brake + deceleration.x[-1])  # the drives' last breakpoint, to the bit
    return dataclasses.replace(
        scenario,
        drives=drives,
        braking_time=float(duration),
        t_brake=t_brake,
        t_stop=t_stop,
        t_end=t_stop + (scenario.t_end - scenario.t_stop),
    )


def peak_decelerations(
    scenario: Scenario,
    duration: float,
    *,
    profiles=PROFILES,
    mode: Mode | None = None,
    jerk_fraction: float = JERK_FRACTION,
) -> dict[str, np.ndarray]:
    """Each shape's largest deceleration lasting `duration` s, per type of braked joint.

    Returns {joint type: (P,)}, one entry per :class:`rfemb.model.JointKind` among the
    scenario's braked joints, "revolute" first: the fastest joint of that type's |w|·max â,
    in :data:`UNITS` (rad/s² revolute, m/s² prismatic; an angle's and a length's rate are
    never compared). NaN where a shape cannot be that short. `mode`: the design mode of
    "zv" and "zvd" (default :func:`first_mode` of `scenario`).
    """
    fastest: dict[JointKind, float] = {}
    for j, drive in _braked(scenario).items():
        kind = JointKind(int(scenario.model.kind[j]))
        fastest[kind] = max(fastest.get(kind, 0.0), abs(drive.speed))
    if mode is None and any(p in ("zv", "zvd") for p in profiles):
        mode = first_mode(scenario)
    per_unit_speed = np.array(
        [
            peak(shape(p, duration, mode=mode, jerk_fraction=jerk_fraction))
            if duration > minimum_duration(p, mode)
            else math.nan
            for p in profiles
        ]
    )
    return {kind.name.lower(): fastest[kind] * per_unit_speed for kind in JointKind if kind in fastest}


def residual(case: Scenario) -> float:
    """m, residual tip range of `case` over its window (:func:`rfemb.analysis._metrics.residual_vibration`).

    The default modal integrator, whose exact linear tail gives the window's extrema
    exactly; where it refuses the motion (a stop so short and hard that the beam deflects
    beyond its limit) the general "modal-radau" instead (extrema from samples every
    1e-4 s), not SciPy's much slower Radau.
    """
    try:
        result = case.simulate(fallback="raise")
    except ModalNotApplicable:
        result = case.simulate(method="modal-radau")
    return case.residual(result, joints=()).tip_range


@dataclass(frozen=True, eq=False)
class StopComparison:
    """Residual tip range per stop shape and duration, nominal and with the stiffness off.

    Residual triples are (nominal, soft, stiff): the true stiffness k, k·(1 - e), k·(1 + e),
    the stop always designed with the nominal first mode. P = len(profiles), N durations;
    NaN where a shape cannot be that short (ZV, ZVD).

    Attributes:
      profiles: the shapes.  durations: (N,) s.  mode: the design mode.
      jerk_fraction: the S-curve's r.  stiffness_error: e.
      curves: (P, 3, N) m, the residual triples over the durations.
      reference_duration: s, the paper's constant-deceleration braking at its optimum: the
        constant stop's local minimum nearest the scenario's braking length
        (:func:`rfemb.analysis._optimize.optimize_braking`).  at_reference: (P, 3) m, every shape
        lasting that long.  reference_peak: :func:`peak_decelerations` there, {joint type:
        (P,)}, rad/s² for "revolute", m/s² for "prismatic".
      best_duration: (P,) s, each shape's least nominal residual over the durations (grid
        minimum refined by bounded Brent to 1e-5 s, or the reference duration if lower).
        at_best: (P, 3) m, there.
      n_simulations: residuals computed.  wall_time_s: the whole comparison.
    """

    profiles: tuple[str, ...]
    durations: np.ndarray
    mode: Mode
    jerk_fraction: float
    stiffness_error: float
    curves: np.ndarray
    reference_duration: float
    at_reference: np.ndarray
    reference_peak: dict
    best_duration: np.ndarray
    at_best: np.ndarray
    n_simulations: int
    wall_time_s: float

    def rows(self) -> list[dict]:
        """The summary table, one dict per shape (durations s, residuals mm, peak decelerations
        per braked joint type: `reference_peak_deceleration_rad_s2` of the revolute joints,
        `..._m_s2` of the prismatic ones)."""
        e = f"{100 * self.stiffness_error:g}"
        out = []
        for i, p in enumerate(self.profiles):
            ref, best = 1e3 * self.at_reference[i], 1e3 * self.at_best[i]
            peaks = {
                f"reference_peak_deceleration_{_column_unit(kind)}": float(values[i])
                for kind, values in self.reference_peak.items()
            }
            out.append(
                {
                    "profile": p,
                    "reference_duration_s": self.reference_duration,
                    **peaks,
                    "reference_mm": ref[0],
                    f"reference_k-{e}%_mm": ref[1],
                    f"reference_k+{e}%_mm": ref[2],
                    "best_duration_s": float(self.best_duration[i]),
                    "best_mm": best[0],
                    f"best_k-{e}%_mm": best[1],
                    f"best_k+{e}%_mm": best[2],
                }
            )
        return out


def _column_unit(kind: str) -> str:
    """A joint type's deceleration unit as a column-name suffix: rad_s2, m_s2."""
    return UNITS[kind].replace("/", "_").replace("²", "2")


class _Residuals:
    """Residual triples of one shape at any duration (memoised)."""

    def __init__(self, beams: tuple[Scenario, ...], profile: str, mode: Mode, jerk_fraction: float):
        self.beams, self.profile, self.mode, self.jerk_fraction = beams, profile, mode, jerk_fraction
        self.memo: dict = {}

    def __call__(self, duration: float, beam: int = 0) -> float:
        if not duration > minimum_duration(self.profile, self.mode):
            return math.nan
        key = (float(duration), beam)
        if key not in self.memo:
            case = shaped_scenario(
                self.beams[beam], self.profile, float(duration), mode=self.mode, jerk_fraction=self.jerk_fraction
            )
            self.memo[key] = residual(case)
        return self.memo[key]

    def triple(self, duration: float) -> np.ndarray:
        return np.array([self(duration, beam) for beam in range(len(self.beams))])

    def best(self, durations: np.ndarray, values: np.ndarray, candidate: float) -> float:
        """The least residual's duration: the grid's best refined by bounded Brent between its
        neighbours, or `candidate` (a duration known to be good) if that is lower."""
        i = int(np.nanargmin(values))
        lo = max(durations[max(i - 1, 0)], minimum_duration(self.profile, self.mode) + 1e-6)
        hi = durations[min(i + 1, durations.size - 1)]
        from scipy.optimize import minimize_scalar  # imported here: scipy.optimize costs ~0.2 s at start-up

        found = minimize_scalar(self, bounds=(lo, hi), method="bounded", options={"xatol": 1e-5})
        picks = [(values[i], float(durations[i])), (found.fun, float(found.x))]
        if durations[0] <= candidate <= durations[-1] and candidate > minimum_duration(self.profile, self.mode):
            picks.append((self(candidate), float(candidate)))
        return min(picks)[1]


def compare_stops(
    scenario: Scenario,
    durations,
    *,
    profiles=PROFILES,
    jerk_fraction: float = JERK_FRACTION,
    stiffness_error: float = STIFFNESS_ERROR,
) -> StopComparison:
    """Residual tip range of each stop shape over `durations` (N ≥ 3 increasing, s), at the
    paper's optimum and at each shape's best, for the nominal beam and the stiffness ±e off.

    Every stop is designed with the nominal beam's first mode (:func:`first_mode`) and ends
    at the scenario's final pose; the soft and stiff beams are
    :func:`rfemb.analysis._robust.perturbed_scenario` (every SDE's stiffness × (1 ∓ e), recorded in
    their ``parameters["perturbation"]``).
    """
    start = time.perf_counter()
    times = _check_durations(durations)
    profiles = tuple(profiles)
    for p in profiles:
        _check_profile(p, None, need_mode=False)
    error = finite_number("stiffness_error", stiffness_error, "in (0, 1)", lambda v: 0.0 < v < 1.0)
    _braked(scenario)
    beams = (scenario, perturbed_scenario(scenario, 1.0 - error), perturbed_scenario(scenario, 1.0 + error))
    mode = first_mode(scenario)
    shapes = [_Residuals(beams, p, mode, jerk_fraction) for p in profiles]
    for r in shapes:  # every stop fits the scenario (the longest starts braking earliest), before any work
        shaped_scenario(scenario, r.profile, float(times[-1]), mode=mode, jerk_fraction=jerk_fraction)
    reference = optimize_braking(scenario).braking_time
    curves = np.array([[[r(b, beam) for b in times] for beam in range(3)] for r in shapes])
    best = np.array([r.best(times, curves[i, 0], reference) for i, r in enumerate(shapes)])
    peaks = peak_decelerations(scenario, reference, profiles=profiles, mode=mode, jerk_fraction=jerk_fraction)
    return StopComparison(
        profiles,
        times.copy(),
        mode,
        float(jerk_fraction),
        error,
        curves,
        reference,
        np.array([r.triple(reference) for r in shapes]),
        peaks,
        best,
        np.array([r.triple(b) for r, b in zip(shapes, best)]),
        sum(len(r.memo) for r in shapes),
        time.perf_counter() - start,
    )


def _check_durations(durations) -> np.ndarray:
    times = finite_values(
        "durations", durations, "(s), at least 3, increasing", lambda v: v.size >= 3 and (np.diff(v) > 0).all()
    )
    if times[0] <= 0.0:
        raise ModelError(f"`durations` must be > 0 s, got {times[0]!r}")
    return times


def _braked(scenario: Scenario) -> dict:
    braked = {j: d for j, d in scenario.drives.items() if isinstance(d, Braking)}
    if not braked:
        raise ModelError(f"scenario {scenario.name!r} has no braking drive: there is no stop to reshape")
    return braked


def _check_profile(profile, mode, *, need_mode: bool = True) -> None:
    if profile not in PROFILES:
        raise ModelError(f"stop profile must be one of {', '.join(PROFILES)}, got {profile!r}")
    if need_mode and profile in ("zv", "zvd") and not isinstance(mode, Mode):
        raise ModelError(f"a {profile!r} stop needs the design `mode` (rfemb.analysis._shaping.Mode), got {mode!r}")
