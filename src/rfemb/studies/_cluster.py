"""The Dask cluster of a study: a local cluster started, or an existing scheduler reached, and
every worker checked to run this rfemb version, its compiled kernels loaded (:func:`study_client`).

Every way the cluster can fail to start or answer is a :class:`ClusterError` of one line.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import contextlib
import importlib.metadata
import logging
import math
import os
import urllib.parse
import warnings

from rfemb._errors import ModelError
from rfemb._version import __version__
from rfemb.studies._evaluate import one_line
from rfemb.studies._spec import is_number

__all__ = ["ClusterError", "study_client", "scheduler_address", "START_TIMEOUT"]

START_TIMEOUT = 60.0
"""s given to each local worker to start, and to a scheduler to answer (under load a
worker starts in ~3 s)."""


class ClusterError(RuntimeError):
    """The Dask cluster could not be started or reached, or its workers cannot run this study."""


def scheduler_address(text: str) -> str:
    """The text as it is if it is a Dask scheduler address ``tcp://HOST:PORT``; ModelError otherwise.

    Args:
      text: the address given (``--scheduler``).
    """
    parts = urllib.parse.urlsplit(text)
    try:
        port = parts.port
    except ValueError:
        port = None
    if (
        parts.scheme != "tcp"
        or not parts.hostname
        or not port
        or parts.path
        or parts.query
        or parts.fragment
        or parts.username is not None
    ):
        raise ModelError(
            f"scheduler address {text!r}: expected tcp://HOST:PORT (PORT 1-65535), e.g. tcp://10.0.0.5:8786"
        )
    return text


@contextlib.contextmanager
def study_client(*, workers: int | None = None, scheduler: str | None = None, timeout: float = START_TIMEOUT):
    """A Dask client for a study: its workers run this rfemb version, their compiled kernels loaded.

    Args:
      workers: local worker processes (default: the CPUs this process may use); only
        without `scheduler`.  The local cluster: one thread per worker, scheduler on
        127.0.0.1 (a free port), no dashboard, its logs silenced (failures are rows).
      scheduler: address of an existing Dask scheduler, ``tcp://HOST:PORT``.
      timeout: s given to each local worker to start, or to the scheduler to answer.

    Raises:
      ModelError: bad arguments.
      ClusterError: the cluster did not start or answer in time, has no workers, or its
        workers run another rfemb version.
    """
    from rfemb.integrate import warm_up

    _check_options(workers, scheduler, timeout)
    with contextlib.ExitStack() as stack:
        if scheduler is None:
            target = stack.enter_context(_local_cluster(workers or _available_cpus(), timeout))
        else:
            target = scheduler_address(scheduler)
            _answers(target, timeout)
        client = stack.enter_context(_connected(target, timeout))
        _check_workers(client)
        client.run(warm_up)
        yield client


def _check_options(workers: int | None, scheduler: str | None, timeout: float) -> None:
    """ModelError unless :func:`study_client`'s arguments go together."""
    if scheduler is not None and workers is not None:
        raise ModelError("the workers of an existing Dask cluster are its own: give a scheduler or a worker count")
    if workers is not None and workers < 1:
        raise ModelError(f"the worker count must be ≥ 1, got {workers}")
    if not (is_number(timeout) and timeout > 0 and math.isfinite(timeout)):
        raise ModelError(f"the cluster timeout must be a number of seconds > 0, got {timeout!r}")


@contextlib.contextmanager
def _local_cluster(n: int, timeout: float):
    """A LocalCluster of `n` one-thread worker processes; each must start within `timeout` s
    (the nannies' ``death_timeout``: a worker that does not start in time fails the start)."""
    from distributed import LocalCluster

    try:
        with warnings.catch_warnings():  # the scheduler's unused HTTP server takes another port than 8787: no news
            warnings.filterwarnings("ignore", message="Port .* is already in use", category=UserWarning)
            cluster = LocalCluster(
                n_workers=n,
                threads_per_worker=1,
                processes=True,
                host="127.0.0.1",
                scheduler_port=0,
                dashboard_address=None,
                silence_logs=logging.CRITICAL,
                death_timeout=timeout,
            )
    except Exception as err:  # noqa: BLE001 - any start failure is one line
        raise ClusterError(
            f"the local Dask cluster of {n} worker{'s' * (n != 1)} did not start (each worker may take "
            f"{timeout:g} s): {one_line(err)}"
        ) from None
    with cluster:
        yield cluster


def _answers(address: str, timeout: float) -> None:
    """ClusterError unless a Dask connection to `address` completes its handshake within
    `timeout` s (distributed's Client waits for the handshake of a silent peer forever)."""
    from distributed.comm import connect

    async def handshake():
        comm = await asyncio.wait_for(connect(address, timeout=timeout), timeout)
        await comm.close()

    with concurrent.futures.ThreadPoolExecutor(1) as pool:  # its own event loop, whoever calls
        try:
            pool.submit(asyncio.run, handshake()).result()
        except (TimeoutError, OSError) as err:
            raise ClusterError(
                f"no Dask scheduler answered at {address} within {timeout:g} s ({one_line(err)})"
            ) from None


@contextlib.contextmanager
def _connected(target, timeout: float):
    """A Client of `target` (a cluster or an address), connected within `timeout` s."""
    from distributed import Client

    try:
        client = Client(target, timeout=timeout)
    except Exception as err:  # noqa: BLE001 - any connection failure is one line
        raise ClusterError(
            f"cannot connect to the Dask scheduler {getattr(target, 'scheduler_address', target)} "
            f"within {timeout:g} s: {one_line(err)}"
        ) from None
    with client:
        yield client


def _check_workers(client) -> None:
    """ClusterError unless the cluster has workers and every one runs this rfemb version."""
    try:
        versions = client.run(importlib.metadata.version, "rfemb")
    except Exception as err:  # noqa: BLE001 - a worker without rfemb, or one that cannot answer
        raise ClusterError(
            f"cannot read the workers' rfemb version ({one_line(err)}); they need rfemb {__version__}"
        ) from None
    if not versions:
        raise ClusterError(f"the Dask scheduler {client.scheduler.address} has no workers")
    other = {worker: v for worker, v in versions.items() if v != __version__}
    if other:
        worker, version = next(iter(other.items()))
        raise ClusterError(
            f"{len(other)} of {len(versions)} workers run another rfemb ({worker}: rfemb {version}); "
            f"this study needs rfemb {__version__} on every worker"
        )


def on_this_version(version: str, function, chunk):
    """``function(chunk)`` on a worker running rfemb `version`; ClusterError on any other.

    Every task of a study runs through it, so a worker that joined the cluster after the
    study started (and after :func:`study_client` checked the first ones) is checked too:
    its tasks fail, they compute nothing, and the study stops with that error.

    Args:
      version: the rfemb version of the process that runs the study.
      function: chunk -> result, e.g. :func:`rfemb.studies.evaluate_chunk`.
      chunk: its argument.
    """
    installed = importlib.metadata.version("rfemb")
    if installed != version:
        from distributed import get_worker

        raise ClusterError(
            f"worker {get_worker().address} runs rfemb {installed} (it joined after the study started?); "
            f"this study needs rfemb {version} on every worker"
        )
    return function(chunk)


def _available_cpus() -> int:
    """The CPUs this process may run on."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
