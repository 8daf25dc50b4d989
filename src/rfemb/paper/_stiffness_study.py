"""Where braking-time tuning pays off, over the planar beam's stiffness (`rfemb stiffness-study`).

The paper concludes that braking-time tuning
works for the middle range of beam elasticity only. The planar beam's SDE stiffness is
scaled by s (0.1 to 10) and its damping by √s, which keeps every mode's damping ratio that of
the paper's c (the SDE damping is stiffness-proportional, C = (c/k) K, so ζ_i = (c/k) ω_i / 2
and ω_i ∝ √s): what changes is only the beam's elasticity. Per beam: T₁ and two braking
lengths, the lowest-residual one in [T₁/2, 2 s] and the tuned one (the local minimum with the
largest reduction factor), every local minimum of the sampled curve refined. The reduction
factor of a length b is the worst residual of the brakings up to half a period longer,
[b, b + T₁/2] (the next maximum, near (n + ½)·T₁), over b's own: like the paper's 0.509 s
against 0.469 s, a tuned length against a slightly longer untuned one. The comparison is with
equal or gentler decelerations, so tuning is not credited with what braking more gently gives
anyway, nor with the larger residual of a shorter, harsher stop (a window reaching back to
(n - ½)·T₁ would be, most at n = 1, where it reaches T₁/2). A length within T₁/2 of the
longest allowed is compared with the half period before it instead. For both lengths: the
residual there when the true stiffness is ±e off.

Every residual comes from :class:`rfemb.analysis._robust.ResidualCurve`, which falls back to
:func:`rfemb.analysis._robust.two_stage_residual` where the default modal integrator refuses
the soft beams' motion.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from rfemb._errors import ModelError
from rfemb._validate import finite_number, finite_values
from rfemb.analysis import Scenario, perturbed_scenario, refined_minima
from rfemb.analysis._robust import ResidualCurve, braking_grid, check_percent
from rfemb.paper._scenarios import planar

__all__ = ["BrakingPick", "StiffnessCase", "StiffnessStudy", "stiffness_study", "STUDY_SCALES", "STUDY_DAMPINGS"]

STUDY_SCALES = (0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0)
"""Stiffness scales of :func:`stiffness_study` (× the planar beam's k = 1.5865e4 N·m/rad)."""

STUDY_DAMPINGS = (0.5, 1.0, 5.0)
"""The paper's c (N·m·s/rad; it uses 1 and 5) of the study's damping lines, scaled by √s."""

STUDY_PER_PERIOD = 8
"""Grid points per period T₁ in :func:`stiffness_study`: every local minimum of the sampled
curve is refined, so the grid only has to bracket them (one per period)."""


@dataclass(frozen=True)
class BrakingPick:
    """One braking length of a :class:`StiffnessCase`; lengths in s, residual tip ranges in m.

    Attributes:
      braking_time: a refined local minimum (or an end) of the residual.  mode_multiple:
        braking_time / T₁.  residual: the tip range there.
      baseline_braking_time, baseline_residual: the worst residual over [b, b + T₁/2] (over
        [b - T₁/2, b] when b + T₁/2 exceeds the longest allowed length).
      softer_residual, stiffer_residual: the tip range at braking_time of the beam whose true
        stiffness is (1 - e)·s, (1 + e)·s.
    """

    braking_time: float
    mode_multiple: float
    residual: float
    baseline_braking_time: float
    baseline_residual: float
    softer_residual: float
    stiffer_residual: float

    @property
    def reduction_factor(self) -> float:
        """Baseline residual / this one's: the gain of tuning the length."""
        return self.baseline_residual / self.residual

    @property
    def sensitivity(self) -> float:
        """Factor lost to the stiffness error: max(softer, stiffer residual) / residual."""
        return max(self.softer_residual, self.stiffer_residual) / self.residual

    @property
    def kept_reduction_factor(self) -> float:
        """The reduction factor left with the stiffness error: baseline / max(softer, stiffer)."""
        return self.baseline_residual / max(self.softer_residual, self.stiffer_residual)


@dataclass(frozen=True)
class StiffnessCase:
    """One beam of :func:`stiffness_study`.

    Attributes:
      stiffness_scale: s, SDE stiffness / the planar beam's 1.5865e4 N·m/rad.
      damping: the paper's c (N·m·s/rad) this beam's line stands for.  sde_damping: c·√s, the
        SDE damping used (every mode's damping ratio stays that of c on the paper's beam).
      period: s, T₁ at the final pose.  damping_ratio: ζ₁.
      lowest: :class:`BrakingPick`, the lowest-residual length in [T₁/2, longest].
        at_bound: it is `longest` itself.
      tuned: :class:`BrakingPick`, the local minimum with the largest reduction factor (the
        best that tuning achieves; selected with the grid's maxima as baselines, which
        sample the broad maxima to within 1 - cos(π/8) ≈ 8 %, then its own baseline refined).
      two_stage_cases: lengths (of this beam and the two perturbed ones) the modal integrator
        refused, computed by :func:`rfemb.analysis._robust.two_stage_residual`.
      n_simulations: simulated cases and probes.
    """

    stiffness_scale: float
    damping: float
    sde_damping: float
    period: float
    damping_ratio: float
    lowest: BrakingPick
    at_bound: bool
    tuned: BrakingPick
    two_stage_cases: int
    n_simulations: int


@dataclass(frozen=True)
class StiffnessStudy:
    """Result of :func:`stiffness_study`: cases ordered by damping, then stiffness scale.

    Attributes:
      cases: tuple of :class:`StiffnessCase`.  error_pct: e·100.  longest: s, longest braking.
      n_simulations: all cases'.  wall_time_s: the whole study.
    """

    cases: tuple
    error_pct: float
    longest: float
    n_simulations: int
    wall_time_s: float


def _baseline_window(b: float, half: float, lo: float, hi: float) -> tuple[float, float]:
    """[b, b + half], or [b - half, b] when that leaves [lo, hi] (see :class:`BrakingPick`)."""
    return (b, b + half) if b + half <= hi else (max(lo, b - half), b)


def _worst_in(curve: ResidualCurve, grid: np.ndarray, values: np.ndarray, window: tuple[float, float], xtol: float):
    """(length, residual) of the largest residual in `window`: the grid's maxima there
    refined, the window's ends and the samples in it as candidates."""
    near = (grid >= window[0]) & (grid <= window[1])
    ends = np.array(window)
    peaks, tops = refined_minima(lambda x: -curve(x), grid[near], -values[near], xtol)
    x = np.concatenate([peaks, grid[near], ends])
    f = np.concatenate([-tops, values[near], curve(ends)])
    k = int(f.argmax())
    return float(x[k]), float(f[k])


def _pick(curve, perturbed, grid, values, b: float, residual: float, period: float, xtol: float) -> BrakingPick:
    """A :class:`BrakingPick` at the refined minimum (b, residual)."""
    window = _baseline_window(b, 0.5 * period, grid[0], grid[-1])
    baseline_b, baseline = _worst_in(curve, grid, values, window, xtol)
    softer, stiffer = (float(c([b])[0]) for c in perturbed)
    return BrakingPick(
        braking_time=b,
        mode_multiple=b / period,
        residual=residual,
        baseline_braking_time=baseline_b,
        baseline_residual=baseline,
        softer_residual=softer,
        stiffer_residual=stiffer,
    )


def _study_beam(stiffness_scale: float, damping: float) -> tuple[Scenario, float, float]:
    """(scenario, T₁ s, ζ₁ at the final pose) of the study's beam with every SDE stiffness × s
    and damping c·√s."""
    beam = perturbed_scenario(planar(damping=damping * math.sqrt(stiffness_scale)), stiffness_scale)
    modes = beam.modes()
    return beam, float(modes.periods_s[0]), float(modes.damping_ratios[0])


def _check_longest(longest: float, beams: list) -> None:
    """ModelError unless `longest` exceeds T₁/2, the shortest braking searched, of every beam
    ([((s, c), (scenario, T₁, ζ₁))]); the message names T₁/2 per scale where it does not."""
    short: dict[float, float] = {}
    for (s, _), (_, period, _) in beams:
        if not longest > 0.5 * period:
            short[s] = max(short.get(s, 0.0), 0.5 * period)
    if short:
        listing = ", ".join(f"T₁/2 = {half:.4g} s at s = {s:g}" for s, half in short.items())
        raise ModelError(
            f"`longest` ({longest:g} s) must exceed T₁/2, the shortest braking searched, of every beam; "
            f"it does not: {listing}"
        )


def _study_case(
    stiffness_scale: float,
    damping: float,
    study_beam: tuple[Scenario, float, float],
    error: float,
    longest: float,
    xtol: float,
) -> StiffnessCase:
    """One beam of the study (see :func:`stiffness_study`); `study_beam` from :func:`_study_beam`."""
    beam, period, zeta = study_beam
    lo = 0.5 * period
    curve = ResidualCurve(beam, lo, longest)
    perturbed = [ResidualCurve(perturbed_scenario(beam, 1.0 + sign * error), lo, longest) for sign in (-1.0, 1.0)]
    grid = braking_grid(lo, longest, period / STUDY_PER_PERIOD)
    values = curve(grid)
    x, f = refined_minima(curve, grid, values, xtol)
    ends_x, ends_f = grid[[0, -1]], values[[0, -1]]
    lowest = int(np.append(f, ends_f).argmin())
    b, r = float(np.append(x, ends_x)[lowest]), float(np.append(f, ends_f)[lowest])
    best = _pick(curve, perturbed, grid, values, b, r, period, xtol)
    tuned = best
    if x.size:
        windows = [_baseline_window(xj, 0.5 * period, grid[0], grid[-1]) for xj in x]
        rough = np.array([values[(grid >= a) & (grid <= z)].max(initial=0.0) for a, z in windows]) / f
        j = int(rough.argmax())
        tuned = _pick(curve, perturbed, grid, values, float(x[j]), float(f[j]), period, xtol)
    every = [curve, *perturbed]
    return StiffnessCase(
        stiffness_scale=float(stiffness_scale),
        damping=float(damping),
        sde_damping=beam.damping,
        period=period,
        damping_ratio=zeta,
        lowest=best,
        at_bound=b >= longest,
        tuned=tuned,
        two_stage_cases=sum(c.two_stage_cases for c in every),
        n_simulations=sum(c.count for c in every),
    )


def stiffness_study(
    scales=STUDY_SCALES, dampings=STUDY_DAMPINGS, *, error_pct: float = 5.0, longest: float = 2.0, xtol: float = 1e-5
) -> StiffnessStudy:
    """Best braking per beam stiffness: how much tuning gains and how much a stiffness error costs.

    Over the planar scenario (DESIGN §3) with every SDE stiffness × s and damping c·√s (the
    same damping ratios as the paper's beam with c; see the module notes), per (s, c): T₁,
    the lowest-residual braking length in [T₁/2, `longest`] and the local minimum with the
    largest reduction factor (a grid of :data:`STUDY_PER_PERIOD` points per period, every
    local minimum refined); for each the worst residual of the brakings up to T₁/2 longer (the
    reduction factor's baseline) and the residual there of the beams with stiffness (1 ± e)·s
    (:class:`StiffnessCase`).

    Args:
      scales: (S,) stiffness scales > 0.  dampings: (D,) the paper's c, N·m·s/rad, ≥ 0.
      error_pct: e·100 in (0, 50).  longest: s, longest braking, in (0, 2] (2·T_eq) and
        above every beam's T₁/2 (checked before any simulation).
      xtol: s, tolerance of the refined lengths.
    Raises:
      ModelError: bad input (a `longest` too short names T₁/2 of each scale it misses).
    """
    start = time.perf_counter()
    error = check_percent("error_pct", error_pct) / 100.0
    scales = finite_values("scales", scales, "> 0", lambda v: (v > 0).all())
    dampings = finite_values("dampings", dampings, "≥ 0", lambda v: (v >= 0).all())
    longest = finite_number("longest", longest, "in (0, 2] s (0 < Δt_b ≤ 2·T_eq)", lambda v: 0.0 < v <= 2.0)
    finite_number("xtol", xtol, "a finite number > 0", lambda v: v > 0.0)
    beams = [((float(s), float(c)), _study_beam(float(s), float(c))) for c in dampings for s in scales]
    _check_longest(longest, beams)
    cases = tuple(_study_case(s, c, beam, error, longest, xtol) for (s, c), beam in beams)
    return StiffnessStudy(
        cases=cases,
        error_pct=error * 100.0,
        longest=float(longest),
        n_simulations=sum(case.n_simulations for case in cases),
        wall_time_s=time.perf_counter() - start,
    )
