"""Trained policies: their names, their files, and loading one as a function from observations to actions.

Every policy is named after its role (``safety_leader``, ``efficiency_leader``, ``safety_follower_p20``, ...,
``wu_p05``, ...). Training (:mod:`carl_lib.rl.training`), the SUMO environments (:mod:`carl_lib.rl.envs`) and the
RL methods of the rollout engine (:mod:`carl_lib.rl.methods`) all load and name policies through this module.
"""

from __future__ import annotations

import shutil
from collections.abc import Callable
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from carl_lib.artifacts import PRETRAINED_DIR, pct, read_json, require, stable_provenance, write_json
from carl_lib.config import REPO_ROOT, Config, check_profile_name
from carl_lib.rl.policy_file import load_actor_critic
from carl_lib.sim.ring import rv_count

Policy = Callable[[np.ndarray], np.ndarray]
"""Observations (n, obs_dim) -> accelerations (n,): a frozen policy, e.g. the leader in front of followers."""


def frozen(model) -> Policy:
    """A trained SB3 model as a deterministic policy function (observations -> accelerations).

    The same numbers as ``model.predict(obs, deterministic=True)``, bit for bit (tested), without its per-call
    bookkeeping: switching every module to eval mode, building a distribution and calling modules cost about 5/6
    of a 380 us call, and a rollout makes one call per step and policy. For an MLP policy with a Gaussian head the
    layers are applied as the same torch operations in the same order; any other policy takes SB3's own path.
    """
    layers = _mlp_actor(model.policy)
    if layers is None:
        return lambda obs: model.predict(np.asarray(obs, dtype=np.float32), deterministic=True)[0].reshape(-1)
    import torch

    space = model.policy.action_space
    obs_shape, act_shape, low, high = model.policy.observation_space.shape, space.shape, space.low, space.high

    def act(obs: np.ndarray) -> np.ndarray:
        x = torch.as_tensor(np.asarray(obs, dtype=np.float32).reshape(-1, *obs_shape)).flatten(1)
        with torch.no_grad():
            for layer in layers:
                x = layer(x)
        return np.clip(x.numpy().reshape(-1, *act_shape), low, high).reshape(-1)

    return act


def _mlp_actor(policy) -> list | None:
    """The actor of an SB3 MLP policy as torch functions, input to the Gaussian's mean (its mode); None when the
    policy is of another kind (not an actor-critic, image or non-Box spaces, layers other than Linear/Tanh/ReLU,
    a squashed or other head)."""
    import torch
    from gymnasium import spaces
    from stable_baselines3.common.distributions import DiagGaussianDistribution
    from stable_baselines3.common.policies import ActorCriticPolicy
    from stable_baselines3.common.preprocessing import is_image_space
    from stable_baselines3.common.torch_layers import FlattenExtractor

    fits = (
        isinstance(policy, ActorCriticPolicy)
        and isinstance(policy.action_dist, DiagGaussianDistribution)
        and isinstance(policy.observation_space, spaces.Box)
        and not is_image_space(policy.observation_space)  # SB3 scales images; this path does not
        and isinstance(policy.action_space, spaces.Box)
        and isinstance(policy.pi_features_extractor, FlattenExtractor)
        and not policy.squash_output
    )
    if not fits:
        return None
    policy.set_training_mode(False)
    layers = []
    for module in [*policy.mlp_extractor.policy_net, policy.action_net]:
        if isinstance(module, torch.nn.Linear):
            layers.append(lambda x, w=module.weight, b=module.bias: torch.nn.functional.linear(x, w, b))
        elif isinstance(module, (torch.nn.Tanh, torch.nn.ReLU)):
            layers.append(torch.tanh if isinstance(module, torch.nn.Tanh) else torch.relu)
        else:
            return None
    return layers


def load_policy(path: Path, action_bound: float, obs_dim: int | None = None) -> Policy:
    """A saved SB3 policy (zip) as a deterministic policy function, read as data
    (:func:`carl_lib.rl.policy_file.load_actor_critic`); ``action_bound``: the profile's RV acceleration bound,
    for a file that does not record the one it trained with; ``obs_dim``: the observation size it will be given,
    which its first layer must take (None: any)."""
    found = require(Path(path), "notebook 06 (the RV training), or python -m carl_lib train,")
    policy = load_actor_critic(found, action_bound, obs_dim)
    return frozen(SimpleNamespace(policy=policy, predict=policy.predict))


def wu_name(penetration: float) -> str:
    return f"wu_{pct(penetration)}"


def leader_name(kind: str) -> str:
    return f"{kind}_leader"


def follower_name(kind: str, penetration: float) -> str:
    return f"{kind}_follower_{pct(penetration)}"


def policy_files(cfg: Config, method_kind: str, penetration: float) -> dict[str, Path]:
    """The files of the CARL policies of ``method_kind`` ("wu", "safety" or "efficiency") at ``penetration``, by
    role, from where the profile points (``rl.policy_dir``, ``rl.classifier_path``; empty: the pretrained ones)."""
    policy_dir = REPO_ROOT / (cfg.rl.policy_dir or PRETRAINED_DIR)  # relative paths: the repository's
    if method_kind == "wu":
        return {"policy": shipped(policy_dir, f"{wu_name(penetration)}.zip")}
    files = {
        "classifier": REPO_ROOT / (cfg.rl.classifier_path or PRETRAINED_DIR / "classifier.npz"),
        "leader": shipped(policy_dir, f"{leader_name(method_kind)}.zip"),
    }
    if rv_count(cfg.ring.n_vehicles, penetration) > 1:
        files["followers"] = shipped(policy_dir, f"{follower_name(method_kind, penetration)}.zip")
        if files["followers"].parent != files["leader"].parent:  # followers drive only behind their own leader
            if files["followers"].parent == policy_dir:
                raise FileNotFoundError(
                    f"{files['followers']} has no leader of its own in {policy_dir} (followers drive only behind "
                    f"the leader they trained with): add {files['leader'].name} there"
                )
            files["leader"] = files["followers"].parent / files["leader"].name
    return files


def shipped(policy_dir: Path, file_name: str) -> Path:
    """``policy_dir / file_name``; in a profile's own pretrained folder (``carl_lib/pretrained/<profile>``), which
    holds only the policies trained with that profile's values, a file it lacks is the paper profile's."""
    path = Path(policy_dir) / file_name
    if not path.is_file() and Path(policy_dir).parent == PRETRAINED_DIR:
        return PRETRAINED_DIR / file_name
    return path


def all_policy_names() -> list[str]:
    """The twelve policies of the paper, by name (:func:`carl_lib.rl.training.paper_policies` holds the same as
    specs; training imports this module, so the names are spelled here from the same naming functions)."""
    names = [wu_name(p) for p in (0.05, 0.2, 0.4, 0.6)] + [leader_name(k) for k in ("safety", "efficiency")]
    return names + [follower_name(k, p) for k in ("safety", "efficiency") for p in (0.2, 0.4, 0.6)]


def publish_pretrained(
    names: list[str], policy_dir: Path, classifier_path: Path, records: dict, profile: str, out: Path = PRETRAINED_DIR
) -> Path:
    """Copy trained policies and the classifier to ``out`` (``carl_lib/pretrained``) with ``provenance.json``, so
    that notebook 07 runs without retraining; returns the provenance file. Nothing in it changes from one run of
    the same profile to the next (no wall times, no commit), so a rerun leaves the checkout clean."""
    out.mkdir(parents=True, exist_ok=True)
    for name in names:
        shutil.copy(Path(policy_dir) / f"{name}.zip", out / f"{name}.zip")
    shutil.copy(classifier_path, out / "classifier.npz")
    stable = {name: {k: v for k, v in r.items() if k not in VOLATILE_RECORD_KEYS} for name, r in records.items()}
    provenance_file = write_json(
        out / "provenance.json", {"profile": profile, "policies": stable, **stable_provenance()}
    )
    record_published(profile, [out / f"{name}.zip" for name in names] + [out / "classifier.npz", provenance_file])
    return provenance_file


def record_published(profile: str, files: list[Path]) -> None:
    """Record on this machine (``artifacts/<profile>/published.json``) the digest of each file a run published
    under ``carl_lib/pretrained``: the shipped-file check (:func:`carl_lib.artifacts.check_shipped`) accepts them
    as made here."""
    from carl_lib.artifacts import PUBLISHED_RECORD, artifacts_root, file_digest

    record = artifacts_root() / check_profile_name(profile) / PUBLISHED_RECORD
    known = read_json(record) if record.is_file() else {}
    for f in files:
        resolved = Path(f).resolve()
        if resolved.is_relative_to(REPO_ROOT.resolve()):
            known[resolved.relative_to(REPO_ROOT.resolve()).as_posix()] = file_digest(resolved)
    record.parent.mkdir(parents=True, exist_ok=True)
    write_json(record, dict(sorted(known.items())))


VOLATILE_RECORD_KEYS = ("wall_s", "loaded", "restarted_after", "curve")
"""Training record fields that differ between runs that train the same policy."""

SUMMARY_RECORD_KEYS = (
    "timesteps",
    "wall_s",
    "backend",
    "loaded",
    "setting",
    "penetration",
    "leader",
    "seed",
    "selection",
)
"""What notebook 06 keeps of each training record (``selection`` only after a sweep); all but the volatile keys
go into the shipped provenance."""
