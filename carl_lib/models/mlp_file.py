"""Small MLPs stored as ``.npz``: layer weights ``W0.., b0..``, the input standardisation and a JSON record."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from carl_lib.artifacts import ProductFileError, read_npz, save_npz_stable


def save_mlp(path: Path, weights, biases, mean, std, meta_key: str, meta: dict) -> Path:
    """Write atomically and byte-stably; ``meta`` is stored as JSON under ``meta_key``."""
    arrays = {"mean": mean, "std": std, meta_key: np.array(json.dumps(meta, sort_keys=True))}
    arrays |= {f"W{i}": W for i, W in enumerate(weights)} | {f"b{i}": b for i, b in enumerate(biases)}
    return save_npz_stable(Path(path), arrays)


def load_mlp(path: Path, meta_key: str, made_by: str):
    """(weights, biases, mean, std, meta) of a saved MLP; a missing file names ``made_by``."""
    data = read_npz(Path(path), made_by)
    n = sum(1 for k in data if k.startswith("W") and k[1:].isdigit())
    try:
        return (
            [data[f"W{i}"] for i in range(n)],
            [data[f"b{i}"] for i in range(n)],
            data["mean"],
            data["std"],
            json.loads(str(data[meta_key])),
        )
    except (KeyError, ValueError) as err:
        raise ProductFileError(
            f"{path}: not a saved MLP (missing or unreadable {err}); make it with {made_by}"
        ) from None


class SavedMLP:
    """A small MLP evaluated in numpy: standardised inputs, hidden layers with ``activation``, linear output."""

    meta_key = "meta"
    """Name of the JSON record in the file."""
    made_by = "the notebook that trains it"
    activation = staticmethod(np.tanh)

    def __init__(self, weights, biases, mean, std, meta: dict) -> None:
        self.weights, self.biases, self.mean, self.std, self.meta = weights, biases, mean, std, meta

    def normalise(self, X: np.ndarray) -> np.ndarray:
        return (np.asarray(X, dtype=float) - self.mean) / self.std

    def forward(self, X: np.ndarray) -> np.ndarray:
        h = self.normalise(np.atleast_2d(X))
        for W, b in zip(self.weights[:-1], self.biases[:-1]):
            h = self.activation(h @ W + b)
        return h @ self.weights[-1] + self.biases[-1]

    def n_parameters(self) -> int:
        return int(sum(W.size + b.size for W, b in zip(self.weights, self.biases)))

    def save(self, path: Path) -> Path:
        return save_mlp(path, self.weights, self.biases, self.mean, self.std, self.meta_key, self.meta)

    @classmethod
    def load(cls, path: Path):
        return cls(*load_mlp(path, cls.meta_key, cls.made_by))
