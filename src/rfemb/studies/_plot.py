"""The summary plot of a study table (needs matplotlib)."""

from __future__ import annotations

import contextlib
import itertools
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rfemb._errors import ModelError
from rfemb.io import atomic_write
from rfemb.studies._evaluate import STATUS_OK
from rfemb.studies._spec import BRAKING
from rfemb.studies._table import StudyTable

__all__ = ["plot_study", "MAX_PANELS"]

MAX_PANELS = 4
"""Most panels of a study plot (one per value of the last parameter other than x)."""


def plot_study(table: StudyTable, path: Path):
    """The study's first metric against its parameters, written to an image file; error rows
    are left out. Returns the matplotlib Figure.

    Two parameters, neither BRAKING: a heat map (log colour scale). Otherwise the metric
    (log axis) against BRAKING (else the first parameter), one line per combination of
    the other parameters, and one panel per value of the last of them when there are at
    least two others and it has at most :data:`MAX_PANELS` values. A parameter with a
    text or true/false value is an axis of categories, its values in grid order.

    Args:
      table: a study table (:func:`rfemb.studies.read_table`).
      path: the image file (format from the suffix, default png), written atomically.

    Raises:
      ModelError: no case succeeded (nothing to plot).
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    options = table.metadata["parameters"]  # key -> values (text), in grid order
    metric = table.columns[len(options) + 2]
    ok = [dict(zip(table.columns, r)) for r in table.rows if r[table.columns.index("status")] == STATUS_OK]
    if not ok:
        raise ModelError("no case succeeded: nothing to plot")
    layout = _layout(options)
    panels = options[layout.panel] if layout.panel else [None]
    fig = Figure(figsize=(4.5 + 3.5 * len(panels), 5.5), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, len(panels), sharey=True, squeeze=False)[0]
    for ax, value in zip(axes, panels):
        _panel(fig, ax, [r for r in ok if layout.panel is None or r[layout.panel] == value], layout, options, metric)
        ax.set_title(f"{layout.panel} = {value}" if layout.panel else "", fontsize=9)
    if not layout.heat and len(axes[0].get_lines()) > 1:
        fig.legend(
            handles=axes[0].get_lines(), loc="outside lower center", ncols=min(5, len(axes[0].get_lines())), fontsize=7
        )
    fig.suptitle(
        f"{table.metadata['model']}: {_label(metric)}, {table.metadata['n_cases']} cases "
        f"({len(table.rows) - len(ok)} errors)",
        fontsize=10,
    )
    with atomic_write(path, "wb") as fh:
        fig.savefig(fh, format=Path(path).suffix[1:].lower() or "png", dpi=150)
    return fig


@dataclass(frozen=True)
class _Layout:
    """Where each parameter goes on a study plot.

    Attributes:
      heat: a heat map (two parameters, neither BRAKING), else lines.
      x: the parameter on the x axis.
      others: heat map: the parameter on the y axis; lines: those with one line per
        combination of their values.
      panel: the parameter with one panel per value, or None (one panel).
    """

    heat: bool
    x: str
    others: list
    panel: str | None


def _layout(options: dict) -> _Layout:
    """The layout of a plot of the parameters `options` ({key: value texts}, in grid order)."""
    keys = list(options)
    heat = len(keys) == 2 and BRAKING not in keys
    x = keys[1] if heat else (BRAKING if BRAKING in keys else keys[0])
    others = [k for k in keys if k != x]
    panel = others[-1] if not heat and len(others) >= 2 and len(options[others[-1]]) <= MAX_PANELS else None
    return _Layout(heat, x, [k for k in others if k != panel], panel)


def _panel(fig, ax, rows: list[dict], layout: _Layout, options: dict, metric: str) -> None:
    """One panel: the heat map or the lines of `rows` ({column: cell}) on `ax`."""
    x = _Axis(layout.x, options[layout.x])
    if layout.heat:
        _heat_map(fig, ax, rows, x, _Axis(layout.others[0], options[layout.others[0]]), metric)
    else:
        _lines(ax, rows, x, layout.others, options, metric)


class _Axis:
    """One parameter on a plot axis: its values' coordinates, numbers as they are, or
    categories 0, 1, ... in grid order when any value is text or true/false."""

    def __init__(self, key: str, texts: list[str]):
        """The axis of one parameter.

        Args:
          key: the parameter's key path.
          texts: its values as the table writes them, in grid order.
        """
        numbers = [_number(text) for text in texts]
        self.key, self.categories = key, None if None not in numbers else list(texts)
        self.at = dict(zip(texts, numbers)) if self.categories is None else {t: float(i) for i, t in enumerate(texts)}

    def label(self, ax, which: str) -> None:
        """Name the x or y axis of `ax` (`which`), with one tick per category."""
        getattr(ax, f"set_{which}label")(self.key)
        if self.categories is not None:
            getattr(ax, f"set_{which}ticks")(range(len(self.categories)), self.categories, fontsize=8)


def _number(text: str) -> float | None:
    """The finite number `text` reads as, else None (text, true/false)."""
    with contextlib.suppress(ValueError):
        value = float(text)
        if math.isfinite(value):
            return value
    return None


def _label(metric: str) -> str:
    """The axis label of a metric column."""
    if metric == "residual_tip_range_mm":
        return "residual tip range (mm)"
    return f"residual range of joint {metric.rsplit('_', 1)[1]} (mrad)"


def _heat_map(fig, ax, rows, x: _Axis, y: _Axis, metric: str) -> None:
    """`metric` of `rows` ({column: cell}) over the x and y parameters, log colour scale, on `ax`."""
    from matplotlib.colors import LogNorm

    xs, ys = sorted(set(x.at.values())), sorted(set(y.at.values()))
    grid = np.full((len(ys), len(xs)), np.nan)
    for r in rows:
        grid[ys.index(y.at[r[y.key]]), xs.index(x.at[r[x.key]])] = float(r[metric])
    mesh = ax.pcolormesh(xs, ys, grid, shading="nearest", norm=LogNorm())
    fig.colorbar(mesh, ax=ax, label=_label(metric))
    x.label(ax, "x")
    y.label(ax, "y")


def _lines(ax, rows, x: _Axis, line_keys: list, options: dict, metric: str) -> None:
    """One line per combination of `line_keys` (in grid order), `metric` against `x`
    (with markers when x is categories)."""
    for combination in itertools.product(*(options[k] for k in line_keys)):
        points = sorted(
            (x.at[r[x.key]], float(r[metric])) for r in rows if all(r[k] == v for k, v in zip(line_keys, combination))
        )
        if points:
            xs, ys = np.array(points).T
            ax.plot(
                xs,
                ys,
                lw=1.0,
                marker="o" if x.categories else None,
                label=", ".join(f"{k} = {v}" for k, v in zip(line_keys, combination)) or None,
            )
    ax.set_yscale("log")
    x.label(ax, "x")
    ax.set_ylabel(_label(metric))
    ax.grid(True, which="both", alpha=0.3)
