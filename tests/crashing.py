"""A function for executor tests that kills its worker process on one item (importable by spawned
workers, and light: it imports nothing of quadstudy)."""

import os
import threading
import time


def double_or_die(item: int) -> int:
    """2 * item after 10 ms (a case's worth of work: long beside the pool's ~1 ms to notice a dead
    worker); item 3 kills its process instead."""
    if item == 3:
        os._exit(13)  # as a segfault in a solver would: no exception, the process is gone
    time.sleep(0.01)
    return 2 * item


def double_or_raise_unpicklable(item: int) -> int:
    """2 * item after 10 ms; item 3 raises an exception that cannot be pickled (it holds a lock)."""
    if item == 3:
        error = RuntimeError("boom")
        error.lock = threading.Lock()
        raise error
    time.sleep(0.01)
    return 2 * item


def own_pid(_item=None) -> int:
    """The worker's process id (a warm-up, or an item)."""
    time.sleep(0.01)
    return os.getpid()


def worker_setup(_item=None) -> tuple[bool, bool, list[int]]:
    """In the worker: whether SIGTERM has its default action and SIGINT is ignored, and the thread
    counts of its loaded BLAS libraries (threadpoolctl)."""
    import signal

    from threadpoolctl import threadpool_info

    blas = [pool["num_threads"] for pool in threadpool_info() if pool["user_api"] == "blas"]
    return (
        signal.getsignal(signal.SIGTERM) is signal.SIG_DFL,
        signal.getsignal(signal.SIGINT) is signal.SIG_IGN,
        blas,
    )
