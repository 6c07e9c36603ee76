"""A controller whose worker process is killed (SIGKILL, as the kernel's OOM killer would) the first time it drives,
or every time with ``CARL_TEST_DIE_ALWAYS``: for the grid's retry of a dead local worker. ``CARL_TEST_DIE_MARKER``
names the file that remembers the first death; the grid's workers import this module as the method's."""

import dataclasses
import os
import signal
from pathlib import Path

from carl_lib.controllers import CONTROLLERS, follower_stopper, register


def _dies_once(nb, p, memory, dt):
    marker = Path(os.environ["CARL_TEST_DIE_MARKER"])
    if os.environ.get("CARL_TEST_DIE_ALWAYS") or not marker.exists():
        marker.touch()
        os.kill(os.getpid(), signal.SIGKILL)
    return follower_stopper(nb, p, memory, dt)


register("fs_dies_once", dataclasses.replace(CONTROLLERS["fs"], accel=_dies_once, label="FS that dies", module=""))
