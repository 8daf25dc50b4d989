"""`rfemb study [SPEC.toml]`: a parameter grid over any model parameters, on Dask (docs/study.md).

The library (:mod:`rfemb.studies`) does the work; this module reads the options,
starts the local cluster or connects to `--scheduler`, shows the progress line on stderr
and prints the summary. Exit status: 0 the study is complete (a plot that could not be
drawn is a warning), 1 the cluster failed (the table keeps the finished cases), 2 bad
input, 130 interrupted.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import sys
import time
from pathlib import Path

from rfemb import studies

from ._common import InputError, check_output, finite, plot_formats, positive_int

PROGRESS_EVERY = 0.2
"""s between updates of the progress line on a terminal."""

LOG_EVERY = 10.0
"""s between progress lines when stderr is not a terminal (a log file)."""


def register(sub) -> None:
    """Add the `study` subcommand to the subparsers `sub`."""
    p = sub.add_parser("study", help="residual vibration over a grid of model parameters, on Dask")
    p.add_argument(
        "spec",
        nargs="?",
        type=Path,
        metavar="SPEC.toml",
        help="study spec: model, [parameters], [settings] (docs/study.md)",
    )
    p.add_argument("--model", metavar="MODEL", help="shipped model name or model file (default: the spec's, or planar)")
    p.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="KEY=VALUES",
        help="a parameter's values, KEY=V1,V2,... or KEY=START:STOP:NUM (repeatable; adds to or replaces the spec's)",
    )
    p.add_argument(
        "--out",
        type=Path,
        required=True,
        metavar="FILE.csv",
        help="the table, one row per case (NAME.summary.json beside it)",
    )
    where = p.add_mutually_exclusive_group()
    where.add_argument(
        "--workers", type=positive_int("--workers"), metavar="N", help="local worker processes (default: one per CPU)"
    )
    where.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="run on this existing Dask cluster")
    p.add_argument(
        "--start-timeout",
        type=finite("--start-timeout"),
        default=studies.START_TIMEOUT,
        metavar="S",
        help=f"s each local worker may take to start, or the scheduler to answer (default {studies.START_TIMEOUT:g})",
    )
    again = p.add_mutually_exclusive_group()
    again.add_argument("--resume", action="store_true", help="complete an existing table: compute only missing cases")
    again.add_argument("--overwrite", action="store_true", help="start again even if --out exists")
    p.add_argument("--retry-errors", action="store_true", help="with --resume: compute the error rows' cases again")
    p.add_argument("--plot", type=Path, metavar="FILE.png", help="summary plot of the table (needs matplotlib)")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.set_defaults(run=run)


def _spec(args) -> studies.StudySpec:
    params = [studies.parse_param_option(text) for text in args.param]
    if args.spec is not None:
        if not args.spec.is_file():
            raise InputError(f"spec file {str(args.spec)!r} does not exist")
        spec = studies.read_spec(args.spec)
        model = None if args.model is None else studies.resolve_model(args.model, Path("."))
        return spec.with_parameters(params, model) if params or model else spec
    if not params:
        raise InputError("give a study spec (SPEC.toml) or at least one --param KEY=VALUES")
    return studies.StudySpec(studies.resolve_model(args.model or "planar", Path(".")), ()).with_parameters(params)


def _require_distributed() -> None:
    if importlib.util.find_spec("distributed") is None:
        raise InputError("rfemb study needs dask.distributed: pip install 'rfemb[dask]'")


def _check_options(args) -> None:
    check_output("--out", args.out)
    check_output("--plot", args.plot)
    studies.check_table_path(args.out)
    if args.retry_errors and not args.resume:
        raise InputError("--retry-errors applies to a resumed table: add --resume")
    if not args.start_timeout > 0:
        raise InputError(f"--start-timeout must be > 0 s, got {args.start_timeout:g}")
    if args.scheduler is not None:
        studies.scheduler_address(args.scheduler)
    if args.out.exists() and not (args.resume or args.overwrite):
        raise InputError(f"--out {str(args.out)!r} exists; pass --resume to complete it or --overwrite to start again")
    if args.plot is not None and (args.plot.suffix[1:].lower() or "png") not in plot_formats():
        raise InputError(f"--plot: unknown image format {args.plot.suffix!r}; use .png, .pdf or .svg")


class ProgressLine:
    """``study: done/total cases (p %), r cases/s, t left`` on stderr: redrawn in place on a
    terminal, one line every :data:`LOG_EVERY` s otherwise; silent when `quiet`."""

    def __init__(self, quiet: bool, stream=None):
        self.stream = stream or sys.stderr
        self.quiet, self.tty = quiet, self.stream.isatty()
        self.last, self.shown = -float("inf"), False

    def __call__(self, done: int, total: int, computed: int, elapsed: float) -> None:
        now = time.monotonic()
        if self.quiet or (done < total and now - self.last < (PROGRESS_EVERY if self.tty else LOG_EVERY)):
            return
        self.last = now
        rate = computed / elapsed if elapsed > 0 else 0.0
        left = f"{_duration((total - done) / rate)} left" if rate > 0 else "time left unknown"
        text = f"study: {done}/{total} cases ({100 * done / total:.0f} %), {rate:.1f} cases/s, {left}"
        self.stream.write(f"\r{text:<78}" if self.tty else f"{text}\n")
        self.stream.flush()
        self.shown = True

    def close(self) -> None:
        if self.tty and self.shown and not self.quiet:
            self.stream.write("\n")
            self.stream.flush()


def _duration(seconds: float) -> str:
    minutes, s = divmod(round(seconds), 60)
    hours, m = divmod(minutes, 60)
    return f"{hours} h {m:02d} min" if hours else (f"{m} min {s:02d} s" if m else f"{s} s")


def run(args) -> int:
    """Run `rfemb study`; returns the exit status."""
    started = time.perf_counter()
    _require_distributed()
    spec = _spec(args)
    _check_options(args)
    study = studies.prepare_study(spec)
    if args.resume and args.out.exists():
        studies.resumable_rows(study, args.out)  # a table of another study is refused before the cluster starts
    try:
        summary = _on_cluster(args, study, started)
    except studies.StudyInterrupted as err:
        print(f"rfemb: study interrupted: {err}", file=sys.stderr)
        return 1
    except studies.ClusterError as err:
        print(f"rfemb: error: {err}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"rfemb: study interrupted; rerun with --resume to complete {str(args.out)!r}", file=sys.stderr)
        return 130
    summary = dataclasses.replace(summary, wall_time_s=time.perf_counter() - started)  # with the cluster's shutdown
    studies.write_summary(summary)
    _plot(args, summary)
    print(
        f"{summary.n_cases} cases ({summary.n_ok} ok, {summary.n_errors} errors): {summary.cases_computed} "
        f"computed ({summary.cases_reused} kept from the table) in {summary.compute_time_s:.2f} s, "
        f"{summary.cases_per_s:.1f} cases/s on {summary.workers} worker{'s' * (summary.workers != 1)}; "
        f"wall time {summary.wall_time_s:.2f} s"
    )
    print(f"table: {summary.table}; summary: {studies.summary_path(args.out)}")
    return 0


def _on_cluster(args, study: studies.Study, started: float) -> studies.StudySummary:
    """The study run on the cluster of the options (started here, or reached), with its
    progress line, ended before the caller reports how the run went.

    Args:
      args: the parsed options.
      study: from :func:`rfemb.studies.prepare_study`.
      started: ``time.perf_counter()`` when the command began.
    """
    progress = ProgressLine(args.quiet)
    try:
        with studies.study_client(workers=args.workers, scheduler=args.scheduler, timeout=args.start_timeout) as client:
            return studies.run_study(
                study,
                args.out,
                client,
                resume=args.resume,
                retry_errors=args.retry_errors,
                on_progress=progress,
                started=started,
            )
    finally:
        progress.close()


def _plot(args, summary: studies.StudySummary) -> None:
    """The --plot figure; a study without any ok case has nothing to plot: a warning."""
    if args.plot is None:
        return
    if summary.n_ok == 0:
        print(f"rfemb: warning: no case succeeded: {str(args.plot)!r} not written", file=sys.stderr)
        return
    studies.plot_study(studies.read_table(args.out), args.plot)
