"""One numeric platform for every process of the suite, whatever CPU it runs on.

OpenBLAS, MKL, oneDNN, ATen (torch), NumPy and Arrow each pick their kernels for the CPU at hand (AVX-512 or
AVX2, Intel or AMD), and kernels of different widths round differently: the same profile gave other bytes on
another x86-64 machine. So before NumPy or torch loads, :func:`pin` fixes every such choice to the x86-64-v3
level (AVX2 and FMA), which every x86-64 CPU of the last decade runs (MKL, which picks by the CPU's vendor too, to
its branch that Intel and AMD CPUs run alike), and one thread per numeric library (the suite
runs in parallel by processes; reductions split over threads round by the thread count). It overrides what the
environment says. ``CARL_NUMERIC_PLATFORM=native`` opts out, for native speed without byte reproducibility.

A CPU that cannot run the pinned level (arm64, an x86-64 without AVX2) keeps its own kernels; its products are
then compared by number, not by byte (:mod:`carl_lib.verify`). :func:`describe` says which platform a process is
on, as manifests and provenance record it.

This module imports nothing heavy: ``carl_lib/__init__`` calls :func:`pin` before anything loads NumPy.
"""

from __future__ import annotations

import os
import platform
import sys
import warnings

OPT_OUT = "CARL_NUMERIC_PLATFORM"
"""Set to ``native`` to keep the kernels the CPU and environment choose (results then differ between CPUs)."""
LEVEL = "x86-64-v3"
"""The pinned instruction level: AVX2, FMA, BMI1/2, F16C, LZCNT, MOVBE."""
LEVEL_FLAGS = ("avx", "avx2", "fma", "bmi1", "bmi2", "f16c", "abm", "movbe")
"""The /proc/cpuinfo flags a CPU needs for the pinned level (``abm`` is LZCNT)."""
PINNED_KERNELS = {
    "OPENBLAS_CORETYPE": "Haswell",  # NumPy's and SciPy's OpenBLAS
    # torch's MKL (its SGEMM): conditional numerical reproducibility on the one branch MKL runs alike on Intel and
    # AMD; the AVX2 branch holds on Intel only, and on an AMD CPU MKL silently takes its own (AUTO) instead
    "MKL_CBWR": "COMPATIBLE,STRICT",
    "ATEN_CPU_CAPABILITY": "avx2",  # torch's own vectorised kernels
    "ONEDNN_MAX_CPU_ISA": "AVX2",  # torch's oneDNN
    "NPY_ENABLE_CPU_FEATURES": "X86_V3",  # NumPy's dispatched loops (transcendentals, sorts) at the v3 level
    "ARROW_USER_SIMD_LEVEL": "AVX2",  # pyarrow's compute kernels
    # numba's compiled kernels: code for no particular CPU (no FMA to contract into, whatever LLVM would do) and
    # without Intel's SVML; its cache is keyed on the CPU name, so a cache made for another never loads
    "NUMBA_CPU_NAME": "generic",
    "NUMBA_DISABLE_INTEL_SVML": "1",
}
"""Environment that selects the pinned kernels; each library reads it when it loads."""
PINNED_THREADS = {name: "1" for name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}
"""One thread per numeric library."""
CONFLICTING = ("NPY_DISABLE_CPU_FEATURES",)
"""Variables that contradict the pin (NumPy refuses to load with both lists set): removed where it pins."""
HEAVY_MODULES = ("numpy", "torch", "scipy", "pyarrow", "numba")
"""Libraries that read the pin when they load: loaded before :func:`pin`, they keep their own choice."""


def cpu_flags() -> set[str] | None:
    """The CPU's feature flags from /proc/cpuinfo (Linux), or None where they cannot be read."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("flags"):
                    return set(line.split(":", 1)[1].split())
    except OSError:
        return None
    return None


def can_pin() -> bool:
    """Whether this CPU runs the pinned level: an x86-64 whose flags include every one of :data:`LEVEL_FLAGS`."""
    if platform.machine().lower() not in ("x86_64", "amd64"):
        return False
    flags = cpu_flags()
    return flags is not None and all(flag in flags for flag in LEVEL_FLAGS)


def wanted() -> bool:
    """Pinned unless ``CARL_NUMERIC_PLATFORM=native``; any other value is an error, not a silent default."""
    value = os.environ.get(OPT_OUT, "pinned")
    if value not in ("pinned", "native"):
        raise ValueError(f"{OPT_OUT}={value!r}: use 'pinned' (the default) or 'native'")
    return value == "pinned"


def pinned_environment() -> dict[str, str]:
    """What :func:`pin` writes into ``os.environ`` on this machine (nothing where it cannot or should not pin)."""
    if not wanted() or not can_pin():
        return {}
    return {**PINNED_KERNELS, **PINNED_THREADS}


_loaded_early = False
"""Whether a numeric library had loaded its own kernels before :func:`pin` ran in this process."""


def pin() -> None:
    """Set the pinned environment for this process and every process it starts (notebook kernels, workers).

    Called on ``import carl_lib``. If NumPy or torch loaded other kernels before it, this process keeps them and
    says so (a warning; :func:`describe` reports it native), and so do the processes it starts: they get
    ``CARL_NUMERIC_PLATFORM=native``, so that a worker's rollouts are this process's.
    """
    global _loaded_early
    environment = pinned_environment()
    if not environment:
        return
    saved = {name: os.environ.get(name) for name in (*environment, *CONFLICTING)}
    os.environ.update(environment)
    for name in CONFLICTING:
        os.environ.pop(name, None)
    early = [name for name in HEAVY_MODULES if name in sys.modules]
    if early and not _loaded_as_pinned():
        for name, value in saved.items():  # as it was: what this process runs, its children run
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value
        os.environ[OPT_OUT] = "native"
        _loaded_early = True
        warnings.warn(
            f"{', '.join(early)} loaded before carl_lib with other kernels: this process and those it starts run "
            "native kernels, whose results may differ from the manifests' bytes. Import carl_lib first (or use the "
            "'Python 3 (carl)' kernel, which pins them), or restart.",
            RuntimeWarning,
            stacklevel=3,
        )
        return
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)


def _loaded_as_pinned() -> bool:
    """Whether the libraries already loaded run the pinned kernels (e.g. the kernel spec pinned them)."""
    return all(os.environ.get(k) == v for k, v in PINNED_KERNELS.items()) and describe()["pinned"]


def _numpy_features() -> list[str] | None:
    if "numpy" not in sys.modules:
        return None
    from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__

    return [name for name in __cpu_dispatch__ if __cpu_features__.get(name)]


def _openblas_cores() -> list[str] | None:
    if "numpy" not in sys.modules:
        return None
    try:
        from threadpoolctl import threadpool_info
    except ImportError:
        return None
    return sorted({info.get("architecture", "?") for info in threadpool_info() if info["internal_api"] == "openblas"})


def _numba_cpu() -> str | None:
    """The CPU numba compiles for and whether it may call SVML, as loaded (None: numba not loaded)."""
    if "numba" not in sys.modules:
        return None
    from numba.core import config

    return f"{config.CPU_NAME or 'host'}/{'svml' if config.USING_SVML else 'no-svml'}"


def describe() -> dict:
    """The numeric platform of this process, as a manifest records it.

    ``id`` is what two runs must share for their bytes to be comparable: ``x86_64/x86-64-v3/glibc2.36`` when
    pinned (the machine, the level, the C library whose libm SUMO and NumPy's scalar loops call), else the machine,
    ``native`` and the C library. The kernels actually loaded (NumPy's dispatch, OpenBLAS's core, torch's
    capability) are read back where those libraries are loaded, so a pin that did not take shows.
    """
    machine = platform.machine().lower().replace("amd64", "x86_64")
    libc = "".join(platform.libc_ver()) or "no-libc"  # SUMO and NumPy's scalar fallbacks use the system's libm
    environment = pinned_environment()
    pinned = bool(environment) and all(os.environ.get(k) == v for k, v in environment.items())
    numpy_features = _numpy_features()
    openblas = _openblas_cores()
    torch_capability = sys.modules["torch"].backends.cpu.get_cpu_capability() if "torch" in sys.modules else None
    numba_cpu = _numba_cpu()
    if pinned:
        pinned = (
            (numpy_features is None or numpy_features == ["X86_V3"])
            and (openblas is None or openblas == ["Haswell"])
            and (torch_capability is None or torch_capability == "AVX2")
            and (numba_cpu is None or numba_cpu == "generic/no-svml")
        )
    if pinned:
        return {
            "id": f"{machine}/{LEVEL}/{libc}",
            "pinned": True,
            "kernels": dict(sorted({**PINNED_KERNELS, **PINNED_THREADS}.items())),
        }
    return {
        "id": f"{machine}/native/{libc}",
        "pinned": False,
        "why": _why_native(),
        "numpy_features": numpy_features,
        "openblas_cores": openblas,
        "torch_cpu_capability": torch_capability,
        "numba_cpu": numba_cpu,
    }


def _why_native() -> str:
    if _loaded_early:
        return "a numeric library was loaded before carl_lib pinned its kernels"
    if not wanted():
        return f"{OPT_OUT}=native"
    if not can_pin():
        return f"this CPU ({platform.machine()}) does not run {LEVEL}"
    return "a numeric library was loaded before carl_lib pinned its kernels"
