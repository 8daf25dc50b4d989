"""Running a study on a Dask cluster: its table written as chunks finish, resumable, and its summary.

The cases missing from the table are cut into the study's chunks, each one Dask task
(:class:`rfemb.studies._executor.DaskCluster`). Rows are appended to the CSV table (flushed
and fsynced) as chunks finish; at the end the table is rewritten sorted by case id,
atomically. A case that fails is a row with status "error" and the error message; a task
that fails on the cluster (a killed worker, a lost connection, a worker with other code) is
no row: the run stops with :class:`StudyInterrupted` once the other tasks are done, and a
resumed run computes only the cases missing from the table.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from rfemb._errors import ModelError
from rfemb._version import __version__
from rfemb.io import atomic_write
from rfemb.studies._cluster import ClusterError, on_this_version
from rfemb.studies._evaluate import STATUS_OK, Chunk, Outcome, evaluate_chunk, one_line
from rfemb.studies._executor import DaskCluster, run_chunks
from rfemb.studies._study import Study
from rfemb.studies._table import appending, check_table_path, resumable_rows, write_table

__all__ = ["StudyInterrupted", "StudySummary", "run_study", "summary_path", "write_summary", "RETRIES"]

RETRIES = 2
"""Times Dask reruns a chunk whose task raised (a killed worker's task is rerun anyway)."""


class StudyInterrupted(ClusterError):
    """The study stopped on a failure of the cluster, not of a case (a lost connection,
    a task that kept failing); the table keeps every finished case, --resume completes it."""


@dataclass(frozen=True)
class StudySummary:
    """What a run did (written as JSON next to the table; the table itself has no timing).

    Attributes:
      table: the table's path.
      n_cases: grid size.
      n_ok: rows with status "ok".
      n_errors: rows with status "error".
      cases_computed: cases computed by this run.
      cases_reused: rows taken from the resumed table.
      chunks_computed: Dask tasks run.
      workers: the cluster's workers.
      scheduler: its address.
      wall_time_s: s, from `started` (see :func:`run_study`) to the summary written;
        ``rfemb study`` counts from its start, before the cluster starts, and writes the
        summary again once the cluster has shut down.
      compute_time_s: s, from the first task submitted to the last row written.
      cases_per_s: cases_computed / compute_time_s (0 when nothing was computed).
      spec_sha256: the study's digest.
      rfemb: the rfemb version.
    """

    table: str
    n_cases: int
    n_ok: int
    n_errors: int
    cases_computed: int
    cases_reused: int
    chunks_computed: int
    workers: int
    scheduler: str
    wall_time_s: float
    compute_time_s: float
    cases_per_s: float
    spec_sha256: str
    rfemb: str = __version__


def summary_path(table: Path) -> Path:
    """Where the summary JSON of a table goes: ``NAME.summary.json`` beside it.

    Args:
      table: the table's path, ``NAME.csv``.
    """
    table = Path(table)
    return table.with_name(f"{table.stem}.summary.json")


def write_summary(summary: StudySummary) -> Path:
    """Write a summary as JSON to :func:`summary_path` of its table, atomically; returns that path.

    Args:
      summary: from :func:`run_study`.
    """
    path = summary_path(summary.table)
    with atomic_write(path) as fh:
        fh.write(json.dumps(dataclasses.asdict(summary), indent=2) + "\n")
    return path


def run_study(
    study: Study,
    out: Path,
    client,
    *,
    resume: bool = False,
    retry_errors: bool = False,
    on_progress: Callable | None = None,
    started: float | None = None,
) -> StudySummary:
    """Compute every case of a study missing from its table, on a Dask cluster.

    Args:
      study: from :func:`rfemb.studies.prepare_study`.
      out: the CSV table, ``*.csv`` (written as cases finish, sorted at the end);
        ``NAME.summary.json`` goes next to it.
      client: a connected :class:`distributed.Client` (:func:`rfemb.studies.study_client`).
      resume: keep the rows of an existing table made by the same study (ModelError if
        another study made it) and compute only the missing cases; else start afresh.
      retry_errors: with `resume`, compute the cases of its error rows again.
      on_progress: called as ``on_progress(done, total, computed, elapsed_s)`` after every
        chunk (done: rows in the table; computed: cases computed by this run).
      started: ``time.perf_counter()`` when the run began, for the summary's wall time
        (default: now).

    Returns:
      The :class:`StudySummary` (also written as JSON).

    Raises:
      StudyInterrupted: a task failed on the cluster, not in a case (after Dask's retries),
        or the cluster went away; raised once every other task has ended, their rows kept.
    """
    started = time.perf_counter() if started is None else started
    out = check_table_path(out)
    rows = _kept_rows(study, out, resume, retry_errors)
    reused = len(rows)
    write_table(out, study, rows.values())  # drops a killed run's partial line
    chunks = [c for c in study.chunks() if any(i not in rows for i in c.indices)]
    first_submit = time.perf_counter()

    def progress(done: int) -> None:
        """Report `done` rows in the table to `on_progress`."""
        if on_progress is not None:
            on_progress(done, study.spec.n_cases, done - reused, time.perf_counter() - first_submit)

    _compute(study, chunks, client, out, rows, progress)
    compute_time = time.perf_counter() - first_submit
    write_table(out, study, [rows[i] for i in sorted(rows)])
    computed = len(rows) - reused
    n_ok = sum(row[study.columns().index("status")] == STATUS_OK for row in rows.values())
    summary = StudySummary(
        table=str(out),
        n_cases=study.spec.n_cases,
        n_ok=n_ok,
        n_errors=len(rows) - n_ok,
        cases_computed=computed,
        cases_reused=reused,
        chunks_computed=len(chunks),
        workers=len(client.nthreads()),
        scheduler=str(client.scheduler.address),
        wall_time_s=time.perf_counter() - started,
        compute_time_s=compute_time,
        cases_per_s=computed / compute_time if computed and compute_time > 0 else 0.0,
        spec_sha256=study.digest,
    )
    write_summary(summary)
    return summary


def _kept_rows(study: Study, out: Path, resume: bool, retry_errors: bool) -> dict[int, list[str]]:
    """index -> row of the table `out` that the run keeps: none unless it resumes an existing table."""
    if retry_errors and not resume:
        raise ModelError("retry_errors applies to a resumed table only (resume=True)")
    return resumable_rows(study, out, retry_errors=retry_errors) if resume and out.exists() else {}


def _compute(
    study: Study, chunks: list[Chunk], client, out: Path, rows: dict[int, list[str]], progress: Callable[[int], None]
) -> None:
    """Every chunk on the cluster, its new rows appended to the table as it finishes.

    Args:
      study: the study.
      chunks: the chunks to compute.
      client: a connected :class:`distributed.Client`.
      out: the table, which has every row of `rows`.
      rows: index -> row, the table's rows, updated in place.
      progress: called with the number of rows after every chunk.

    Raises:
      StudyInterrupted: once every chunk has ended, if any task failed on the cluster.
    """
    failed = []
    with appending(out) as append:

        def record(index: int, outcomes: list[Outcome]) -> None:
            """Append the rows of a finished chunk's cases the table does not hold yet."""
            new = {o.index: study.row(o) for o in outcomes if o.index not in rows}
            append(new.values())
            rows.update(new)
            progress(len(rows))

        backend = DaskCluster(client, f"rfemb-study-{study.digest[:12]}", RETRIES)
        run_chunks(
            functools.partial(on_this_version, __version__, evaluate_chunk),
            chunks,
            record,
            backend=backend,
            on_failure=lambda index, err: failed.append((chunks[index], err)),
        )
    if failed:
        raise StudyInterrupted(_failures(failed, len(chunks), len(rows), study.spec.n_cases))


def _failures(failed: list[tuple[Chunk, BaseException]], n_chunks: int, n_rows: int, n_cases: int) -> str:
    """One line on the tasks that failed on the cluster: how many, the first one's error."""
    chunk, err = min(failed, key=lambda f: f[0].number)
    return (
        f"{len(failed)} of {n_chunks} tasks failed on the Dask cluster, not in a case (chunk {chunk.number}: "
        f"{one_line(err)}); the table keeps {n_rows} of {n_cases} cases: rerun with --resume to compute the rest"
    )
