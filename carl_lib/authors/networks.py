"""The authors' networks in NumPy, and the byte-stable ``.npz`` layout they are stored in.

Layout of every converted model: ``W0, b0, W1, b1, ...`` with ``W`` shaped (in, out), an input ``mean`` and
``std`` (the network sees ``(X - mean) / std``) and ``meta``, a 0-d unicode array holding a JSON object.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from carl_lib.artifacts import read_npz, save_npz_stable
from carl_lib.authors.rllib import AuthorsModelError
from carl_lib.limits import loads_json
from carl_lib.models.mlp_file import check_layers

__all__ = [
    "AuthorsPolicy",
    "forward_mlp",
    "load_npz_model",
    "npz_model_arrays",
    "save_npz_stable",
]

_ACTIVATIONS = {
    "tanh": np.tanh,
    "relu": lambda z: np.maximum(z, 0.0),
    "linear": lambda z: z,
}


def npz_model_arrays(
    layers: Sequence[tuple[np.ndarray, np.ndarray]],
    mean: np.ndarray | None,
    std: np.ndarray | None,
    meta: Mapping[str, Any],
) -> dict[str, np.ndarray]:
    """The arrays of the model layout, in member order, ready for :func:`save_npz_stable`."""
    n_in = layers[0][0].shape[0]
    arrays: dict[str, np.ndarray] = {}
    for i, (w, b) in enumerate(layers):
        arrays[f"W{i}"] = np.asarray(w)
        arrays[f"b{i}"] = np.asarray(b)
    arrays["mean"] = np.zeros(n_in) if mean is None else np.asarray(mean, dtype=float)
    arrays["std"] = np.ones(n_in) if std is None else np.asarray(std, dtype=float)
    if arrays["mean"].shape != (n_in,) or arrays["std"].shape != (n_in,):
        raise ValueError(f"mean and std must have shape ({n_in},)")
    arrays["meta"] = np.array(json.dumps(dict(meta), sort_keys=True))
    return arrays


def load_npz_model(
    path: str | Path,
) -> tuple[list[tuple[np.ndarray, np.ndarray]], np.ndarray, np.ndarray, dict[str, Any]]:
    """Read a model written in this layout.

    Returns
    -------
    layers, mean, std, meta
        ``layers`` as ``[(W (in, out), b), ...]`` in the stored dtype, ``meta`` the decoded JSON.
    """
    npz = read_npz(Path(path), "python -m carl_lib import-authors")
    n = sum(1 for k in npz if k.startswith("W") and k[1:].isdigit())
    try:
        layers = [(npz[f"W{i}"], npz[f"b{i}"]) for i in range(n)]
        mean, std = npz["mean"], npz["std"]
        meta = loads_json(str(npz["meta"].reshape(-1)[0]), f"{path}: entry meta")
    except (KeyError, ValueError) as err:
        raise AuthorsModelError(f"{path}: not a converted authors' model (missing or unreadable {err})") from None
    check_layers(Path(path), [w for w, _ in layers], [b for _, b in layers], mean, std)
    return layers, mean, std, meta


def forward_mlp(
    layers: Sequence[tuple[np.ndarray, np.ndarray]],
    X: np.ndarray,
    *,
    hidden: str = "tanh",
    mean: np.ndarray | None = None,
    std: np.ndarray | None = None,
) -> np.ndarray:
    """``(X - mean) / std`` through the layers: ``hidden`` activation after each but the last (linear).

    Computed in float64 whatever the stored dtype.
    """
    act = _ACTIVATIONS[hidden]
    z = np.asarray(X, dtype=np.float64)
    if mean is not None:
        z = z - np.asarray(mean, dtype=np.float64)
    if std is not None:
        z = z / np.asarray(std, dtype=np.float64)
    for i, (w, b) in enumerate(layers):
        z = z @ np.asarray(w, dtype=np.float64) + np.asarray(b, dtype=np.float64)
        if i < len(layers) - 1:
            z = act(z)
    return z


class AuthorsPolicy:
    """An RLlib 0.8 PPO policy network: tanh hidden layers, a linear output of (mean, log_std).

    Parameters
    ----------
    layers
        ``[(W (in, out), b), ...]``; the last layer has ``2 * act_dim`` outputs.
    meta
        Provenance stored with the weights.
    mean, std
        Input normalisation; RLlib's ``NoFilter`` means zeros and ones (the default).
    """

    def __init__(
        self,
        layers: Sequence[tuple[np.ndarray, np.ndarray]],
        meta: Mapping[str, Any] | None = None,
        mean: np.ndarray | None = None,
        std: np.ndarray | None = None,
    ):
        self.layers = [(np.asarray(w), np.asarray(b)) for w, b in layers]
        n_out = self.layers[-1][0].shape[1]
        if n_out % 2:
            raise ValueError(f"the output layer has {n_out} units, not 2 * act_dim")
        self.meta = dict(meta or {})
        self.obs_dim = self.layers[0][0].shape[0]
        self.act_dim = n_out // 2
        self.input_mean = np.zeros(self.obs_dim) if mean is None else np.asarray(mean, dtype=float)
        self.input_std = np.ones(self.obs_dim) if std is None else np.asarray(std, dtype=float)

    @property
    def network(self) -> str:
        """``"in -> h1 -> ... -> out"``."""
        return " -> ".join(str(n) for n in [self.obs_dim] + [w.shape[1] for w, _ in self.layers])

    def _outputs(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
        obs = np.asarray(obs, dtype=np.float64)
        single = obs.ndim == 1
        obs = np.atleast_2d(obs)
        if obs.ndim != 2 or obs.shape[1] != self.obs_dim:
            raise ValueError(f"observations must have shape (n, {self.obs_dim}), got {obs.shape}")
        out = forward_mlp(self.layers, obs, hidden="tanh", mean=self.input_mean, std=self.input_std)
        return out[:, : self.act_dim], out[:, self.act_dim :], single

    def _shape(self, a: np.ndarray, single: bool) -> np.ndarray:
        if self.act_dim == 1:
            a = a[:, 0]
        return a[0] if single else a

    def forward(self, obs: np.ndarray) -> np.ndarray:
        """Raw network outputs ``(n, 2 * act_dim)``: means then log standard deviations."""
        mu, log_std, _ = self._outputs(obs)
        return np.concatenate([mu, log_std], axis=1)

    def mean(self, obs: np.ndarray) -> np.ndarray:
        """Gaussian mean, unclipped: ``(n,)`` for one action, ``(n, act_dim)`` otherwise."""
        mu, _, single = self._outputs(obs)
        return self._shape(mu, single)

    def log_std(self, obs: np.ndarray) -> np.ndarray:
        """Log standard deviation the network outputs for each observation (same shape as :meth:`mean`)."""
        _, log_std, single = self._outputs(obs)
        return self._shape(log_std, single)

    def act(self, obs: np.ndarray, mode: str = "mean", rng: np.random.Generator | None = None) -> np.ndarray:
        """Actions clipped to [-1, 1], as RLlib's ``clip_actions`` did.

        Parameters
        ----------
        obs
            ``(n, obs_dim)`` (or one observation ``(obs_dim,)``).
        mode
            ``"mean"`` (deterministic) or ``"sample"`` (a draw from the diagonal Gaussian, as RLlib 0.8's
            ``compute_action`` evaluated).
        rng
            Generator for ``"sample"``; a fresh unseeded one if None.
        """
        mu, log_std, single = self._outputs(obs)
        if mode == "mean":
            a = mu
        elif mode == "sample":
            rng = np.random.default_rng() if rng is None else rng
            a = mu + np.exp(log_std) * rng.standard_normal(mu.shape)
        else:
            raise ValueError(f"mode must be 'mean' or 'sample', not {mode!r}")
        return self._shape(np.clip(a, -1.0, 1.0), single)

    def save(self, path: str | Path) -> Path:
        """Byte-stable ``.npz`` (see :func:`save_npz_stable`); ``meta`` gets the network string."""
        meta = {**self.meta, "network": self.network}
        return save_npz_stable(path, npz_model_arrays(self.layers, self.input_mean, self.input_std, meta))

    @classmethod
    def load(cls, path: str | Path) -> AuthorsPolicy:
        """Read a policy written by :meth:`save`, checking its layers against the stored network string."""
        layers, mean, std, meta = load_npz_model(path)
        policy = cls(layers, meta, mean, std)
        if meta.get("network", policy.network) != policy.network:
            raise AuthorsModelError(f"{path}: meta says {meta['network']}, the arrays form {policy.network}")
        return policy
