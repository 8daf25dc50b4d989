"""The paper's numerical study reproduced: every figure, the animation and the report in one run.

:func:`make_figures` simulates the paper's cases with the default "modal" integrator and
writes, into one directory:

* Fig. 8 (planar, c = 5: SDE joint 4 for Δt_b = 0.507 and 0.466 s), Fig. 9 (c = 1:
  0.509 and 0.469 s), Fig. 10 (c = 1: tip vertical position after the stop, about its
  final equilibrium, same pair), Fig. 12 and 13 (spatial, c = 10: joints 6 and 7 for
  Δt_b = 2.0 and 1.9 s); the two cases of a figure share their scales, and the phases
  A (constant speed), B (braking) and C (stopped) are shaded. PNG and PDF each
  (:mod:`rfemb.paper._plots`).
* Sweeps of the residual tip range over Δt_b = 0.40-0.60 s for c = 1 and c = 5 (log
  scale, n·T₁ marked, local minima labelled, the paper's pair and rfemb's optimum marked).
* An animated GIF of the planar motion with the beam's deflection magnified
  (:mod:`rfemb.paper._animation`).
* A Markdown report (:mod:`rfemb.paper._report`) with one table of the paper's numbers and
  rfemb's side by side, the explanation of every difference, and the tables of the
  discretisation study and of classical versus modified RFE (:mod:`rfemb.paper._comparisons`),
  from the numbers of :mod:`rfemb.paper._cases`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

from rfemb._errors import ModelError
from rfemb.paper._animation import animate_planar
from rfemb.paper._cases import FACTORIES, Case, StudyNumbers, compute_numbers, run_case
from rfemb.paper._plots import SweepMark, plot_joint_pair, plot_sweep, plot_tip_pair
from rfemb.paper._report import write_report
from rfemb.paper._scenarios import PAPER, planar

__all__ = ["FIGURES", "ANIMATION", "FiguresResult", "make_figures"]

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

JOINT_FIGURES = {
    "fig08": (4, "Fig. 8 (rfemb): planar, c = 5 N·m·s/rad, first SDE (joint 4)"),
    "fig09": (4, "Fig. 9 (rfemb): planar, c = 1 N·m·s/rad, first SDE (joint 4)"),
    "fig12": (6, "Fig. 12 (rfemb): spatial, c = 10 N·m·s/rad, SDE 1 first direction (joint 6)"),
    "fig13": (7, "Fig. 13 (rfemb): spatial, c = 10 N·m·s/rad, SDE 1 second direction (joint 7)"),
}
"""Figure key -> (paper joint plotted, title) of the joint figures."""

TIP_FIGURE = ("fig10", "Fig. 10 (rfemb): planar, c = 1, tip vertical position in phase C")
"""Key and title of the tip figure."""

SWEEPS = {"sweep_c1": (1.0, "planar_c1"), "sweep_c5": (5.0, "planar_c5")}
"""Sweep figure key -> (c, the optimum marked)."""

SWEEP_TITLE = "planar, c = {c:g} N·m·s/rad: residual tip range (T₁ = {period:.5f} s)"

ANIMATION = "planar_motion.gif"
"""File name of the animation."""


@dataclass(frozen=True)
class FiguresResult:
    """Files written by :func:`make_figures`: key -> paths; the report; the numbers; wall time s."""

    files: dict
    report: Path
    numbers: StudyNumbers
    wall_time_s: float


def _simulate_cases() -> dict:
    """(name, c, Δt_b) -> :class:`rfemb.paper._cases.Case` of every braking length of :data:`FIGURES`."""
    cases = {}
    for _, name, c, pair in FIGURES.values():
        for b in pair:
            key = (name, float(c), float(b))
            if key not in cases:
                cases[key] = run_case(FACTORIES[name](b, c))
    return cases


def _pair(cases: dict, key: str) -> tuple[Case, Case]:
    """The two cases of figure `key`."""
    _, name, c, pair = FIGURES[key]
    return tuple(cases[(name, float(c), float(b))] for b in pair)


def _sweep_marks(pair: tuple[Case, Case], optimum) -> list[SweepMark]:
    """The paper's pair and rfemb's optimum (:class:`rfemb.paper._cases.Optimum`) on a sweep plot."""
    marks = [
        SweepMark(
            case.braking_time, case.tip_range_mm, f"{name}: {case.braking_time:g} s, {case.tip_range_mm:.3g} mm", marker
        )
        for case, marker, name in zip(pair, ("v", "^"), ("paper's choice", "paper's other"))
    ]
    label = f"rfemb optimum: {optimum.braking_time:.5f} s, {optimum.tip_range_mm:.3g} mm"
    return marks + [SweepMark(optimum.braking_time, optimum.tip_range_mm, label, "*", "C4", 12.0)]


def _plot_figures(out: Path, cases: dict, numbers: StudyNumbers) -> dict:
    """Figure key -> the PNG and PDF written into `out`."""
    files = {}
    for key, (joint, title) in JOINT_FIGURES.items():
        files[key] = plot_joint_pair(out / FIGURES[key][0], _pair(cases, key), joint, title)
    key, title = TIP_FIGURE
    files[key] = plot_tip_pair(out / FIGURES[key][0], _pair(cases, key), title)
    for key, (c, opt) in SWEEPS.items():
        curve = numbers.sweeps[c]
        files[key] = plot_sweep(
            out / FIGURES[key][0],
            curve.braking_times,
            curve.tip_mm,
            curve.period_s,
            SWEEP_TITLE.format(c=c, period=curve.period_s),
            marks=_sweep_marks(_pair(cases, key), numbers.optima[opt]),
            formats=("png", "pdf"),
        )
    return {key: files[key] for key in FIGURES}


def _animate(out: Path, cases: dict, numbers: StudyNumbers, quick: bool) -> Path:
    """The GIF of the paper's c = 1 choice against rfemb's optimum (24 frames in a quick run, else 140)."""
    best = run_case(planar(numbers.optima["planar_c1"].braking_time, 1.0))
    return animate_planar(
        out / ANIMATION, (cases[("planar", 1.0, PAPER["planar_c1_pair"][0])], best), frames=24 if quick else 140
    )


def make_figures(
    out: Path, *, quick: bool = False, report: Path | None = None, progress=None, command: str | None = None
) -> FiguresResult:
    """Simulate the paper's cases, write every figure (PNG + PDF), the GIF and the report.

    Args:
      out: existing directory for the images.
      quick: coarser sweeps and studies, 24 GIF frames (for tests).
      report: path of the Markdown report (default out/report.md); its image links are
        relative to its own directory.
      progress: callable(str) told about each step, or None.
      command: printed in the report.
    """
    start = time.perf_counter()
    out = Path(out)
    if not out.is_dir():
        raise ModelError(f"`out` must be an existing directory, got {str(out)!r}")
    report = out / "report.md" if report is None else Path(report)
    say = progress or (lambda _msg: None)
    say("simulating the paper's cases")
    t0 = time.perf_counter()
    cases = _simulate_cases()
    simulated = time.perf_counter() - t0
    numbers = compute_numbers(cases, quick=quick, progress=progress)
    numbers.timings["the paper's cases (simulate + residuals)"] = simulated
    say("plotting")
    t0 = time.perf_counter()
    files = _plot_figures(out, cases, numbers)
    numbers.timings["figures (PNG + PDF)"] = time.perf_counter() - t0
    say("animating")
    t0 = time.perf_counter()
    files["animation"] = [_animate(out, cases, numbers, quick)]
    numbers.timings["animation"] = time.perf_counter() - t0
    images = {key: next(p for p in paths if p.suffix in (".png", ".gif")) for key, paths in files.items()}
    say("writing the report")
    write_report(report, numbers, images, wall_time_s=time.perf_counter() - start, command=command)
    return FiguresResult(files, report, numbers, time.perf_counter() - start)
