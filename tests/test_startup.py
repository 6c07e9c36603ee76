"""Start-up sized to the work: a classical rollout from the command line, its workers and the standing check
included, loads neither torch nor stable-baselines3 nor pandas (it writes no frame)."""

import os
import re
import subprocess
import sys

import pytest

pytestmark = pytest.mark.sumo

HEAVY = ("torch", "stable_baselines3", "pandas", "sklearn", "matplotlib")


def test_a_classical_rollout_from_the_command_line_loads_no_heavy_library(tmp_path):
    profile = tmp_path / "short.yaml"
    profile.write_text(
        "profile: short\nconfig:\n  base: smoke\n  ring:\n    warmup_steps: 300\n  perturbation:\n"
        "    start_step: 400\n    end_step: 800\n  rollout:\n    total_steps: 900\n    window_start_step: 400\n"
        "    window_end_step: 800\n    backend: twin\n"
    )
    out = subprocess.run(
        [sys.executable, "-m", "carl_lib", "rollout", "--profile", str(profile), "--method", "fs"]
        + ["--penetration", "0.2", "--seeds", "0-1", "--workers", "2", "--out", str(tmp_path / "out")],
        env={**os.environ, "PYTHONPROFILEIMPORTTIME": "1"},  # every process's imports, workers' too
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    assert "2 run, 0 already done" in out.stdout
    loaded = set(re.findall(r"^import time:\s+\d+ \|\s+\d+ \|\s+(\S+)$", out.stderr, flags=re.M))
    assert {"numba", "libsumo", "carl_lib.sim.twin_kernel"} <= loaded  # the measure sees the workers' imports
    assert not loaded & set(HEAVY), sorted(loaded & set(HEAVY))
