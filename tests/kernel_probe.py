"""The suite's kernel-sensitive steps, each reduced to a SHA-256 of its product; run as a script, prints JSON.

``tests/test_numeric_platform.py`` runs this in subprocesses with the environment set to other kernel choices
(OpenBLAS core types, ATen capabilities, NumPy's dispatch, MKL's branch, thread counts), as another CPU would
make them, and compares the digests with the default run's.
"""

# ruff: noqa: I001  (carl_lib before numpy: importing it pins the kernels NumPy loads)
from __future__ import annotations

import hashlib
import json
import sys
import tempfile
from pathlib import Path

import carl_lib  # noqa: F401  (first: it pins the numeric platform)
import numpy as np

HERE = Path(__file__).resolve().parent
STEPS = ("filter", "bc_model", "classifier", "tsne_kmeans", "ppo", "twin_kernel")


def digest(*arrays) -> str:
    h = hashlib.sha256()
    for a in arrays:
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


def noisy_platoon() -> list[dict]:
    """Three vehicles in one lane, 5 s apart, with random-walk speeds and position noise (drawn with NumPy's
    Generator, whose normal draws use no dispatched kernel)."""
    rng = np.random.default_rng(7)
    t0, n = 1669118400.0, 1500
    t = t0 + np.arange(n) * 0.04
    speed = 20.0 + np.cumsum(rng.normal(0.0, 0.05, size=n))
    travelled = np.cumsum(speed * 0.04) / 0.3048
    docs = []
    for i in range(3):
        x = 1000.0 - travelled + 400.0 * i + rng.normal(0.0, 0.1, size=n)
        docs.append(
            {
                "_id": {"$oid": f"{i:024x}"},
                "timestamp": t.tolist(),
                "x_position": x.tolist(),
                "y_position": [18.0] * n,
                "direction": -1,
                "coarse_vehicle_class": 0,
                "length": 15.0,
                "width": 6.0,
                "height": 5.0,
                "first_timestamp": float(t[0]),
                "last_timestamp": float(t[-1]),
            }
        )
    return docs


def step_filter(folder: Path) -> str:
    import pyarrow.parquet as pq

    from carl_lib.config import I24Config
    from carl_lib.i24.pipeline import run_filter
    from carl_lib.i24.reader import iter_documents
    from carl_lib.i24.staging import kinematics

    cfg = I24Config()
    day = folder / "day.json"
    day.write_text(json.dumps(noisy_platoon()))
    run_filter(day, folder / "samples.parquet", cfg)
    table = pq.read_table(folder / "samples.parquet")
    arrays = [table.column(name).to_numpy() for name in table.column_names if table.schema.field(name).type != "string"]
    for fixture in sorted((HERE / "data" / "i24").glob("*.json")):
        (doc,) = list(iter_documents(fixture))
        kin = kinematics(doc, cfg)
        arrays += [kin["speed"], kin["accel"]]
    return digest(*arrays)


def step_bc_model() -> str:
    from carl_lib.models.imitation import train_bc

    rng = np.random.default_rng(0)
    X = np.column_stack([rng.uniform(2, 40, 1500), rng.uniform(0, 15, 1500), rng.uniform(0, 15, 1500)])
    y = 0.1 * (X[:, 2] - X[:, 1]) + 0.02 * (X[:, 0] - 15) + rng.normal(0, 0.2, 1500)
    model, _ = train_bc(X, y, epochs=3, seed=0, progress=False)
    return digest(*model.weights, *model.biases)


def step_classifier() -> str:
    from carl_lib.config import CongestionConfig
    from carl_lib.congestion.classifier import train

    rng = np.random.default_rng(1)
    X = rng.normal(size=(900, 20))
    y = (np.abs(X[:, :6]).argmax(axis=1)).astype(np.int64)
    model, _, _ = train(X, y, CongestionConfig(epochs=3), seed=0, progress=False)
    return digest(*model.weights, *model.biases)


def step_tsne_kmeans() -> str:
    from sklearn.cluster import KMeans
    from sklearn.manifold import TSNE

    rng = np.random.default_rng(2)
    X = np.concatenate([rng.normal(c, 1.0, size=(60, 8)) for c in range(4)])
    emb = TSNE(n_components=2, random_state=0, init="pca", perplexity=20).fit_transform(X)
    labels = KMeans(n_clusters=4, random_state=0, n_init=3).fit_predict(emb)
    return digest(emb, labels)


def step_ppo() -> str:
    import torch
    from stable_baselines3 import PPO

    from carl_lib.config import load_profile
    from carl_lib.rl.envs import TwinVecEnv

    env = TwinVecEnv(load_profile("smoke"), "wu", 0.05, seed=3)
    model = PPO("MlpPolicy", env, n_steps=40, batch_size=20, n_epochs=2, seed=3, device="cpu")
    model.learn(total_timesteps=160)
    return digest(*[p.detach().numpy() for p in model.policy.parameters()], torch.zeros(1).numpy())


def main(steps: list[str]) -> dict:
    from carl_lib.numeric_platform import describe

    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in steps:
            fn = globals()[f"step_{name}"]
            out[name] = fn(Path(tmp)) if name == "filter" else fn()
    out["platform"] = describe()["id"]
    return out


def step_twin_kernel() -> str:
    """A short FollowerStopper rollout of two rings on the compiled twin kernel, perturbed, no BC model (so that
    nothing of it runs on a BLAS): numba's code for whatever CPU it was compiled for."""
    import warnings

    from carl_lib.config import load_profile
    from carl_lib.evaluation.rollout import simulate_batch

    cfg = load_profile("smoke").replace(
        ring={"warmup_steps": 300},
        perturbation={"start_step": 400, "end_step": 800, "bc_model_path": ""},
        rollout={"total_steps": 900, "window_start_step": 400, "window_end_step": 800, "backend": "twin"},
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # no BC model, on purpose
        recs = simulate_batch(cfg, "fs", 0.2, [0, 1])
    return digest(*(a for r in recs for a in (r.travelled, r.speed, r.fuel_mg_per_s)))


if __name__ == "__main__":
    print(json.dumps(main(sys.argv[1:] or list(STEPS))))
