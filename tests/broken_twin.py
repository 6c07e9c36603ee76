"""A twin broken on purpose, for the standing check's test: importing this module makes every twin ring's fuel rate
1 % higher than SUMO's HBEFA3 (dynamics untouched), on the NumPy loop and on the compiled kernel alike, and
registers a controller so that the grid's worker processes import it too (they import every module that registered
a method they run)."""

import dataclasses

from carl_lib.controllers import CONTROLLERS, register
from carl_lib.evaluation import rollout
from carl_lib.sim import twin_ring

_honest_fuel = twin_ring.TwinRing._fuel
_honest_kernel_loop = rollout.kernel_loop


def _drifting_fuel(self, speed, accel):
    return _honest_fuel(self, speed, accel) * 1.01


def _drifting_kernel_loop(twin, controller, noise_block, steps, out, *drivers):
    _honest_kernel_loop(twin, controller, noise_block, steps, out, *drivers)
    out.rec["fuel_mg_per_s"] *= 1.01


twin_ring.TwinRing._fuel = _drifting_fuel
rollout.kernel_loop = _drifting_kernel_loop

register("fs_on_a_broken_twin", dataclasses.replace(CONTROLLERS["fs"], label="FS on a broken twin", module=""))


def mend() -> None:
    """Give this process its honest twin back."""
    twin_ring.TwinRing._fuel = _honest_fuel
    rollout.kernel_loop = _honest_kernel_loop
