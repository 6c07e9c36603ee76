"""PPO training of the RL robot vehicles with stable-baselines3 (Table I's hyperparameters), on the twin VecEnv or
SUMO rings in subprocesses (``rl.backend``).

Every policy is named after its role (:mod:`carl_lib.rl.policies`). Training writes TensorBoard logs and checkpoints
under ``<out>/<name>/``; a run that was interrupted starts over (its checkpoints are snapshots to look at, never
resumed, so that it ends in the bytes of an uninterrupted run); the finished policy is ``<out>/<name>.zip``. A
policy trained to the budget (behind the same leader) is loaded. A policy saved on the way of a longer run (a
snapshot) has its record, curve and ``run.json`` in its folder; its logs and checkpoints are the longer run's.
"""

from __future__ import annotations

import json
import re
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from carl_lib.artifacts import read_json
from carl_lib.config import TRAINING_READS, TRAINING_STAGE_READS, TRAINING_WU_PPO_READS, Config
from carl_lib.rl.policies import follower_name, leader_name, load_policy, wu_name
from carl_lib.rl.settings import SETTINGS, get_setting
from carl_lib.rl.settings import registering_modules as setting_modules


@dataclass(frozen=True)
class PolicySpec:
    """One policy to train: its name, setting, penetration and, for followers, its leader."""

    name: str
    setting: str
    penetration: float
    leader: str | None = None

    @property
    def family(self) -> str:
        return get_setting(self.setting).family


def paper_policies(penetrations=(0.05, 0.2, 0.4, 0.6)) -> list[PolicySpec]:
    """The paper's policies: Wu at each penetration, both leaders, followers behind each leader above 5 %."""
    specs = [PolicySpec(wu_name(p), "wu", p) for p in penetrations]
    specs += [PolicySpec(leader_name(kind), kind, 0.05) for kind in ("safety", "efficiency")]
    specs += [
        PolicySpec(follower_name(kind, p), "follower", p, leader_name(kind))
        for kind in ("safety", "efficiency")
        for p in penetrations
        if p > 0.05
    ]
    return specs


def budgets(cfg: Config) -> dict[str, int]:
    """Training timesteps of each registered setting, from the ``rl`` key it names (``rl.timesteps_leader``,
    ``_follower``, ``_wu``)."""
    return {name: getattr(cfg.rl, s.budget) for name, s in SETTINGS.items()}


def schedule_value(knots, timestep: int, key: str) -> float:
    """A (timestep, value) schedule at ``timestep``: linear between its knots, held before the first and after
    the last; ``key`` names it in the error."""
    array = np.asarray(knots, dtype=float)
    if array.ndim != 2 or array.shape[1] != 2 or (np.diff(array[:, 0]) <= 0).any():
        raise ValueError(f"{key} must be [[timestep, value], ...] with rising timesteps, got {knots!r}")
    return float(np.interp(timestep, array[:, 0], array[:, 1]))


def entropy_coefficient(cfg: Config, timestep: int) -> float:
    """``rl.ent_coef_schedule`` at ``timestep``."""
    return schedule_value(cfg.rl.ent_coef_schedule, timestep, "rl.ent_coef_schedule")


def learning_rate(cfg: Config, timestep: int) -> float:
    """``rl.lr_schedule`` at ``timestep``, or ``rl.learning_rate`` without one."""
    if not cfg.rl.lr_schedule:
        return cfg.rl.learning_rate
    return schedule_value(cfg.rl.lr_schedule, timestep, "rl.lr_schedule")


def training_config(cfg: Config, spec: PolicySpec) -> Config:
    """The profile a policy trains with: for Wu with ``wu_ppo.own_values``, Wu et al.'s own PPO values, episode
    length, batch and ring lengths (facts §2.6); otherwise the profile itself."""
    w = cfg.wu_ppo
    if spec.family != "wu" or not w.own_values:
        return cfg
    return cfg.replace(
        rl={
            "learning_rate": w.learning_rate,
            "lr_schedule": [],
            "n_epochs": w.n_epochs,
            "clip_range": w.clip_range,
            "clip_range_vf": w.clip_range_vf,
            "ent_coef_schedule": [[0, w.ent_coef]],
            "batch_size": w.batch_size,
            "horizon_steps": w.horizon_steps,
            "n_steps": w.horizon_steps,
            "n_rings": w.n_rings,
            "ring_length_range_m": list(w.ring_length_range_m),
        }
    )


def training_digest(cfg: Config, spec: PolicySpec, classifier=None) -> str:
    """SHA-256 of what a policy's training reads: the ring, IDM, RV bound, safe-speed cap, the ``rl`` values that
    shape learning, Wu's own PPO values when Wu trains with them, the classifier's zone layout and weights when
    the setting observes stages. A policy trained with other values is retrained."""
    import hashlib

    plain = cfg.identity()
    values = TRAINING_READS.of(plain)
    if spec.family == "wu" and cfg.wu_ppo.own_values:
        values |= TRAINING_WU_PPO_READS.of(plain)
    if get_setting(spec.setting).needs_classifier:
        values |= TRAINING_STAGE_READS.of(plain)
        if classifier is not None:
            arrays = [*classifier.weights, *classifier.biases, classifier.mean, classifier.std]
            values["classifier"] = hashlib.sha256(b"".join(np.asarray(a, float).tobytes() for a in arrays)).hexdigest()
    values["policy"] = [spec.name, spec.setting, spec.penetration, spec.leader]
    return hashlib.sha256(json.dumps(values, sort_keys=True).encode()).hexdigest()


def _callbacks(cfg: Config, total: int, folder: Path, progress: bool):
    from stable_baselines3.common.callbacks import BaseCallback

    class EntropySchedule(BaseCallback):
        """Entropy coefficient of ``rl.ent_coef_schedule`` and learning rate of ``rl.lr_schedule`` at the current
        timestep."""

        def _on_rollout_start(self) -> None:
            self.model.ent_coef = entropy_coefficient(cfg, self.model.num_timesteps)
            self.logger.record("train/ent_coef_scheduled", self.model.ent_coef)
            if cfg.rl.lr_schedule:
                from stable_baselines3.common.utils import ConstantSchedule

                rate = learning_rate(cfg, self.model.num_timesteps)
                self.model.learning_rate = rate
                self.model.lr_schedule = ConstantSchedule(rate)  # a class, saved by reference (no source path)

        def _on_step(self) -> bool:
            return True

    class Progress(BaseCallback):
        def _on_training_start(self) -> None:
            from carl_lib.progress import progress_bar as tqdm

            self.bar = tqdm(total=total, initial=self.model.num_timesteps, desc=folder.name, disable=not progress)

        def _on_step(self) -> bool:
            self.bar.n = min(self.model.num_timesteps, total)
            self.bar.refresh()
            return True

        def _on_training_end(self) -> None:
            self.bar.close()

    class Curve(BaseCallback):
        """Mean episode return per finished episode batch, for the notebook's learning curves."""

        def _on_training_start(self) -> None:
            self.points = []

        def _on_step(self) -> bool:
            for info in self.locals.get("infos", [])[:1]:
                if "episode" in info:
                    rewards = [i["episode"]["r"] for i in self.locals["infos"] if "episode" in i]
                    self.points.append((int(self.model.num_timesteps), float(np.mean(rewards))))
            return True

    return EntropySchedule(), Progress(), Curve()


def latest_checkpoint(folder: Path) -> Path | None:
    found = sorted(
        folder.glob("checkpoints/ckpt_*_steps.zip"), key=lambda p: int(re.search(r"_(\d+)_steps", p.name).group(1))
    )
    return found[-1] if found else None


def train(
    cfg: Config,
    spec: PolicySpec,
    out: Path,
    *,
    timesteps: int,
    seed: int = 0,
    classifier=None,
    leader_policy=None,
    progress: bool = True,
    leader_dir: Path | None = None,
    snapshot: tuple[int, Path] | None = None,
) -> dict:
    """Train one policy (an interrupted run starts over; one trained already is loaded); returns its record
    (timesteps, wall seconds, backend, curve). A follower's leader is ``<leader_dir>/<leader>.zip`` (default:
    ``out``).

    ``snapshot`` (timesteps, folder): the same policy's shorter run, saved into that folder on the way, as a run of
    those timesteps would have ended (the same bytes: nothing in training reads the budget); the record returned
    holds its record under ``"snapshot"``. Whichever of the two is trained already is loaded, and only the other
    trains (the shorter one then on its own)."""
    import torch

    from carl_lib.artifacts import file_digest, require

    torch.set_num_threads(1)  # about 1.7x faster PPO on two cores (and the process's torch so from here on)
    out = Path(out)
    folder = out / spec.name
    folder.mkdir(parents=True, exist_ok=True)
    # followers learn behind one particular leader: a retrained leader makes them stale
    leader_file = Path(leader_dir or out) / f"{spec.leader}.zip"
    leader_digest = file_digest(require(leader_file, f"training of {spec.leader}")) if spec.leader else None
    digest = training_digest(cfg, spec, classifier)
    run = {"timesteps": timesteps, "seed": seed, "leader_sha256": leader_digest, "config_sha256": digest}
    done = _trained_record(out, spec.name, timesteps, seed, leader_digest, digest)
    if snapshot is not None:
        alone = dict(cfg=cfg, spec=spec, seed=seed, classifier=classifier, leader_policy=leader_policy)
        pair = _snapshot_pair(out, timesteps, snapshot, done, run, dict(alone, progress=progress), leader_file)
        if pair is not None:
            return pair
    if done is not None:
        return dict(done, loaded=True)  # trained already to this budget, behind this leader, with these values
    cfg = training_config(cfg, spec)
    env = _training_env(cfg, spec, seed, classifier, leader_policy, folder, leader_file)
    interrupted_at = _fresh_run(folder, run, spec.name, snapshot)
    return _learn(cfg, spec, env, out, folder, run, interrupted_at, snapshot, progress)


def _snapshot_pair(out: Path, timesteps: int, snapshot, done, run: dict, alone: dict, leader_file: Path):
    """With a snapshot asked for: when one of the two runs is trained already, the other trained alone (if at all)
    and both records; None when neither is (the long run then saves the short one on its way)."""
    name = alone["spec"].name
    if snapshot[0] > timesteps:
        raise ValueError(f"{name}: a snapshot at {snapshot[0]} steps lies beyond the run's {timesteps}")
    if Path(snapshot[1]).resolve() == out.resolve():
        raise ValueError(f"{name}: a snapshot goes to another folder than its run's ({out})")
    keys = (run["seed"], run["leader_sha256"], run["config_sha256"])
    short = _trained_record(Path(snapshot[1]), name, snapshot[0], *keys)
    if short is None and done is None:
        return None
    if short is None:
        short = train(out=Path(snapshot[1]), timesteps=snapshot[0], leader_dir=leader_file.parent, **alone)
    elif done is None:
        done = train(out=out, timesteps=timesteps, leader_dir=leader_file.parent, **alone)
    return dict(done, loaded=done.get("loaded", True), snapshot=dict(short, loaded=short.get("loaded", True)))


def _training_env(cfg: Config, spec: PolicySpec, seed: int, classifier, leader_policy, folder: Path, leader_file):
    """The vectorised environment of ``rl.backend``: twin rings in this process, or SUMO rings in subprocesses."""
    from carl_lib.rl.envs import TwinVecEnv

    rl = cfg.rl
    if rl.backend == "twin":
        return TwinVecEnv(
            cfg, spec.setting, spec.penetration, seed=seed, classifier=classifier, leader_policy=leader_policy
        )
    if rl.backend == "libsumo":
        from carl_lib.rl.envs import sumo_vec_env

        path = str(classifier.save(folder / "classifier.npz")) if classifier is not None else None
        leader_path = str(leader_file) if spec.leader else None
        return sumo_vec_env(cfg, spec.setting, spec.penetration, seed, path, leader_path)
    raise ValueError(f"rl.backend must be 'twin' or 'libsumo', got {rl.backend!r}")


def _ppo_values(cfg: Config, spec: PolicySpec, seed: int, folder: Path) -> dict:
    """PPO's arguments: Table I's values (or Wu's own) and the network of the policy's family."""
    import torch

    rl = cfg.rl
    net = list(rl.net_wu if spec.family == "wu" else rl.net_ours)
    return dict(
        learning_rate=learning_rate(cfg, 0),
        n_steps=rl.n_steps,
        batch_size=rl.batch_size,
        n_epochs=rl.n_epochs,
        gamma=rl.gamma,
        gae_lambda=rl.gae_lambda,
        clip_range=rl.clip_range,
        clip_range_vf=rl.clip_range_vf,
        ent_coef=entropy_coefficient(cfg, 0),
        target_kl=rl.target_kl,
        seed=seed,
        device="cpu",
        tensorboard_log=str(folder / "tb"),
        policy_kwargs=dict(net_arch=dict(pi=net, vf=net), activation_fn=torch.nn.Tanh),
    )


def _fresh_run(folder: Path, run: dict, name: str, snapshot) -> Path | None:
    """Begin the run from nothing: an interrupted one starts over (a checkpoint holds the weights and the optimizer,
    not the environments' state, the random streams or the rollout buffer, so a run resumed from it would end in
    other bytes than an uninterrupted one; checkpoints are snapshots to look at, never read back). Returns the
    interrupted run's last checkpoint, if there was one."""
    run_path = folder / "run.json"
    interrupted_at = latest_checkpoint(folder) if run_path.is_file() and read_json(run_path) == run else None
    if interrupted_at is not None:
        warnings.warn(
            f"{name}: its interrupted run (checkpoint {interrupted_at.name}) starts over, so that it ends in the "
            "bytes of an uninterrupted run",
            stacklevel=3,
        )
    for old_ckpt in folder.glob("checkpoints/ckpt_*_steps.zip"):
        old_ckpt.unlink()
    if snapshot is not None:  # the shorter run's folder holds no checkpoints of an earlier run of its own
        for old_ckpt in (Path(snapshot[1]) / name).glob("checkpoints/ckpt_*_steps.zip"):
            old_ckpt.unlink()
    run_path.write_text(json.dumps(run))
    return interrupted_at


def _learn(cfg: Config, spec: PolicySpec, env, out: Path, folder: Path, run: dict, interrupted_at, snapshot, progress):
    """PPO on ``env`` for the run's timesteps, the policy and its record saved (and the snapshot's on the way)."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import CheckpointCallback

    timesteps = run["timesteps"]
    model = PPO("MlpPolicy", env, **_ppo_values(cfg, spec, run["seed"], folder))
    entropy, bar, curve = _callbacks(cfg, timesteps, folder, progress)
    checkpoint = CheckpointCallback(
        save_freq=max(1, cfg.rl.checkpoint_every // env.num_envs),
        save_path=str(folder / "checkpoints"),
        name_prefix="ckpt",
    )
    start = time.perf_counter()
    restarted = interrupted_at.name if interrupted_at else None

    def finish(folder_out: Path, budget: int) -> dict:
        return _finish(model, cfg, spec, run, out, folder, folder_out, budget, start, restarted, curve)

    callbacks = [entropy, bar, curve, checkpoint]
    shorter = None
    if snapshot is not None:
        shorter = _snapshot_callback(lambda: finish(Path(snapshot[1]), snapshot[0]), snapshot[0])
        callbacks.insert(0, shorter)  # first: before the entropy schedule moves on to the next rollout's value
    model.learn(total_timesteps=timesteps, callback=callbacks, tb_log_name="ppo")
    if shorter is not None and shorter.record is None:  # the longer run ended where the shorter one would have
        shorter.record = finish(Path(snapshot[1]), snapshot[0])
    record = finish(out, timesteps)
    env.close()
    if shorter is not None:
        record["snapshot"] = dict(shorter.record, loaded=False)
    return dict(record, loaded=False)


def _finish(model, cfg, spec, run, out, folder, folder_out: Path, budget: int, start, restarted, curve) -> dict:
    """Save the policy and its record as a run of ``budget`` timesteps into ``folder_out`` ends."""
    (folder_out / spec.name).mkdir(parents=True, exist_ok=True)
    _save_as_run(model, budget, folder_out / f"{spec.name}.zip", cfg.rv.accel_bound_mps2)
    record = {
        "name": spec.name,
        "setting": spec.setting,
        "penetration": spec.penetration,
        "leader": spec.leader,
        "timesteps": int(model.num_timesteps),
        "wall_s": time.perf_counter() - start,
        "backend": cfg.rl.backend,
        "seed": run["seed"],
        "leader_sha256": run["leader_sha256"],
        "config_sha256": run["config_sha256"],
        "restarted_after": restarted,
        "curve": list(getattr(curve, "points", [])),
    }
    if folder_out != out:
        record["trained_within"] = str(folder)  # the run it was saved from
    (folder_out / spec.name / "run.json").write_text(json.dumps(dict(run, timesteps=budget)))
    (folder_out / spec.name / "curve.json").write_text(json.dumps({"curve": record["curve"]}))
    (folder_out / spec.name / "record.json").write_text(json.dumps(record))
    return record


def _trained_record(out: Path, name: str, timesteps: int, seed: int, leader_digest, digest: str) -> dict | None:
    """The record of ``<out>/<name>.zip`` if it was trained to at least ``timesteps`` with this seed, behind this
    leader and with these values; else None."""
    record_path = Path(out) / name / "record.json"
    if not (record_path.is_file() and (Path(out) / f"{name}.zip").is_file()):
        return None
    record = read_json(record_path)
    same = (
        record.get("leader_sha256") == leader_digest
        and record.get("config_sha256") == digest
        and record.get("seed", seed) == seed  # a sweep may have kept another seed's policy here
    )
    return record if record["timesteps"] >= timesteps and same else None


def _save_as_run(model, budget: int, path: Path, action_bound: float) -> None:
    """Save ``model`` as ``learn(total_timesteps=budget)`` leaves it: SB3 records the budget and the progress left
    (``1 - timesteps / budget``, as its learning loop last computed it) beside the weights."""
    from carl_lib.rl.policy_file import make_sb3_zip_stable

    kept = model._total_timesteps, model._current_progress_remaining
    model._total_timesteps = budget
    model._current_progress_remaining = 1.0 - float(model.num_timesteps) / float(budget)
    try:
        model.save(path)
    finally:
        model._total_timesteps, model._current_progress_remaining = kept
    make_sb3_zip_stable(path, action_bound)  # equal weights, equal bytes


def _snapshot_callback(save, timesteps: int):
    """A callback that calls ``save`` once, at the start of the first rollout from ``timesteps`` on: the point where
    a run of ``timesteps`` has made its last update and returned from ``learn``; ``.record`` holds what it returned."""
    from stable_baselines3.common.callbacks import BaseCallback

    class Snapshot(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.record = None

        def _on_rollout_start(self) -> None:
            if self.record is None and self.model.num_timesteps >= timesteps:
                self.record = save()

        def _on_step(self) -> bool:
            return True

    return Snapshot()


def _train_in_worker(
    cfg_dict: dict,
    spec: PolicySpec,
    out: str,
    timesteps: int,
    seed: int,
    classifier_path: str | None,
    leader_dir: str | None = None,
    validate: bool = False,
    snapshot: tuple[int, str] | None = None,
) -> dict:
    """One policy trained in a worker; with ``validate``, its record carries its validation return too; with
    ``snapshot``, the record of the shorter run saved on the way under ``"snapshot"`` (:func:`train`)."""
    from carl_lib.config import from_dict
    from carl_lib.congestion.classifier import StageClassifier

    cfg = from_dict(cfg_dict)
    classifier = StageClassifier.load(classifier_path) if classifier_path else None
    leader_path = Path(leader_dir or out) / f"{spec.leader}.zip" if spec.leader else None
    leader = load_policy(leader_path, cfg.rv.accel_bound_mps2) if leader_path else None
    record = train(
        cfg,
        spec,
        Path(out),
        timesteps=timesteps,
        seed=seed,
        classifier=classifier,
        leader_policy=leader,
        progress=False,
        leader_dir=Path(leader_dir) if leader_dir else None,
        snapshot=(snapshot[0], Path(snapshot[1])) if snapshot else None,
    )
    if not validate:
        return record
    from carl_lib.rl.selection import score_candidate

    return score_candidate(training_config(cfg, spec), record, Path(out) / f"{spec.name}.zip", classifier, leader)


def train_all(
    cfg: Config,
    specs: list[PolicySpec],
    out: Path,
    budgets: dict[str, int],
    *,
    seed: int = 0,
    classifier_path: str | None = None,
    workers: int = 1,
    elsewhere: dict[str, tuple[int, Path]] | None = None,
) -> dict[str, dict]:
    """Train (or load) every policy, ``workers`` at a time in separate processes: the policies without a leader
    first, then the followers behind them, the longest budgets of each first. Each policy trains as :func:`train`
    would alone (same seed, same result); returns the records by name, in ``specs`` order.

    ``elsewhere``: policies also wanted at another budget in another folder, by name, (timesteps, folder)
    (notebook 06's parity runs): such a policy trains once, to the larger budget, and the smaller is saved where it
    belongs on the way (:func:`train`'s ``snapshot``), which spares a run.

    With ``rl.training_seeds`` above 1 each policy is a sweep (:mod:`carl_lib.rl.selection`): one task per
    training seed, the candidate with the best validation return kept as ``<out>/<name>.zip``."""
    from carl_lib.parallel import worker_pool
    from carl_lib.progress import progress_bar as tqdm
    from carl_lib.rl.selection import candidate_dir, candidate_seeds, keep_chosen

    # a budget of 0 would train one rollout's worth anyway, a negative one save an untrained policy: refused
    wrong = {k: v for k, v in budgets.items() if isinstance(v, bool) or not isinstance(v, int) or v < 1}
    if wrong:
        raise ValueError(f"training budgets must be whole numbers of at least 1 timestep, got {wrong}")
    out = Path(out).resolve()
    seeds = candidate_seeds(seed, cfg.rl.training_seeds, cfg.rl.n_rings if cfg.rl.backend == "libsumo" else 1)
    sweep = len(seeds) > 1
    records: dict[str, dict] = {}
    bar = tqdm(total=len(specs) * len(seeds), desc="policies" if not sweep else "policies x seeds")
    modules = setting_modules({s.setting for s in specs})  # a setting of a plugin module: the workers import it

    def run_of(spec: PolicySpec) -> tuple[str | None, int, tuple[int, str] | None, bool]:
        """Where a policy's run trains (None: here), to how many timesteps, the snapshot it saves on the way when
        the policy is also wanted at another budget (not in a sweep: its candidates train apart), and whether
        the policy wanted here is that snapshot."""
        budget, other = budgets[spec.setting], None if sweep else (elsewhere or {}).get(spec.name)
        if other is None:
            return None, budget, None, False
        there = str(Path(other[1]).resolve())
        if spec.leader or there == str(out):  # a follower's other run would drive behind another folder's leader
            raise ValueError(f"{spec.name}: only a policy without a leader trains for another folder ({there})")
        if other[0] > budget:
            return there, other[0], (budget, str(out)), True
        return None, budget, (other[0], there), False

    with worker_pool(cfg.engine, workers, modules) as pool:  # fresh processes (or Ray tasks): one torch thread each
        for stage in ([s for s in specs if not s.leader], [s for s in specs if s.leader]):
            runs = {s.name: run_of(s) for s in stage}
            # the longest first, so that the last to finish are short ones (the stage waits for its last)
            futures = {
                (s.name, k): pool.submit(
                    _train_in_worker,
                    cfg.to_dict(),
                    s,
                    runs[s.name][0] or str(candidate_dir(out, k) if sweep else out),
                    runs[s.name][1],
                    k,
                    classifier_path,
                    str(out),  # followers drive behind the leader kept, not their own seed's
                    sweep,
                    runs[s.name][2],
                )
                for s in sorted(stage, key=lambda s: -runs[s.name][1])
                for k in seeds
            }
            for s in stage:
                candidates = {k: futures[s.name, k].result() for k in seeds}
                if runs[s.name][3]:
                    candidates = {k: r["snapshot"] for k, r in candidates.items()}
                bar.update(len(seeds))
                records[s.name] = r = keep_chosen(out, s.name, candidates) if sweep else candidates[seed]
                how = "loaded, trained before" if r.get("loaded") else f"trained in {r['wall_s']:.0f} s"
                _, total, saved, is_snapshot = runs[s.name]
                if saved and not r.get("loaded"):
                    how += f" on the way of its run to {total} steps" if is_snapshot else f", saved at {saved[0]} too"
                chosen = f", seed {r['selection']['chosen_seed']} of {seeds} kept by validation" if sweep else ""
                print(f"{s.name}: {r['timesteps']} steps, {how}{chosen}", flush=True)  # one line per policy
    bar.close()
    return {s.name: records[s.name] for s in specs}
