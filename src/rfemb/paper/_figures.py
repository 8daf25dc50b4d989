"""The paper's numerical study reproduced: figures, animation, report.

:func:`make_figures` simulates the paper's cases with the default "modal" integrator and
writes, into one directory:

* Fig. 8 (planar, c = 5: SDE joint 4 for Δt_b = 0.507 and 0.466 s), Fig. 9 (c = 1:
  0.509 and 0.469 s), Fig. 10 (c = 1: tip vertical position after the stop, about its
  final equilibrium, same pair), Fig. 12 and 13 (spatial, c = 10: joints 6 and 7 for
  Δt_b = 2.0 and 1.9 s); the two cases of a figure share their scales, and the phases
  A (constant speed), B (braking) and C (stopped) are shaded. PNG and PDF each.
* Sweeps of the residual tip range over Δt_b = 0.40-0.60 s for c = 1 and c = 5 (log
  scale, n·T₁ marked, local minima labelled, the paper's pair and rfemb's optimum marked).
* An animated GIF of the planar motion with the beam's deflection magnified.
* A Markdown report (:func:`write_report`) with one table of the paper's numbers and
  rfemb's side by side, the explanation of every difference, and the tables of the
  discretisation study and of classical versus modified RFE (:mod:`rfemb.paper._comparisons`).

matplotlib (the ``plot`` extra) is imported only here, lazily, and used through its Agg
canvas (no pyplot, no global backend switch).
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rfemb.analysis._minima import local_minima
from rfemb._version import __version__
from rfemb._errors import ModelError
from rfemb.dynamics._kinematics import frame_position, orientations, positions
from rfemb.analysis._metrics import residual_vibration
from rfemb.analysis._modes import natural_modes
from rfemb.dynamics._linearize import linearize
from rfemb.analysis._optimize import BrakingOptimum, optimize_braking
from rfemb.paper._explain import explain
from rfemb.dynamics._partitioned import PartitionedSystem, initial_equilibrium
from rfemb.analysis._scenario import Scenario
from rfemb.paper._scenarios import PLANAR_BEAM, planar, spatial
from rfemb.integrate._simulate import SimulationResult
from rfemb.analysis._sweep import braking_sweep

__all__ = ["PAPER", "Case", "Optimum", "ImpliedBeam", "SweepCurve", "StudyNumbers", "FiguresResult",
           "make_figures", "compute_numbers", "write_report", "table_rows", "scaled_beam"]

PAPER = {
    "planar_c1_pair": (0.509, 0.469),
    "planar_c5_pair": (0.507, 0.466),
    "spatial_pair": (2.0, 1.9),
    "planar_c1_tip_mm": (0.12, 3.0),
    "planar_c1_ratio": 25.0,
}
"""What the paper reports: the braking pairs (s, the first one being the paper's choice)
and, for the planar c = 1 pair, the residual tip ranges (mm, "about") and their ratio."""

PLOT_DPI = 110
"""dpi of the PNG figures (moderate: they are committed under docs/figures)."""

GIF_DPI = 80
"""dpi of the animation frames."""

MAGNIFY = 50.0
"""Factor on the SDE angles in the animation (the beam's deflection magnified)."""

SAMPLE_DT = 5e-4
"""s, spacing of the plotted time series (from the continuous solution)."""

_PHASE_COLOURS = {"A": "#4c72b0", "B": "#dd8452", "C": "#55a868"}


# -- simulated cases -----------------------------------------------------------------------------------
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
        return self.scenario.braking_time


def run_case(scenario: Scenario) -> Case:
    """Simulate `scenario` and measure its residual vibration (DESIGN §3)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = scenario.simulate()
    vib = residual_vibration(result, scenario.window, frame=scenario.tip_frame, vertical=scenario.vertical,
                             joints=scenario.residual_joints)
    return Case(scenario, result, 1e3 * vib.tip_range, {j + 1: 1e3 * v for j, v in vib.joint_range.items()})


def scaled_beam(scenario: Scenario, *, stiffness: float = 1.0, mass: float = 1.0) -> Scenario:
    """The same scenario with every SDE stiffness × `stiffness` and the masses and inertias
    of the bodies moved by the free (SDE) joints × `mass` (the clamped RFE_0 is kept)."""
    model = scenario.model
    free = PartitionedSystem(model, scenario.drives).free
    masses, inertia = model.mass.copy(), model.inertia.copy()
    masses[free] *= mass
    inertia[free] *= mass
    arrays = {"stiffness": model.stiffness * stiffness, "mass": masses, "inertia": inertia}
    for a in arrays.values():
        a.setflags(write=False)  # read-only like the compiled model's (the compiled kernels' signature)
    new = dataclasses.replace(model, **arrays)
    return dataclasses.replace(scenario, model=new)


# -- numbers of the report -----------------------------------------------------------------------------
@dataclass(frozen=True)
class Optimum:
    """Summary of a :class:`rfemb.analysis._optimize.BrakingOptimum` (lengths s, residuals mm or mrad)."""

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
        return cls(label, opt.objective, unit, opt.baseline, opt.braking_time, 1e3 * opt.value,
                   1e3 * opt.baseline_value, opt.reduction_factor, 1e3 * opt.tip_range, opt.estimate,
                   opt.mode_number, opt.period, opt.diagnosis.damping_ratio, opt.diagnosis.linear_optimum,
                   explain(opt, name), opt.n_simulations, opt.wall_time_s)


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
    """A braking sweep: lengths (N,) s, residual tip range (N,) mm, its sampled local minima."""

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
        final pose.  planar_period, spatial_period: T₁.  zeta: c -> ζ₁ of the planar beam.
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
        return self.cases[(name, float(damping), float(braking))][0]

    def joint(self, name: str, damping: float, braking: float, joint: int) -> float:
        return self.cases[(name, float(damping), float(braking))][1][joint]


def _first_modes(scenario: Scenario):
    system = PartitionedSystem(scenario.model, scenario.drives)
    return natural_modes(linearize(system, scenario.t_stop))


def sweep_curve(damping: float, braking_times) -> SweepCurve:
    """Batched planar sweep (:func:`rfemb.analysis._sweep.braking_sweep`) at damping c."""
    scenario = planar(float(np.mean(braking_times)), damping)
    res = braking_sweep(scenario, braking_times)
    tip = 1e3 * res.tip_range
    minima = tuple((float(res.braking_times[i]), float(tip[i])) for i in local_minima(tip))
    return SweepCurve(float(damping), res.braking_times, tip, minima, float(_first_modes(scenario).periods_s[0]),
                      res.wall_time_s)


def implied_beam(damping: float, pair: tuple, start: float, *, iterations: int = 5, xtol: float = 1e-5,
                 mass_check: bool = True) -> ImpliedBeam:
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
    modes = _first_modes(stiff)
    res = braking_sweep(stiff, list(pair))
    tip = tuple(float(v) for v in 1e3 * res.tip_range)
    mass_opt = optimize_braking(scaled_beam(base, mass=1.0 / factor), near=target).braking_time if mass_check \
        else math.nan
    return ImpliedBeam(float(damping), target, tuple(pair), factor, optimum, runs, float(modes.frequencies_hz[0]),
                       float(modes.periods_s[0]), tip, tip[1] / tip[0], mass_opt)


def compute_numbers(cases: dict, *, quick: bool = False, progress=None) -> StudyNumbers:
    """The report's numbers; `cases` maps (name, c, Δt_b) -> :class:`Case` (the figures' cases).

    Args:
      quick: coarser sweeps and studies, fewer optimiser iterations (for tests).
      progress: callable(str) told about each step, or None.
    """
    from rfemb.paper import _comparisons as studies

    say = progress or (lambda _msg: None)
    timings = {}

    def timed(name, fn, *args, **kw):
        say(name)
        t0 = time.perf_counter()
        out = fn(*args, **kw)
        timings[name] = time.perf_counter() - t0
        return out

    p_modes = _first_modes(planar())
    s_modes = _first_modes(spatial())
    n_sweep = 41 if quick else 201
    sweeps = {c: timed(f"sweep c = {c:g}", sweep_curve, c, np.linspace(0.40, 0.60, n_sweep)) for c in (1.0, 5.0)}
    optima = {
        "planar_c1": Optimum.of("planar c = 1", timed("optimum planar c = 1", optimize_braking, planar(0.509, 1.0)),
                                "planar"),
        "planar_c5": Optimum.of("planar c = 5", timed("optimum planar c = 5", optimize_braking, planar(0.507, 5.0)),
                                "planar"),
        "spatial_tip": Optimum.of("spatial c = 10, tip", timed("optimum spatial (tip)", optimize_braking, spatial(2.0)),
                                  "spatial"),
        "spatial_j6": Optimum.of("spatial c = 10, joint 6",
                                 timed("optimum spatial (joint 6)", optimize_braking, spatial(2.0), joint=5), "spatial"),
        "spatial_j7": Optimum.of("spatial c = 10, joint 7",
                                 timed("optimum spatial (joint 7)", optimize_braking, spatial(2.0), joint=6), "spatial"),
    }
    fit = {"iterations": 1, "mass_check": False} if quick else {}
    implied = {c: timed(f"implied beam c = {c:g}", implied_beam, c, PAPER[key], optima[opt].braking_time, **fit)
               for c, key, opt in ((1.0, "planar_c1_pair", "planar_c1"), (5.0, "planar_c5_pair", "planar_c5"))}
    disc = timed("discretisation study", studies.discretisation_study,
                 **({"sections": (10, 20), "coarse": 11, "fine": 11} if quick else {}))
    comparison = timed("classical vs modified", studies.classical_vs_modified,
                       **({"sections": 5, "repeat": 1} if quick else {}))
    radau = {} if quick else {b: timed(f"Radau cross-check {b} s", _radau_tip, planar(b, 1.0))
                              for b in PAPER["planar_c1_pair"]}
    area = math.pi * PLANAR_BEAM["diameter"] ** 2 / 4.0
    steel = float(studies.euler_bernoulli_frequencies(1, mass_per_length=7850.0 * area)[0])
    return StudyNumbers(
        quick=quick, cases={k: (c.tip_range_mm, dict(c.joint_range_mrad)) for k, c in cases.items()},
        planar_hz=p_modes.frequencies_hz[:3].copy(), planar_period=float(p_modes.periods_s[0]),
        spatial_hz=s_modes.frequencies_hz[:4].copy(), spatial_period=float(s_modes.periods_s[0]),
        optima=optima, implied=implied, sweeps=sweeps, discretisation=disc, comparison=comparison,
        spatial_axes=_final_axes(spatial()), radau=radau, steel_hz=steel, timings=timings)


def _radau_tip(scenario: Scenario) -> float:
    """Residual tip range, mm, with SciPy's Radau (default tolerances) instead of "modal"."""
    result = scenario.simulate(method="Radau")
    return 1e3 * residual_vibration(result, scenario.window, frame=scenario.tip_frame,
                                    vertical=scenario.vertical).tip_range


def _final_axes(scenario: Scenario) -> dict:
    """Paper joint -> (3,) world axis of each residual SDE joint at the final equilibrium; "beam" -> beam direction."""
    system = PartitionedSystem(scenario.model, scenario.drives)
    q = linearize(system, scenario.t_stop).q
    T, T_parent = orientations(scenario.model, q)
    _, origin, _ = positions(scenario.model, q, T, T_parent)
    axes = {j + 1: T_parent[j] @ scenario.model.axis[j] for j in scenario.residual_joints}
    beam = frame_position(scenario.model, q, scenario.tip_frame) - origin[scenario.residual_joints[0]]
    axes["beam"] = beam / np.linalg.norm(beam)
    return axes


# -- plots ---------------------------------------------------------------------------------------------
def _figure(width: float, height: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig, stem: Path, formats=("png", "pdf")) -> list[Path]:
    """Write `stem`.png and `stem`.pdf (atomically); returns the paths."""
    out = []
    for fmt in formats:
        path = stem.with_suffix(f".{fmt}")
        tmp = path.with_name(f".{path.name}.tmp")
        fig.savefig(tmp, format=fmt, dpi=PLOT_DPI)
        os.replace(tmp, path)
        out.append(path)
    return out


def _shade_phases(ax, scenario: Scenario, t_end: float) -> None:
    """Phases A [0, t_bo], B [t_bo, t_bf], C [t_bf, end] shaded and labelled."""
    from matplotlib.transforms import blended_transform_factory

    spans = {"A": (0.0, scenario.t_brake), "B": (scenario.t_brake, scenario.t_stop), "C": (scenario.t_stop, t_end)}
    top = blended_transform_factory(ax.transData, ax.transAxes)
    for name, (a, b) in spans.items():
        ax.axvspan(a, b, color=_PHASE_COLOURS[name], alpha=0.10, lw=0)
        ax.text(0.5 * (a + b), 0.97, name, transform=top, ha="center", va="top", fontsize=11, weight="bold",
                color=_PHASE_COLOURS[name])
    for t in (scenario.t_brake, scenario.t_stop):
        ax.axvline(t, color="0.4", lw=0.6, ls=":")


def plot_joint_pair(stem: Path, pair: tuple[Case, Case], joint: int, title: str) -> list[Path]:
    """SDE `joint` (paper numbering) against time for two cases side by side, same scales."""
    fig = _figure(11.0, 4.2)
    axes = fig.subplots(1, 2, sharey=True, sharex=True)
    for ax, case, tag in zip(axes, pair, "ab"):
        sc, res = case.scenario, case.result
        t = np.arange(0.0, sc.t_end, SAMPLE_DT)
        q, _ = res.state(t)
        ax.plot(t, 1e3 * q[:, joint - 1], color="k", lw=0.8)
        ax.margins(y=0.14)  # room for the phase labels above the curve
        _shade_phases(ax, sc, sc.t_end)
        ax.set_title(f"({tag}) Δt_b = {_s(sc.braking_time)} s: residual range {case.joint_range_mrad[joint]:.3g} mrad",
                     fontsize=10)
        ax.set_xlabel("time t (s)")
        ax.grid(True, alpha=0.3)
    axes[0].set_xlim(0.0, max(c.scenario.t_end for c in pair))
    axes[0].set_ylabel(f"SDE joint {joint} deflection (mrad)")
    fig.suptitle(title, fontsize=11)
    return _save(fig, stem)


def _tip_about_equilibrium(case: Case) -> tuple[np.ndarray, np.ndarray]:
    """(t - t_bf (M,), tip vertical coordinate minus its final static equilibrium (M,) mm) after the stop."""
    sc, res = case.scenario, case.result
    t = np.arange(sc.t_stop, sc.t_end, SAMPLE_DT / 2)
    q, _ = res.state(t)
    tip = frame_position(sc.model, q, sc.tip_frame)[:, sc.vertical]
    q_eq = res.state([sc.t_end])[0][0]
    q_eq[res.free] = initial_equilibrium(res.system, sc.t_end)
    tip_eq = frame_position(sc.model, q_eq, sc.tip_frame)[sc.vertical]
    return t - sc.t_stop, 1e3 * (tip - tip_eq)


def plot_tip_pair(stem: Path, pair: tuple[Case, Case], title: str) -> list[Path]:
    """Tip vertical position in phase C about its final equilibrium, two cases, same scales."""
    from rfemb.analysis._scenario import WINDOW_DELAY

    fig = _figure(11.0, 4.0)
    axes = fig.subplots(1, 2, sharey=True, sharex=True)
    for ax, case, tag in zip(axes, pair, "ab"):
        t, y = _tip_about_equilibrium(case)
        ax.plot(t, y, color="k", lw=0.8)
        ax.axvspan(0.0, WINDOW_DELAY, color="0.5", alpha=0.2, lw=0)
        ax.text(WINDOW_DELAY, 0.03, " window →", transform=ax.get_xaxis_transform(), fontsize=8, color="0.3")
        ax.set_title(f"({tag}) Δt_b = {case.braking_time:g} s: residual tip range {case.tip_range_mm:.3g} mm",
                     fontsize=10)
        ax.set_xlabel("time after the stop t − t_bf (s)")
        ax.grid(True, alpha=0.3)
    axes[0].set_xlim(0.0, min(c.scenario.t_end - c.scenario.t_stop for c in pair))
    axes[0].set_ylabel("tip vertical position − final equilibrium (mm)")
    fig.suptitle(title, fontsize=11)
    return _save(fig, stem)


def plot_sweep(stem: Path, curve: SweepCurve, pair: tuple[Case, Case], optimum: Optimum, title: str) -> list[Path]:
    """Residual tip range (log) against Δt_b: n·T₁, local minima, the paper's pair, rfemb's optimum."""
    from matplotlib.ticker import FuncFormatter

    b, r, period = curve.braking_times, curve.tip_mm, curve.period_s
    fig = _figure(9.5, 5.6)
    ax = fig.add_subplot()
    ax.semilogy(b, r, "-", color="C0", lw=1.2, label=f"residual tip range ({b.size} cases)")
    first = math.ceil(b[0] / period)
    for n in range(first, math.floor(b[-1] / period) + 1):
        ax.axvline(n * period, color="C3", ls="--", lw=0.8, label="n·T₁ (modal estimate)" if n == first else None)
        ax.annotate(f"{n}T₁ = {n * period:.4f} s", (n * period, 1.0), xycoords=("data", "axes fraction"),
                    ha="center", va="bottom", fontsize=8, color="C3")
    if curve.minima:
        mb, mr = np.array(curve.minima).T
        ax.plot(mb, mr, "o", color="C1", ms=4, label="local minima (sampled)")
        for x, y in curve.minima:
            ax.annotate(f"{x:.4f} s\n{y:.3g} mm", (x, y), textcoords="offset points", xytext=(8, -6), ha="left",
                        va="top", fontsize=7, color="C1")
    for case, marker, name in zip(pair, ("v", "^"), ("paper's choice", "paper's other")):
        ax.plot([case.braking_time], [case.tip_range_mm], marker, color="C2", ms=8, mec="k", mew=0.5,
                label=f"{name}: {case.braking_time:g} s, {case.tip_range_mm:.3g} mm", zorder=5)
    ax.plot([optimum.braking_time], [optimum.tip_range_mm], "*", color="C4", ms=12, mec="k", mew=0.5,
            label=f"rfemb optimum: {optimum.braking_time:.5f} s, {optimum.tip_range_mm:.3g} mm", zorder=6)
    ax.set_ylim(min(r.min(), optimum.tip_range_mm) / 4, r.max() * 1.6)
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    ax.yaxis.set_minor_formatter(FuncFormatter(lambda v, _: f"{v:g}" if f"{v:.0e}"[0] in "25" else ""))
    ax.tick_params(axis="y", which="minor", labelsize=7)
    ax.set_xlabel("braking length Δt_b (s)")
    ax.set_ylabel("residual tip range (mm)")
    ax.set_title(title, pad=14, fontsize=11)
    ax.grid(True, which="both", alpha=0.3)
    fig.legend(loc="outside lower center", ncols=3, fontsize=8)
    return _save(fig, stem)


def _planar_chain(case: Case, times: np.ndarray, magnify: float) -> tuple[np.ndarray, np.ndarray]:
    """(robot points (F, 4, 2), beam points (F, m + 2, 2)) m, SDE angles × `magnify`."""
    sc, res = case.scenario, case.result
    q, _ = res.state(times)
    q[:, res.free] *= magnify
    model = sc.model
    T, T_parent = orientations(model, q)
    _, origin, _ = positions(model, q, T, T_parent)
    tip = frame_position(model, q, sc.tip_frame)
    robot = np.concatenate([np.zeros((times.size, 1, 3)), origin[:, list(res.driven)]], axis=1)
    sdes = sc.beam.joints_of("bend1")
    beam = np.concatenate([origin[:, [res.driven[-1]]], origin[:, sdes], tip[:, None]], axis=1)
    return robot[..., :2], beam[..., :2]


def animate_planar(path: Path, cases: tuple[Case, ...], *, frames: int = 140, fps: int = 25,
                   magnify: float = MAGNIFY) -> Path:
    """GIF of the planar motion, one panel per case: arms, and the beam with its SDE angles
    × `magnify`; time and phase shown. Frames equally spaced in time up to the earliest end."""
    from matplotlib.animation import PillowWriter

    end = min(c.scenario.t_end for c in cases)
    times = np.linspace(0.0, end, frames)
    chains = [_planar_chain(c, times, magnify) for c in cases]
    every = np.concatenate([np.concatenate([r.reshape(-1, 2), b.reshape(-1, 2)]) for r, b in chains])
    lo, hi = every.min(axis=0) - 0.08, every.max(axis=0) + 0.08
    fig = _figure(3.6 * len(cases), 3.0)
    axes = np.atleast_1d(fig.subplots(1, len(cases)))
    artists = []
    for ax, case in zip(axes, cases):
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_title(f"Δt_b = {case.braking_time:.4g} s: residual {case.tip_range_mm:.3g} mm", fontsize=9)
        ax.plot([lo[0], hi[0]], [0, 0], color="0.6", lw=0.8)
        robot, = ax.plot([], [], "-o", color="0.25", lw=3, ms=4)
        beam, = ax.plot([], [], "-", color="C0", lw=2)
        trail, = ax.plot([], [], "-", color="C3", lw=0.6, alpha=0.6)
        ax.set_xlabel(" ", fontsize=9)  # time and phase, set per frame
        artists.append((robot, beam, trail, ax, case))
    fig.suptitle(f"planar, c = {cases[0].scenario.damping:g} N·m·s/rad; beam deflection ×{magnify:g}", fontsize=9)
    tmp = path.with_name(f".{path.name}.tmp.gif")
    writer = PillowWriter(fps=fps)
    with writer.saving(fig, str(tmp), dpi=GIF_DPI):
        for k, t in enumerate(times):
            for (robot, beam, trail, ax, case), (rp, bp) in zip(artists, chains):
                sc = case.scenario
                phase = "A" if t < sc.t_brake else ("B" if t < sc.t_stop else "C")
                robot.set_data(rp[k, :, 0], rp[k, :, 1])
                beam.set_data(bp[k, :, 0], bp[k, :, 1])
                start = max(0, k - 25)
                trail.set_data(bp[start:k + 1, -1, 0], bp[start:k + 1, -1, 1])
                ax.set_xlabel(f"t = {t:.3f} s,  phase {phase}", fontsize=9, color=_PHASE_COLOURS[phase])
            writer.grab_frame()
    os.replace(tmp, path)
    return path


# -- report --------------------------------------------------------------------------------------------
def _s(b: float) -> str:
    """A braking length for titles: 2.0, 1.9, 0.509."""
    return f"{b:.1f}" if float(b).is_integer() else f"{b:g}"


def _f(x: float, digits: int = 4) -> str:
    return f"{x:.{digits}g}"


def table_rows(n: StudyNumbers) -> list[tuple[str, str, str]]:
    """(label, paper, rfemb) rows of the report's comparison table (see :data:`PAPER`)."""
    a1, b1 = PAPER["planar_c1_pair"]
    a5, b5 = PAPER["planar_c5_pair"]
    a2, b2 = PAPER["spatial_pair"]
    p_tip, p_ratio = PAPER["planar_c1_tip_mm"], PAPER["planar_c1_ratio"]
    rows = [
        (f"planar c = 1, Δt_b = {a1} s: residual tip range (mm)", f"≈ {p_tip[0]:g}", _f(n.tip("planar", 1, a1))),
        (f"planar c = 1, Δt_b = {b1} s: residual tip range (mm)", f"≈ {p_tip[1]:g}", _f(n.tip("planar", 1, b1))),
        (f"planar c = 1: tip range ratio {b1} s / {a1} s", f"≈ {p_ratio:g}",
         _f(n.tip("planar", 1, b1) / n.tip("planar", 1, a1), 3)),
        (f"planar c = 1, Δt_b = {a1} s / {b1} s: tip range with SciPy Radau (mm)", "—",
         " / ".join(_f(n.radau[b]) for b in (a1, b1)) if n.radau else "not run (quick run)"),
        (f"planar c = 1, Δt_b = {a1} s: joint 4 residual range (mrad)", "not given (Fig. 9a: the smaller)",
         _f(n.joint("planar", 1, a1, 4))),
        (f"planar c = 1, Δt_b = {b1} s: joint 4 residual range (mrad)", "not given (Fig. 9b: the larger)",
         _f(n.joint("planar", 1, b1, 4))),
        (f"planar c = 1: joint 4 range ratio {b1} s / {a1} s", "> 1 (Fig. 9)",
         _f(n.joint("planar", 1, b1, 4) / n.joint("planar", 1, a1, 4), 3)),
        (f"planar c = 5, Δt_b = {a5} s: residual tip range (mm)", "not given", _f(n.tip("planar", 5, a5))),
        (f"planar c = 5, Δt_b = {b5} s: residual tip range (mm)", "not given", _f(n.tip("planar", 5, b5))),
        (f"planar c = 5, Δt_b = {a5} s: joint 4 residual range (mrad)", "not given (Fig. 8a: the smaller)",
         _f(n.joint("planar", 5, a5, 4))),
        (f"planar c = 5, Δt_b = {b5} s: joint 4 residual range (mrad)", "not given (Fig. 8b: the larger)",
         _f(n.joint("planar", 5, b5, 4))),
        (f"planar c = 5: joint 4 range ratio {b5} s / {a5} s", "> 1 (Fig. 8)",
         _f(n.joint("planar", 5, b5, 4) / n.joint("planar", 5, a5, 4), 3)),
    ]
    for t, tag, size in ((a2, "a", "the smaller"), (b2, "b", "the larger")):
        rows += [
            (f"spatial c = 10, Δt_b = {_s(t)} s: joint 6 residual range (mrad)", f"not given (Fig. 12{tag}: {size})",
             _f(n.joint("spatial", 10, t, 6))),
            (f"spatial c = 10, Δt_b = {_s(t)} s: joint 7 residual range (mrad)", f"not given (Fig. 13{tag})",
             _f(n.joint("spatial", 10, t, 7))),
            (f"spatial c = 10, Δt_b = {_s(t)} s: residual tip range (mm)", "not given", _f(n.tip("spatial", 10, t))),
        ]
    rows += [
        (f"spatial c = 10: joint 6 range ratio {_s(b2)} s / {_s(a2)} s", "> 1 (Fig. 12)",
         _f(n.joint("spatial", 10, b2, 6) / n.joint("spatial", 10, a2, 6), 3)),
        (f"spatial c = 10: joint 7 range ratio {_s(b2)} s / {_s(a2)} s", "≈ 1 (Fig. 13: weakly affected)",
         _f(n.joint("spatial", 10, b2, 7) / n.joint("spatial", 10, a2, 7), 3)),
    ]
    paper_side = {"planar_c1": (f"≈ {p_tip[0]:g} (at {a1} s)", f"≈ {p_ratio:g} ({b1} s vs {a1} s)")}
    for key in ("planar_c1", "planar_c5", "spatial_tip", "spatial_j6", "spatial_j7"):
        o = n.optima[key]
        value, factor = paper_side.get(key, ("not given", "not given"))
        what = "tip range (mm)" if o.objective == "tip" else f"{o.objective.replace(':', ' ')} range (mrad)"
        rows += [
            (f"{o.label}: rfemb optimal Δt_b near {_s(o.baseline)} s (s)", f"{_s(o.baseline)} (paper's choice)",
             f"{o.braking_time:.5f}"),
            (f"{o.label}: {what} at the optimum", value, _f(o.value)),
            (f"{o.label}: reduction factor vs {_s(o.baseline)} s", factor, _f(o.reduction_factor, 3)),
        ]
    f, T = n.planar_hz, n.planar_period
    multiples = ", ".join(f"{k}·T₁ = {k * T:.4f}" for k in range(5, 8))
    i1, i5 = n.implied[1.0], n.implied[5.0]
    rho_a = PLANAR_BEAM["mass_per_length"] / i1.stiffness_factor
    mass_check = f"optimum {i1.mass_optimum:.5f} s" if math.isfinite(i1.mass_optimum) else "not checked in a quick run"
    rows += [
        ("planar: first three frequencies f₁, f₂, f₃ (Hz)", "not given", ", ".join(f"{x:.3f}" for x in f)),
        ("planar: first period T₁ (s)", f"not given (the pair fits ≈ {a1 / 6:.4f} = {a1}/6)", f"{T:.5f}"),
        ("planar: modal multiples n·T₁ near 0.5 s (s)", "not given", multiples),
        ("planar: f₁ implied by the paper's pair (Hz)", f"{6 / a1:.2f} ({a1}/6), {6 / a5:.2f} ({a5}/6)",
         f"{i1.frequency_hz:.3f} (c = 1), {i5.frequency_hz:.3f} (c = 5): beams whose optimum is there"),
        (f"planar: EI putting the c = 1 optimum at {a1} s (N·m²)", f"{PLANAR_BEAM['EI']:g} (printed k·Δ)",
         f"{PLANAR_BEAM['EI'] * i1.stiffness_factor:.1f} (× {i1.stiffness_factor:.4f}, optimum {i1.optimum:.5f} s)"),
        (f"planar: EI putting the c = 5 optimum at {a5} s (N·m²)", f"{PLANAR_BEAM['EI']:g} (printed k·Δ)",
         f"{PLANAR_BEAM['EI'] * i5.stiffness_factor:.1f} (× {i5.stiffness_factor:.4f}, optimum {i5.optimum:.5f} s)"),
        (f"planar: ρA for the c = 1 optimum at {a1} s, k kept (kg/m)", f"{PLANAR_BEAM['mass_per_length']:g} (printed)",
         f"{rho_a:.3f} (× {1 / i1.stiffness_factor:.4f}, {mass_check})"),
        (f"planar, that EI, c = 1: residual tip range at {a1} s / {b1} s (mm)", f"≈ {p_tip[0]:g} / ≈ {p_tip[1]:g}",
         f"{_f(i1.tip_mm[0])} / {_f(i1.tip_mm[1])}"),
        (f"planar, that EI, c = 1: tip range ratio {b1} s / {a1} s", f"≈ {p_ratio:g}", _f(i1.ratio, 3)),
        ("spatial: lowest frequencies (Hz)", "not given", ", ".join(f"{x:.3f}" for x in n.spatial_hz)),
        ("spatial: first period T₁ (s)", "not given",
         f"{n.spatial_period:.5f} ({_s(a2)} s = {a2 / n.spatial_period:.2f}·T₁, "
         f"{_s(b2)} s = {b2 / n.spatial_period:.2f}·T₁)"),
    ]
    return rows


def _rel(target: Path, start: Path) -> str:
    return Path(os.path.relpath(target, start)).as_posix()


def _bending_plane(axis: np.ndarray) -> str:
    """Plane in which a revolute SDE about world `axis` bends a horizontal beam."""
    up = abs(float(axis[2]))
    return "the horizontal plane" if up > 0.9 else ("the vertical plane" if up < 0.1 else "an oblique plane")


def _vec(v) -> str:
    return "(" + ", ".join(f"{x + 0.0:.2f}" for x in np.round(v, 2)) + ")"


def write_report(path: Path, numbers: StudyNumbers, images: dict | None = None, *,
                 wall_time_s: float | None = None, command: str | None = None) -> Path:
    """Write the Markdown report to `path`.

    Args:
      numbers: :class:`StudyNumbers`.  images: key -> image path ("fig08", "fig09", "fig10",
        "fig12", "fig13", "sweep_c1", "sweep_c5", "animation"), linked relative to
        `path`'s directory; missing keys are left out.
      wall_time_s: s, of the whole run (printed).  command: the command that made it.
    """
    from rfemb.paper._comparisons import discretisation_table

    path = Path(path)
    images = images or {}
    here = path.parent
    n = numbers
    a1, b1 = PAPER["planar_c1_pair"]
    a5, b5 = PAPER["planar_c5_pair"]
    a2, b2 = PAPER["spatial_pair"]
    p_tip, p_ratio = PAPER["planar_c1_tip_mm"], PAPER["planar_c1_ratio"]
    T, f = n.planar_period, n.planar_hz
    o1, o5, ot, o6, o7 = (n.optima[k] for k in ("planar_c1", "planar_c5", "spatial_tip", "spatial_j6", "spatial_j7"))
    i1, i5 = n.implied[1.0], n.implied[5.0]
    disc, comp = n.discretisation, n.comparison
    out = []
    w = out.append

    def image(key, caption):
        if key in images:
            w(f"![{caption}]({_rel(images[key], here)})\n\n*{caption}*\n")

    w("# The paper's study reproduced by rfemb\n")
    w(f"Generated by `{command or 'rfemb figures'}` (rfemb {__version__}"
      + (f", {wall_time_s:.0f} s wall time" if wall_time_s is not None else "") + "). Every number below is "
      "computed by that run, with the default \"modal\" integrator unless said otherwise. The scenarios are "
      "those of DESIGN §3 (the paper's printed element data) and so are the residual metrics: peak-to-peak over "
      "(t_bf + 0.05 s, t_bf + 1.5 s) of the tip's vertical coordinate (mm) and of SDE coordinates (mrad), "
      "extrema located exactly on the continuous solution. The paper's numbers are those of its text (section "
      "4: the planar c = 1 pair); it reads no other values off its figures, so for them only the ranking its text "
      "describes is listed (\"not given\").\n")
    if n.quick:
        w("> **Quick run** (`--quick`): coarser sweeps, one optimiser run per fitted beam, smaller studies and no "
          "Radau cross-check; the numbers are less precise than those of a full run.\n")
    w("## The paper and rfemb side by side\n")
    w("| quantity | paper | rfemb |")
    w("|---|---|---|")
    for label, paper, ours in table_rows(n):
        w(f"| {label} | {paper} | {ours} |")
    w("")
    w("## What differs, and why\n")

    # -- the planar pair
    ratio1 = n.tip("planar", 1, b1) / n.tip("planar", 1, a1)
    minima1 = ", ".join(f"{x:.4f} s ({y:.3g} mm)" for x, y in n.sweeps[1.0].minima)
    checks = []
    if n.radau:
        worst = max(abs(n.radau[b] / n.tip("planar", 1, b) - 1) for b in (a1, b1))
        checks.append(f"SciPy's Radau gives the same residuals to {worst:.1e} (relative)")
    at_a1 = [d for d in disc if abs(d.residual_tip_range_mm) > 0]
    if at_a1:
        spread = max(abs(d.residual_tip_range_mm / at_a1[0].residual_tip_range_mm - 1) for d in at_a1)
        checks.append(f"{'/'.join(str(d.sections) for d in at_a1)} sections of the beam built from physics change the "
                      f"residual at {a1} s by at most {100 * spread:.1f} %")
    checks.append(f"classical six-DOF SDEs change it by {100 * comp.residual_difference_rel:+.2f} %")
    j1 = n.joint("planar", 1, b1, 4) / n.joint("planar", 1, a1, 4)
    j5 = n.joint("planar", 5, b5, 4) / n.joint("planar", 5, a5, 4)
    t5 = n.tip("planar", 5, b5) / n.tip("planar", 5, a5)
    same_way = (j1 < 1) == (ratio1 < 1) and (j5 < 1) == (t5 < 1)
    w(f"**The planar pair is ranked {'the other way round' if ratio1 < 1 else 'as in the paper'}.** The printed element data give a first bending "
      f"frequency of {f[0]:.3f} Hz at the final pose (T₁ = {T:.5f} s; Euler–Bernoulli for EI = k·Δ = "
      f"{PLANAR_BEAM['EI']:g} N·m² and ρA = {PLANAR_BEAM['mass_per_length']:g} kg/m: "
      f"{comp.euler_bernoulli_hz[0]:.3f} Hz). A constant-deceleration stop excites the beam twice, when the "
      f"deceleration starts and when it ends; the two nearly cancel when Δt_b is a whole number of periods, so "
      f"the residual has its minima near n·T₁: 6·T₁ = {6 * T:.4f} s and 7·T₁ = {7 * T:.4f} s (sampled minima of "
      f"the c = 1 sweep: {minima1}). {b1} s lies {1e3 * abs(b1 - 6 * T):.1f} ms from the 6·T₁ minimum, while "
      f"{a1} s = {a1 / T:.2f}·T₁ lies near the maximum between two minima (6.5·T₁ = {6.5 * T:.4f} s). rfemb "
      f"therefore finds {n.tip('planar', 1, a1):.3g} mm at {a1} s and {n.tip('planar', 1, b1):.3g} mm at {b1} s, "
      f"a ratio of {ratio1:.2f} where the paper has ≈ {p_ratio:g}. For c = 5 rfemb finds {n.tip('planar', 5, a5):.3g} "
      f"mm at {a5} s and {n.tip('planar', 5, b5):.3g} mm at {b5} s; the joint-4 ranges of Figs. 8 and 9 go "
      f"{'the same way' if same_way else 'partly the other way'} (ratios {j1:.2f} for c = 1 and {j5:.2f} for c = 5, "
      f"where the paper's text describes the shorter length as the worse one). It is not a numerical artefact: "
      f"{'; '.join(checks)}.\n")

    # -- the implied beam
    if math.isfinite(i1.mass_optimum) and abs(i1.mass_optimum - a1) <= 5e-5:
        mass_text = (f"its optimum lands at {i1.mass_optimum:.5f} s as well: only k/m sets the clamped beam's "
                     f"modes, gravity's share of the stiffness being negligible here")
    elif math.isfinite(i1.mass_optimum):
        mass_text = (f"its optimum lands at {i1.mass_optimum:.5f} s, {1e3 * (i1.mass_optimum - a1):+.2f} ms from "
                     f"{a1} s: the heavier elements also change gravity's and the motion's loads")
    else:
        mass_text = "not checked in a quick run"
    steel_density = "7850 kg/m³"
    w(f"**Which beam the paper's pair implies.** If {a1} s is a residual minimum near 6·T₁, then T₁ ≈ {a1}/6 = "
      f"{a1 / 6:.4f} s, f₁ ≈ {6 / a1:.2f} Hz (c = 5: {a5}/6 = {a5 / 6:.4f} s, {6 / a5:.2f} Hz), instead of "
      f"{f[0]:.3f} Hz. rfemb's optimiser on the full nonlinear model agrees: scaling every SDE stiffness by "
      f"{i1.stiffness_factor:.4f} moves the c = 1 optimum to {i1.optimum:.5f} s ({i1.iterations} optimiser "
      f"run{'s' if i1.iterations != 1 else ''}), that beam having f₁ = {i1.frequency_hz:.3f} Hz; for c = 5 the "
      f"factor is {i5.stiffness_factor:.4f} (optimum {i5.optimum:.5f} s, f₁ = {i5.frequency_hz:.3f} Hz). That is "
      f"EI ≈ {PLANAR_BEAM['EI'] * i1.stiffness_factor:.0f} N·m² (k ≈ {1.5865e4 * i1.stiffness_factor:.5g} N·m/rad; "
      f"E ≈ {PLANAR_BEAM['EI'] * i1.stiffness_factor / (math.pi * PLANAR_BEAM['diameter'] ** 4 / 64) / 1e9:.0f} GPa "
      f"for d = {PLANAR_BEAM['diameter']:g} m) instead of {PLANAR_BEAM['EI']:g} N·m², or, keeping k, element masses "
      f"and inertias × {1 / i1.stiffness_factor:.4f} (ρA ≈ {PLANAR_BEAM['mass_per_length'] / i1.stiffness_factor:.3f} "
      f"kg/m instead of {PLANAR_BEAM['mass_per_length']:g}; {mass_text}). With the softer beam rfemb gives "
      f"{i1.tip_mm[0]:.3g} mm at {a1} s and {i1.tip_mm[1]:.3g} mm at {b1} s, a ratio of {i1.ratio:.3g}, against "
      f"the paper's ≈ {p_tip[0]:g} mm, ≈ {p_tip[1]:g} mm and ≈ {p_ratio:g}: "
      + (f"the ranking and the size of the effect are reproduced (within a factor {max(i1.ratio, p_ratio) / min(i1.ratio, p_ratio):.2f} "
         f"on the ratio)" if i1.ratio > 1 else "even then the ranking is not reproduced")
      + f", and the residual at {a1} s is {i1.tip_mm[0] / p_tip[0]:.1f}× the paper's. So the "
      f"paper's pair fits a beam about {100 * (1 - i1.stiffness_factor):.0f} % softer (or "
      f"{100 * (1 / i1.stiffness_factor - 1):.0f} % heavier) than its printed data describe. The printed data "
      f"imply ρ ≈ 10,030 kg/m³ and E ≈ 2.02e11 Pa; a steel beam ({steel_density}) with the printed EI would be "
      f"stiffer still (Euler–Bernoulli f₁ = {n.steel_hz:.2f} Hz). Which value the paper's own computation used "
      f"cannot be told from its text.\n")

    # -- the optimum
    w(f"**The residual at the best length is not zero.** rfemb's optimum for c = 1 is {o1.braking_time:.5f} s "
      f"({1e3 * (o1.braking_time - o1.estimate):+.2f} ms from {o1.mode_number}·T₁) with {o1.value:.3g} mm, "
      f"{o1.reduction_factor:.3g} times less than at {a1} s (the paper reports ≈ {p_tip[0]:g} mm at its choice). "
      f"The optimiser's own diagnosis: {o1.explanation}\n")

    # -- damping
    w(f"**Damping moves the optimum much less than the paper's choice suggests.** The paper lengthens the "
      f"braking from {a5} s (c = 5) to {a1} s (c = 1) \"as the vibration frequency depends slightly on the used "
      f"damping coefficient\". In rfemb the first-mode damping ratio is ζ₁ = {o1.damping_ratio:.4f} (c = 1) and "
      f"{o5.damping_ratio:.4f} (c = 5); the damped period exceeds the undamped one by ≈ ζ₁²/2 (at most "
      f"{o5.damping_ratio ** 2 / 2:.1e} relative, {1e3 * 6 * T * o5.damping_ratio ** 2 / 2:.3f} ms at 6·T₁), and "
      f"the optimum moves from {o1.braking_time:.5f} s (c = 1) to {o5.braking_time:.5f} s (c = 5), "
      f"{1e3 * (o5.braking_time - o1.braking_time):+.2f} ms, where the paper moves {1e3 * (a5 - a1):+.0f} ms. "
      f"Damping does raise the residual left at the optimum ({o1.value:.3g} mm for c = 1, {o5.value:.3g} mm for "
      f"c = 5): the vibration excited when braking starts has decayed more by the time it stops, so the stop's "
      f"excitation cancels it less completely.\n")

    # -- spatial
    ax6, ax7, beam = n.spatial_axes.get(6), n.spatial_axes.get(7), n.spatial_axes.get("beam")
    sj6 = (n.joint("spatial", 10, a2, 6), n.joint("spatial", 10, b2, 6))
    sj7 = (n.joint("spatial", 10, a2, 7), n.joint("spatial", 10, b2, 7))
    st = (n.tip("spatial", 10, a2), n.tip("spatial", 10, b2))
    geometry = ""
    if ax6 is not None and ax7 is not None and beam is not None:
        geometry = (f"At the final pose the beam points along {_vec(beam)}, joint 6's axis is {_vec(ax6)} and "
                    f"joint 7's {_vec(ax7)}: joint 6 bends the beam in {_bending_plane(ax6)} and joint 7 in "
                    f"{_bending_plane(ax7)}, so the tip's vertical range measures joint 7's direction. ")
    w(f"**Spatial case.** The paper gives no numbers, only Figs. 12 and 13; by its text {_s(a2)} s is the tuned "
      f"length, leaving less first-direction (joint 6) vibration than {_s(b2)} s, and the second direction "
      f"(joint 7) depends weakly on the braking length. rfemb's lowest frequencies at the final pose are "
      f"{', '.join(f'{x:.3f}' for x in n.spatial_hz)} Hz (near pairs, one per bending direction), T₁ = "
      f"{n.spatial_period:.5f} s, so {_s(a2)} s = {a2 / n.spatial_period:.2f}·T₁ and {_s(b2)} s = "
      f"{b2 / n.spatial_period:.2f}·T₁: neither is near a multiple. Joint 6: {sj6[0]:.3g} mrad at {_s(a2)} s, "
      f"{sj6[1]:.3g} mrad at {_s(b2)} s ("
      + ("the paper's ranking" if sj6[0] < sj6[1] else "the reverse of the paper's ranking")
      + f"); joint 7: {sj7[0]:.3g} and {sj7[1]:.3g} mrad; tip: {st[0]:.3g} and {st[1]:.3g} mm. {geometry}"
      f"The braking length hardly controls joint 7 (its own optimum, {o7.braking_time:.5f} s, is only "
      f"{o7.reduction_factor:.3g}× better than {_s(a2)} s) nor, therefore, the tip (optimum {ot.braking_time:.5f} "
      f"s, {ot.reduction_factor:.3g}×), while joint 6 comes down {o6.reduction_factor:.3g}× (optimum "
      f"{o6.braking_time:.5f} s, {o6.value:.3g} mrad)"
      + (": as the paper concludes, the method works in one bending direction and hardly in the other. "
         if o6.reduction_factor > 1.2 * o7.reduction_factor else ". ")
      + f"Why the joint-6 optimum is where it is, in the optimiser's words: "
      f"{o6.explanation} The spatial beam is 1.6 m beyond the clamp (DESIGN §3 follows the paper's joint "
      f"numbering and element data; its text says 2 m), and joints 2 and 3 roll it about its own axis during the "
      f"motion, so joints 6 and 7 bend about axes fixed in the beam, not in the world.\n")

    w("## Figures\n")
    image("fig09", f"Fig. 9: planar, c = 1, SDE joint 4, Δt_b = {a1} s (a) and {b1} s (b), phases A/B/C shaded")
    image("fig10", f"Fig. 10: planar, c = 1, tip vertical position after the stop about its final equilibrium, "
                   f"Δt_b = {a1} s (a) and {b1} s (b), identical scales")
    image("fig08", f"Fig. 8: planar, c = 5, SDE joint 4, Δt_b = {a5} s (a) and {b5} s (b)")
    image("fig12", f"Fig. 12: spatial, c = 10, SDE joint 6 (first direction), Δt_b = {_s(a2)} s (a) and "
                   f"{_s(b2)} s (b)")
    image("fig13", f"Fig. 13: spatial, c = 10, SDE joint 7 (second direction), Δt_b = {_s(a2)} s (a) and "
                   f"{_s(b2)} s (b)")
    for c in (1.0, 5.0):
        s = n.sweeps[c]
        image(f"sweep_c{c:g}", f"Sweep: planar, c = {c:g}, residual tip range for {s.braking_times.size} braking "
                                f"lengths from {s.braking_times[0]:g} to {s.braking_times[-1]:g} s "
                                f"({s.wall_time_s:.1f} s, batched), n·T₁ and the sampled local minima marked")
    image("animation", f"Animation: planar, c = 1, the paper's {a1} s (left) against rfemb's optimum "
                       f"{o1.braking_time:.4f} s (right); SDE angles magnified ×{MAGNIFY:g}")

    w("## Convergence in the discretisation (planar beam from physics)\n")
    w(f"The modified planar beam built from physics (EI = {PLANAR_BEAM['EI']:g} N·m², ρA = "
      f"{PLANAR_BEAM['mass_per_length']:g} kg/m, thin-rod inertia; the damping per SDE scaled with the section "
      f"count so that c/k stays the paper's), c = 1, residual at Δt_b = {a1} s and the best Δt_b near n·T₁ "
      f"(`rfemb.paper._comparisons.discretisation_study`, two batched sweeps per section count):\n")
    w(discretisation_table(disc, a1))
    w("")
    if len(disc) >= 2:
        first, last = disc[0], disc[-1]
        w(f"From {first.sections} to {last.sections} sections f₁ changes by "
          f"{100 * (last.frequencies_hz[0] / first.frequencies_hz[0] - 1):+.2f} %, the best braking length by "
          f"{1e3 * (last.optimal_braking_s - first.optimal_braking_s):+.2f} ms, the residual at {a1} s by "
          f"{100 * (last.residual_tip_range_mm / first.residual_tip_range_mm - 1):+.2f} % and the residual at the "
          f"best length by {100 * (last.optimal_residual_mm / first.optimal_residual_mm - 1):+.2f} %. Ten sections "
          f"cost about {1e3 * abs(last.optimal_braking_s - first.optimal_braking_s):.1f} ms in the braking length, "
          f"against the {1e3 * (a1 - o1.braking_time):.0f} ms between the paper's choice and rfemb's optimum.\n")

    w("## Classical versus modified RFE\n")
    w(f"The same planar beam ({comp.modified.free} sections, Δt_b = {comp.braking_time:g} s, c = "
      f"{comp.damping:g}) with the modified method (one bending joint per SDE; the printed element data, and the "
      f"beam from physics with solid inertia) and with classical six-DOF SDEs (axial EA/Δ, two shears κGA/Δ, "
      f"torsion GJ/Δ, two bendings EI/Δ; solid inertia; `rfemb.paper._comparisons.classical_vs_modified`). Frequencies are "
      f"the in-plane bending ones at the final pose, against Euler–Bernoulli; times are the best of the timed "
      f"runs after a warm-up:\n")
    w(comp.table())
    w("")
    w(f"The classical model has {comp.classical.coordinates} coordinates against {comp.modified.coordinates} "
      f"({comp.classical.mass_matrix[0]}×{comp.classical.mass_matrix[1]} against "
      f"{comp.modified.mass_matrix[0]}×{comp.modified.mass_matrix[1]} mass matrices) and takes "
      f"{comp.time_ratio:.0f}× longer to simulate; its first three bending frequencies are within "
      f"{100 * np.abs(comp.frequency_difference_rel).max():.2f} % of the modified ones and its residual tip range "
      f"differs by {100 * comp.residual_difference_rel:+.2f} % ({1e3 * comp.residual_difference_mm:+.2f} µm). "
      f"The paper's claim, smaller matrices and less computing time for the modified method, holds, at no "
      f"visible cost in accuracy for this beam.\n")
    if n.timings:
        w("## Run\n")
        w("| step | wall time (s) |")
        w("|---|---|")
        for name, seconds in n.timings.items():
            w(f"| {name} | {seconds:.1f} |")
        w("")
    text = "\n".join(out)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)
    return path


# -- the whole run -------------------------------------------------------------------------------------
@dataclass(frozen=True)
class FiguresResult:
    """Files written by :func:`make_figures`: key -> paths; the report; wall time s."""

    files: dict
    report: Path
    numbers: StudyNumbers
    wall_time_s: float


FIGURES = {
    "fig08": ("fig08_planar_c5_joint4", "planar", 5.0, PAPER["planar_c5_pair"]),
    "fig09": ("fig09_planar_c1_joint4", "planar", 1.0, PAPER["planar_c1_pair"]),
    "fig10": ("fig10_planar_c1_tip", "planar", 1.0, PAPER["planar_c1_pair"]),
    "fig12": ("fig12_spatial_joint6", "spatial", 10.0, PAPER["spatial_pair"]),
    "fig13": ("fig13_spatial_joint7", "spatial", 10.0, PAPER["spatial_pair"]),
    "sweep_c1": ("sweep_planar_c1", "planar", 1.0, PAPER["planar_c1_pair"]),
    "sweep_c5": ("sweep_planar_c5", "planar", 5.0, PAPER["planar_c5_pair"]),
}
"""Figure key -> (file stem, scenario, c, braking pair)."""

ANIMATION = "planar_motion.gif"
"""File name of the animation."""


def make_figures(out: Path, *, quick: bool = False, report: Path | None = None, progress=None,
                 command: str | None = None) -> FiguresResult:
    """Simulate the paper's cases, write every figure (PNG + PDF), the GIF and the report.

    Args:
      out: existing directory for the images.  quick: coarser sweeps and studies, 24 GIF
        frames (for tests).  report: path of the Markdown report (default out/report.md);
        its image links are relative to its own directory.
      progress: callable(str) told about each step, or None.  command: printed in the report.
    """
    start = time.perf_counter()
    out = Path(out)
    if not out.is_dir():
        raise ModelError(f"`out` must be an existing directory, got {str(out)!r}")
    report = out / "report.md" if report is None else Path(report)
    say = progress or (lambda _msg: None)
    factories = {"planar": planar, "spatial": spatial}
    say("simulating the paper's cases")
    t0 = time.perf_counter()
    cases = {}
    for _, name, c, pair in FIGURES.values():
        for b in pair:
            key = (name, float(c), float(b))
            if key not in cases:
                cases[key] = run_case(factories[name](b, c))
    simulated = time.perf_counter() - t0
    numbers = compute_numbers(cases, quick=quick, progress=progress)
    numbers.timings["the paper's cases (simulate + residuals)"] = simulated

    def pair_of(key):
        _, name, c, pair = FIGURES[key]
        return tuple(cases[(name, float(c), float(b))] for b in pair)

    files = {}
    say("plotting")
    t0 = time.perf_counter()
    files["fig08"] = plot_joint_pair(out / FIGURES["fig08"][0], pair_of("fig08"), 4,
                                     "Fig. 8 (rfemb): planar, c = 5 N·m·s/rad, first SDE (joint 4)")
    files["fig09"] = plot_joint_pair(out / FIGURES["fig09"][0], pair_of("fig09"), 4,
                                     "Fig. 9 (rfemb): planar, c = 1 N·m·s/rad, first SDE (joint 4)")
    files["fig10"] = plot_tip_pair(out / FIGURES["fig10"][0], pair_of("fig10"),
                                   "Fig. 10 (rfemb): planar, c = 1, tip vertical position in phase C")
    files["fig12"] = plot_joint_pair(out / FIGURES["fig12"][0], pair_of("fig12"), 6,
                                     "Fig. 12 (rfemb): spatial, c = 10 N·m·s/rad, SDE 1 first direction (joint 6)")
    files["fig13"] = plot_joint_pair(out / FIGURES["fig13"][0], pair_of("fig13"), 7,
                                     "Fig. 13 (rfemb): spatial, c = 10 N·m·s/rad, SDE 1 second direction (joint 7)")
    for key, c, opt in (("sweep_c1", 1.0, "planar_c1"), ("sweep_c5", 5.0, "planar_c5")):
        curve = numbers.sweeps[c]
        files[key] = plot_sweep(out / FIGURES[key][0], curve, pair_of(key), numbers.optima[opt],
                                f"planar, c = {c:g} N·m·s/rad: residual tip range (T₁ = {curve.period_s:.5f} s)")
    numbers.timings["figures (PNG + PDF)"] = time.perf_counter() - t0
    say("animating")
    t0 = time.perf_counter()
    best = run_case(planar(numbers.optima["planar_c1"].braking_time, 1.0))
    gif = animate_planar(out / ANIMATION, (cases[("planar", 1.0, PAPER["planar_c1_pair"][0])], best),
                         frames=24 if quick else 140)
    files["animation"] = [gif]
    numbers.timings["animation"] = time.perf_counter() - t0
    images = {key: next(p for p in paths if p.suffix in (".png", ".gif")) for key, paths in files.items()}
    wall = time.perf_counter() - start
    say("writing the report")
    write_report(report, numbers, images, wall_time_s=wall, command=command)
    return FiguresResult(files, report, numbers, time.perf_counter() - start)
