"""The numeric platform: pinned kernels give the same bytes whatever kernels the environment or CPU would pick,
the filter's smoothing needs no BLAS, and a process that cannot pin says so."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from carl_lib import numeric_platform as P
from carl_lib.i24.smoothing import correlate_valid, savgol_taps

PROBE = Path(__file__).resolve().parent / "kernel_probe.py"
needs_pin = pytest.mark.skipif(not P.can_pin(), reason=f"this CPU does not run {P.LEVEL}: nothing to pin")

OTHER_CPUS = {
    # kernel choices this CPU can also run, as other machines make them by default
    "an AVX2 machine, two threads": {
        "OPENBLAS_CORETYPE": "Zen",
        "ATEN_CPU_CAPABILITY": "avx2",
        "NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR",
        "MKL_CBWR": "AVX2",
        "OMP_NUM_THREADS": "2",
        "OPENBLAS_NUM_THREADS": "2",
        "MKL_NUM_THREADS": "2",
    },
    "an older machine": {"OPENBLAS_CORETYPE": "Sandybridge", "ATEN_CPU_CAPABILITY": "default", "MKL_CBWR": "AUTO"},
    "an AVX-512 machine": {
        "OPENBLAS_CORETYPE": "SkylakeX",
        "ATEN_CPU_CAPABILITY": "avx512",
        "MKL_CBWR": "AVX512",
        "NUMBA_CPU_NAME": "skylake-avx512",
    },
}


def probe(steps=(), **environment) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in P.PINNED_KERNELS and k not in P.PINNED_THREADS}
    env.pop("NPY_DISABLE_CPU_FEATURES", None)
    env.update(environment)
    out = subprocess.run(
        [sys.executable, str(PROBE), *steps], env=env, capture_output=True, text=True, timeout=600, check=False
    )
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def default_run():
    return probe()


@needs_pin
@pytest.mark.parametrize("cpu", list(OTHER_CPUS))
def test_kernel_sensitive_steps_give_the_default_bytes_whatever_the_cpu_would_choose(default_run, cpu):
    """The filter, a BC-model fit, a classifier fit, t-SNE with K-means and a few PPO updates, with the
    environment set as another CPU's defaults would set it: every product is byte for byte the default run's."""
    other = probe(**OTHER_CPUS[cpu])
    assert other["platform"] == default_run["platform"] and default_run["platform"].startswith(f"x86_64/{P.LEVEL}/")
    differ = [step for step in default_run if other[step] != default_run[step]]
    assert not differ, f"{differ} depend on the kernels of {cpu}"


@needs_pin
def test_the_opt_out_really_selects_other_kernels(default_run):
    """Native kernels on the probe's torch steps give other bits (so the test above could fail), and the
    filter's smoothing, which needs no BLAS, the same bits under any OpenBLAS core."""
    old_cpu = probe(("filter", "bc_model", "ppo"), CARL_NUMERIC_PLATFORM="native", **OTHER_CPUS["an older machine"])
    avx512 = probe(("filter",), CARL_NUMERIC_PLATFORM="native", OPENBLAS_CORETYPE="SkylakeX")
    assert old_cpu["platform"] == avx512["platform"] and old_cpu["platform"].startswith("x86_64/native/")
    assert old_cpu["filter"] == avx512["filter"] == default_run["filter"]
    assert old_cpu["ppo"] != default_run["ppo"] and old_cpu["bc_model"] != default_run["bc_model"]


@needs_pin
def test_the_twin_kernel_gives_the_same_bytes_compiled_for_this_very_cpu(default_run, tmp_path):
    """numba's code for this machine's own CPU (AVX-512 and FMA where it has them, SVML allowed) gives the twin
    kernel's bytes of the pinned generic code: the kernel's arithmetic leaves nothing to the CPU's choice."""
    host = probe(
        ("twin_kernel",),
        CARL_NUMERIC_PLATFORM="native",  # numba's CPU name unset: the host's, with all its features
        NUMBA_CACHE_DIR=str(tmp_path),  # compiled afresh, not loaded from the generic cache
    )
    assert host["twin_kernel"] == default_run["twin_kernel"]


@needs_pin
def test_this_process_and_its_workers_run_pinned():
    from carl_lib.parallel import process_pool

    assert P.describe()["pinned"] and P.describe()["id"].startswith(f"x86_64/{P.LEVEL}/")
    with process_pool(1) as pool:
        assert pool.submit(P.describe).result()["id"] == P.describe()["id"]


def test_numpy_loaded_before_carl_lib_is_warned_about_and_reported_native():
    """NumPy loaded first keeps the kernels it chose; where those are not the pinned ones (a CPU with AVX-512, or
    another OpenBLAS core), the process warns and it and the processes it starts report themselves native. On a
    CPU whose own choice is the pinned one (an AVX2 CPU without AVX-512), nothing differs, and all say pinned."""
    env = {k: v for k, v in os.environ.items() if k not in P.PINNED_KERNELS and k not in P.PINNED_THREADS}
    env.pop("NPY_DISABLE_CPU_FEATURES", None)
    # what NumPy and its OpenBLAS chose by themselves (the opt-out keeps carl_lib from pinning), beside the pin
    code = "import numpy, carl_lib.numeric_platform as P; print(P._numpy_features(), P._openblas_cores())"
    native = subprocess.run(
        [sys.executable, "-c", code], env={**env, P.OPT_OUT: "native"}, capture_output=True, text=True, check=True
    )
    pinned = [P.PINNED_KERNELS["NPY_ENABLE_CPU_FEATURES"]], [P.PINNED_KERNELS["OPENBLAS_CORETYPE"]]
    choice_is_pinned = native.stdout.strip() == " ".join(map(str, pinned))
    code = "import numpy, warnings; warnings.simplefilter('error'); import carl_lib"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=False)
    if P.can_pin() and not choice_is_pinned:
        assert out.returncode != 0 and "loaded before carl_lib" in out.stderr
    else:
        assert out.returncode == 0, out.stderr[-2000:]
    # it keeps its own kernels, and the processes it starts run them too: a worker's rollouts are its own
    code = (
        "import numpy; import carl_lib.numeric_platform as P, carl_lib.parallel as W\n"
        "with W.process_pool(1) as pool: print(P.describe()['id'], pool.submit(P.describe).result()['id'])"
    )
    out = subprocess.run([sys.executable, "-W", "ignore", "-c", code], env=env, capture_output=True, text=True)
    mine, worker = out.stdout.split()
    expected = f"/{P.LEVEL}/" if P.can_pin() and choice_is_pinned else "/native/"
    assert expected in mine and worker == mine


@needs_pin
def test_mkl_runs_its_vendor_neutral_branch():
    """MKL picks its code by the CPU's vendor as well as its instructions: its AVX2 branch holds on Intel only (an
    AMD CPU silently gets MKL's own choice, other bits for every torch product). The pinned process must run the
    branch both run alike, as MKL's own log of a matrix product says."""
    code = "import carl_lib, torch; torch.ones(64, 64) @ torch.ones(64, 64)"
    env = {k: v for k, v in os.environ.items() if k not in P.PINNED_KERNELS}
    out = subprocess.run(
        [sys.executable, "-c", code],
        env={**env, "MKL_CBWR": "AUTO", "MKL_VERBOSE": "1"},
        capture_output=True,
        text=True,
        check=True,
    )
    branches = {word for word in out.stdout.split() if word.startswith("CNR:")}
    assert branches == {f"CNR:{P.PINNED_KERNELS['MKL_CBWR']}"}, out.stdout[-2000:]


def test_a_bad_opt_out_value_is_an_error(monkeypatch):
    monkeypatch.setenv(P.OPT_OUT, "fast")
    with pytest.raises(ValueError, match="'pinned' .* or 'native'"):
        P.pinned_environment()


def test_savgol_taps_on_hand_computed_cases():
    # the classic 5-point tables: quadratic smoothing (-3, 12, 17, 12, -3) / 35, first derivative (-2..2) / 10
    assert np.array_equal(savgol_taps(5, 2, 0, 1.0), np.array([-3, 12, 17, 12, -3]) / 35)
    assert np.array_equal(savgol_taps(5, 2, 1, 1.0), np.array([-2, -1, 0, 1, 2]) / 10)
    assert np.array_equal(savgol_taps(5, 2, 1, 0.5), np.array([-2, -1, 0, 1, 2]) / 5)  # per unit of delta
    # a cubic is differentiated exactly by an order-3 fit
    x = np.arange(25) * 0.04
    cubic = 1 + 2 * x - 3 * x**2 + 0.5 * x**3
    assert correlate_valid(cubic, savgol_taps(25, 3, 1, 0.04))[0, 0] == pytest.approx(2 - 6 * x[12] + 1.5 * x[12] ** 2)
    assert correlate_valid(cubic, savgol_taps(25, 3, 2, 0.04))[0, 0] == pytest.approx(-6 + 3 * x[12])


def test_savgol_taps_are_scipys_to_round_off_and_refuse_bad_windows():
    from scipy.signal import savgol_coeffs

    for deriv in (0, 1, 2, 3):
        ours, scipys = savgol_taps(25, 3, deriv, 0.04), savgol_coeffs(25, 3, deriv=deriv, delta=0.04, use="dot")
        np.testing.assert_allclose(ours, scipys, rtol=0, atol=1e-13 * np.abs(scipys).max())
    with pytest.raises(ValueError, match="odd"):
        savgol_taps(24, 3, 1, 0.04)
    with pytest.raises(ValueError, match="derivative"):
        savgol_taps(25, 3, 4, 0.04)


def test_correlation_sums_tap_by_tap_from_the_first():
    rng = np.random.default_rng(0)
    x, taps = rng.normal(size=40), rng.normal(size=(2, 7))
    expected = np.zeros((2, 34))
    for j in range(2):
        for i in range(34):
            total = taps[j, 0] * x[i]
            for k in range(1, 7):
                total = total + taps[j, k] * x[i + k]
            expected[j, i] = total
    assert np.array_equal(correlate_valid(x, taps), expected)
    assert correlate_valid(x[:5], taps).shape == (2, 0)


def test_ray_workers_get_the_pin_here_and_only_the_opt_out_and_threads_on_a_cluster(monkeypatch):
    from carl_lib.parallel import worker_environment

    cluster = worker_environment(local=False)
    assert cluster == {P.OPT_OUT: "pinned", **P.PINNED_THREADS}  # each node pins what its CPU runs
    assert worker_environment(local=True) == {**P.pinned_environment(), P.OPT_OUT: "pinned"}
    monkeypatch.setenv(P.OPT_OUT, "native")
    assert worker_environment(local=True) == {P.OPT_OUT: "native"}
