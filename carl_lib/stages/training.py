"""What notebook 06 and the results after it read of a profile's training: its policies and classifier (notebook
06's and 05's last complete runs, else those shipped in ``carl_lib/pretrained``), and the training parity run that
notebook 06 makes beside the authors' policies (:mod:`carl_lib.rl.parity`).
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import TYPE_CHECKING

from carl_lib import products
from carl_lib.artifacts import PRETRAINED_DIR
from carl_lib.config import REPO_ROOT, Config
from carl_lib.evaluation import grid
from carl_lib.rl.parity import AUTHORS_OF, PARITY_POLICIES, parity_budgets, parity_table, train_parity
from carl_lib.rl.policies import all_policy_names, follower_name, leader_name, shipped
from carl_lib.stages.stage import Stage

if TYPE_CHECKING:
    import pandas as pd


def with_trained_policies(cfg: Config, profile: str) -> tuple[Config, dict]:
    """``cfg`` pointing at notebook 06's policies and notebook 05's classifier of ``profile`` when they exist,
    else at the pretrained ones shipped in ``carl_lib/pretrained``; a profile that names its own
    (``rl.policy_dir``, ``rl.classifier_path``) keeps them."""
    if cfg.rl.policy_dir:
        given = (REPO_ROOT / cfg.rl.policy_dir).resolve()  # relative: to the repository, wherever a run starts
        if not given.is_dir():
            raise FileNotFoundError(f"rl.policy_dir {given} is not a folder: point it at a folder of policy zips")
        beside = given / "classifier.npz"  # the classifier the policies trained with, when it travels with them
        classifier = REPO_ROOT / (
            cfg.rl.classifier_path or (beside if beside.is_file() else PRETRAINED_DIR / "classifier.npz")
        )
        if not cfg.rl.classifier_path and not beside.is_file():
            warnings.warn(
                f"rl.policy_dir {given} holds no classifier.npz and the profile names no rl.classifier_path: the "
                "CARL leaders there observe the pretrained classifier",
                stacklevel=2,
            )
        note = {"policies": str(given), "classifier": str(classifier), "pretrained": False}
        note["paper_profile_policies"] = []
        return cfg.replace(rl={"policy_dir": str(given), "classifier_path": str(classifier)}), note
    policies = products.complete(profile, "policies")  # only notebook 06's last complete run
    borrowed: list[str] = []
    if policies is not None and any(policies.glob("*.zip")):
        # the classifier the policies trained with: notebook 05's, which notebook 06 required
        use_policies, use_classifier = policies, products.require(profile, "classifier")
    else:
        own = products.pretrained_dir(profile)  # where notebook 06 of the profile ships them
        use_policies = own if own is not None and any(own.glob("*.zip")) else trained_alike(cfg, profile)
        if use_policies is None:  # none until it trains them: its own folders, where notebooks 06 and 05 put them
            reason = untrained_reason(cfg, profile)
            warnings.warn(reason, stacklevel=2)
            # its own policies' folder; the shipped classifier, which a training run of it (python -m carl_lib train)
            # observes as before: notebook 06 trains with notebook 05's, and the classifier is no policy
            use_policies, use_classifier = products.path(profile, "policies"), PRETRAINED_DIR / "classifier.npz"
            note = {"policies": str(use_policies), "classifier": str(use_classifier), "pretrained": False}
            note |= {"paper_profile_policies": [], "untrained": reason}
            return cfg.replace(rl={"policy_dir": str(use_policies), "classifier_path": str(use_classifier)}), note
        use_classifier = shipped(use_policies, "classifier.npz")
        borrowed = [n for n in all_policy_names() if shipped(use_policies, f"{n}.zip").parent != use_policies]
        # a leader of its own still gives way to the paper's above 5 % when the followers are the paper's
        borrowed += [
            f"{leader_name(kind)} (above 5 %, with the paper's followers)"
            for kind in ("safety", "efficiency")
            if leader_name(kind) not in borrowed and any(follower_name(kind, p) in borrowed for p in (0.2, 0.4, 0.6))
        ]
    note = {
        "policies": str(use_policies),
        "classifier": str(use_classifier),
        "pretrained": use_policies.parent == PRETRAINED_DIR or use_policies == PRETRAINED_DIR,
        "paper_profile_policies": borrowed,  # shipped for this profile by the paper profile's training
    }
    return cfg.replace(rl={"policy_dir": str(use_policies), "classifier_path": str(use_classifier)}), note


def training_values(cfg: Config) -> dict:
    """Every value a policy's training reads (:func:`carl_lib.rl.training.training_digest`), by dotted key."""
    from carl_lib.config import TRAINING_READS, TRAINING_STAGE_READS, TRAINING_WU_PPO_READS

    plain = cfg.identity()
    values = TRAINING_READS.of(plain) | TRAINING_STAGE_READS.of(plain)
    if cfg.wu_ppo.own_values:
        values |= TRAINING_WU_PPO_READS.of(plain)

    def flat(tree: dict, prefix: str = ""):
        for key, value in tree.items():
            yield from flat(value, f"{prefix}{key}.") if isinstance(value, dict) else [(f"{prefix}{key}", value)]

    return dict(flat(values))


def _shipped_sets():
    """(profile, folder, its config, its classifier) of every shipped set of policies."""
    from carl_lib.config import load_profile
    from carl_lib.congestion.classifier import StageClassifier

    for name in products.SHIPS_POLICIES:
        folder = products.pretrained_dir(name)
        if folder is not None and any(folder.glob("*.zip")):
            yield name, folder, load_profile(name), StageClassifier.load(shipped(folder, "classifier.npz"))


def trained_alike(cfg: Config, profile: str) -> Path | None:
    """The shipped policies that trained exactly as ``profile`` would train them (every policy's training digest
    the same: a profile derived from ``original`` that changes evaluation keys only gets ``original``'s); None
    where none did: policies trained otherwise are never used in its name."""
    from carl_lib.rl.training import paper_policies, training_digest

    for _, folder, theirs, classifier in _shipped_sets():
        if all(training_digest(cfg, s, classifier) == training_digest(theirs, s, classifier) for s in paper_policies()):
            return folder
    return None


def untrained_reason(cfg: Config, profile: str) -> str:
    """Why ``profile`` has no policies: the training values it changes against the closest shipped set."""
    mine, closest = training_values(cfg), None
    for name, _, theirs, _ in _shipped_sets():
        other = training_values(theirs)
        differ = sorted(k for k in mine.keys() | other.keys() if mine.get(k) != other.get(k))
        if closest is None or len(differ) < len(closest[1]):
            closest = (name, differ)
    shown = f" (it trains with other {', '.join(closest[1][:6])} than {closest[0]})" if closest else ""
    return (
        f"profile {profile} has no trained policies of its own{shown}: its CARL and Wu methods need notebook 06 "
        f"(make reproduce PROFILE={profile} ONLY=06), or a set named on purpose (rl.policy_dir)"
    )


def parity_runs(cfg: Config, profile: str) -> dict[str, tuple[int, Path]]:
    """The parity policies' runs, by name, (timesteps, folder): notebook 06 trains its policies of the same names
    and these in one run each (:func:`~carl_lib.rl.training.train_all`'s ``elsewhere``), and :func:`run_parity`
    then loads them."""
    budgets, folder = parity_budgets(cfg), products.path(profile, "parity_policies")
    return {s.name: (budgets[s.setting], folder) for s in PARITY_POLICIES}


def run_parity(cfg: Config, profile: str, classifier_path: str, workers: int = 2) -> tuple[dict, pd.DataFrame]:
    """Train (or load) the parity policies of ``profile``, run ``parity.n_seeds`` Table II rollouts of ours and the
    authors' at 5 % on the profile's rollout backend (``cfg`` as evaluated: perturbations, BC model), and write
    ``parity.{csv,md}`` to the training notebook's folders. Returns the training records and the parity table."""
    policy_dir = products.path(profile, "parity_policies")
    from carl_lib.reporting import tables  # pandas: loaded by the parity run, not by every profile's reader

    records = train_parity(cfg, policy_dir, classifier_path, workers=workers, seed=cfg.seed)
    eval_cfg = cfg.replace(rl={"policy_dir": str(policy_dir), "classifier_path": str(classifier_path)})
    tasks = grid.grid_tasks([*AUTHORS_OF, *AUTHORS_OF.values()], [0.05], range(cfg.parity.n_seeds))
    out = products.path(profile, "parity_rollouts")
    grid.run_grid(eval_cfg, tasks, out, workers=workers, progress=False)
    table = parity_table(tables.aggregate(grid.load_metrics(tasks, out)))
    for folder in products.figure_dirs(profile, products.TRAINING):
        tables.write_frame(table.round(4), folder, "parity")
    return records, table


STAGE = Stage(
    products.TRAINING,
    products=("policies", "parity_policies", "parity_rollouts"),
    requires=("classifier",),
    optional=("bc_model", "perturbation_model"),  # the parity rollouts run the profile as it is evaluated
)
"""Notebook 06: the twelve policies on notebook 05's classifier, and the training parity beside the authors'."""
