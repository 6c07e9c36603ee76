"""Training parity with the original authors: our Wu and efficiency leader at 5 %, trained as the originals were
(the ``original`` profile: their rewards, learning-rate and entropy schedules, Wu's own PPO values and ring lengths,
the budgets of their evaluated checkpoints), set beside the authors' own policies on Table II's metrics.

The goal (the models issue): ours at least 90 % as good as theirs on TTC, fuel economy and throughput, and DRAC at
most 1.1 times theirs.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from carl_lib.config import Config
from carl_lib.evaluation.methods import METHODS, LiveMapping, authors_row, own_methods
from carl_lib.evaluation.metric_registry import table_metrics
from carl_lib.rl.policies import follower_name, leader_name, wu_name
from carl_lib.rl.training import PolicySpec, train_all

if TYPE_CHECKING:  # pandas loads with the tables, not with every command that registers the RL methods
    import pandas as pd

PARITY_POLICIES = (PolicySpec("wu_p05", "wu", 0.05), PolicySpec("efficiency_leader", "efficiency", 0.05))
"""Ours, each beside the authors' policy of the same role."""


def _all_authors_of() -> dict[str, str]:
    pairs = {ours: authors_row(ours) for ours in own_methods()}
    return {ours: theirs for ours, theirs in pairs.items() if theirs is not None}


ALL_AUTHORS_OF = LiveMapping(_all_authors_of)
"""Our method -> the same method with the authors' policies (every RL method registered with ``authors_of``): at
5, 20, 40 and 60 % they drive all twelve policies (Wu's four, each leader, and the leader with its followers
above 5 %)."""
AUTHORS_OF = LiveMapping(
    lambda: {
        ours: theirs
        for ours, theirs in _all_authors_of().items()
        if METHODS[ours].setting in {spec.setting for spec in PARITY_POLICIES}
    }
)
"""Of :data:`ALL_AUTHORS_OF`, the two notebook 06 trains at 5 % as the originals were (:data:`PARITY_POLICIES`)."""
GOAL_HIGHER, GOAL_LOWER = 0.9, 1.1
"""Ours / theirs at least 0.9 where higher is better; at most 1.1 on DRAC."""


def parity_budgets(cfg: Config) -> dict[str, int]:
    """Training timesteps of :data:`PARITY_POLICIES` by setting: the authors' (``parity``)."""
    return {"wu": cfg.parity.timesteps_wu, "efficiency": cfg.parity.timesteps_efficiency_leader}


def train_parity(cfg: Config, out: Path, classifier_path: str, workers: int = 2, seed: int = 0) -> dict[str, dict]:
    """Train (or load) :data:`PARITY_POLICIES` into ``out`` with the budgets of ``parity`` (the authors')."""
    budgets = parity_budgets(cfg)
    return train_all(
        cfg, list(PARITY_POLICIES), out, budgets, seed=seed, classifier_path=classifier_path, workers=workers
    )


def parity_table(table: pd.DataFrame, penetration: float = 0.05, pairs: dict[str, str] = AUTHORS_OF) -> pd.DataFrame:
    """Ours beside the authors' policy per metric at ``penetration``, from a Table II frame (:mod:`tables`) that
    holds both: the ratio ours / theirs and whether it meets the goal; ``pairs``: our method -> theirs."""
    import pandas as pd

    t = table.set_index(["method", "penetration"])
    rows = []
    for ours, theirs in pairs.items():
        if (ours, penetration) not in t.index or (theirs, penetration) not in t.index:
            continue
        for metric, higher in ((m.name, m.higher_is_better) for m in table_metrics()):
            a, b = (
                float(t.loc[(ours, penetration), f"{metric}_mean"]),
                float(t.loc[(theirs, penetration), f"{metric}_mean"]),
            )
            ratio = a / b if b else float("nan")
            meets = ratio >= GOAL_HIGHER if higher else ratio <= GOAL_LOWER
            rows.append(
                {"method": ours, "metric": metric, "ours": a, "authors": b, "ratio": ratio, "meets_goal": bool(meets)}
            )
    return pd.DataFrame(rows)


def policy_parity(table: pd.DataFrame, flags: dict | None = None) -> pd.DataFrame:
    """:func:`parity_table` of every method of :data:`ALL_AUTHORS_OF` at every penetration the Table II frame
    holds, with the penetration, the policies that drove each row (our names) and whose RVs drove implausibly
    (``flags`` of :func:`~carl_lib.evaluation.driving_checks.driving_flags`, keyed by method and penetration):
    "ours", "authors", "both" or "". A ratio against a ring held still says nothing about the policy."""
    import pandas as pd

    flags = flags or {}
    frames = []
    for p in sorted(table.penetration.unique()):
        frame = parity_table(table, p, ALL_AUTHORS_OF)
        if not frame.empty:
            frame.insert(1, "penetration", p)
            frame.insert(2, "policies", [policies_of(m, p) for m in frame.method])
            frame["implausible"] = [_implausible(flags, m, p) for m in frame.method]
            frames.append(frame)
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()


def _implausible(flags: dict, method: str, penetration: float) -> str:
    ours, theirs = bool(flags.get((method, penetration))), bool(flags.get((ALL_AUTHORS_OF[method], penetration)))
    return {(True, True): "both", (True, False): "ours", (False, True): "authors"}.get((ours, theirs), "")


def policies_of(method: str, penetration: float) -> str:
    """Our policies that drive ``method`` at ``penetration`` (the leader alone at 5 %, with its followers above)."""
    kind = METHODS[method].setting
    if kind == "wu":
        return wu_name(penetration)
    if penetration <= 0.05:
        return leader_name(kind)
    return f"{leader_name(kind)} + {follower_name(kind, penetration)}"
