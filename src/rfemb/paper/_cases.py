"""The numbers of the paper's study as rfemb computes them (what the figures and the report show).

* :func:`run_case`: one simulated braking length and its residual vibration (DESIGN §3).
* :func:`compute_numbers`: everything the report prints (:class:`StudyNumbers`): the final
  poses' modes, the planar sweeps, rfemb's optima, the beams implied by the paper's pairs, the
  discretisation study and classical versus modified RFE (:mod:`rfemb.paper._comparisons`),
  and a SciPy-Radau cross-check.
"""

from __future__ import annotations

import dataclasses
import math
import time
import warnings
from dataclasses import dataclass, field

import numpy as np

from rfemb._errors import FallbackWarning
from rfemb.analysis import BrakingOptimum, Scenario, braking_sweep, local_minima, optimize_braking
from rfemb.dynamics import frame_position, linearize, orientations, positions
from rfemb.integrate import SimulationResult
from rfemb.paper._comparisons import classical_vs_modified, discretisation_study, euler_bernoulli_frequencies
from rfemb.paper._explain import explain
from rfemb.paper._scenarios import PAPER, PLANAR_BEAM, planar, spatial

__all__ = [
    "Case",
    "Optimum",
    "ImpliedBeam",
    "SweepCurve",
    "StudyNumbers",
    "STEEL_DENSITY",
    "run_case",
    "scaled_beam",
    "sweep_curve",
    "implied_beam",
    "compute_numbers",
]

STEEL_DENSITY = 7850.0
"""kg/m³, steel's density (the report's Euler–Bernoulli f₁ of a steel beam with the printed EI)."""

OPTIMA = {
    "planar_c1": ("planar c = 1", "optimum planar c = 1", "planar", PAPER["planar_c1_pair"][0], 1.0, None),
    "planar_c5": ("planar c = 5", "optimum planar c = 5", "planar", PAPER["planar_c5_pair"][0], 5.0, None),
    "spatial_tip": ("spatial c = 10, tip", "optimum spatial (tip)", "spatial", PAPER["spatial_pair"][0], 10.0, None),
    "spatial_j6": (
        "spatial c = 10, joint 6",
        "optimum spatial (joint 6)",
        "spatial",
        PAPER["spatial_pair"][0],
        10.0,
        5,
    ),
    "spatial_j7": (
        "spatial c = 10, joint 7",
        "optimum spatial (joint 7)",
        "spatial",
        PAPER["spatial_pair"][0],
        10.0,
        6,
    ),
}
"""Optimum key -> (label, timed step, scenario, baseline Δt_b s, c N·m·s/rad, 0-based joint or None for the tip)."""

FACTORIES = {"planar": planar, "spatial": spatial}
"""Scenario name -> its factory (braking_time, damping)."""


@dataclass(frozen=True, eq=False)
class Case:
    """One simulated braking length.

    Attributes:
      scenario: the case.  result: its simulation ("modal").
      tip_range_mm: residual tip range (DESIGN §3).  joint_range_mrad: paper joint number ->
        residual range of that SDE coordinate.
    """

    scenario: Scenario
    result: SimulationResult
    tip_range_mm: float
    joint_range_mrad: dict

    @property
    def braking_time(self) -> float:
        """Δt_b, s."""
        return self.scenario.braking_time


def run_case(scenario: Scenario) -> Case:
    """Simulate `scenario` and measure its residual vibration (DESIGN §3)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FallbackWarning)  # the result records the fallback
        result = scenario.simulate()
    vib = scenario.residual(result)
    return Case(scenario, result, 1e3 * vib.tip_range, {j + 1: 1e3 * v for j, v in vib.joint_range.items()})


def scaled_beam(scenario: Scenario, *, stiffness: float = 1.0, mass: float = 1.0) -> Scenario:
    """The same scenario with every SDE stiffness × `stiffness` and the masses and inertias
    of the bodies moved by the free (SDE) joints × `mass` (the clamped RFE_0 is kept)."""
    model = scenario.model
    free = scenario.system.free
    masses, inertia = model.mass.copy(), model.inertia.copy()
    masses[free] *= mass
    inertia[free] *= mass
    arrays = {"stiffness": model.stiffness * stiffness, "mass": masses, "inertia": inertia}
    for a in arrays.values():
        a.setflags(write=False)  # read-only like the compiled model's (the compiled kernels' signature)
    new = dataclasses.replace(model, **arrays)
    return dataclasses.replace(scenario, model=new)


@dataclass(frozen=True)
class Optimum:
    """Summary of a :class:`rfemb.analysis.BrakingOptimum` (lengths s, residuals mm or mrad).

    Attributes:
      label: e.g. "planar c = 1".  objective: "tip" or "joint:N".  unit: "mm" or "mrad".
      baseline: the paper's length, s.  braking_time: the optimum, s.  value, baseline_value:
        the objective there and at the baseline.  reduction_factor: baseline_value / value.
      tip_range_mm: residual tip range at the optimum.  estimate: n·T₁, s.  mode_number: n.
      period: T₁, s.  damping_ratio: ζ₁.  linear_optimum: the linear model's optimum, s.
      explanation: :func:`rfemb.paper._explain.explain`.  n_simulations, wall_time_s: its cost.
    """

    label: str
    objective: str
    unit: str
    baseline: float
    braking_time: float
    value: float
    baseline_value: float
    reduction_factor: float
    tip_range_mm: float
    estimate: float
    mode_number: int
    period: float
    damping_ratio: float
    linear_optimum: float
    explanation: str
    n_simulations: int
    wall_time_s: float

    @classmethod
    def of(cls, label: str, opt: BrakingOptimum, name: str) -> Optimum:
        """The summary of `opt`, an optimum of the scenario called `name`."""
        unit = "mm" if opt.objective == "tip" else "mrad"
        return cls(
            label,
            opt.objective,
            unit,
            opt.baseline,
            opt.braking_time,
            1e3 * opt.value,
            1e3 * opt.baseline_value,
            opt.reduction_factor,
            1e3 * opt.tip_range,
            opt.estimate,
            opt.mode_number,
            opt.period,
            opt.diagnosis.damping_ratio,
            opt.diagnosis.linear_optimum,
            explain(opt, name),
            opt.n_simulations,
            opt.wall_time_s,
        )


@dataclass(frozen=True)
class ImpliedBeam:
    """The planar beam whose residual minimum sits at the paper's braking length.

    Attributes:
      damping: c.  target: s, the paper's choice (0.509 s for c = 1).  pair: the paper's pair.
      stiffness_factor: s_k, SDE stiffness × s_k (EI × s_k) puts rfemb's optimum at `target`
        (secant iterations on the optimiser's answer).  optimum: s, the optimum reached.
      iterations: optimiser runs.  frequency_hz, period_s: f₁, T₁ of that beam (final pose).
      tip_mm: (2,) residual tip range of that beam at the paper's pair.  ratio: second / first.
      mass_optimum: s, optimum of the beam with the SDE stiffness kept and the element masses
        and inertias × 1/s_k instead (the same k/m; gravity loads differ).
    """

    damping: float
    target: float
    pair: tuple
    stiffness_factor: float
    optimum: float
    iterations: int
    frequency_hz: float
    period_s: float
    tip_mm: tuple
    ratio: float
    mass_optimum: float


@dataclass(frozen=True)
class SweepCurve:
    """A braking sweep: lengths (N,) s, residual tip range (N,) mm, its sampled local minima
    ((Δt_b s, mm) pairs), T₁ s, and the sweep's wall time s; at damping c N·m·s/rad."""

    damping: float
    braking_times: np.ndarray
    tip_mm: np.ndarray
    minima: tuple
    period_s: float
    wall_time_s: float


@dataclass(frozen=True)
class StudyNumbers:
    """Everything the report prints (lengths s, tip mm, joints mrad, frequencies Hz).

    Attributes:
      quick: reduced resolution (tests).  cases: (scenario name, c, Δt_b) ->
        (tip range, {paper joint: range}).  planar_hz, spatial_hz: lowest frequencies at the
        final pose.  planar_period, spatial_period: T₁.
      optima: key -> :class:`Optimum`.  implied: c -> :class:`ImpliedBeam`.
      sweeps: c -> :class:`SweepCurve`.  discretisation: list of
        :class:`rfemb.paper._comparisons.DiscretisationCase`.  comparison:
        :class:`rfemb.paper._comparisons.ComparisonResult`.  spatial_axes: paper joint -> (3,) world
        axis of that SDE joint at the spatial final pose; "beam" -> the beam's direction there.
      radau: Δt_b -> planar c = 1 residual tip range with SciPy's Radau (cross-check; empty
        in a quick run).  steel_hz: Euler–Bernoulli f₁ of the planar beam with the printed EI
        and steel's density.  timings: step -> s.
    """

    quick: bool
    cases: dict
    planar_hz: np.ndarray
    planar_period: float
    spatial_hz: np.ndarray
    spatial_period: float
    optima: dict
    implied: dict
    sweeps: dict
    discretisation: list
    comparison: object
    spatial_axes: dict
    radau: dict
    steel_hz: float
    timings: dict = field(default_factory=dict)

    def tip(self, name: str, damping: float, braking: float) -> float:
        """Residual tip range, mm, of the case (name, c, Δt_b)."""
        return self.cases[(name, float(damping), float(braking))][0]

    def joint(self, name: str, damping: float, braking: float, joint: int) -> float:
        """Residual range, mrad, of paper joint `joint` in the case (name, c, Δt_b)."""
        return self.cases[(name, float(damping), float(braking))][1][joint]


def sweep_curve(damping: float, braking_times) -> SweepCurve:
    """Batched planar sweep (:func:`rfemb.analysis.braking_sweep`) at damping c over (N,) lengths, s."""
    scenario = planar(float(np.mean(braking_times)), damping)
    res = braking_sweep(scenario, braking_times)
    tip = 1e3 * res.tip_range
    minima = tuple((float(res.braking_times[i]), float(tip[i])) for i in local_minima(tip))
    return SweepCurve(
        float(damping), res.braking_times, tip, minima, float(scenario.modes().periods_s[0]), res.wall_time_s
    )


def implied_beam(
    damping: float, pair: tuple, start: float, *, iterations: int = 5, xtol: float = 1e-5, mass_check: bool = True
) -> ImpliedBeam:
    """Scale the planar SDE stiffness until rfemb's optimum near `pair[0]` sits there.

    The optimum scales like T₁ ∝ 1/√k: starting from rfemb's optimum `start` (s) of the
    printed beam, each step multiplies the factor by (optimum / target)²; at most
    `iterations` optimiser runs, stopping within `xtol`. The reported optimum is that of
    the reported factor. `mass_check`: also optimise the beam with k kept and the masses
    × 1/factor.
    """
    target = float(pair[0])
    base = planar(target, damping)
    factor, optimum, runs = (start / target) ** 2, math.nan, 0
    while runs < max(1, iterations):
        optimum = optimize_braking(scaled_beam(base, stiffness=factor), near=target).braking_time
        runs += 1
        if abs(optimum - target) <= xtol or runs == iterations:
            break
        factor *= (optimum / target) ** 2
    stiff = scaled_beam(base, stiffness=factor)
    modes = stiff.modes()
    res = braking_sweep(stiff, list(pair))
    tip = tuple(float(v) for v in 1e3 * res.tip_range)
    mass_opt = (
        optimize_braking(scaled_beam(base, mass=1.0 / factor), near=target).braking_time if mass_check else math.nan
    )
    return ImpliedBeam(
        float(damping),
        target,
        tuple(pair),
        factor,
        optimum,
        runs,
        float(modes.frequencies_hz[0]),
        float(modes.periods_s[0]),
        tip,
        tip[1] / tip[0],
        mass_opt,
    )


class _Steps:
    """Runs the named steps of :func:`compute_numbers`, telling `progress` and timing each (s)."""

    def __init__(self, progress):
        self.say = progress or (lambda _msg: None)
        self.timings: dict[str, float] = {}

    def __call__(self, name: str, fn, *args, **kw):
        self.say(name)
        t0 = time.perf_counter()
        out = fn(*args, **kw)
        self.timings[name] = time.perf_counter() - t0
        return out


def _optima(step: _Steps) -> dict:
    """Key -> :class:`Optimum` of :data:`OPTIMA`."""
    optima = {}
    for key, (label, name, scenario, baseline, damping, joint) in OPTIMA.items():
        opt = step(name, optimize_braking, FACTORIES[scenario](baseline, damping), joint=joint)
        optima[key] = Optimum.of(label, opt, scenario)
    return optima


def _implied_beams(step: _Steps, optima: dict, quick: bool) -> dict:
    """c -> :class:`ImpliedBeam` for the paper's planar pairs, from rfemb's optima."""
    fit = {"iterations": 1, "mass_check": False} if quick else {}
    return {
        c: step(f"implied beam c = {c:g}", implied_beam, c, PAPER[key], optima[opt].braking_time, **fit)
        for c, key, opt in ((1.0, "planar_c1_pair", "planar_c1"), (5.0, "planar_c5_pair", "planar_c5"))
    }


def _studies(step: _Steps, quick: bool) -> tuple[list, object]:
    """(discretisation study, classical versus modified RFE), smaller in a quick run."""
    disc = step(
        "discretisation study",
        discretisation_study,
        **({"sections": (10, 20), "coarse": 11, "fine": 11} if quick else {}),
    )
    comparison = step("classical vs modified", classical_vs_modified, **({"sections": 5, "repeat": 1} if quick else {}))
    return disc, comparison


def compute_numbers(cases: dict, *, quick: bool = False, progress=None) -> StudyNumbers:
    """The report's numbers; `cases` maps (name, c, Δt_b) -> :class:`Case` (the figures' cases).

    Args:
      cases: the simulated cases of the figures.
      quick: coarser sweeps and studies, fewer optimiser iterations (for tests).
      progress: callable(str) told about each step, or None.
    """
    step = _Steps(progress)
    p_modes, s_modes = planar().modes(), spatial().modes()
    n_sweep = 41 if quick else 201
    sweeps = {c: step(f"sweep c = {c:g}", sweep_curve, c, np.linspace(0.40, 0.60, n_sweep)) for c in (1.0, 5.0)}
    optima = _optima(step)
    implied = _implied_beams(step, optima, quick)
    disc, comparison = _studies(step, quick)
    radau = (
        {}
        if quick
        else {b: step(f"Radau cross-check {b} s", _radau_tip, planar(b, 1.0)) for b in PAPER["planar_c1_pair"]}
    )
    area = math.pi * PLANAR_BEAM["diameter"] ** 2 / 4.0
    steel = float(euler_bernoulli_frequencies(1, mass_per_length=STEEL_DENSITY * area)[0])
    return StudyNumbers(
        quick=quick,
        cases={k: (c.tip_range_mm, dict(c.joint_range_mrad)) for k, c in cases.items()},
        planar_hz=p_modes.frequencies_hz[:3].copy(),
        planar_period=float(p_modes.periods_s[0]),
        spatial_hz=s_modes.frequencies_hz[:4].copy(),
        spatial_period=float(s_modes.periods_s[0]),
        optima=optima,
        implied=implied,
        sweeps=sweeps,
        discretisation=disc,
        comparison=comparison,
        spatial_axes=_final_axes(spatial()),
        radau=radau,
        steel_hz=steel,
        timings=step.timings,
    )


def _radau_tip(scenario: Scenario) -> float:
    """Residual tip range, mm, with SciPy's Radau (default tolerances) instead of "modal"."""
    return 1e3 * scenario.residual(scenario.simulate(method="Radau")).tip_range


def _final_axes(scenario: Scenario) -> dict:
    """Paper joint -> (3,) world axis of each residual SDE joint at the final equilibrium; "beam" -> beam direction."""
    q = linearize(scenario.system, scenario.t_stop).q
    T, T_parent = orientations(scenario.model, q)
    _, origin, _ = positions(scenario.model, q, T, T_parent)
    axes = {j + 1: T_parent[j] @ scenario.model.axis[j] for j in scenario.residual_joints}
    beam = frame_position(scenario.model, q, scenario.tip_frame) - origin[scenario.residual_joints[0]]
    axes["beam"] = beam / np.linalg.norm(beam)
    return axes
