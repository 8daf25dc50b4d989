"""`rfemb compare-stops [MODEL]`: the paper's braking against other vibration-reducing stops.

Runs :func:`rfemb.analysis.compare_stops`: the constant-deceleration braking, a jerk-limited
S-curve and the ZV and ZVD input-shaped stops (designed from the computed first mode), all
with the same phase-A speeds and final pose (a shape with mean time τ̄ starts braking T/2 - τ̄
later than the paper's braking of the same duration T), over a range of stop durations, for
the nominal beam and with its stiffness ±e off. MODEL, `--damping` and `--set KEY=VALUE` as
the model commands (:func:`rfemb.cli._common.model_overrides`). Prints the summary table: every stop at the
paper's optimum (the constant stop's local minimum nearest the model's braking length) and
at its own best duration. `--out DIR` writes `shaping.csv` (that table), `shaping_curves.csv`
(residual per duration) and `shaping.png` (residual vs duration, log scale, ±e bands; needs
matplotlib).
"""

from __future__ import annotations

import importlib.util
import json
import math
from pathlib import Path

import numpy as np

from rfemb._version import __version__
from rfemb.analysis import Scenario, StopComparison, compare_stops
from rfemb.analysis._shaping import JERK_FRACTION, PROFILES, STIFFNESS_ERROR, UNITS
from rfemb.io import atomic_write, load_scenario
from rfemb.paper._plots import new_figure, save_figure

from ._common import InputError, add_model_arguments, finite, model_overrides, require_braking
from ._outputs import all_or_none, check_directory

CSV_NAME, CURVES_NAME, PNG_NAME = "shaping.csv", "shaping_curves.csv", "shaping.png"

MAX_DURATIONS = 2000
"""Most durations accepted (each costs 3 simulations per stop shape)."""

LABELS = {
    "constant": "constant deceleration (the paper's)",
    "s-curve": "S-curve (jerk-limited)",
    "zv": "ZV-shaped",
    "zvd": "ZVD-shaped",
}


def register(sub) -> None:
    """Add the `compare-stops` subcommand to the subparsers `sub`."""
    p = sub.add_parser("compare-stops", help="constant-deceleration braking vs S-curve, ZV and ZVD stops")
    add_model_arguments(p, braking=False, default="planar")
    p.add_argument(
        "--from",
        dest="start",
        type=finite("--from"),
        default=0.05,
        metavar="A",
        help="shortest stop duration, s (default 0.05)",
    )
    p.add_argument(
        "--to", dest="stop", type=finite("--to"), default=1.0, metavar="B", help="longest stop duration, s (default 1)"
    )
    p.add_argument("--step", type=finite("--step"), default=0.005, metavar="S", help="spacing, s (default 0.005)")
    p.add_argument(
        "--jerk-fraction",
        type=finite("--jerk-fraction"),
        default=JERK_FRACTION,
        metavar="R",
        help=f"S-curve: share of the duration in each jerk phase, (0, 0.5] (default {JERK_FRACTION:g})",
    )
    p.add_argument(
        "--stiffness-error",
        type=finite("--stiffness-error"),
        default=100 * STIFFNESS_ERROR,
        metavar="PCT",
        help=f"the true beam stiffness is ±PCT %% off (default {100 * STIFFNESS_ERROR:g})",
    )
    p.add_argument(
        "--out",
        type=Path,
        metavar="DIR",
        help=f"write {CSV_NAME}, {CURVES_NAME} and {PNG_NAME} there (created if missing)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(run=run)


def durations(start: float, stop: float, step: float) -> np.ndarray:
    """A, A + S, ... ≤ B (s), validated (InputError)."""
    if not 0.0 < start < stop:
        raise InputError(f"--from A --to B must satisfy 0 < A < B, got {start:g} {stop:g}")
    if not step > 0.0:
        raise InputError(f"--step must be > 0, got {step:g}")
    count = math.floor((stop - start) / step + 1e-9) + 1
    if count < 3:
        raise InputError(f"--from {start:g} --to {stop:g} --step {step:g} gives {count} durations; at least 3 needed")
    if count > MAX_DURATIONS:
        raise InputError(f"--step {step:g} gives {count} durations; at most {MAX_DURATIONS}")
    return start + step * np.arange(count)


def _mm(value: float) -> float | None:
    """m -> mm, NaN -> None (JSON)."""
    return None if math.isnan(value) else 1e3 * float(value)


def _table(comparison: StopComparison) -> list[dict]:
    """:meth:`StopComparison.rows` with NaN (a stop that cannot be that short) as None."""
    return [{k: None if isinstance(v, float) and math.isnan(v) else v for k, v in r.items()} for r in comparison.rows()]


def _metadata(scenario: Scenario, comparison: StopComparison) -> dict:
    mode = comparison.mode
    return {
        "rfemb": __version__,
        "scenario": scenario.name,
        "source": scenario.source,
        "damping": scenario.damping,
        "first_mode_hz": mode.omega / (2 * math.pi),
        "first_mode_zeta": mode.zeta,
        "zv_spacing_s": mode.damped_half_period,
        "jerk_fraction": comparison.jerk_fraction,
        "stiffness_error_pct": 100 * comparison.stiffness_error,
        "reference_duration_s": comparison.reference_duration,
        "n_simulations": comparison.n_simulations,
        "wall_time_s": round(comparison.wall_time_s, 3),
    }


def _curve_columns(comparison: StopComparison) -> dict:
    """duration_s and, per shape, its nominal, soft and stiff residual (mm) per duration."""
    e = f"{100 * comparison.stiffness_error:g}"
    columns = {"duration_s": comparison.durations.tolist()}
    for i, p in enumerate(comparison.profiles):
        for j, which in enumerate(("", f"_k-{e}%", f"_k+{e}%")):
            columns[f"{p}{which}_mm"] = [_mm(v) for v in comparison.curves[i, j]]
    return columns


def _write_csv(path: Path, metadata: dict, columns: dict) -> None:
    """`#` metadata lines, a header and the rows (written atomically); empty cells for NaN."""
    with atomic_write(path) as fh:
        for key, value in metadata.items():
            fh.write(f"# {key}: {json.dumps(value)}\n")
        fh.write(",".join(columns) + "\n")
        for row in zip(*columns.values()):
            fh.write(",".join("" if v is None else f"{v:.10g}" if isinstance(v, float) else str(v) for v in row) + "\n")


def plot(path: Path, comparison: StopComparison, title: str) -> None:
    """Residual tip range vs stop duration, log scale, one line per shape. Top: the nominal
    beam, a marker at each best duration. Bottom: the true stiffness ±e off (the band
    between the two, the worse of them as the line): the robustness. Written atomically."""
    fig = new_figure(9, 8)
    nominal_ax, robust_ax = fig.subplots(2, 1, sharex=True, sharey=True)
    t = comparison.durations
    e = f"{100 * comparison.stiffness_error:g}"
    for i, p in enumerate(comparison.profiles):
        nominal, soft, stiff = 1e3 * comparison.curves[i]
        nominal_ax.semilogy(t, nominal, color=f"C{i}", lw=1.2, label=LABELS[p])
        nominal_ax.semilogy(
            comparison.best_duration[i], 1e3 * comparison.at_best[i, 0], "o", color=f"C{i}", mfc="none", ms=8
        )
        robust_ax.fill_between(t, np.fmin(soft, stiff), np.fmax(soft, stiff), color=f"C{i}", alpha=0.2, lw=0)
        robust_ax.semilogy(t, np.fmax(soft, stiff), color=f"C{i}", lw=1.2, label=f"{LABELS[p]}: worse of the two")
    for ax in (nominal_ax, robust_ax):
        ax.axvline(
            comparison.reference_duration,
            color="0.4",
            ls=":",
            lw=1,
            label=f"the paper's optimum, {comparison.reference_duration:.4f} s",
        )
        ax.set_ylabel("residual tip range (mm)")
        ax.grid(True, which="both", alpha=0.3)
    nominal_ax.plot([], [], "o", color="0.3", mfc="none", label="best duration of each stop")
    nominal_ax.set_title(f"{title}\nnominal beam (every stop designed for it)", fontsize=10)
    robust_ax.set_title(f"true beam stiffness −{e} % and +{e} % (band between them), the stops unchanged", fontsize=10)
    robust_ax.set_xlabel("total stop duration (s)")
    nominal_ax.legend(fontsize=8, loc="upper right")
    robust_ax.legend(fontsize=8, loc="upper right")
    save_figure(fig, path, dpi=110)


def _print_table(comparison: StopComparison) -> None:
    e = f"{100 * comparison.stiffness_error:g}"
    mode = comparison.mode
    print(
        f"first mode {mode.omega / (2 * math.pi):.4f} Hz, ζ = {mode.zeta:.5f}; residual tip range (mm), "
        f"nominal and true stiffness -{e} % / +{e} %"
    )
    head = f"{'nominal':>9} {'-' + e + '%':>8} {'+' + e + '%':>8}"
    kinds = list(comparison.reference_peak)
    at = f"at {comparison.reference_duration:.5f} s (the paper's optimum)"
    print(f"{'':13}{at:<{28 + 11 * len(kinds)}}  best in [{comparison.durations[0]:g}, {comparison.durations[-1]:g}] s")
    print(f"{'stop':<12} " + "".join(f"{UNITS[k]:>10} " for k in kinds) + f"{head}   {'T s':>8} {head}")
    for i, p in enumerate(comparison.profiles):
        ref, best = 1e3 * comparison.at_reference[i], 1e3 * comparison.at_best[i]
        peaks = "".join(f"{comparison.reference_peak[k][i]:10.4g} " for k in kinds)
        print(
            f"{p:<12} {peaks}{ref[0]:9.4g} {ref[1]:8.4g} {ref[2]:8.4g}   "
            f"{comparison.best_duration[i]:8.5f} {best[0]:9.4g} {best[1]:8.4g} {best[2]:8.4g}"
        )
    print("peak deceleration of the fastest braked " + " and ".join(f"{k} joint ({UNITS[k]})" for k in kinds))
    print(f"{comparison.n_simulations} simulations in {comparison.wall_time_s:.1f} s")


def run(args) -> int:
    """Run `rfemb compare-stops`; returns the exit status."""
    times = durations(args.start, args.stop, args.step)
    if not 0.0 < args.jerk_fraction <= 0.5:
        raise InputError(f"--jerk-fraction must be in (0, 0.5], got {args.jerk_fraction:g}")
    if not 0.0 < args.stiffness_error < 100.0:
        raise InputError(f"--stiffness-error must be a percentage in (0, 100), got {args.stiffness_error:g}")
    if args.out is not None:
        if importlib.util.find_spec("matplotlib") is None:
            raise InputError(f"--out writes {PNG_NAME}, which needs matplotlib: pip install 'rfemb[plot]'")
        check_directory(args.out)
    scenario = load_scenario(args.scenario, model_overrides(args))
    require_braking(scenario, "compare-stops")
    comparison = compare_stops(
        scenario,
        times,
        profiles=PROFILES,
        jerk_fraction=args.jerk_fraction,
        stiffness_error=args.stiffness_error / 100.0,
    )
    metadata = _metadata(scenario, comparison)
    rows = _table(comparison)
    files = []
    if args.out is not None:
        with all_or_none(args.out, (CSV_NAME, CURVES_NAME, PNG_NAME)) as tmp:
            _write_csv(tmp[CSV_NAME], metadata, {key: [r[key] for r in rows] for key in rows[0]})
            _write_csv(tmp[CURVES_NAME], metadata, _curve_columns(comparison))
            plot(
                tmp[PNG_NAME],
                comparison,
                f"{scenario.name}, c = {scenario.damping:g} N·m·s/rad: residual vibration "
                f"after stops with the same speeds and final pose",
            )
        files = [(args.out / name).as_posix() for name in (CSV_NAME, CURVES_NAME, PNG_NAME)]
    if args.json:
        print(
            json.dumps(
                {**metadata, "table": rows, "curves": _curve_columns(comparison), "files": files}, allow_nan=False
            )
        )
        return 0
    _print_table(comparison)
    for name in files:
        print(f"wrote {name}")
    return 0
