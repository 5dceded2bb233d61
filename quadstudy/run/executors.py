"""Where cases run: in this process, in local worker processes, or on a Dask distributed cluster.

Every executor takes a picklable function and a list of items and yields ``(index, result)`` as the
items complete, in any order; ``result`` is the function's return value or the exception that kept
it from returning one (a worker process that died, a task the cluster gave up on). At most
``window`` items are in flight, so a run that is interrupted has little work half done and the
results are consumed (written) as they come.

- ``inline``: one item after the other in this process (``--jobs 1``), BLAS on one thread meanwhile
  (``single_threaded_blas``).
- ``processes``: a ``concurrent.futures.ProcessPoolExecutor`` of ``jobs`` workers, sent up to
  ``MAX_CHUNK`` items per task (the window counts tasks). On Linux, a pool made while this process
  runs one thread only (the CLI, before its first case) forks its workers: they start with what this
  process has imported (Python, numpy, pydantic and quadstudy's modules: most of a second of CPU
  each, which spawned workers spend importing them again). Otherwise (other systems, or threads that
  could hold a lock across the fork: an API user's, this process's own once a run is going, as when
  a pool is replaced) they are spawned. Either way no solver state is inherited: this process solves
  no QP before its workers start, and each worker builds its own solver objects. ``start_workers``
  starts them ahead, so that their start-up overlaps what this process does meanwhile (reading the
  study), and ``processes`` takes them over.
  Workers run BLAS on one thread (unless the environment says otherwise): the matrices are small,
  and several processes each spinning a BLAS thread pool on the same cores run slower than one
  process (docs/measurements.md, "Threads").
  When a worker dies (a segfault in a solver, the OOM killer), the pool is replaced and the items
  that were in flight are run again, one at a time, each alone in the pool: only an item that kills
  its worker when it runs alone comes back as ``WorkerDied``; the rest of the study goes on.
- ``dask``: ``distributed.Client(address)``; items are submitted as tasks (``pure=False``), results
  gathered as they complete. Dask retries a task whose worker died, and reports ``KilledWorker``
  after its ``allowed-failures``. Workers need quadstudy installed (the same version); they need no
  access to the results folder, since results come back to this process.
"""

from __future__ import annotations

import functools
import logging
import multiprocessing
import os
import pickle
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from typing import Any

from quadstudy.errors import QuadstudyError

EXECUTORS = ("local", "dask")
#: Seconds to wait for a Dask scheduler to answer.
CONNECT_TIMEOUT = 10.0
#: Seconds beyond CONNECT_TIMEOUT to wait for the client's own timeout before giving up on it.
HANDSHAKE_MARGIN = 2.0
#: How often a worker process checks that the main process is still there (s).
PARENT_POLL_SECONDS = 0.5
#: The most items a worker process gets per task (``chunk_size``).
MAX_CHUNK = 16
#: How long an interrupted run waits for a worker to end on SIGTERM before it kills it (s).
WORKER_GRACE_SECONDS = 5.0


class ExecutorError(QuadstudyError):
    """An executor could not start (a scheduler that does not answer, dask not installed)."""


class WorkerDied(QuadstudyError):
    """The worker process running an item died before returning (it, or an item next to it,
    crashed the process)."""


#: Thread-count variables of the BLAS/OpenMP libraries, set to 1 in workers where not set already.
SINGLE_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


@contextmanager
def single_threaded_blas() -> Iterator[None]:
    """The thread pools loaded in this process when the block starts (numpy's and scipy's OpenBLAS,
    which it loads first: the MPC imports scipy only with its first case; OpenMP only if something
    loaded it already) run on one thread inside it (threadpoolctl), unless
    the environment sets a thread count (then it is the user's choice). Multi-threaded OpenBLAS
    stalls the small products of an MPC step and speeds up nothing (docs/measurements.md, "Threads").
    (proxsuite loads libgomp with its first case, after the block starts; its dense solve starts no
    OpenMP threads.)"""
    if any(name in os.environ for name in SINGLE_THREAD_VARIABLES):
        yield
        return
    import scipy.linalg.blas  # noqa: F401 -- scipy's own OpenBLAS, loaded now so that the limit reaches it
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1):
        yield


def inline(function: Callable, items: list) -> Iterator[tuple[int, Any]]:
    with single_threaded_blas():
        for index, item in enumerate(items):
            yield index, function(item)


def _start_worker() -> None:
    """Worker initializer: BLAS on one thread (the variables, read by the libraries a spawned worker
    loads, this module importing nothing heavy; threadpoolctl for those a forked one has loaded),
    unless the environment sets a thread count; Ctrl-C ignored (it reaches the whole process group,
    and the main process stops the workers itself, without a traceback from each); SIGTERM's default
    action (a forked worker inherits the run's handler, which raises); and a watch that
    ends the worker when the main process is gone (``kill -9``), instead of leaving it computing for
    nobody. The signals first: a worker ended while it starts must not raise the run's ``Terminated``."""
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # a forked worker's is the run's (``stop.py``)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    chosen = {name for name in SINGLE_THREAD_VARIABLES if name in os.environ}
    for name in SINGLE_THREAD_VARIABLES:
        os.environ.setdefault(name, "1")
    if "numpy" in sys.modules:  # forked: the libraries it has loaded read the variables before these
        _limit_loaded_libraries(chosen)
    threading.Thread(target=_exit_with_parent, args=(os.getppid(),), daemon=True, name="parent-watch").start()


#: The thread pools threadpoolctl limits in a forked worker, each by the variable a spawned one reads.
_LIBRARY_VARIABLES = {
    "openblas": "OPENBLAS_NUM_THREADS",
    "openmp": "OMP_NUM_THREADS",
    "mkl": "MKL_NUM_THREADS",
}


def _limit_loaded_libraries(chosen: set[str]) -> None:
    """One thread for each loaded library whose variable the environment did not set (``chosen``):
    what a spawned worker's libraries read from the variables ``_start_worker`` sets."""
    from threadpoolctl import ThreadpoolController

    loaded = ThreadpoolController()
    for library, name in _LIBRARY_VARIABLES.items():
        if name not in chosen:
            loaded.select(internal_api=library).limit(limits=1)


def _exit_with_parent(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(PARENT_POLL_SECONDS)
    os._exit(1)


#: Pools spawned ahead by ``start_workers``, by worker count, until ``processes`` takes one.
_STARTED: dict[int, ProcessPoolExecutor] = {}
#: The ids of the pools among them that ``processes(keep=True)`` kept: idle, they are shut down
#: gracefully (their workers may still be in their initializer: a SIGTERM there is a traceback).
_KEPT: set[int] = set()


def start_workers(jobs: int, warm_up: Callable[[], Any]) -> None:
    """Spawn the ``jobs`` workers of the next ``processes`` run of as many now, each task running
    ``warm_up`` (a picklable function: the imports the items will need), so that their start-up runs
    while this process goes on. ``stop_started_workers`` ends them if no run takes them."""
    if jobs not in _STARTED:
        with _interrupts_ignored_by_children():
            _STARTED[jobs] = pool = _new_pool(jobs)
            for _ in range(jobs):  # each submit spawns a worker
                pool.submit(warm_up)


@contextmanager
def _interrupts_ignored_by_children() -> Iterator[None]:
    """SIGINT ignored while the block spawns processes, which keep it ignored from their start (an
    ignored signal stays ignored across exec): a Ctrl-C while a worker starts, before its initializer
    ignores it, would print the worker's traceback (the main process stops the workers itself). A
    Ctrl-C in these few milliseconds is lost. Only from the main thread (where signals are set)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def stop_started_workers() -> None:
    """End the workers ``start_workers`` spawned that no ``processes`` run took over (at once: a
    study that fails to load need not wait for their imports)."""
    while _STARTED:
        _, pool = _STARTED.popitem()
        if id(pool) in _KEPT:
            _KEPT.discard(id(pool))
        else:
            _end_workers(pool)
        pool.shutdown(wait=True, cancel_futures=True)


def _started_pool(jobs: int) -> ProcessPoolExecutor | None:
    """A pool ``start_workers`` spawned with ``jobs`` workers or more, None if there is none: a study
    of fewer cases than ``--jobs`` runs on it (the spare workers idle) instead of on a second pool
    spawned beside it."""
    count = min((count for count in _STARTED if count >= jobs), default=None)
    if count is None:
        return None
    _KEPT.discard(id(_STARTED[count]))
    return _STARTED.pop(count)


def _new_pool(jobs: int) -> ProcessPoolExecutor:
    return ProcessPoolExecutor(max_workers=jobs, mp_context=_start_method(), initializer=_start_worker)


def _start_method() -> multiprocessing.context.BaseContext:
    """fork on Linux while this process runs a single thread (see the module docstring), else spawn."""
    forks = sys.platform == "linux" and threading.active_count() == 1
    return multiprocessing.get_context("fork" if forks else "spawn")


def processes(function: Callable, items: list, jobs: int, keep: bool = False) -> Iterator[tuple[int, Any]]:
    """Run ``function`` over ``items`` in ``jobs`` worker processes (see the module docstring), a few
    items per task (``chunk_size``); the workers ``start_workers`` spawned, if at least ``jobs``. With
    ``keep``, the workers of a run that ends normally are kept for the next one (as if spawned by
    ``start_workers``; ``stop_started_workers`` ends them if none takes them)."""
    task, size = functools.partial(_run_chunk, function), chunk_size(len(items), jobs)
    window, pending, cursor = 2 * jobs, {}, 0
    suspects: list[int] = []  # items in flight when a worker died: each runs again, alone
    pool = _started_pool(jobs) or _new_pool(jobs)
    stopped = True
    try:
        while cursor < len(items) or pending or suspects:
            broken = False
            while (suspects or cursor < len(items)) and len(pending) < (1 if suspects else window):
                indexes = suspects[:1] if suspects else range(cursor, min(cursor + size, len(items)))
                try:
                    pending[pool.submit(task, [items[i] for i in indexes])] = indexes
                except BrokenProcessPool:  # a worker died since the last wait: these items were not sent
                    broken = True
                    break
                if suspects:
                    del suspects[0]
                else:
                    cursor = indexes[-1] + 1
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            outcomes = [(pending.pop(future), _outcome(future)) for future in done]
            broken |= any(isinstance(outcome, WorkerDied) for _, outcome in outcomes)
            if broken:  # the pool is gone: what it finished counts; what it lost is run again
                outcomes += [(pending[future], _outcome(future)) for future in wait(pending).done]
                pending.clear()
                _end_workers(pool)  # also a worker it started for a task submitted as it broke
                pool.shutdown(wait=False, cancel_futures=True)
                pool = _new_pool(jobs)
            yield from _settle(outcomes, suspects)
        stopped = False
    finally:
        if stopped:  # interrupted: what is in flight will not be read, end it now
            _end_workers(pool)
        if keep and not stopped and pool._max_workers not in _STARTED:
            _STARTED[pool._max_workers] = pool
            _KEPT.add(id(pool))
        else:
            pool.shutdown(wait=True, cancel_futures=True)


def chunk_size(items: int, jobs: int) -> int:
    """Items per task: up to ``MAX_CHUNK``, so that a task's cost in the pool (pickling, two queues,
    a future: ~0.5 ms of CPU for a case) is shared, and at least 8 tasks per worker (one item each
    for a small study), so that the work stays spread and an interrupt finds little in flight."""
    return max(1, min(MAX_CHUNK, items // (8 * jobs)))


def _run_chunk(function: Callable, items: list) -> list:
    """``function`` of each item in a worker: its value, or the exception it raised."""
    results = []
    for item in items:
        try:
            results.append(function(item))
        except Exception as error:
            results.append(_portable(error))
    return results


def _portable(error: Exception) -> Exception:
    """``error``, or a RuntimeError with its text when it would not survive the way back to the main
    process (pickled here, unpickled there): one such exception would fail every item of its task."""
    try:
        pickle.loads(pickle.dumps(error))
    except Exception:
        return RuntimeError(f"{type(error).__name__}: {error}")
    return error


def _settle(outcomes: list[tuple[Any, Any]], suspects: list[int]) -> Iterator[tuple[int, Any]]:
    """(index, result) of each item of the finished tasks ((indexes, outcome) pairs): its own value, or
    its task's failure. The items of tasks lost with a dead worker go to ``suspects`` to run again
    alone instead, unless one item ran alone in the pool: that one killed its worker (WorkerDied)."""
    alone = len(outcomes) == 1 and len(outcomes[0][0]) == 1
    for indexes, outcome in outcomes:
        if isinstance(outcome, list):
            yield from zip(indexes, outcome, strict=True)
        elif isinstance(outcome, WorkerDied) and not alone:
            suspects.extend(indexes)
        else:
            for index in indexes:
                yield index, outcome


def _end_workers(pool: ProcessPoolExecutor) -> None:
    """End the pool's workers now (SIGTERM, SIGKILL after ``WORKER_GRACE_SECONDS``) and let its manager
    thread see them gone, so that ``shutdown(wait=True)`` returns.

    A broken pool needs it too: a task submitted while a worker was dying but before the pool knew
    starts a new worker (workers start on demand), which its manager thread, already past ending the
    workers it had, then waits for forever (the interpreter hung at exit, about 1 run in 12 of the
    dying-worker tests).

    A worker ended while it sends a result (a case log is larger than the pipe's buffer, so sending
    it takes several writes) leaves the manager thread blocked reading the rest of that message, which
    never comes: this process holds the pipe's write end too, so the read gets no end-of-file, and
    the shutdown would wait for the manager thread forever. Closing that write end once the workers
    are gone ends the read (EOFError: the pool counts as broken, which it is)."""
    workers = list((getattr(pool, "_processes", None) or {}).values())
    for worker in workers:
        worker.terminate()
    for worker in workers:
        worker.join(WORKER_GRACE_SECONDS)
        if worker.exitcode is None:
            worker.kill()
            worker.join()
    results = getattr(pool, "_result_queue", None)
    if results is not None:
        results._writer.close()


def _outcome(future) -> Any:
    """A finished future's result, or the exception that took its place (WorkerDied for a dead pool)."""
    try:
        return future.result()
    except BrokenProcessPool as error:
        return WorkerDied(f"a worker process died while this case was in flight ({error})")
    except Exception as error:
        return error


def connect_dask(address: str):
    """A ``distributed.Client`` for the scheduler at ``address``; ExecutorError if dask is missing,
    the address names no protocol dask knows, or no scheduler completes the handshake within
    ``CONNECT_TIMEOUT`` seconds (distributed waits for the handshake without a timeout: a listener
    that never answers would hang the run, so the client is built in a thread that is given up on)."""
    try:
        from distributed import Client
        from distributed.comm import get_address_host, parse_address
        from distributed.comm.registry import get_backend
    except ModuleNotFoundError:
        raise ExecutorError(
            "--executor dask needs dask.distributed: pip install '.[dask]' in the quadstudy checkout"
        ) from None
    try:
        get_backend(parse_address(address)[0])
        get_address_host(address)
    except (ValueError, TypeError) as error:
        raise ExecutorError(
            f"--scheduler {address!r}: not a Dask address ({error}); e.g. tcp://host:8786"
        ) from None
    built: dict[str, Any] = {}

    def build() -> None:
        try:
            built["client"] = Client(address, timeout=CONNECT_TIMEOUT, set_as_default=False)
        except Exception as error:
            built["error"] = error

    thread = threading.Thread(target=build, daemon=True, name="dask-connect")
    thread.start()
    thread.join(CONNECT_TIMEOUT + HANDSHAKE_MARGIN)
    if "client" in built:
        return built["client"]
    why = f"{type(built['error']).__name__}: {built['error']}" if "error" in built else "no handshake"
    raise ExecutorError(
        f"--scheduler: no Dask scheduler answers at {address!r} within {CONNECT_TIMEOUT:g} s ({why})"
    )


def close_dask(client) -> None:
    """Close the client whatever state its scheduler is in (gone, hung), without its log's tracebacks
    (a reconnect cancelled by the close logs one); never raises."""
    logging.getLogger("distributed.client").setLevel(logging.CRITICAL)
    try:
        client.close(timeout=CONNECT_TIMEOUT)
    except Exception:
        pass


class SchedulerLost(ExecutorError):
    """The Dask scheduler stopped answering mid-run."""


def dask(function: Callable, items: list, client) -> Iterator[tuple[int, Any]]:
    """Run ``function`` over ``items`` as tasks of the cluster behind ``client``; ``SchedulerLost``
    when the scheduler goes away (the client gives up reconnecting after its timeout)."""
    from distributed import as_completed

    window = 2 * max(1, sum(client.nthreads().values()))
    outstanding: dict[str, tuple[Any, int]] = {}

    def submit(index: int):
        future = client.submit(function, items[index], pure=False)
        outstanding[future.key] = (future, index)
        return future

    def lost(error: BaseException | None) -> SchedulerLost:
        first = str(error).strip().splitlines()[0] if error is not None and str(error).strip() else ""
        why = f" ({type(error).__name__}: {first})" if error is not None else ""
        return SchedulerLost(
            f"--scheduler {client.scheduler.address}: the Dask scheduler stopped answering{why}"
        )

    cursor = min(window, len(items))
    quiet = logging.getLogger("distributed.client")  # a lost scheduler is said in one line by the run,
    level = quiet.level  # not in the client's log tracebacks
    quiet.setLevel(logging.CRITICAL)
    try:
        completed = as_completed([submit(index) for index in range(cursor)], loop=client.loop)
        for future in completed:
            _, index = outstanding.pop(future.key)
            try:
                result = future.result()
            except Exception as error:
                if client.status != "running":
                    raise lost(error) from None
                result = error
            future.release()
            if cursor < len(items):
                completed.add(submit(cursor))
                cursor += 1
            yield index, result
    except (OSError, RuntimeError) as error:  # CommClosedError, ClosedClientError: the scheduler is gone
        raise lost(error) from None
    finally:
        quiet.setLevel(level)
        if outstanding and client.status == "running":  # interrupted: the cluster need not finish them
            try:
                client.cancel([future for future, _ in outstanding.values()])
            except Exception:
                pass


def worker_versions(client) -> dict[str, dict[str, str]]:
    """Worker address -> the package versions there (``runner.package_versions``)."""
    from quadstudy.results.versions import package_versions

    return client.run(package_versions)
