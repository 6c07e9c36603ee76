"""Ctrl-C and SIGTERM stop a grid within seconds and leave no worker behind; workers die with their parent."""

import os
import signal
import subprocess
import sys
import time

import psutil
import pytest

from carl_lib.parallel import process_pool

pytestmark = pytest.mark.sumo

GRID = [
    sys.executable,
    "-m",
    "carl_lib",
    "rollout",
    "--method",
    "fs",
    "--penetration",
    "0.2",
    "--seeds",
    "0-59",  # enough rollouts that the grid cannot finish before the signal
    "--profile",
    "smoke",
    "--workers",
    "2",
    "--backend",
    "libsumo",  # a rollout per task: the twin would run all 60 as two batches before the signal
]


def _start_grid(out):
    env = {**os.environ, "CARL_ARTIFACTS": str(out / "artifacts")}  # no notebook products of this machine
    proc = subprocess.Popen(
        [*GRID, "--out", str(out)],
        start_new_session=True,
        # as from a terminal: Ctrl-C raises KeyboardInterrupt even if this test process ignores SIGINT (a child
        # started with SIGINT ignored keeps it ignored, and Python then installs no handler)
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    parent = psutil.Process(proc.pid)
    deadline = time.time() + 60
    while len(parent.children(recursive=True)) < 2 and time.time() < deadline:  # the workers are up
        time.sleep(0.2)
    time.sleep(2.0)  # a rollout is under way in each worker
    return proc, [c.pid for c in parent.children(recursive=True)]


def _gone(pids, within_s=15.0):
    deadline = time.time() + within_s
    while time.time() < deadline:
        alive = [p for p in pids if psutil.pid_exists(p) and psutil.Process(p).status() != psutil.STATUS_ZOMBIE]
        if not alive:
            return True
        time.sleep(0.2)
    for p in pids:  # clean up by process id, never by name
        if psutil.pid_exists(p):
            os.kill(p, signal.SIGKILL)
    return False


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_an_interrupt_cancels_the_queue_and_stops_the_workers(tmp_path, sig):
    proc, children = _start_grid(tmp_path)
    start = time.time()
    os.killpg(proc.pid, sig)  # as a terminal's Ctrl-C does: the whole process group
    try:
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130 and "interrupted" in err
    assert time.time() - start < 20
    assert _gone(children)
    done = list(tmp_path.rglob("metrics.json"))
    assert len(done) < 60  # the queue did not run to its end
    assert not list(tmp_path.rglob(".seed_*"))  # nothing half-written left behind


def _sleep(seconds):
    time.sleep(seconds)
    return os.getpid()


def test_workers_exit_when_their_parent_dies(tmp_path):
    script = tmp_path / "orphan.py"
    script.write_text(
        "import time\n"
        "from carl_lib.parallel import process_pool\n"
        "from tests.test_interrupts import _sleep\n"
        "if __name__ == '__main__':\n"
        "    with process_pool(2) as pool:\n"
        "        futures = [pool.submit(_sleep, 60) for _ in range(2)]\n"
        "        time.sleep(60)\n"
    )
    repo = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    proc = subprocess.Popen([sys.executable, str(script)], cwd=repo, env={**os.environ, "PYTHONPATH": repo})
    parent = psutil.Process(proc.pid)
    deadline = time.time() + 60
    while len(parent.children()) < 2 and time.time() < deadline:
        time.sleep(0.2)
    workers = [c.pid for c in parent.children() if "spawn_main" in " ".join(c.cmdline())]
    assert workers
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert _gone(workers, within_s=10.0)


def test_a_pool_that_is_left_by_an_exception_stops_its_workers():
    with pytest.raises(RuntimeError, match="stop"):
        with process_pool(2) as pool:
            futures = [pool.submit(_sleep, 30) for _ in range(4)]
            time.sleep(1.0)
            workers = list(pool._processes)
            raise RuntimeError("stop")
    assert _gone(workers, within_s=10.0)
    assert all(f.cancelled() or f.running() or f.done() for f in futures)


def test_workers_run_one_openmp_thread_each():
    # idle OpenMP threads spin: two workers with torch's default threads on two cores ran 6x slower
    with process_pool(2) as pool:
        threads = pool.submit(eval, "__import__('torch').get_num_threads()").result()
        env = pool.submit(eval, "__import__('os').environ['OMP_NUM_THREADS']").result()
    assert threads == 1 and env == "1"
