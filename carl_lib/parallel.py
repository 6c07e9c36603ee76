"""Worker processes that stop when asked: the one process pool of the grid, training and data collection.

Two engines run the same tasks: ``local`` (a pool of spawned processes on this machine) and ``ray`` (Ray tasks: a
local Ray started and stopped by the command, or a running cluster joined by its address). Both hand out
:class:`concurrent.futures.Future` objects, so callers do not know which one runs their work.

Workers are spawned (fresh processes: one libsumo and one torch thread each, no forked state). They ignore
Ctrl-C, which the parent handles: on an interrupt (or SIGTERM, see :func:`interrupt_on_sigterm`) the parent cancels
the queued tasks, terminates the running workers and re-raises, so the command exits within seconds and leaves
no process behind. Workers also exit by themselves when their parent dies (killed with SIGKILL, say).
"""

from __future__ import annotations

import functools
import importlib
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections.abc import Iterator
from concurrent.futures import Future, ProcessPoolExecutor
from contextlib import contextmanager

from carl_lib import numeric_platform

PARENT_POLL_S = 1.0
"""How often a worker checks that its parent is still alive."""


def worker_modules(modules) -> tuple[str, ...]:
    """``modules`` and those that define plugins' parameter sections: what a spawned process imports before it
    loads the profile it is sent (a profile may name a plugin section whatever the process runs)."""
    from carl_lib.config.loader import section_modules

    return tuple(dict.fromkeys([*modules, *section_modules()]))


def import_modules(modules) -> None:
    """Import ``modules`` in this (spawned) process: those that registered what it is to run (a method, a metric,
    an RL setting, a trajectory source), so that it knows them as its parent does."""
    for module in modules:
        importlib.import_module(module)


def _watch_parent(parent: int) -> None:
    while True:
        time.sleep(PARENT_POLL_S)
        if os.getppid() != parent:  # re-parented: the parent is gone, and nobody will read our results
            os._exit(1)


EXIT_GRACE_S = 3.0
"""Time a terminated worker has to unwind its task before it exits."""


_stopping = threading.Event()
"""Set in a worker once it was told to stop: it must not start another task while it unwinds this one."""


_critical = 0
"""Depth of :func:`deferred_stop` blocks in this process."""
_deferred: int | None = None
"""A stop signal that arrived inside such a block."""


def _exit_cleanly(signum, frame) -> None:
    # unwind the task (its staging folders, tempfile, are removed), then exit: the pool's worker loop would
    # otherwise report the SystemExit as the task's result and run the next queued task
    global _deferred
    if not _stopping.is_set():
        _stopping.set()
        threading.Timer(EXIT_GRACE_S, os._exit, args=(128 + signum,)).start()
    if _critical:
        _deferred = signum  # raised when the block ends: a half-moved rollout folder is never left behind
        return
    raise SystemExit(128 + signum)


@contextmanager
def deferred_stop() -> Iterator[None]:
    """A block that a stop request does not cut short (within the grace time): a rollout's write and publish."""
    global _critical, _deferred
    _critical += 1
    try:
        yield
    finally:
        _critical -= 1
        if not _critical and _deferred is not None:
            signum, _deferred = _deferred, None
            raise SystemExit(128 + signum)


def _guarded(fn, *args):
    """Run a task, unless this worker is stopping (then exit at once, before the task writes anything)."""
    if _stopping.is_set():
        os._exit(128 + signal.SIGTERM)
    return fn(*args)


class LocalPool:
    """The spawned process pool, each task guarded by :func:`_guarded`."""

    def __init__(self, executor: ProcessPoolExecutor) -> None:
        self.executor = executor

    def submit(self, fn, *args):
        return self.executor.submit(_guarded, fn, *args)

    def map(self, fn, iterable):
        return self.executor.map(functools.partial(_guarded, fn), iterable)

    @property
    def _processes(self):
        return self.executor._processes


THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def one_thread_each() -> None:
    """One OpenMP/BLAS thread in this worker: workers share the cores, and idle OpenMP threads spin. Two rollouts
    of a policy method side by side on two cores took 45 s each with torch's default threads, 7.7 s with one."""
    for name in THREAD_VARIABLES:
        os.environ[name] = "1"  # read when torch or numpy's BLAS loads, which in a fresh worker is after this
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)


def _init_worker(parent: int, modules: tuple[str, ...]) -> None:
    one_thread_each()
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent stops us; a Ctrl-C must not kill a task half-way
    signal.signal(signal.SIGTERM, _exit_cleanly)
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True).start()
    import_modules(modules)  # e.g. the modules that registered the methods the tasks run


@contextmanager
def process_pool(workers: int, modules: tuple[str, ...] | list[str] = ()) -> Iterator[LocalPool]:
    """A pool of ``workers`` spawned processes that each import ``modules`` first; interrupted, it stops them."""
    ctx = multiprocessing.get_context("spawn")
    pool = ProcessPoolExecutor(
        max_workers=max(1, workers),
        mp_context=ctx,
        initializer=_init_worker,
        initargs=(os.getpid(), worker_modules(modules)),
    )
    try:
        yield LocalPool(pool)
    except BaseException:
        processes = list((pool._processes or {}).values())  # the executor has no public way to stop running tasks
        pool.shutdown(wait=False, cancel_futures=True)
        for process in processes:
            process.terminate()
        for process in processes:
            process.join(timeout=5)
        raise
    pool.shutdown(wait=True)


ENGINES = ("local", "ray")


def _ray_task(fn, modules: tuple[str, ...], platform_id: str, *args):
    one_thread_each()  # Ray sets OMP_NUM_THREADS for its workers; torch may be loaded already
    import_modules(modules)
    here = numeric_platform.describe()["id"]
    if here != platform_id:  # a node of another CPU kind would make other bits than the driver's
        raise RuntimeError(f"a Ray worker runs on numeric platform {here}, the driver on {platform_id}")
    return fn(*args)


class RayPool:
    """``submit(fn, *args)`` as a Ray task of one CPU; returns a concurrent.futures.Future."""

    def __init__(self, modules: tuple[str, ...]) -> None:
        import ray

        # a worker that dies (killed, out of memory) is retried once; a task that raises is not retried
        self._remote = ray.remote(num_cpus=1, max_retries=RAY_RETRIES)(_ray_task)
        self.modules = modules
        self.platform_id = numeric_platform.describe()["id"]
        self.refs: list = []

    def submit(self, fn, *args):
        ref = self._remote.remote(fn, self.modules, self.platform_id, *args)
        self.refs.append(ref)
        return _one_line_crashes(ref.future(), getattr(fn, "__name__", str(fn)))


RAY_RETRIES = 1
"""Times a Ray task whose worker died is run again before the run stops."""


class WorkerDiedError(RuntimeError):
    """A task's worker died, on every try."""


def _one_line_crashes(future: Future, name: str) -> Future:
    """``future`` with Ray's worker-death errors (a traceback of Ray's internals) as one line naming the task."""
    import ray.exceptions

    out: Future = Future()

    died = (ray.exceptions.WorkerCrashedError, ray.exceptions.NodeDiedError, ray.exceptions.OutOfMemoryError)

    def settle(done: Future) -> None:
        try:
            if done.cancelled():
                out.cancel()
                out.set_running_or_notify_cancel()
                return
            err = done.exception()
            if err is None:
                out.set_result(done.result())
            elif isinstance(err, died):
                why = f"the Ray worker running {name} died {RAY_RETRIES + 1} times ({type(err).__name__})"
                out.set_exception(WorkerDiedError(why))
            else:
                out.set_exception(err)
        except BaseException as err:  # whatever happens here, whoever waits on ``out`` hears of it
            if not out.done():
                out.set_exception(err)

    future.add_done_callback(settle)
    return out


RAY_OBJECT_STORE_BYTES = 256 * 1024**2
"""Object store of a local Ray: the tasks return small results (their products go to the artifacts folder)."""


def worker_environment(local: bool) -> dict[str, str]:
    """What Ray's workers get in their environment, which they read before a task runs (they load NumPy first):
    on this machine the driver's pinned kernels; on a cluster, whose nodes may be other CPUs, only the opt-out and
    the thread counts, each node pinning what it can (a task on a node of another platform then stops, named)."""
    mode = {numeric_platform.OPT_OUT: os.environ.get(numeric_platform.OPT_OUT, "pinned")}
    if local:
        return {**numeric_platform.pinned_environment(), **mode} if mode[numeric_platform.OPT_OUT] == "pinned" else mode
    return {**numeric_platform.PINNED_THREADS, **mode}


@contextmanager
def ray_pool(workers: int, modules: tuple[str, ...] | list[str] = (), address: str | None = None) -> Iterator[RayPool]:
    """Ray tasks on a cluster at ``address`` (or ``RAY_ADDRESS``), else on a local Ray of ``workers`` CPUs that
    this context starts and stops (no Ray process outlives it). Interrupted, it cancels every task."""
    import ray

    address = address or os.environ.get("RAY_ADDRESS") or None
    local = address is None
    ray.init(
        address=address or "local",  # "local": a new Ray of our own, never a cluster `ray start` left on this machine
        num_cpus=max(1, workers) if local else None,
        object_store_memory=RAY_OBJECT_STORE_BYTES if local else None,
        include_dashboard=False,
        configure_logging=False,
        log_to_driver=False,
        runtime_env={"env_vars": worker_environment(local)},
    )
    pool = RayPool(worker_modules(modules))
    try:
        yield pool
    except BaseException:
        for ref in pool.refs:
            ray.cancel(ref, force=True)
        raise
    finally:
        ray.shutdown()


def worker_pool(engine: str, workers: int, modules: tuple[str, ...] | list[str] = (), address: str | None = None):
    """The pool of ``engine`` ("local" or "ray"); ``address`` joins a Ray cluster."""
    if engine == "local":
        return process_pool(workers, modules)
    if engine == "ray":
        return ray_pool(workers, modules, address)
    raise ValueError(f"engine must be one of {ENGINES}, got {engine!r}")


def interrupt_on_sigterm() -> None:
    """Turn SIGTERM into KeyboardInterrupt in this (main) process, so that it stops like Ctrl-C."""

    def _raise(signum, frame):
        raise KeyboardInterrupt(f"signal {signum}")

    signal.signal(signal.SIGTERM, _raise)
