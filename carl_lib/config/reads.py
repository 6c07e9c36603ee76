"""What a consumer of a profile reads, declared once: a rollout, a policy's training. A rollout's resume identity and
a policy's training digest are taken over exactly the keys its declaration names, so a key it reads can never be
left out of them by a second, hand-kept list. Every section of a profile is either read or declared not read by
each consumer (``tests/test_config.py``): a new section is a decision, not a silent stale resume.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

from carl_lib.config.loader import Config
from carl_lib.config.sections import FREE_FLOW_HOLD_KEYS

ALL = "all"
"""Every key of the section (a key added to it later is read too: its rollouts are redone, never stale)."""


@dataclass(frozen=True)
class AllBut:
    """Every key of the section but these (which do not change the result)."""

    keys: tuple[str, ...]


@dataclass(frozen=True)
class Reads:
    """A consumer's declaration: per section, ``ALL``, :class:`AllBut` some keys, or a tuple of the only keys read;
    ``not_read``: the sections it never reads."""

    consumer: str
    sections: Mapping[str, str | AllBut | tuple[str, ...]]
    not_read: tuple[str, ...] = ()

    def of(self, identity: dict[str, Any]) -> dict[str, Any]:
        """The declared keys of a profile's identity (:meth:`Config.identity`), in the profile's order."""
        out = {}
        for section, values in identity.items():
            rule = self.sections.get(section)
            if rule is None:
                continue
            if rule == ALL or not isinstance(values, dict):
                out[section] = values
            elif isinstance(rule, AllBut):
                out[section] = {k: v for k, v in values.items() if k not in rule.keys}
            else:
                out[section] = {k: v for k, v in values.items() if k in rule}
        return out

    def undeclared(self) -> list[str]:
        """Sections of :class:`Config` this declaration neither reads nor names as not read, sections it names
        twice, and keys it names that do not exist: what a new or renamed key leaves to decide."""
        found = []
        sections = {f.name: f for f in fields(Config)}
        for name in sections:
            if (name in self.sections) == (name in self.not_read):
                found.append(f"{self.consumer}: section {name!r} must be read or not read, once")
        for name, rule in self.sections.items():
            if name not in sections:
                found.append(f"{self.consumer}: no section {name!r}")
                continue
            keys = rule.keys if isinstance(rule, AllBut) else () if rule == ALL else rule
            known = {f.name for f in fields(sections[name].default_factory)} if keys else set()
            found += [f"{self.consumer}: no key {name}.{k}" for k in keys if k not in known]
        return found


STAGE_ZONE_KEYS = ("zone_m", "max_rows", "speed_scale_mps")
"""The ``congestion`` keys of the classifier's observation (its zone layout), which a CARL leader reads."""

ROLLOUT_READS = Reads(
    "rollout",
    {
        "seed": ALL,
        "ring": ALL,
        "idm": ALL,
        "rv": ALL,
        "failsafe": ALL,
        "follower_stopper": ALL,
        "piws": ALL,
        "bcm": ALL,
        "lacc": ALL,
        "perturbation": AllBut(("bc_model_path", "data_ranges")),  # the model is an input file; ranges applied
        "rollout": AllBut(("workers", "n_seeds", "methods", "penetrations", "sumo_check_seeds")),
        "metrics": ALL,
        "congestion": STAGE_ZONE_KEYS,
        "rl": (
            "speed_norm_mps",
            "position_norm_m",
            "follower_speed_norm_mps",
            "wu_gap_norm_m",
            "evaluation_actions",
            *FREE_FLOW_HOLD_KEYS,
        ),  # the rest trains policies, whose files are inputs
        "authors": AllBut(("condition_seeds", "models_dir")),  # a count for notebook 07's table; files are inputs
        "plugins": ALL,  # a plugin controller's parameters
    },
    # where a rollout runs, and the stages before and beside it (Fig. 4's values reach its rollouts through the
    # ring and rollout sections)
    not_read=("engine", "attribution", "sweep", "i24", "histogram", "imitation", "events", "wu_ppo", "parity", "fig4"),
)
"""What a rollout reads besides its input files (:func:`carl_lib.evaluation.rollout.rollout_identity`)."""

TRAINING_READS = Reads(
    "training",
    {
        "ring": ALL,
        "idm": ALL,
        "rv": ALL,
        "failsafe": ALL,
        "rl": AllBut(
            (
                "workers",
                "policy_dir",
                "classifier_path",
                "evaluation_actions",
                *FREE_FLOW_HOLD_KEYS,  # a hold at test only
                "checkpoint_every",
                # budgets: a longer-trained policy serves a shorter budget; its record says how long it trained
                "timesteps_leader",
                "timesteps_follower",
                "timesteps_wu",
                "training_seeds",
                "validation_episodes",
            )
        ),
    },
    # wu_ppo (Wu's own PPO values, when Wu trains with them) and the classifier's zone layout (when a setting
    # observes stages) are read as the policy needs them: TRAINING_WU_PPO_READS, TRAINING_STAGE_READS
    not_read=(
        "seed",  # the training seeds are the runs' own
        "engine",
        "follower_stopper",
        "piws",
        "bcm",
        "lacc",
        "perturbation",
        "rollout",
        "metrics",
        "attribution",
        "sweep",
        "congestion",
        "i24",
        "histogram",
        "imitation",
        "events",
        "wu_ppo",
        "parity",
        "authors",
        "fig4",
        "plugins",
    ),
)
"""What every policy's training reads (:func:`carl_lib.rl.training.training_digest`)."""
TRAINING_WU_PPO_READS = Reads("training (Wu's own PPO values)", {"wu_ppo": ALL})
TRAINING_STAGE_READS = Reads("training (observed stages)", {"congestion": STAGE_ZONE_KEYS})
