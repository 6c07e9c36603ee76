"""Worker processes that stop when asked: the one process pool of the grid, training and data collection.

Workers are spawned (fresh processes: one libsumo and one torch thread each, no forked state). They ignore
Ctrl-C, which the parent handles: on an interrupt (or SIGTERM, see :func:`interrupt_on_sigterm`) the parent cancels
the queued tasks, terminates the running workers and re-raises, so the command exits within seconds and leaves
no process behind. Workers also exit by themselves when their parent dies (killed with SIGKILL, say).
"""

from __future__ import annotations

import importlib
import multiprocessing
import os
import signal
import threading
import time
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager

PARENT_POLL_S = 1.0
"""How often a worker checks that its parent is still alive."""


def _watch_parent(parent: int) -> None:
    while True:
        time.sleep(PARENT_POLL_S)
        if os.getppid() != parent:  # re-parented: the parent is gone, and nobody will read our results
            os._exit(1)


EXIT_GRACE_S = 1.0
"""Time a terminated worker has to unwind its task before it exits."""


def _exit_cleanly(signum, frame) -> None:
    # unwind the task (its staging folders, tempfile, are removed), then exit: the pool's worker loop would
    # otherwise report the SystemExit as the task's result and wait for more work
    threading.Timer(EXIT_GRACE_S, os._exit, args=(128 + signum,)).start()
    raise SystemExit(128 + signum)


def _init_worker(parent: int, modules: tuple[str, ...]) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent stops us; a Ctrl-C must not kill a task half-way
    signal.signal(signal.SIGTERM, _exit_cleanly)
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True).start()
    for module in modules:  # e.g. the modules that registered the methods the tasks run
        importlib.import_module(module)


@contextmanager
def process_pool(workers: int, modules: tuple[str, ...] | list[str] = ()) -> Iterator[ProcessPoolExecutor]:
    """A pool of ``workers`` spawned processes that each import ``modules`` first; interrupted, it stops them."""
    ctx = multiprocessing.get_context("spawn")
    pool = ProcessPoolExecutor(
        max_workers=max(1, workers), mp_context=ctx, initializer=_init_worker, initargs=(os.getpid(), tuple(modules))
    )
    try:
        yield pool
    except BaseException:
        processes = list((pool._processes or {}).values())  # the executor has no public way to stop running tasks
        pool.shutdown(wait=False, cancel_futures=True)
        for process in processes:
            process.terminate()
        for process in processes:
            process.join(timeout=5)
        raise
    pool.shutdown(wait=True)


def interrupt_on_sigterm() -> None:
    """Turn SIGTERM into KeyboardInterrupt in this (main) process, so that it stops like Ctrl-C."""

    def _raise(signum, frame):
        raise KeyboardInterrupt(f"signal {signum}")

    signal.signal(signal.SIGTERM, _raise)
