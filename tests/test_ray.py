"""Ray as the execution engine: the same rollouts byte for byte, no process left behind, a cluster on loopback."""

import filecmp
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

from carl_lib.config import load_profile
from carl_lib.evaluation.grid import grid_tasks, run_grid

pytestmark = pytest.mark.sumo


@pytest.fixture(scope="module")
def tiny():
    return load_profile("smoke").replace(
        ring={"warmup_steps": 300},
        perturbation={"start_step": 400, "end_step": 600},
        rollout={"total_steps": 700, "window_start_step": 400, "window_end_step": 600},
    )


def ray_processes() -> list[psutil.Process]:
    """Ray's node processes among this test's descendants."""
    names = ("raylet", "gcs_server", "ray::", "default_worker", "dashboard", "log_monitor")
    found = []
    for p in psutil.Process().children(recursive=True):
        try:
            text = " ".join(p.cmdline()) or p.name()
        except psutil.Error:
            continue
        if any(n in text for n in names):
            found.append(p)
    return found


def same_tree(a: Path, b: Path) -> list[str]:
    """Files that differ (or exist on one side only) between two rollout folders."""
    files_a = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    files_b = sorted(p.relative_to(b) for p in b.rglob("*") if p.is_file())
    if files_a != files_b:
        return sorted({str(p) for p in set(files_a) ^ set(files_b)})
    return [str(p) for p in files_a if not filecmp.cmp(a / p, b / p, shallow=False)]


def test_ray_engine_writes_the_local_engines_bytes_and_stops_ray(tiny, tmp_path):
    tasks = grid_tasks(["idm", "piws"], [0.2], [0, 1])
    run_grid(tiny, tasks, tmp_path / "local", workers=2, progress=False)
    ray_cfg = tiny.replace(engine="ray")
    timing = run_grid(ray_cfg, tasks, tmp_path / "ray", workers=2, progress=False)
    assert timing["rollouts_run"] == 4
    assert same_tree(tmp_path / "local", tmp_path / "ray") == []
    assert ray_processes() == []  # the local Ray the grid started is gone
    # resumable like the local engine: nothing left to do
    assert run_grid(ray_cfg, tasks, tmp_path / "ray", workers=2, progress=False)["rollouts_run"] == 0


def test_a_training_sweep_on_ray_keeps_the_local_engines_policy(tmp_path):
    from carl_lib.rl.training import PolicySpec, train_all

    cfg = load_profile("smoke").replace(
        ring={"warmup_steps": 100},
        rl={"horizon_steps": 40, "n_rings": 2, "n_steps": 32, "batch_size": 32, "training_seeds": 2},
    )
    spec = [PolicySpec("wu_p05", "wu", 0.05)]
    local = train_all(cfg, spec, tmp_path / "local", {"wu": 64}, workers=2)["wu_p05"]
    ray = train_all(cfg.replace(engine="ray"), spec, tmp_path / "ray", {"wu": 64}, workers=2)["wu_p05"]
    assert ray["selection"] == local["selection"]
    assert (tmp_path / "ray" / "wu_p05.zip").read_bytes() == (tmp_path / "local" / "wu_p05.zip").read_bytes()
    assert ray_processes() == []


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_node(args: list[str]) -> subprocess.Popen:
    ray = str(Path(sys.executable).with_name("ray"))
    return subprocess.Popen(
        [ray, "start", "--block", "--num-cpus", "1", "--include-dashboard", "false", *args],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )


def stop_nodes(nodes: list[subprocess.Popen]) -> None:
    """Stop each node and every process it started, by process id."""
    procs = []
    for node in nodes:
        try:
            procs += [psutil.Process(node.pid), *psutil.Process(node.pid).children(recursive=True)]
        except psutil.NoSuchProcess:
            pass
    for p in procs:
        try:
            p.terminate()
        except psutil.NoSuchProcess:
            pass
    _, alive = psutil.wait_procs(procs, timeout=10)
    for p in alive:
        p.kill()
    for node in nodes:
        node.wait(timeout=10)


def test_smoke_grid_on_a_head_and_a_worker_node(tiny, tmp_path):
    port = free_port()
    address = f"127.0.0.1:{port}"
    nodes = [start_node(["--head", "--node-ip-address", "127.0.0.1", "--port", str(port)])]
    try:
        deadline = time.time() + 60
        ray = str(Path(sys.executable).with_name("ray"))
        while subprocess.run([ray, "status", "--address", address], capture_output=True).returncode != 0:
            assert time.time() < deadline, "the head node did not come up"
            time.sleep(1)
        nodes.append(start_node(["--address", address, "--node-ip-address", "127.0.0.1"]))
        tasks = grid_tasks(["bcm"], [0.2], [0, 1])
        run_grid(tiny, tasks, tmp_path / "local", workers=1, progress=False)
        env_before = os.environ.get("RAY_ADDRESS")
        timing = run_grid(tiny.replace(engine="ray"), tasks, tmp_path / "cluster", progress=False, address=address)
        assert os.environ.get("RAY_ADDRESS") == env_before
        assert timing["rollouts_run"] == 2
        assert same_tree(tmp_path / "local", tmp_path / "cluster") == []
    finally:
        stop_nodes(nodes)
    assert all(node.returncode is not None for node in nodes)
    assert ray_processes() == []


def test_a_killed_ray_worker_is_retried_once_then_named_in_one_line(tmp_path):
    from carl_lib.parallel import WorkerDiedError, ray_pool

    marker = tmp_path / "died_once"
    # a shell whose parent is the worker: it kills the worker on the first try (as the OOM killer would)
    die_once = f"test -e {marker} || {{ touch {marker}; kill -9 $PPID; }}"
    with ray_pool(1) as pool:
        assert pool.submit(os.system, die_once).result() == 0 and marker.exists()
        with pytest.raises(WorkerDiedError) as err:
            pool.submit(os.abort).result()
    assert str(err.value) == "the Ray worker running abort died 2 times (WorkerCrashedError)"
    assert ray_processes() == []
