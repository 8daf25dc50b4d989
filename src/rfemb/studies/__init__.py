"""Parameter studies: a grid over any model parameters, run on Dask, resumable (docs/study.md).

A study is a model (a shipped name or a model file) and, for some of its parameters, the
values to try (:class:`StudySpec`, from :func:`read_spec`, :func:`spec_from_mapping` or
``--param`` options, :func:`parse_param_option`). :func:`prepare_study` checks it against its
model (:class:`Study`: case ids, digest, chunks); :func:`run_study` computes the cases missing
from its CSV table on a Dask client (:func:`study_client`), appending rows as chunks finish,
and returns a :class:`StudySummary`. :func:`read_table` reads a table back, :func:`plot_study`
plots it. A failed case is an error row; a failed cluster is a :class:`ClusterError`, or a
:class:`StudyInterrupted` once rows are written (resume the table to complete it).
:func:`evaluate_chunk` computes one of :meth:`Study.chunks` in this process.

Modules: ``_spec`` (the spec), ``_study`` (the study), ``_evaluate`` (its cases computed),
``_executor`` (chunks run serially, on local processes or on Dask; also ``rfemb sweep --jobs``),
``_table`` (the table), ``_cluster`` (the Dask client), ``_run`` (a run and its summary),
``_plot`` (the plot).
"""

from typing import TYPE_CHECKING

from rfemb._lazy import lazy_exports

if TYPE_CHECKING:  # imported on first use (rfemb._lazy): a command loads only the modules it needs
    from rfemb.studies._cluster import START_TIMEOUT as START_TIMEOUT
    from rfemb.studies._cluster import ClusterError as ClusterError
    from rfemb.studies._cluster import scheduler_address as scheduler_address
    from rfemb.studies._cluster import study_client as study_client
    from rfemb.studies._evaluate import Chunk as Chunk
    from rfemb.studies._evaluate import Outcome as Outcome
    from rfemb.studies._evaluate import evaluate_chunk as evaluate_chunk
    from rfemb.studies._plot import plot_study as plot_study
    from rfemb.studies._run import StudyInterrupted as StudyInterrupted
    from rfemb.studies._run import StudySummary as StudySummary
    from rfemb.studies._run import run_study as run_study
    from rfemb.studies._run import summary_path as summary_path
    from rfemb.studies._run import write_summary as write_summary
    from rfemb.studies._spec import BRAKING as BRAKING
    from rfemb.studies._spec import DEFAULT_CHUNK as DEFAULT_CHUNK
    from rfemb.studies._spec import MAX_CASES as MAX_CASES
    from rfemb.studies._spec import METRICS as METRICS
    from rfemb.studies._spec import StudySpec as StudySpec
    from rfemb.studies._spec import parse_param_option as parse_param_option
    from rfemb.studies._spec import read_spec as read_spec
    from rfemb.studies._spec import resolve_model as resolve_model
    from rfemb.studies._spec import spec_from_mapping as spec_from_mapping
    from rfemb.studies._study import Study as Study
    from rfemb.studies._study import prepare_study as prepare_study
    from rfemb.studies._table import StudyTable as StudyTable
    from rfemb.studies._table import check_table_path as check_table_path
    from rfemb.studies._table import read_table as read_table
    from rfemb.studies._table import resumable_rows as resumable_rows

__all__ = [
    "START_TIMEOUT",
    "ClusterError",
    "scheduler_address",
    "study_client",
    "Chunk",
    "Outcome",
    "evaluate_chunk",
    "plot_study",
    "StudyInterrupted",
    "StudySummary",
    "run_study",
    "summary_path",
    "write_summary",
    "BRAKING",
    "DEFAULT_CHUNK",
    "MAX_CASES",
    "METRICS",
    "StudySpec",
    "parse_param_option",
    "read_spec",
    "resolve_model",
    "spec_from_mapping",
    "Study",
    "prepare_study",
    "StudyTable",
    "check_table_path",
    "read_table",
    "resumable_rows",
]

__getattr__, __dir__ = lazy_exports(__name__, __file__)
