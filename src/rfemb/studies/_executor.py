"""One chunked executor: work cut into chunks, each chunk one call of a function, run in this
process, on N local worker processes or on a Dask cluster, with a callback as each chunk finishes.

``rfemb sweep --jobs N`` (chunks of braking lengths) and the studies (chunks of cases, on Dask)
both run through :func:`run_chunks`. The chunks never depend on where they run, so every
backend gives the same results, bit for bit. A backend is one of:

* :class:`Serial`: every chunk in this process, one after another;
* :class:`Processes`: N worker processes (forked where the platform can);
* :class:`DaskCluster`: one Dask task per chunk on a connected :class:`distributed.Client`.

:func:`local` picks the first or the second for a number of jobs.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import multiprocessing
import uuid
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

__all__ = ["Backend", "Serial", "Processes", "DaskCluster", "local", "chunked", "run_chunks", "TASK_ERRORS"]

TASK_ERRORS = (Exception, concurrent.futures.CancelledError)
"""What a chunk's failure is: its function raised, or its task was cancelled (a lost cluster)."""

Finished = Iterator[tuple[int, Any]]
"""(index of the chunk, its future: ``.result()`` returns or raises), in the order chunks finish."""


class Backend(Protocol):
    """Where chunks run: :class:`Serial`, :class:`Processes` or :class:`DaskCluster`."""

    def finished(self, function: Callable, chunks: Sequence) -> Finished:
        """Run ``function(chunk)`` for every chunk; see :data:`Finished`. Closing the iterator
        early cancels the chunks not started.

        Args:
          function: chunk -> result.
          chunks: the chunks, at least one.
        """


@dataclass(frozen=True)
class Serial:
    """Every chunk in this process, one after another, in chunk order."""

    def finished(self, function: Callable, chunks: Sequence) -> Finished:
        """:meth:`Backend.finished`: each chunk runs when the previous one has been taken."""
        for index, chunk in enumerate(chunks):
            future = concurrent.futures.Future()
            try:
                future.set_result(function(chunk))
            except Exception as err:  # noqa: BLE001 - the chunk's failure, raised by future.result()
                future.set_exception(err)
            yield index, future


@dataclass(frozen=True)
class Processes:
    """`jobs` worker processes (no more than there are chunks), forked where the platform can.

    Attributes:
      jobs: worker processes, ≥ 1.
    """

    jobs: int

    def finished(self, function: Callable, chunks: Sequence) -> Finished:
        """:meth:`Backend.finished`: every chunk submitted to a pool of processes at once."""
        methods = multiprocessing.get_all_start_methods()
        context = multiprocessing.get_context("fork" if "fork" in methods else None)
        pool = concurrent.futures.ProcessPoolExecutor(max_workers=min(self.jobs, len(chunks)), mp_context=context)
        try:
            futures = {pool.submit(function, chunk): index for index, chunk in enumerate(chunks)}
            for future in concurrent.futures.as_completed(futures):
                yield futures[future], future
        finally:
            pool.shutdown(cancel_futures=True)


@dataclass(frozen=True)
class DaskCluster:
    """One Dask task per chunk, keyed ``NAME-RUN-INDEX`` (RUN: new for every run).

    Attributes:
      client: a connected :class:`distributed.Client`.
      name: the tasks' key prefix.
      retries: times Dask reruns a task that raised (a killed worker's task is rerun anyway).
    """

    client: Any
    name: str
    retries: int = 0

    def finished(self, function: Callable, chunks: Sequence) -> Finished:
        """:meth:`Backend.finished`: every chunk submitted at once; a future is released once
        taken, and the tasks not finished are released (cancelled) with the iterator."""
        from distributed import as_completed

        run = uuid.uuid4().hex[:8]
        futures = {
            self.client.submit(function, chunk, key=f"{self.name}-{run}-{index}", retries=self.retries): index
            for index, chunk in enumerate(chunks)
        }
        for future in as_completed(futures):
            yield futures.pop(future), future


def local(jobs: int) -> Serial | Processes:
    """The backend of `jobs` local processes: :class:`Serial` (this process) for one job.

    Args:
      jobs: worker processes, ≥ 1.
    """
    return Serial() if jobs == 1 else Processes(jobs)


def chunked(items: Sequence, size: int) -> list:
    """`items` cut into consecutive slices of `size` items (the last one shorter).

    Args:
      items: a list, tuple or array (slices keep its type).
      size: items per chunk, ≥ 1.
    """
    return [items[start : start + size] for start in range(0, len(items), size)]


def run_chunks(
    function: Callable,
    chunks: Sequence,
    on_chunk: Callable,
    *,
    backend: Backend | None = None,
    ordered: bool = False,
    on_failure: Callable | None = None,
) -> None:
    """Run ``function(chunk)`` for every chunk on `backend`, calling back as each one finishes.

    Args:
      function: chunk -> result; for processes and Dask a module-level function (or a
        :func:`functools.partial` of one), as it is pickled.
      chunks: the chunks (e.g. from :func:`chunked`).
      on_chunk: called as ``on_chunk(index, result)``, index the chunk's position in `chunks`.
      backend: :class:`Serial` (default), :class:`Processes` or :class:`DaskCluster`.
      ordered: call back in chunk order (a chunk that finishes early waits for the earlier
        ones); else as the chunks finish.
      on_failure: called as ``on_failure(index, error)`` for a chunk that failed
        (:data:`TASK_ERRORS`), and the run goes on; without it the first failure is raised and
        the chunks not started are cancelled.
    """
    if not chunks:
        return
    with contextlib.closing((backend or Serial()).finished(function, chunks)) as finished:
        for index, future in _in_order(finished) if ordered else finished:
            try:
                result = future.result()
            except TASK_ERRORS as err:
                if on_failure is None:
                    raise
                on_failure(index, err)
                continue
            on_chunk(index, result)


def _in_order(finished: Finished) -> Finished:
    """`finished` in chunk order: each chunk held back until every earlier one has finished."""
    waiting, next_index = {}, 0
    for index, future in finished:
        waiting[index] = future
        while next_index in waiting:
            yield next_index, waiting.pop(next_index)
            next_index += 1
