"""The behavioural-cloning model of close car-following (paper §Perturbations via imitation learning).

An MLP with exactly 801 parameters, 3 -> 32 -> 16 -> 8 -> 1 with tanh and dropout 0.1 after the first two
hidden layers (facts §6), mapping (space headway, ego speed, leader speed) to acceleration. The inputs are
standardised with the training split's mean and std, which are stored with the weights and applied identically
at inference (the original trained and deployed with different scales; facts §3, §6). Served in numpy as a
callable with the perturbation hook's signature ``model(gap, speed, leader_speed) -> accel``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from carl_lib.artifacts import read_npz
from carl_lib.models.mlp_file import SavedMLP, load_mlp
from carl_lib.models.torch_fit import fit

HIDDEN = (32, 16, 8)
INPUTS = ("space_gap_m", "ego_speed_mps", "leader_speed_mps")
"""The model's inputs: the bumper-to-bumper gap, as the ring's perturbed HVs see it, and both speeds."""


@dataclass
class BCLog:
    train_loss: list[float] = field(default_factory=list)
    val_loss: list[float] = field(default_factory=list)
    best_epoch: int = 0
    target_variance: float = float("nan")
    """Variance of the validation targets: the MSE of always predicting their mean."""


class BCModel(SavedMLP):
    """Numpy forward pass of the trained network (dropout off), with its stored input standardisation."""

    meta_key = "info"
    made_by = "notebook 03 (the behavioural-cloning model)"

    @property
    def info(self) -> dict:
        return self.meta

    @classmethod
    def load(cls, path: Path) -> BCModel:
        """Ours (record under "info"), or the authors' model as converted (``carl_lib/pretrained/authors/
        bc_model.npz``, record under "meta", inputs scaled as their ring simulator scaled them)."""
        data = read_npz(Path(path), cls.made_by)
        key = "meta" if "meta" in data and cls.meta_key not in data else cls.meta_key
        return cls.checked(path, *load_mlp(path, key, cls.made_by))

    @classmethod
    def shape_of_use(cls, meta: dict) -> tuple[int, int]:
        """The three inputs of :data:`INPUTS`, one acceleration out."""
        return len(INPUTS), 1

    def predict(self, X: np.ndarray) -> np.ndarray:
        """Accelerations for rows of (space headway, ego speed, leader speed)."""
        return self.forward(X)[:, 0]

    def __call__(self, gap: np.ndarray, speed: np.ndarray, leader_speed: np.ndarray) -> np.ndarray:
        return self.predict(np.column_stack([gap, speed, leader_speed]))


def network(dropout: float = 0.1):
    """The torch module: 801 parameters."""
    import torch

    a, b, c = HIDDEN
    return torch.nn.Sequential(
        torch.nn.Linear(3, a),
        torch.nn.Tanh(),
        torch.nn.Dropout(dropout),
        torch.nn.Linear(a, b),
        torch.nn.Tanh(),
        torch.nn.Dropout(dropout),
        torch.nn.Linear(b, c),
        torch.nn.Tanh(),
        torch.nn.Linear(c, 1),
    )


def split(n: int, val_fraction: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Seeded random train / validation indices."""
    order = rng.permutation(n)
    n_val = int(round(val_fraction * n))
    return np.sort(order[n_val:]), np.sort(order[:n_val])


def train_bc(
    X: np.ndarray,
    y: np.ndarray,
    *,
    epochs: int,
    seed: int,
    lr: float = 1e-3,
    weight_decay: float = 1e-5,
    batch_size: int = 128,
    val_fraction: float = 0.15,
    dropout: float = 0.1,
    progress: bool = True,
) -> tuple[BCModel, BCLog]:
    """MSE training with Adam; keeps the weights of the epoch with the lowest validation loss."""
    import torch

    torch.manual_seed(seed)
    train_idx, val_idx = split(len(y), val_fraction, np.random.default_rng(seed))
    mean, std = X[train_idx].mean(axis=0), X[train_idx].std(axis=0)
    std = np.where(std > 1e-9, std, 1.0)
    to_t = lambda a: torch.as_tensor(a, dtype=torch.float32)  # noqa: E731
    Xt, yt = to_t((X[train_idx] - mean) / std), to_t(y[train_idx])[:, None]
    Xv, yv = to_t((X[val_idx] - mean) / std), to_t(y[val_idx])[:, None]
    model = network(dropout)
    opt = torch.optim.Adam(model.parameters(), lr=lr, weight_decay=weight_decay)
    loss_fn = torch.nn.MSELoss()
    fitted = fit(
        model,
        loss_fn,
        opt,
        Xt,
        yt,
        Xv,
        yv,
        epochs=epochs,
        batch_size=batch_size,
        seed=seed,
        desc="BC epochs",
        progress=progress,
    )
    log = BCLog(fitted.train_loss, fitted.val_loss, fitted.best_epoch, float(y[val_idx].var()))
    best, best_loss = fitted.best_parameters, fitted.best_loss
    weights = [W.T for W in best[0::2]]
    info = {
        "inputs": list(INPUTS),
        "hidden": list(HIDDEN),
        "val_mse": best_loss,
        "best_epoch": log.best_epoch + 1,
        "target_variance": log.target_variance,
        "n_train": int(len(train_idx)),
        "n_val": int(len(val_idx)),
    }
    return BCModel(weights, list(best[1::2]), mean, std, info), log


def training_sets(samples, im) -> dict:
    """The two training sets of notebook 03: every gap ("all") and close following only ("close", gap up to
    ``imitation.training_headway_m``; the original kept headways up to 10 m)."""
    return {"all": samples, "close": samples[samples.space_gap_m <= im.training_headway_m]}


def fit_models(samples, im, seed: int, progress: bool = True, workers: int = 1) -> tuple[dict, dict, dict]:
    """Train one model per :func:`training_sets` set, each on a seeded random subset of at most
    ``imitation.max_training_samples`` samples, targets clipped to +-``imitation.target_clip_mps2``.

    With ``workers`` above 1 the models train at once, each in its own process (one torch thread each, as the suite
    pins in every process):
    the same subsets are drawn first, in the same order, so every model is the same whichever way it trained.
    Returns (models, training logs, the sets), each by set name.
    """
    rng = np.random.default_rng(seed)
    sets = training_sets(samples, im)
    data_of = {}
    for name, data in sets.items():
        if len(data) > im.max_training_samples:
            data = data.iloc[np.sort(rng.choice(len(data), im.max_training_samples, replace=False))]
        X = data[list(INPUTS)].to_numpy()
        y = np.clip(data.accel_mps2.to_numpy(), -im.target_clip_mps2, im.target_clip_mps2)
        data_of[name] = (X, y)
    options = dict(
        epochs=im.epochs,
        seed=seed,
        lr=im.learning_rate,
        weight_decay=im.weight_decay,
        batch_size=im.batch_size,
        val_fraction=im.val_fraction,
        dropout=im.dropout,
    )
    if workers > 1 and len(data_of) > 1:
        from carl_lib.parallel import process_pool

        with process_pool(min(workers, len(data_of))) as pool:  # no progress bars: they would print in the workers
            futures = {name: pool.submit(_train_bc, X, y, options) for name, (X, y) in data_of.items()}
            fitted = {name: future.result() for name, future in futures.items()}
    else:
        fitted = {name: train_bc(X, y, **options, progress=progress) for name, (X, y) in data_of.items()}
    models = {name: model for name, (model, _) in fitted.items()}
    logs = {name: log for name, (_, log) in fitted.items()}
    return models, logs, sets


def _train_bc(X: np.ndarray, y: np.ndarray, options: dict) -> tuple[BCModel, BCLog]:
    """:func:`train_bc` in a worker process, without its progress bar."""
    return train_bc(X, y, **options, progress=False)
