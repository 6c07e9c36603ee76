"""The suite's Jupyter kernel: IPython with the numeric platform pinned before a cell can load NumPy.

``python -m carl_lib.kernel -f CONNECTION_FILE`` is what the ``python3`` kernel spec of the venv runs (``make
setup`` installs it with ``python -m carl_lib.kernel --install``), so a notebook that imports NumPy before
``carl_lib`` still runs on the pinned kernels (:mod:`carl_lib.numeric_platform`).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import carl_lib  # noqa: F401  (pins the numeric platform)

KERNEL_NAME = "python3"
DISPLAY_NAME = "Python 3 (carl)"


def install(prefix: str = sys.prefix) -> Path:
    """Install the kernel spec into ``prefix`` (the venv), running this module instead of ipykernel's launcher."""
    from ipykernel.kernelspec import install as install_spec

    folder = Path(install_spec(kernel_name=KERNEL_NAME, display_name=DISPLAY_NAME, prefix=prefix))
    spec_file = folder / "kernel.json"
    spec = json.loads(spec_file.read_text())
    spec["argv"] = [sys.executable, "-Xfrozen_modules=off", "-m", "carl_lib.kernel", "-f", "{connection_file}"]
    spec_file.write_text(json.dumps(spec, indent=1) + "\n")
    return folder


def main() -> None:
    if sys.argv[1:] == ["--install"]:
        print(f"kernel spec {KERNEL_NAME!r} installed in {install()}")
        return
    from ipykernel import kernelapp

    kernelapp.launch_new_instance()


if __name__ == "__main__":
    main()
