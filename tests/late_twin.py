"""A twin whose compiled kernel switches the RVs' controller on one step late (SUMO's ring on time), for the
standing check's test; like ``broken_twin``, it registers a controller so that the grid's workers import it."""

import dataclasses

from carl_lib.controllers import CONTROLLERS, register
from carl_lib.evaluation import rollout

_honest_kernel_loop = rollout.kernel_loop


def _late_kernel_loop(twin, controller, noise_block, steps, out, *drivers):
    twin.ring = dataclasses.replace(twin.ring, warmup_steps=twin.ring.warmup_steps + 1)
    _honest_kernel_loop(twin, controller, noise_block, steps, out, *drivers)


rollout.kernel_loop = _late_kernel_loop

register("fs_one_step_late", dataclasses.replace(CONTROLLERS["fs"], label="FS one step late", module=""))


def mend() -> None:
    """Give this process its honest kernel back."""
    rollout.kernel_loop = _honest_kernel_loop
