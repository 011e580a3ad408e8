"""Where the work runs: a ``concurrent.futures.Executor`` on a local process pool or on Dask.

- ``local`` with ``jobs=1``: the tasks run one after another in this process (no worker to spawn;
  BLAS keeps all its threads).
- ``local`` with ``pool``: the caller's running executor, shared by several steps (``run``
  starts one pool for all of its steps, so no step spawns and imports its own workers); it is
  left running.
- ``local``: a ``ProcessPoolExecutor`` with the ``spawn`` start method. The machine's cores are
  divided between the workers: each worker's BLAS/OpenMP pools get ``cores // jobs`` threads
  (``OMP_NUM_THREADS``, ``OPENBLAS_NUM_THREADS``, ``MKL_NUM_THREADS`` are set in the environment
  the workers are spawned with, and again through ``threadpoolctl``).
- ``dask``: ``distributed.Client.get_executor()``. With ``scheduler`` (``tcp://host:port``) it
  joins a running cluster; without, it starts a ``LocalCluster`` of ``jobs`` single-threaded worker
  processes for the duration. ``dask.distributed`` is an optional extra, imported only here.
"""
from __future__ import annotations

import contextlib
import multiprocessing
import os
import sys
from concurrent.futures import Executor, Future, ProcessPoolExecutor
from typing import Iterator

from .errors import ShapeGradingError

EXECUTORS = ("local", "dask")
_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def default_jobs() -> int:
    """Worker count when none is given: the number of usable cores."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def _limit_threads(threads: int) -> None:
    """Worker initializer: cap the BLAS/OpenMP thread pools at ``threads``."""
    for var in _THREAD_VARS:
        os.environ[var] = str(threads)
    from threadpoolctl import threadpool_limits
    threadpool_limits(threads)


@contextlib.contextmanager
def _worker_environment(threads: int) -> Iterator[None]:
    """Set the thread variables while workers are spawned, restore them afterwards."""
    saved = {var: os.environ.get(var) for var in _THREAD_VARS}
    os.environ.update({var: str(threads) for var in _THREAD_VARS})
    try:
        yield
    finally:
        for var, value in saved.items():
            if value is None:
                os.environ.pop(var, None)
            else:
                os.environ[var] = value


class InlineExecutor(Executor):
    """Runs each submitted call at once in the calling process; returns a finished Future."""

    def submit(self, fn, /, *args, **kwargs) -> Future:
        """Run ``fn(*args, **kwargs)`` now, in this process; its result or exception in a done
        Future."""
        future: Future = Future()
        try:
            future.set_result(fn(*args, **kwargs))
        except BaseException as exc:  # delivered through the future, like a pool would
            future.set_exception(exc)
        return future


@contextlib.contextmanager
def local_executor(jobs: int | None = None, pool: Executor | None = None) -> Iterator[Executor]:
    """A ``spawn`` pool of ``jobs`` workers (default: one per core; each with cores // jobs
    BLAS threads), the calling process itself for one job, or ``pool`` when given (a run's
    shared pool, left running)."""
    if pool is not None:
        yield pool
        return
    jobs = jobs or default_jobs()
    if jobs == 1:
        yield InlineExecutor()
        return
    threads = max(1, default_jobs() // jobs)
    with _worker_environment(threads):
        pool = ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context("spawn"),
                                   initializer=_limit_threads, initargs=(threads,))
        try:
            yield pool
        finally:
            pool.shutdown(wait=True, cancel_futures=True)


@contextlib.contextmanager
def fresh_processes(jobs: int = 1, same_threads: bool = False) -> Iterator[Executor]:
    """A ``spawn`` pool of ``jobs`` workers with one BLAS/OpenMP thread each, where every task
    runs in a new worker process (Python 3.11+; before, workers are reused): a task's result can
    depend neither on the caller's thread settings or load nor on what ran before it. With
    ``same_threads`` the workers keep the caller's thread settings instead (its environment), so
    that a result can be compared with the caller's own."""
    extra = {"max_tasks_per_child": 1} if sys.version_info >= (3, 11) else {}
    if not same_threads:
        extra.update(initializer=_limit_threads, initargs=(1,))
    with contextlib.nullcontext() if same_threads else _worker_environment(1):
        pool = ProcessPoolExecutor(max_workers=max(1, jobs),
                                   mp_context=multiprocessing.get_context("spawn"), **extra)
        try:
            yield pool
        finally:
            pool.shutdown(wait=True, cancel_futures=True)


@contextlib.contextmanager
def dask_executor(jobs: int | None = None, scheduler: str | None = None) -> Iterator[Executor]:
    """A Dask client as executor: of the cluster at ``scheduler``, else of a local cluster of
    ``jobs`` one-thread workers."""
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise ShapeGradingError(
            "--executor dask needs dask.distributed: pip install 'shape-grading[dask]'") from None
    with contextlib.ExitStack() as stack:
        if scheduler:
            try:
                client = stack.enter_context(Client(scheduler, timeout="30s"))
            except OSError as exc:
                raise ShapeGradingError(f"cannot reach the Dask scheduler {scheduler}: {exc}") from None
        else:
            cluster = stack.enter_context(LocalCluster(
                n_workers=jobs or default_jobs(), threads_per_worker=1, processes=True,
                dashboard_address=None, env={var: "1" for var in _THREAD_VARS}))
            client = stack.enter_context(Client(cluster))
        yield client.get_executor()


def make_executor(kind: str = "local", jobs: int | None = None, scheduler: str | None = None,
                  pool: Executor | None = None) -> contextlib.AbstractContextManager[Executor]:
    """A context manager yielding the executor ``kind`` (``local``, or the running ``pool`` if
    given; or ``dask``)."""
    if kind == "local":
        if scheduler:
            raise ShapeGradingError("--scheduler needs --executor dask")
        return local_executor(jobs, pool)
    if kind == "dask":
        return dask_executor(jobs, scheduler)
    raise ShapeGradingError(f"unknown executor {kind!r} (choose from {', '.join(EXECUTORS)})")
