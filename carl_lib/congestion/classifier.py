"""The congestion-stage classifier: an MLP trained with torch, served in numpy.

Training follows the paper's Table I (hidden 32, 16, 16; batch 32; lr 0.01; 50 epochs) with cross-entropy and
Adam, keeping the weights of the epoch with the lowest validation loss. The saved artifact (``.npz``) holds the
weights, the input standardisation fitted on the training split and the zone layout; :class:`StageClassifier`
evaluates it in numpy, fast enough to call every environment step.
"""

from __future__ import annotations

import numpy as np

from carl_lib.config import CongestionConfig
from carl_lib.congestion.zones import LABELS
from carl_lib.models.mlp_file import SavedMLP
from carl_lib.models.torch_fit import FitResult, fit


def stratified_split(y: np.ndarray, fraction: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Indices (train, validation) with the same share of every class in the validation part."""
    val = []
    for label in np.unique(y):
        idx = rng.permutation(np.flatnonzero(y == label))
        val.append(idx[: int(round(fraction * len(idx)))])
    val = np.sort(np.concatenate(val))
    train = np.setdiff1d(np.arange(len(y)), val)
    return train, val


def relu(x: np.ndarray) -> np.ndarray:
    return np.maximum(x, 0.0)


class StageClassifier(SavedMLP):
    """Numpy forward pass of the trained MLP (ReLU hidden layers, logits out); ``meta`` holds the zone layout."""

    meta_key = "layout"
    made_by = "notebook 05 (the congestion classifier)"
    activation = staticmethod(relu)

    @classmethod
    def shape_of_use(cls, meta: dict) -> tuple[int | None, int]:
        """A zone input of 2 x ``max_rows`` (from the layout its record holds: the suite's own, or the authors'
        under ``layout``), one logit per stage."""
        layout = meta["layout"] if isinstance(meta.get("layout"), dict) else meta
        rows = layout.get("max_rows")
        return (2 * rows if isinstance(rows, int) and not isinstance(rows, bool) else None), len(LABELS)

    def logits(self, X: np.ndarray) -> np.ndarray:
        return self.forward(X)

    def predict(self, X: np.ndarray) -> np.ndarray:
        """Stage labels (argmax of the logits) of zone inputs of shape (n, 2 * max_rows) or (2 * max_rows,)."""
        return self.logits(X).argmax(axis=1)


def layout_of(c: CongestionConfig) -> dict:
    return {
        "zone_m": c.zone_m,
        "max_rows": c.max_rows,
        "speed_scale_mps": c.speed_scale_mps,
        "offset_steps": c.offset_steps,
    }


def train(
    X: np.ndarray, y: np.ndarray, c: CongestionConfig, seed: int, n_classes: int = 6, progress: bool = True
) -> tuple[StageClassifier, FitResult, np.ndarray]:
    """Train on a stratified split; returns the best-validation-loss model, its training log (``val_metric`` is the
    validation accuracy) and the validation indices."""
    import torch

    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    train_idx, val_idx = stratified_split(y, c.val_fraction, rng)
    mean = X[train_idx].mean(axis=0)
    std = X[train_idx].std(axis=0)
    std = np.where(std > 1e-8, std, 1.0)
    norm = lambda a: torch.as_tensor((a - mean) / std, dtype=torch.float32)  # noqa: E731
    Xt, yt = norm(X[train_idx]), torch.as_tensor(y[train_idx])
    Xv, yv = norm(X[val_idx]), torch.as_tensor(y[val_idx])
    sizes = [X.shape[1], *c.hidden, n_classes]
    layers: list = []
    for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:])):
        layers.append(torch.nn.Linear(a, b))
        if i < len(sizes) - 2:
            layers.append(torch.nn.ReLU())
    model = torch.nn.Sequential(*layers)
    opt = torch.optim.Adam(model.parameters(), lr=c.learning_rate)
    loss_fn = torch.nn.CrossEntropyLoss()
    fitted = fit(
        model,
        loss_fn,
        opt,
        Xt,
        yt,
        Xv,
        yv,
        epochs=c.epochs,
        batch_size=c.batch_size,
        seed=seed,
        desc="CSC epochs",
        progress=progress,
        val_metric=lambda logits, target: (logits.argmax(1) == target).float().mean(),
    )
    weights = [W.T for W in fitted.best_parameters[0::2]]
    biases = list(fitted.best_parameters[1::2])
    return StageClassifier(weights, biases, mean, std, layout_of(c)), fitted, val_idx


def confusion_matrix(y_true: np.ndarray, y_pred: np.ndarray, n_classes: int = 6) -> np.ndarray:
    """Counts with true labels as rows, predictions as columns."""
    out = np.zeros((n_classes, n_classes), dtype=int)
    np.add.at(out, (y_true, y_pred), 1)
    return out
