"""`rfemb stiffness-study`: where braking-time tuning works, over the planar beam's stiffness.

Planar-only by design: the study scales the paper's planar beam (DESIGN §3) and its damping
together, so it takes no MODEL and no `--set`. Runs
:func:`rfemb.paper.stiffness_study` and prints one row per beam (stiffness
scale s, damping line c): T₁ and, for the lowest-residual braking length and for the tuned
one (the local minimum with the largest reduction factor), the length and its multiple of
T₁, the residual, the reduction factor against the worst residual up to T₁/2 longer and the
factor a ±e stiffness error loses. `--out DIR` writes `stiffness_study.csv` (every column of
:func:`row`, `#` metadata lines first) and `stiffness_study.png` (needs matplotlib).
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

from rfemb._version import __version__
from rfemb.io import atomic_write
from rfemb.paper import BrakingPick, StiffnessCase, StiffnessStudy, stiffness_study
from rfemb.paper._plots import new_figure, save_figure
from rfemb.paper._stiffness_study import STUDY_DAMPINGS, STUDY_SCALES

from ._common import InputError, finite
from ._outputs import all_or_none, check_directory

CSV_NAME, PNG_NAME = "stiffness_study.csv", "stiffness_study.png"


def register(sub) -> None:
    """Add the `stiffness-study` subcommand to the subparsers `sub`."""
    p = sub.add_parser(
        "stiffness-study",
        help="best braking, reduction factor and its sensitivity vs beam stiffness "
        "(the planar beam only, by design: no MODEL or --set)",
        description="The planar scenario's beam (only it, by design: no MODEL or --set) with every "
        "SDE stiffness × s and damping c·√s: per beam T₁, the lowest-residual braking "
        "length in [T₁/2, --longest] and the tuned one, their reduction factors and the "
        "factor a stiffness error loses.",
    )
    p.add_argument(
        "--scales",
        type=finite("--scales"),
        nargs="+",
        metavar="S",
        default=list(STUDY_SCALES),
        help="stiffness scales of the planar beam (default: %(default)s)",
    )
    p.add_argument(
        "--dampings",
        type=finite("--dampings"),
        nargs="+",
        metavar="C",
        default=list(STUDY_DAMPINGS),
        help="the paper's c per line, N·m·s/rad, used as c·√s (default: %(default)s)",
    )
    p.add_argument(
        "--error",
        type=finite("--error"),
        default=5.0,
        metavar="PCT",
        help="stiffness error for the sensitivity, %% (default 5)",
    )
    p.add_argument(
        "--longest",
        type=finite("--longest"),
        default=2.0,
        metavar="S",
        help="longest braking length searched, s, in (0, 2] and above every beam's T₁/2 (default 2)",
    )
    p.add_argument(
        "--out", type=Path, metavar="DIR", help=f"write {CSV_NAME} and {PNG_NAME} there (created if missing)"
    )
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(run=run)


def _pick_columns(prefix: str, pick: BrakingPick) -> dict:
    return {
        f"{prefix}_braking_time_s": pick.braking_time,
        f"{prefix}_mode_multiple": pick.mode_multiple,
        f"{prefix}_residual_tip_range_mm": pick.residual * 1e3,
        f"{prefix}_baseline_braking_time_s": pick.baseline_braking_time,
        f"{prefix}_baseline_residual_tip_range_mm": pick.baseline_residual * 1e3,
        f"{prefix}_reduction_factor": pick.reduction_factor,
        f"{prefix}_softer_residual_tip_range_mm": pick.softer_residual * 1e3,
        f"{prefix}_stiffer_residual_tip_range_mm": pick.stiffer_residual * 1e3,
        f"{prefix}_sensitivity": pick.sensitivity,
        f"{prefix}_kept_reduction_factor": pick.kept_reduction_factor,
    }


def row(case: StiffnessCase) -> dict:
    """One case as CSV/JSON columns (lengths s, residuals mm): `lowest_*` the lowest-residual
    length, `tuned_*` the local minimum with the largest reduction factor."""
    return {
        "stiffness_scale": case.stiffness_scale,
        "damping": case.damping,
        "sde_damping": case.sde_damping,
        "period_s": case.period,
        "damping_ratio": case.damping_ratio,
        **_pick_columns("lowest", case.lowest),
        "lowest_at_bound": case.at_bound,
        **_pick_columns("tuned", case.tuned),
        "two_stage_cases": case.two_stage_cases,
        "n_simulations": case.n_simulations,
    }


def write_csv(path: Path, study: StiffnessStudy) -> None:
    """`#` metadata lines, a header, one row per case (written atomically)."""
    rows = [row(case) for case in study.cases]
    metadata = {
        "rfemb": __version__,
        "study": "planar beam, SDE stiffness x s, damping c*sqrt(s)",
        "stiffness_error_pct": study.error_pct,
        "longest_braking_s": study.longest,
        "n_simulations": study.n_simulations,
        "wall_time_s": round(study.wall_time_s, 3),
    }
    with atomic_write(path) as fh:
        for key, value in metadata.items():
            fh.write(f"# {key}: {json.dumps(value)}\n")
        fh.write(",".join(rows[0]) + "\n")
        for r in rows:
            fh.write(",".join(f"{v:.10g}" if isinstance(v, float) else str(v) for v in r.values()) + "\n")


STYLES = {
    "tuned": dict(ls="-", marker="o"),
    "kept": dict(ls="--", marker="v"),
    "lowest": dict(ls=":", marker="s", mfc="none", ms=8),
}
"""Line styles of :func:`plot_study`: the tuned length, it with the stiffness error, the lowest-residual length."""


def _damping_line(axes, cases: list, colour: str) -> None:
    """One damping line's cases (ascending s) on the (gain, level, length) axes."""
    gain, level, length = axes
    s = [case.stiffness_scale for case in cases]
    gain.loglog(s, [case.tuned.reduction_factor for case in cases], color=colour, **STYLES["tuned"])
    gain.loglog(s, [case.tuned.kept_reduction_factor for case in cases], color=colour, **STYLES["kept"])
    gain.loglog(s, [case.lowest.reduction_factor for case in cases], color=colour, **STYLES["lowest"])
    level.loglog(s, [case.tuned.residual * 1e3 for case in cases], color=colour, **STYLES["tuned"])
    level.loglog(s, [case.lowest.residual * 1e3 for case in cases], color=colour, **STYLES["lowest"])
    length.loglog(s, [case.tuned.braking_time for case in cases], color=colour, **STYLES["tuned"])
    length.loglog(s, [case.lowest.braking_time for case in cases], color=colour, **STYLES["lowest"])
    for case in cases:
        length.annotate(
            f"{case.lowest.mode_multiple:.0f}",
            (case.stiffness_scale, case.lowest.braking_time),
            textcoords="offset points",
            xytext=(6, -3),
            fontsize=7,
            color=colour,
        )


def _legend(fig, study: StiffnessStudy, colours: list) -> None:
    """The damping lines' colours and the line styles' meaning, under the axes."""
    from matplotlib.lines import Line2D

    keys = [
        Line2D([], [], color="0.3", label="tuned: the minimum with the largest factor", **STYLES["tuned"]),
        Line2D([], [], color="0.3", label=f"tuned length, true stiffness ±{study.error_pct:g} % off", **STYLES["kept"]),
        Line2D(
            [],
            [],
            color="0.3",
            label=f"lowest residual in [T₁/2, {study.longest:g}] s (n·T₁ labelled)",
            **STYLES["lowest"],
        ),
        Line2D([], [], color="0.6", lw=4, alpha=0.5, label="T₁ (braking lengths)"),
    ]
    fig.legend(handles=colours + keys, fontsize=8, ncol=2, loc="outside lower center")


def _label_axes(axes) -> None:
    """Titles, axis labels, plain-number ticks and grids of the (gain, level, length) axes."""
    from matplotlib.ticker import FuncFormatter

    gain, level, length = axes
    gain.set_ylabel("reduction factor\n(worst up to T₁/2 longer) / minimum")
    gain.set_title(
        "Planar beam, SDE stiffness × s: what tuning Δt_b gains, and keeps with a stiffness error", fontsize=10
    )
    level.set_ylabel("residual tip range (mm)")
    length.set_ylabel("braking length Δt_b (s)")
    length.set_xlabel("stiffness scale s (× 1.5865e4 N·m/rad)")
    plain = FuncFormatter(lambda v, _: f"{v:g}")
    for ax in axes:
        ax.xaxis.set_major_formatter(plain)
        ax.yaxis.set_major_formatter(plain)
        ax.grid(True, which="both", alpha=0.3)


def plot_study(path: Path, study: StiffnessStudy) -> None:
    """Against s, one colour per damping line: the reduction factor of the tuned length (solid),
    what a ±e stiffness error leaves of it (dashed) and that of the lowest-residual length
    (open squares); the residuals at both; both braking lengths (n labelled for the lowest)
    with T₁ for reference. Written atomically (format from the suffix)."""
    from matplotlib.lines import Line2D

    fig = new_figure(8, 11)
    axes = fig.subplots(3, 1, sharex=True)
    colours = []
    for i, c in enumerate(sorted({case.damping for case in study.cases})):
        cases = sorted((case for case in study.cases if case.damping == c), key=lambda case: case.stiffness_scale)
        colours.append(Line2D([], [], color=f"C{i}", lw=3, label=f"c = {c:g}·√s (ζ₁ = {cases[0].damping_ratio:.4f})"))
        _damping_line(axes, cases, f"C{i}")
    first = sorted({(case.stiffness_scale, case.period) for case in study.cases})
    axes[2].loglog(*zip(*first), color="0.6", lw=4, alpha=0.5, zorder=0)
    axes[0].axhline(1.0, color="0.6", lw=0.8)
    _legend(fig, study, colours)
    _label_axes(axes)
    save_figure(fig, path, dpi=120)


def _print_table(study: StiffnessStudy) -> None:
    print(
        f"planar beam, stiffness × s, damping c·√s; factor = worst up to T₁/2 longer / minimum; "
        f"lost/kept: true stiffness ±{study.error_pct:g} % off"
    )
    print(f"{'':17}{'lowest residual in [T₁/2, ' + f'{study.longest:g}' + '] s':<37}{'tuned (largest factor)'}")
    pick = f"{'Δt_b s':>8} {'n':>5} {'mm':>8} {'factor':>6} {'lost':>5}  "
    print(f"{'s':>5} {'c':>4} {'T1 ms':>6} " + pick * 2 + "kept")
    for case in study.cases:
        cells = [f"{case.stiffness_scale:5g} {case.damping:4g} {case.period * 1e3:6.2f}"]
        for pick in (case.lowest, case.tuned):
            cells.append(
                f"{pick.braking_time:8.4f} {pick.mode_multiple:5.1f} {pick.residual * 1e3:8.4g} "
                f"{pick.reduction_factor:6.3g} {pick.sensitivity:5.3g}"
            )
        print(" ".join(cells) + f"  {case.tuned.kept_reduction_factor:.3g}")
    print(f"{len(study.cases)} beams, {study.n_simulations} simulations in {study.wall_time_s:.1f} s")


def _check(args) -> None:
    if min(args.scales) <= 0:
        raise InputError(f"--scales must all be > 0, got {' '.join(f'{v:g}' for v in args.scales)}")
    if min(args.dampings) < 0:
        raise InputError(f"--dampings must all be ≥ 0, got {' '.join(f'{v:g}' for v in args.dampings)}")
    if not 0 < args.error < 50:
        raise InputError(f"--error must be a percentage in (0, 50), got {args.error:g}")
    if not 0 < args.longest <= 2:
        raise InputError(f"--longest must be in (0, 2] s (0 < Δt_b ≤ 2·T_eq), got {args.longest:g}")


def run(args) -> int:
    """Run `rfemb stiffness-study`; returns the exit status."""
    _check(args)
    if args.out is not None:
        if importlib.util.find_spec("matplotlib") is None:
            raise InputError(f"--out writes {PNG_NAME}, which needs matplotlib: pip install 'rfemb[plot]'")
        check_directory(args.out)
    study = stiffness_study(args.scales, args.dampings, error_pct=args.error, longest=args.longest)
    files = []
    if args.out is not None:
        with all_or_none(args.out, (CSV_NAME, PNG_NAME)) as tmp:
            write_csv(tmp[CSV_NAME], study)
            plot_study(tmp[PNG_NAME], study)
        files = [(args.out / CSV_NAME).as_posix(), (args.out / PNG_NAME).as_posix()]
    if args.json:
        print(
            json.dumps(
                {
                    "error_pct": study.error_pct,
                    "longest_s": study.longest,
                    "n_cases": len(study.cases),
                    "n_simulations": study.n_simulations,
                    "wall_time_s": study.wall_time_s,
                    "files": files,
                    "cases": [row(case) for case in study.cases],
                },
                allow_nan=False,
            )
        )
        return 0
    _print_table(study)
    for name in files:
        print(f"wrote {name}")
    return 0
