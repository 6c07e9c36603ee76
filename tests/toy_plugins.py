"""Extensions of the suite as a user would write them, each one definition and one registration (the README's
"Extending the suite"; an RL method pair and the row merging them: three); ``tests/test_extending.py`` imports this
module and sees each of them work end to end. Worker processes import it by name, as they import any module that
registers something."""

from __future__ import annotations

import dataclasses
import json

import numpy as np

from carl_lib.controllers import ControllerSpec, register
from carl_lib.evaluation.methods import MergedRow, MethodSpec, register_merged_row
from carl_lib.evaluation.methods import register as register_method
from carl_lib.evaluation.metric_registry import Metric, register_metric
from carl_lib.i24.sources import I24FormatError, TrajectorySource, register_source, validate
from carl_lib.rl.settings import get_setting, register_setting

HOLD_MPS = 5.0


@dataclasses.dataclass(frozen=True)
class HoldParams:
    """The toy controller's parameter section: profiles set it under ``plugins.toy_hold``."""

    speed_mps: float = HOLD_MPS
    """The speed it holds."""


def hold_speed(nb, params, memory, dt):
    """An RV controller that drives at its speed (5 m/s unless the profile says otherwise), within one step."""
    return (params.speed_mps - nb.speed) / dt, memory


register("toy_hold", ControllerSpec(hold_speed, description="holds 5 m/s", label="Hold 5 m/s", parameters=HoldParams))


def top_speed(window) -> float:
    """A metric: the highest speed any vehicle reached in the metric window."""
    return float(window.speed.max())


register_metric(Metric("top_speed_mps", top_speed, "Top speed", "m/s", False, "Efficiency", latex_unit="m/s"))


def own_speed_reward(view, charged):
    """An RL setting's reward: the front RV's own speed, nothing else."""
    return view.v[:, -1:]


# Wu's agents and observation, the leader's budget, a reward of its own
toy_speed = dataclasses.replace(get_setting("wu"), name="toy_speed", reward=own_speed_reward, budget="timesteps_leader")
register_setting(toy_speed)


def ndjson_documents(path, span=None):
    """A trajectory source: one I-24 MOTION document per line, as a converter from another data set might write;
    ``span``: the bytes (start, end) of whole lines."""
    start, end = span or (0, None)
    with open(path, "rb") as f:
        f.seek(start)
        data = f.read() if end is None else f.read(end - start)
    for index, line in enumerate(data.splitlines()):
        doc = json.loads(line)
        reason = validate(doc)
        if reason:
            raise I24FormatError(reason, index, None)
        yield doc


def ndjson_split(path):
    """The newline that ends the line across the file's middle: the first span ends before it, the second starts
    after it."""
    size = path.stat().st_size
    with open(path, "rb") as f:
        f.seek(size // 2)
        f.readline()
        newline = f.tell() - 1
    return newline if 0 < newline < size - 1 else None


register_source(TrajectorySource("toy_ndjson", ndjson_documents, ndjson_split, "one document per line"))


def calm_driver(cfg, penetration, rng):
    """An RL method's driver factory: RVs that keep their speed (no acceleration), whatever the ring does."""
    from carl_lib.sim.ring import rv_count

    n_rv = rv_count(cfg.ring.n_vehicles, penetration)
    return lambda state: np.zeros(n_rv)


# two RL methods merged into one row, as the paper's "Ours" merges its safety and efficiency RVs
register_merged_row("toy_calm", MergedRow("Calm pair"))
for role, colour, style in (("safety", "#999999", ":"), ("efficiency", "#555555", "--")):
    register_method(
        f"toy_calm_{role}",
        MethodSpec(
            f"keeps its speed ({role} role)",
            driver=calm_driver,
            family="rl",
            label=f"Calm ({role})",
            merged_row="toy_calm",
            merged_role=role,
            colour=colour,
            line_style=style,
        ),
    )
