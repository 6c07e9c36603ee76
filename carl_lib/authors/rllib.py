"""Read the authors' RLlib 0.8 checkpoints without Ray, TensorFlow or arbitrary unpickling.

A checkpoint ``checkpoint-N`` is a pickle of ``{"worker": bytes, "optimizer": ..., "trainer_state": ...}``
whose ``"worker"`` bytes are a second pickle of ``{"filters": {policy_id: NoFilter},
"state": {policy_id: {name: ndarray}}}``. Both are read with :class:`RestrictedUnpickler`, which builds NumPy
arrays and nothing else: Ray classes become inert placeholders and every other global is refused.
"""

from __future__ import annotations

import importlib.util
import io
import pickle
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "AuthorsModelError",
    "RayPlaceholder",
    "RestrictedUnpickler",
    "find_checkpoint",
    "network_string",
    "policy_layers",
    "read_checkpoint",
    "read_tune_metadata",
    "restricted_loads",
]

# NumPy 2 moved numpy.core to numpy._core; the pickles were written by NumPy 1.18.
_NUMPY_CORE = "numpy._core" if importlib.util.find_spec("numpy._core") is not None else "numpy.core"

# The only globals the twelve checkpoints name besides ray.* (checked with pickletools): what an ndarray
# pickle needs. builtins and collections are not needed by these files, so none are allowed.
_ALLOWED = {
    (f"{_NUMPY_CORE}.multiarray", "_reconstruct"),
    ("numpy", "ndarray"),
    ("numpy", "dtype"),
}


class AuthorsModelError(ValueError):
    """An input file of the authors' models is missing, unreadable or not the expected network.

    The message is always one line and names the file.
    """

    def __init__(self, message: str):
        super().__init__(" ".join(str(message).split()))


class RayPlaceholder:
    """Stands in for any ``ray.*`` class (the observation filters, which hold no weights)."""

    ray_name = "ray"

    def __init__(self, *args: Any, **kwargs: Any):
        pass

    def __setstate__(self, state: Any) -> None:
        pass  # NoFilter carries no state worth keeping

    def __repr__(self) -> str:
        return f"<placeholder for {self.ray_name}>"


_PLACEHOLDERS: dict[str, type] = {}


def _placeholder(qualname: str) -> type:
    """One placeholder subclass per Ray name, so a loaded object still says what it replaced."""
    if qualname not in _PLACEHOLDERS:
        _PLACEHOLDERS[qualname] = type(qualname.rsplit(".", 1)[-1], (RayPlaceholder,), {"ray_name": qualname})
    return _PLACEHOLDERS[qualname]


class RestrictedUnpickler(pickle.Unpickler):
    """Unpickler that only builds NumPy arrays; ``ray.*`` classes become :class:`RayPlaceholder`.

    Raises
    ------
    AuthorsModelError
        For any other global, naming it as ``module.name``.
    """

    def find_class(self, module: str, name: str) -> Any:
        if module == "ray" or module.startswith("ray."):
            return _placeholder(f"{module}.{name}")
        mapped = module
        if module == "numpy.core" or module.startswith("numpy.core."):
            mapped = _NUMPY_CORE + module[len("numpy.core") :]
        if (mapped, name) not in _ALLOWED:
            raise AuthorsModelError(f"refusing to load forbidden class {module}.{name}")
        return super().find_class(mapped, name)


def restricted_loads(data: bytes) -> Any:
    """Unpickle ``data`` with :class:`RestrictedUnpickler`."""
    return RestrictedUnpickler(io.BytesIO(data)).load()


def _fail(path: Path, what: str, expected: str | None) -> AuthorsModelError:
    tail = f" (expected network {expected})" if expected else ""
    return AuthorsModelError(f"{path}: {what}{tail}")


def find_checkpoint(path: str | Path, expected: str | None = None) -> Path:
    """The ``checkpoint-N`` file itself, or the single one inside a policy folder."""
    path = Path(path)
    if path.is_file():
        return path
    if not path.exists():
        raise _fail(path, "no such policy folder or checkpoint", expected)
    found = sorted(p for p in path.glob("checkpoint-*") if re.fullmatch(r"checkpoint-\d+", p.name))
    if len(found) != 1:
        raise _fail(path, f"expected exactly one checkpoint-N file, found {len(found)}", expected)
    return found[0]


def read_checkpoint(path: str | Path, expected: str | None = None) -> dict[str, dict[str, np.ndarray]]:
    """Weights of every policy in an RLlib 0.8 checkpoint.

    Parameters
    ----------
    path
        A ``checkpoint-N`` file or the policy folder holding it.
    expected
        Network string named in error messages, e.g. ``"9 -> 64 -> 32 -> 16 -> 2"``.

    Returns
    -------
    dict
        ``{policy_id: {"<policy_id>/fc_1/kernel": ndarray, ...}}``.

    Raises
    ------
    AuthorsModelError
        If the file is missing, truncated, corrupt, names a forbidden class or holds no weights.
    """
    ckpt = find_checkpoint(path, expected)
    try:
        outer = restricted_loads(ckpt.read_bytes())
        if not isinstance(outer, dict) or not isinstance(outer.get("worker"), bytes):
            raise AuthorsModelError("no 'worker' pickle inside")
        worker = restricted_loads(outer["worker"])
        if not isinstance(worker, dict) or not isinstance(worker.get("state"), dict):
            raise AuthorsModelError("worker pickle has no 'state' dict")
    except AuthorsModelError as err:
        raise _fail(ckpt, f"not a readable RLlib 0.8 checkpoint: {err}", expected) from err
    except Exception as err:  # truncated or corrupt pickles raise many different types
        raise _fail(ckpt, f"corrupt or truncated pickle ({type(err).__name__}: {err})", expected) from err
    out: dict[str, dict[str, np.ndarray]] = {}
    for pid, weights in worker["state"].items():
        if not isinstance(weights, dict) or not all(isinstance(a, np.ndarray) for a in weights.values()):
            raise _fail(ckpt, f"policy {pid!r} state is not a dict of arrays", expected)
        out[str(pid)] = {str(k): np.asarray(a) for k, a in weights.items()}
    if not out:
        raise _fail(ckpt, "checkpoint holds no policy weights", expected)
    return out


def read_tune_metadata(path: str | Path) -> dict[str, Any]:
    """The ``checkpoint-N.tune_metadata`` dict (iteration, timesteps_total, ray_version, ...).

    ``path`` may be the metadata file, its checkpoint or the policy folder.
    """
    path = Path(path)
    if path.is_dir():
        path = find_checkpoint(path)
    if not path.name.endswith(".tune_metadata"):
        path = path.with_name(path.name + ".tune_metadata")
    if not path.is_file():
        raise AuthorsModelError(f"{path}: no such tune metadata file")
    try:
        meta = restricted_loads(path.read_bytes())
    except Exception as err:
        raise AuthorsModelError(f"{path}: unreadable tune metadata ({type(err).__name__}: {err})") from err
    if not isinstance(meta, dict) or "iteration" not in meta:
        raise AuthorsModelError(f"{path}: tune metadata is not a dict with an 'iteration'")
    return meta


def network_string(layers: list[tuple[np.ndarray, np.ndarray]]) -> str:
    """``"in -> h1 -> ... -> out"`` for a list of ``(W (in, out), b)``."""
    return " -> ".join(str(n) for n in [layers[0][0].shape[0]] + [w.shape[1] for w, _ in layers])


def policy_layers(
    weights: Mapping[str, Any], policy_id: str, *, expected: str | None = None, source: str | Path | None = None
) -> list[tuple[np.ndarray, np.ndarray]]:
    """The policy network's layers ``fc_1 ... fc_k, fc_out`` as ``[(W (in, out), b), ...]``.

    The value network (``fc_value_*``, ``value_out``) is ignored.

    Parameters
    ----------
    weights
        What :func:`read_checkpoint` returns, or one policy's ``{name: ndarray}`` from it.
    policy_id
        ``"default_policy"``, ``"follower"`` or ``"av"``.
    expected
        If given, the network string the layers must form, e.g. ``"3 -> 3 -> 3 -> 2"``.
    source
        File named in error messages.

    Raises
    ------
    AuthorsModelError
        If a layer is missing, shapes do not chain, or the network differs from ``expected``.
    """
    where = source if source is not None else f"policy {policy_id}"
    inner = weights.get(policy_id) if isinstance(weights.get(policy_id), Mapping) else weights
    prefix = f"{policy_id}/"
    hidden = sorted(int(m.group(1)) for k in inner if (m := re.fullmatch(re.escape(prefix) + r"fc_(\d+)/kernel", k)))
    if not hidden or hidden != list(range(1, len(hidden) + 1)):
        raise _fail(where, f"policy {policy_id!r} has hidden layers {hidden}, not fc_1..fc_k", expected)
    layers = []
    for name in [f"fc_{i}" for i in hidden] + ["fc_out"]:
        kernel, bias = inner.get(f"{prefix}{name}/kernel"), inner.get(f"{prefix}{name}/bias")
        if kernel is None or bias is None:
            raise _fail(where, f"policy {policy_id!r} lacks {name} kernel or bias", expected)
        kernel, bias = np.asarray(kernel), np.asarray(bias)
        if kernel.ndim != 2 or bias.shape != (kernel.shape[1],):
            raise _fail(where, f"{name} kernel {kernel.shape} and bias {bias.shape} do not match", expected)
        if layers and layers[-1][0].shape[1] != kernel.shape[0]:
            raise _fail(
                where, f"{name} takes {kernel.shape[0]} inputs after {layers[-1][0].shape[1]} outputs", expected
            )
        layers.append((kernel, bias))
    found = network_string(layers)
    if layers[-1][0].shape[1] % 2:
        raise _fail(where, f"fc_out has an odd number of outputs ({found}), not (mean, log_std)", expected)
    if expected is not None and found != expected:
        raise _fail(where, f"policy {policy_id!r} is {found}", expected)
    return layers
