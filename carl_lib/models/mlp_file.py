"""Small MLPs stored as ``.npz``: layer weights ``W0.., b0..``, the input standardisation and a JSON record."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from carl_lib.artifacts import ProductFileError, read_npz, save_npz_stable
from carl_lib.limits import LimitError, loads_json


def save_mlp(path: Path, weights, biases, mean, std, meta_key: str, meta: dict) -> Path:
    """Write atomically and byte-stably; ``meta`` is stored as JSON under ``meta_key``."""
    arrays = {"mean": mean, "std": std, meta_key: np.array(json.dumps(meta, sort_keys=True))}
    arrays |= {f"W{i}": W for i, W in enumerate(weights)} | {f"b{i}": b for i, b in enumerate(biases)}
    return save_npz_stable(Path(path), arrays)


def check_layers(
    path: Path,
    weights: list,
    biases: list,
    mean: np.ndarray,
    std: np.ndarray,
    n_inputs: int | None = None,
    n_outputs: int | None = None,
) -> None:
    """Refuse weights that are not a chain of layers: each ``W`` a float matrix (inputs, outputs) taking what the
    one before gives, each ``b`` its outputs' length, ``mean`` and ``std`` one per input with ``std`` nonzero (the
    input is divided by it), and the inputs and outputs the model's use needs (None: any); one line naming the file
    and the entry, instead of a shape error at the first call."""
    if not weights:
        raise ProductFileError(f"{path}: no layers (entries W0, b0, ...)")
    width = None
    for i, (W, b) in enumerate(zip(weights, biases)):
        if W.ndim != 2 or W.dtype.kind != "f":
            raise ProductFileError(f"{path}: entry W{i} is {W.dtype} of shape {W.shape}, not a float matrix")
        if width is not None and W.shape[0] != width:
            raise ProductFileError(f"{path}: entry W{i} takes {W.shape[0]} inputs where W{i - 1} gives {width}")
        width = W.shape[1]
        if b.shape != (width,) or b.dtype.kind != "f":
            raise ProductFileError(f"{path}: entry b{i} is {b.dtype} of shape {b.shape}, W{i} needs ({width},) floats")
    n_in = weights[0].shape[0]
    for name, a in (("mean", mean), ("std", std)):
        if a.shape != (n_in,) or a.dtype.kind != "f":
            raise ProductFileError(f"{path}: entry {name} is {a.dtype} of shape {a.shape}, W0 needs ({n_in},) floats")
    if not (std != 0).all():
        zero = np.flatnonzero(std == 0)[:10].tolist()
        raise ProductFileError(f"{path}: entry std is 0 at input(s) {zero}: the inputs are divided by it")
    if n_inputs is not None and n_in != n_inputs:
        raise ProductFileError(f"{path}: entry W0 takes {n_in} inputs where the model's use gives {n_inputs}")
    if n_outputs is not None and width != n_outputs:
        last = len(weights) - 1
        raise ProductFileError(f"{path}: entry W{last} gives {width} outputs where the model's use needs {n_outputs}")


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
            loads_json(str(data[meta_key]), f"{path}: entry {meta_key}"),
        )
    except LimitError as err:
        raise ProductFileError(f"{err}; make it again with {made_by}") from None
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

    @classmethod
    def shape_of_use(cls, meta: dict) -> tuple[int | None, int | None]:
        """(inputs, outputs) the model's use gives and needs, from its record (None: not known here)."""
        return None, None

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
        return cls.checked(path, *load_mlp(path, cls.meta_key, cls.made_by))

    @classmethod
    def checked(cls, path: Path, weights, biases, mean, std, meta):
        """The model of arrays read from ``path``, once :func:`check_layers` passes them."""
        if not isinstance(meta, dict):
            raise ProductFileError(f"{path}: entry {cls.meta_key} is not a JSON object; make it with {cls.made_by}")
        check_layers(path, weights, biases, mean, std, *cls.shape_of_use(meta))
        return cls(weights, biases, mean, std, meta)
