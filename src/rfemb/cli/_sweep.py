"""`rfemb sweep SCENARIO`: residual vibration over a range of braking lengths (DESIGN §4).

The braking lengths are cut into chunks of `CHUNK` consecutive cases; each chunk is one
batched :func:`rfemb.analysis.braking_sweep` (shared phase A and phase C), and `--jobs N`
runs N chunks at a time in worker processes (the studies' executor,
:func:`rfemb.studies._executor.run_chunks`). The chunks do not depend on N, so every N
gives the same numbers, bit for bit. CSV rows are appended (and flushed) in Δt_b order as
soon as their chunk and every earlier one have finished.
"""

from __future__ import annotations

import contextlib
import json
import math
import sys
import time
from functools import partial
from pathlib import Path

import numpy as np

from rfemb._version import __version__
from rfemb.analysis import Scenario, SweepResult, braking_sweep, local_minima
from rfemb.integrate import warm_up
from rfemb.io import atomic_write, load_scenario
from rfemb.studies._executor import chunked, local, run_chunks

from ._common import (
    InputError,
    add_model_arguments,
    check_output,
    finite,
    model_overrides,
    plot_formats,
    positive_int,
    require_braking,
)

CHUNK = 50
"""Cases per chunk: the unit of parallel work and of CSV output. Each chunk repeats phase A, the linear tail's
set-up and the model's loading (~10 ms in all), so 20-case chunks cost a 200-case sweep ~15 % more CPU time than
50-case ones."""

MAX_CASES = 100_000
"""Largest sweep accepted (a typo in --step should not start a week-long run)."""


def register(sub) -> None:
    """Add the `sweep` subcommand to the subparsers `sub`."""
    p = sub.add_parser("sweep", help="residual vibration for a range of braking lengths")
    add_model_arguments(p, braking=False)
    p.add_argument(
        "--from", dest="start", type=finite("--from"), required=True, metavar="A", help="shortest braking length, s"
    )
    p.add_argument(
        "--to", dest="stop", type=finite("--to"), required=True, metavar="B", help="longest braking length, s"
    )
    grid = p.add_mutually_exclusive_group(required=True)
    grid.add_argument("--step", type=finite("--step"), metavar="S", help="spacing, s (A, A+S, ... ≤ B)")
    grid.add_argument("--num", type=int, metavar="N", help="N equally spaced lengths, both ends included")
    p.add_argument(
        "--jobs",
        type=positive_int("--jobs"),
        default=1,
        metavar="N",
        help="worker processes (default 1; the numbers do not depend on it)",
    )
    p.add_argument("--out", type=Path, metavar="FILE.csv", help="write one row per case as the sweep runs")
    p.add_argument("--plot", type=Path, metavar="FILE.png", help="plot the residual tip range (needs matplotlib)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(run=run)


def braking_lengths(start: float, stop: float, *, step: float | None, num: int | None, longest: float) -> np.ndarray:
    """The sweep's braking lengths (N,) s, validated against (0, longest]."""
    if not start < stop:
        raise InputError(f"--from must be < --to, got {start} and {stop}")
    if start <= 0 or stop > longest:
        raise InputError(f"braking lengths must lie in (0, {longest:g}] s (0 < Δt_b ≤ 2·T_eq), got {start}..{stop}")
    if step is not None:
        if step <= 0:
            raise InputError(f"--step must be > 0, got {step}")
        count = math.floor((stop - start) / step * (1 + 1e-12)) + 1
    else:
        if num < 2:
            raise InputError(f"--num must be ≥ 2, got {num}")
        count = num
    if count > MAX_CASES:
        raise InputError(f"the sweep would have {count} cases; at most {MAX_CASES}")
    if step is not None:
        return start + step * np.arange(count)
    return np.linspace(start, stop, count)


def _chunk(source: str, overrides: dict, times: np.ndarray) -> SweepResult:
    """One chunk, in a worker or in-process (the scenario is reloaded: cheap, nothing to pickle).

    Args:
      source: the model (shipped name or file).
      overrides: the model overrides of the options.
      times: (n,) s, the chunk's braking lengths.
    """
    scenario = load_scenario(source, overrides | {"braking.time": float(times[0])})
    return braking_sweep(scenario, times)


class _Progress:
    """A progress bar on stderr, shown only when stderr is a terminal."""

    def __init__(self, total: int):
        self.total, self.stream, self.start = total, sys.stderr, time.perf_counter()
        self.on = self.stream.isatty()

    def update(self, done: int) -> None:
        if self.on:
            bar = "#" * round(30 * done / self.total)
            self.stream.write(
                f"\rsweep [{bar:<30}] {done}/{self.total} cases, {time.perf_counter() - self.start:.1f} s"
            )
            self.stream.flush()

    def close(self) -> None:
        if self.on:
            self.stream.write("\n")


class _Rows:
    """CSV rows appended as chunks arrive, in case order (metadata lines, header first), to
    `fh`: the temporary file of :func:`rfemb.io.atomic_write`, renamed over --out only when
    the sweep succeeds (None: no --out)."""

    def __init__(self, fh, metadata: dict, joints):
        self.fh = fh
        if self.fh:
            for key, value in metadata.items():
                self.fh.write(f"# {key}: {json.dumps(value)}\n")
            columns = ["braking_time", "residual_tip_range_mm"] + [f"residual_joint_range_mrad_{j + 1}" for j in joints]
            self.fh.write(",".join(columns + ["method"]) + "\n")
            self.fh.flush()

    def add(self, res: SweepResult) -> None:
        """Append the rows of the next chunk, flushed."""
        if self.fh:
            for b, tip, joint, method in zip(res.braking_times, res.tip_range, res.joint_range, res.methods):
                values = [f"{b:.12g}", f"{tip * 1e3:.12g}"] + [f"{v * 1e3:.12g}" for v in joint]
                self.fh.write(",".join(values + [method]) + "\n")
            self.fh.flush()


def sweep_chunks(source: str, overrides: dict, times: np.ndarray, jobs: int, on_chunk) -> list[SweepResult]:
    """Every chunk of the sweep, `jobs` worker processes at a time (in this process for one job).

    Args:
      source: the model (shipped name or file), reloaded for each chunk.
      overrides: the model overrides of the options.
      times: (N,) s, the braking lengths, cut into chunks of :data:`CHUNK`.
      jobs: worker processes (``--jobs``), ≥ 1.
      on_chunk: called as ``on_chunk(result)`` for each chunk in Δt_b order, as soon as it
        and every earlier chunk have finished.

    Returns:
      The chunks' results, in Δt_b order.
    """
    results = []

    def finished(index: int, result: SweepResult) -> None:
        results.append(result)
        on_chunk(result)

    run_chunks(partial(_chunk, source, overrides), chunked(times, CHUNK), finished, backend=local(jobs), ordered=True)
    return results


def _checked_inputs(args) -> tuple[dict, Scenario, np.ndarray]:
    """(overrides, scenario, braking lengths (N,) s) of the command line, checked before any work."""
    overrides = model_overrides(args)
    scenario = load_scenario(args.scenario, overrides)
    require_braking(scenario, "rfemb sweep")
    times = braking_lengths(args.start, args.stop, step=args.step, num=args.num, longest=2.0 * scenario.equivalent_time)
    check_output("--out", args.out)
    check_output("--plot", args.plot)
    if args.plot is not None and (args.plot.suffix[1:].lower() or "png") not in plot_formats():
        raise InputError(f"--plot: unknown image format {args.plot.suffix!r}; use .png, .pdf or .svg")
    return overrides, scenario, times


def _swept(args, overrides: dict, scenario: Scenario, times: np.ndarray, period: float) -> list[SweepResult]:
    """Every chunk's result, CSV rows and the progress line written as the chunks arrive."""
    metadata = {
        "rfemb": __version__,
        "scenario": scenario.name,
        "damping": scenario.damping,
        "from": args.start,
        "to": args.stop,
        "n_cases": int(times.size),
        "first_period_s": period,
    }
    progress, done = _Progress(times.size), [0]
    with contextlib.ExitStack() as stack:
        fh = None if args.out is None else stack.enter_context(atomic_write(args.out))
        rows = _Rows(fh, metadata, scenario.residual_joints)

        def on_chunk(result):
            rows.add(result)
            done[0] += result.braking_times.size
            progress.update(done[0])

        stack.callback(progress.close)
        return sweep_chunks(args.scenario, overrides, times, args.jobs, on_chunk)


def _summary(args, scenario: Scenario, times: np.ndarray, results: list[SweepResult], period: float) -> dict:
    """The --json object without its wall time: cases, n·T₁ estimates and the sampled local minima."""
    joints = scenario.residual_joints
    tip = np.concatenate([r.tip_range for r in results]) * 1e3
    joint = np.concatenate([r.joint_range for r in results]) * 1e3
    methods = [m for r in results for m in r.methods]
    cases = [
        {
            "braking_time": float(b),
            "residual_tip_range_mm": float(t),
            "residual_joint_range_mrad": {str(j + 1): float(v) for j, v in zip(joints, row)},
            "method": m,
        }
        for b, t, row, m in zip(times, tip, joint, methods)
    ]
    estimates = range(math.ceil(times[0] / period), math.floor(times[-1] / period) + 1)
    return {
        "scenario": scenario.name,
        "damping": scenario.damping,
        "n_cases": int(times.size),
        "jobs": args.jobs,
        "first_period_s": period,
        "modal_estimates_s": [n * period for n in estimates],
        "local_minima": [
            {"braking_time": float(times[i]), "residual_tip_range_mm": float(tip[i])} for i in local_minima(tip)
        ],
        "out": None if args.out is None else str(args.out),
        "plot": None if args.plot is None else str(args.plot),
        "cases": cases,
    }


def _print_table(summary: dict, joints, period: float) -> None:
    """The human-readable table: one line per case, then the local minima and the time taken."""
    names = "".join(f"  joint {j + 1} (mrad)" for j in joints)
    cases = summary["cases"]
    print(
        f"{summary['scenario']}, c = {summary['damping']:g} N·m·s/rad, {len(cases)} braking lengths, "
        f"T₁ = {period:.6f} s"
    )
    print(f"  Δt_b (s)   tip (mm){names}")
    for c in cases:
        print(
            f"  {c['braking_time']:8.5f} {c['residual_tip_range_mm']:10.5g}"
            + "".join(f" {v:17.5g}" for v in c["residual_joint_range_mrad"].values())
        )
    for m in summary["local_minima"]:
        n = round(m["braking_time"] / period)
        print(
            f"local minimum at {m['braking_time']:.5f} s: {m['residual_tip_range_mm']:.4g} mm "
            f"({n}·T₁ = {n * period:.5f} s)"
        )
    print(f"{len(cases)} cases in {summary['wall_time_s']:.2f} s")


def run(args) -> int:
    """Run `rfemb sweep`; returns the exit status."""
    start = time.perf_counter()
    overrides, scenario, times = _checked_inputs(args)  # bad input fails before the compiled kernels load
    built = time.perf_counter() - start
    warm_up()  # Numba's one-time loading is not part of wall_time_s (DESIGN §4)
    start = time.perf_counter() - built
    period = float(scenario.modes().periods_s[0])
    results = _swept(args, overrides, scenario, times, period)
    summary = _summary(args, scenario, times, results, period)
    if args.plot is not None:
        from rfemb.paper import plot_sweep  # imported here: the paper's modules cost ~0.1 s at start-up

        tip = [c["residual_tip_range_mm"] for c in summary["cases"]]
        title = f"{scenario.name}, c = {scenario.damping:g} N·m·s/rad: residual tip range (T₁ = {period:.5f} s)"
        plot_sweep(args.plot, times, np.array(tip), period, title)
    summary["wall_time_s"] = time.perf_counter() - start
    if args.json:
        print(json.dumps(summary))
    else:
        _print_table(summary, scenario.residual_joints, period)
    return 0
