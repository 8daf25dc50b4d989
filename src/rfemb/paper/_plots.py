"""The paper's figures as rfemb draws them, and the sweep plot of `rfemb sweep`.

matplotlib (the ``plot`` extra) is imported only inside the functions, lazily, and used
through its Agg canvas (no pyplot, no global backend switch). Every file is written through
:func:`rfemb.io.atomic_path`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rfemb.analysis import Scenario, local_minima
from rfemb.analysis._scenario import WINDOW_DELAY
from rfemb.dynamics import frame_position, initial_equilibrium
from rfemb.io import atomic_path
from rfemb.paper._cases import Case
from rfemb.paper._format import braking_label

__all__ = [
    "PLOT_DPI",
    "SAMPLE_DT",
    "PHASE_COLOURS",
    "SweepMark",
    "new_figure",
    "save_figure",
    "plot_joint_pair",
    "plot_tip_pair",
    "plot_sweep",
]

PLOT_DPI = 110
"""dpi of the PNG figures (moderate: they are committed under docs/figures)."""

SAMPLE_DT = 5e-4
"""s, spacing of the plotted time series (from the continuous solution)."""

PHASE_COLOURS = {"A": "#4c72b0", "B": "#dd8452", "C": "#55a868"}
"""Colour of each phase: A (constant speed), B (braking), C (stopped)."""

MAX_LABELS = 12
"""Most local minima labelled on a sweep plot (the deepest ones)."""

MAX_NAMED_MULTIPLES = 6
"""Most n·T₁ lines on a sweep plot whose label also gives the length (fewer: "nT₁" only)."""


def new_figure(width: float, height: float):
    """A matplotlib Figure of `width` × `height` inches on an Agg canvas, constrained layout."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def save_figure(fig, path: Path, formats: Sequence[str] | None = None, dpi: float = PLOT_DPI) -> list[Path]:
    """Write `fig` atomically and return the paths written.

    Args:
      fig: a matplotlib Figure.
      path: the file; with `formats`, the stem of one file per format.
      formats: e.g. ("png", "pdf"): write `path` with each suffix; None: `path` itself, in the
        format of its suffix (png without one).
      dpi: resolution of the raster formats.
    """
    path = Path(path)
    targets = (
        [(path, path.suffix[1:].lower() or "png")]
        if formats is None
        else [(path.with_suffix(f".{fmt}"), fmt) for fmt in formats]
    )
    for target, fmt in targets:
        with atomic_path(target) as tmp:
            fig.savefig(tmp, format=fmt, dpi=dpi)
    return [target for target, _ in targets]


def _shade_phases(ax, scenario: Scenario, t_end: float) -> None:
    """Phases A [0, t_bo], B [t_bo, t_bf], C [t_bf, end] shaded and labelled."""
    from matplotlib.transforms import blended_transform_factory

    spans = {"A": (0.0, scenario.t_brake), "B": (scenario.t_brake, scenario.t_stop), "C": (scenario.t_stop, t_end)}
    top = blended_transform_factory(ax.transData, ax.transAxes)
    for name, (a, b) in spans.items():
        ax.axvspan(a, b, color=PHASE_COLOURS[name], alpha=0.10, lw=0)
        ax.text(
            0.5 * (a + b),
            0.97,
            name,
            transform=top,
            ha="center",
            va="top",
            fontsize=11,
            weight="bold",
            color=PHASE_COLOURS[name],
        )
    for t in (scenario.t_brake, scenario.t_stop):
        ax.axvline(t, color="0.4", lw=0.6, ls=":")


def plot_joint_pair(stem: Path, pair: tuple[Case, Case], joint: int, title: str) -> list[Path]:
    """SDE `joint` (paper numbering) against time for two cases side by side, same scales; `stem`.png and .pdf."""
    fig = new_figure(11.0, 4.2)
    axes = fig.subplots(1, 2, sharey=True, sharex=True)
    for ax, case, tag in zip(axes, pair, "ab"):
        sc, res = case.scenario, case.result
        t = np.arange(0.0, sc.t_end, SAMPLE_DT)
        q, _ = res.state(t)
        ax.plot(t, 1e3 * q[:, joint - 1], color="k", lw=0.8)
        ax.margins(y=0.14)  # room for the phase labels above the curve
        _shade_phases(ax, sc, sc.t_end)
        ax.set_title(
            f"({tag}) Δt_b = {braking_label(sc.braking_time)} s: residual range "
            f"{case.joint_range_mrad[joint]:.3g} mrad",
            fontsize=10,
        )
        ax.set_xlabel("time t (s)")
        ax.grid(True, alpha=0.3)
    axes[0].set_xlim(0.0, max(c.scenario.t_end for c in pair))
    axes[0].set_ylabel(f"SDE joint {joint} deflection (mrad)")
    fig.suptitle(title, fontsize=11)
    return save_figure(fig, stem, ("png", "pdf"))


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
    """Tip vertical position in phase C about its final equilibrium, two cases, same scales; `stem`.png and .pdf."""
    fig = new_figure(11.0, 4.0)
    axes = fig.subplots(1, 2, sharey=True, sharex=True)
    for ax, case, tag in zip(axes, pair, "ab"):
        t, y = _tip_about_equilibrium(case)
        ax.plot(t, y, color="k", lw=0.8)
        ax.axvspan(0.0, WINDOW_DELAY, color="0.5", alpha=0.2, lw=0)
        ax.text(WINDOW_DELAY, 0.03, " window →", transform=ax.get_xaxis_transform(), fontsize=8, color="0.3")
        ax.set_title(
            f"({tag}) Δt_b = {case.braking_time:g} s: residual tip range {case.tip_range_mm:.3g} mm", fontsize=10
        )
        ax.set_xlabel("time after the stop t − t_bf (s)")
        ax.grid(True, alpha=0.3)
    axes[0].set_xlim(0.0, min(c.scenario.t_end - c.scenario.t_stop for c in pair))
    axes[0].set_ylabel("tip vertical position − final equilibrium (mm)")
    fig.suptitle(title, fontsize=11)
    return save_figure(fig, stem, ("png", "pdf"))


@dataclass(frozen=True)
class SweepMark:
    """A point marked on :func:`plot_sweep` (and named in its legend).

    Attributes:
      braking_time: Δt_b, s.  tip_range_mm: the residual there, mm.  label: legend text.
      marker: matplotlib marker.  colour: its colour.  size: marker size, points.
    """

    braking_time: float
    tip_range_mm: float
    label: str
    marker: str = "o"
    colour: str = "C2"
    size: float = 8.0


def _mark_multiples(ax, b: np.ndarray, period: float) -> None:
    """A dashed line at every n·T₁ within the lengths `b` (s), labelled above the axes."""
    first, last = math.ceil(b[0] / period), math.floor(b[-1] / period)
    named = last - first < MAX_NAMED_MULTIPLES
    for n in range(first, last + 1):
        ax.axvline(n * period, color="C3", ls="--", lw=0.8, label="n·T₁ (modal estimate)" if n == first else None)
        ax.annotate(
            f"{n}T₁ = {n * period:.4f} s" if named else f"{n}T₁",
            (n * period, 1.0),
            xycoords=("data", "axes fraction"),
            ha="center",
            va="bottom",
            fontsize=8,
            color="C3",
        )


def _mark_minima(ax, b: np.ndarray, r: np.ndarray) -> None:
    """The sampled local minima of `r` (mm) over `b` (s), the :data:`MAX_LABELS` deepest labelled beside them."""
    minima = local_minima(r)
    ax.plot(b[minima], r[minima], "o", color="C1", ms=4, label="local minima (sampled)")
    for i in minima[np.argsort(r[minima])[:MAX_LABELS]]:
        ax.annotate(
            f"{b[i]:.4f} s\n{r[i]:.3g} mm",
            (b[i], r[i]),
            textcoords="offset points",
            xytext=(8, -6),
            ha="left",
            va="top",
            fontsize=7,
            color="C1",
        )


def _log_axis(ax) -> None:
    """Plain numbers on the log axis: every decade, and the minor ticks at 2 and 5."""
    from matplotlib.ticker import FuncFormatter

    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    ax.yaxis.set_minor_formatter(FuncFormatter(lambda v, _: f"{v:g}" if f"{v:.0e}"[0] in "25" else ""))
    ax.tick_params(axis="y", which="minor", labelsize=7)


def plot_sweep(
    path: Path,
    braking_times,
    tip_range_mm,
    period: float,
    title: str,
    *,
    marks: Sequence[SweepMark] = (),
    formats: Sequence[str] | None = None,
    dpi: float = PLOT_DPI,
) -> list[Path]:
    """Residual tip range (log scale) against Δt_b: n·T₁ marked, local minima labelled, and `marks`.

    Args:
      path: image file (format from the suffix, default png), or the stem of one file per `formats`.
      braking_times: (N,) s, ascending.
      tip_range_mm: (N,) mm.
      period: T₁, s.
      title: plot title.
      marks: points to mark, e.g. the paper's pair and rfemb's optimum.
      formats: e.g. ("png", "pdf"), see :func:`save_figure`.
      dpi: resolution of the raster formats.

    Returns:
      The files written.
    """
    b, r = np.asarray(braking_times, dtype=float), np.asarray(tip_range_mm, dtype=float)
    fig = new_figure(9.5, 5.6)
    ax = fig.add_subplot()
    ax.semilogy(b, r, "-", color="C0", lw=1.2, label=f"residual tip range ({b.size} cases)")
    _mark_multiples(ax, b, period)
    _mark_minima(ax, b, r)
    for i, mark in enumerate(marks):
        ax.plot(
            [mark.braking_time],
            [mark.tip_range_mm],
            mark.marker,
            color=mark.colour,
            ms=mark.size,
            mec="k",
            mew=0.5,
            label=mark.label,
            zorder=5 + i,
        )
    ax.set_ylim(min([r.min(), *(m.tip_range_mm for m in marks)]) / 4, r.max() * 1.6)  # room for the labels
    _log_axis(ax)
    ax.set_xlabel("braking length Δt_b (s)")
    ax.set_ylabel("residual tip range (mm)")
    ax.set_title(title, pad=14, fontsize=11)
    ax.grid(True, which="both", alpha=0.3)
    fig.legend(loc="outside lower center", ncols=3, fontsize=8)
    return save_figure(fig, path, formats, dpi)
