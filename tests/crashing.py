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
