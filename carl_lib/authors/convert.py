"""Convert the authors' trained models (a copy of ``shared/data/carl_original``) to byte-stable ``.npz``.

Output folder: one ``<policy folder name>.npz`` per RLlib policy, ``classifier.npz``, ``bc_model.npz``, the
authors' ``LICENSE`` (MIT, it must travel with the weights) and ``provenance.json``. Converting the same input
twice gives identical bytes.
"""

from __future__ import annotations

import csv
import re
from pathlib import Path
from typing import Any

import numpy as np

from carl_lib.artifacts import file_digest, write_bytes_atomic, write_json
from carl_lib.authors.networks import AuthorsPolicy, npz_model_arrays, save_npz_stable
from carl_lib.authors.observations import STAGES
from carl_lib.authors.rllib import AuthorsModelError, network_string, policy_layers, read_checkpoint, read_tune_metadata

__all__ = ["MODELS", "OBS_LAYOUTS", "POLICIES", "SOURCE_REPOSITORY", "convert_all", "read_torch_layers"]

SOURCE_REPOSITORY = "poudel-bibek/CARL"

OBS_LAYOUTS = {
    "authors_leader": "[v_rv/15, (v_lead - v_rv)/15, ((x_lead - x_rv) mod L)/260] + one-hot6(stage); the "
    "first three are -1 when the zone holds only the RV (observations.leader_observation)",
    "authors_follower": "for j in [rl_leader] + sorted(rl_0..rl_{n-2}) as strings: ((x_j - x_self) mod L)/L, "
    "(v_j - v_self)/10 (observations.follower_observation)",
    "wu_single": "[v/15, (v_lead - v)/15, ((x_lead - x) mod L)/260], front to front; 270 in training "
    "(observations.wu_observation with vehicle_length_m=0)",
    "wu_multi": "[v/15, (v_lead - v)/15, bumper gap/260]; 270 in training (observations.wu_observation)",
}

_LEADER, _WU_MULTI = "9 -> 64 -> 32 -> 16 -> 2", "3 -> 3 -> 3 -> 2"
# folder -> (policy id, expected policy network, observation layout, RVs in the platoon)
POLICIES: dict[str, tuple[str, str, str, int]] = {
    "ours_safety_leader": ("default_policy", _LEADER, "authors_leader", 1),
    "ours_efficiency_leader": ("default_policy", _LEADER, "authors_leader", 1),
    **{
        f"ours_{kind}_followers_p{p}": ("follower", f"{2 * n} -> 64 -> 32 -> 16 -> 2", "authors_follower", n)
        for kind in ("safety", "efficiency")
        for p, n in ((20, 4), (40, 9), (60, 13))
    },
    "wu_p05": ("default_policy", "3 -> 32 -> 32 -> 32 -> 2", "wu_single", 1),
    **{f"wu_p{p}": ("av", _WU_MULTI, "wu_multi", n) for p, n in ((20, 4), (40, 9), (60, 13))},
}

# output -> (file in the copy, path in the authors' repository, torch state-dict layer names, network)
MODELS: dict[str, tuple[str, str, tuple[str, ...], str]] = {
    "classifier.npz": (
        "models/ring_best_csc_model.pt",
        "ring/Ours/saved_models/ring_best_csc_model.pt",
        ("fc1", "fc2", "fc3"),
        "20 -> 32 -> 16 -> 6",
    ),
    "bc_model.npz": (
        "models/imitation_best_model.pth",
        "imitation_learning/saved_models/imitation_best_model.pth",
        ("fc1", "fc2", "fc3", "fc4"),
        "3 -> 32 -> 16 -> 8 -> 1",
    ),
}

CLASSIFIER_LAYOUT = {
    "zone_m": 50.0,
    "max_rows": 10,
    "speed_scale_mps": 10.0,
    "input": "authors: absolute speeds / 10, positions / zone",
    "activation": "relu",
}

BC_INFO = {
    "inputs": "[gap_m, v_ego_mps, v_lead_mps], in that order",
    "simulator_scaling": "the authors' ring simulator fed [gap/150, v_ego/70, v_lead/70] (bumper-to-bumper "
    "gap, unsigned speeds); mean = 0 and std = (150, 70, 70) here, so (X - mean)/std "
    "reproduces it",
    "training_scaling": "trained on I-24 data with headway/9.99785 (centre distance, headway <= 10 m) and "
    "velocities/65.557 (signed highway speeds): ring inputs are out of distribution",
    "output": "acceleration in m/s^2, unscaled (training targets clipped to [-10, 10]); used unclipped",
    "activation": "tanh after every layer but the last, which is linear; dropout (training only) dropped",
}


def _sources(src: Path) -> dict[str, dict[str, str]]:
    """SOURCES.tsv rows by folder name."""
    path = src / "SOURCES.tsv"
    if not path.is_file():
        raise AuthorsModelError(f"{path}: missing; {src} should be a copy of shared/data/carl_original")
    with path.open(newline="") as f:
        return {row["name"]: row for row in csv.DictReader(f, delimiter="\t")}


def read_torch_layers(path: str | Path, names: tuple[str, ...], expected: str) -> list[tuple[np.ndarray, np.ndarray]]:
    """The ``nn.Linear`` layers of a torch state dict as ``[(W (in, out), b), ...]`` (float32 as stored).

    Both files are legacy (pre-zip) torch serialisations of a plain ``OrderedDict`` of tensors, not pickled
    modules, so ``torch.load(weights_only=True)`` reads them: torch's own restricted unpickler, which builds
    tensors and containers only and refuses any other class. A whole-module pickle is refused, not executed.
    """
    import torch  # only needed here, for these two files

    path = Path(path)
    if not path.is_file():
        raise AuthorsModelError(f"{path}: no such torch file (expected network {expected})")
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:
        raise AuthorsModelError(
            f"{path}: not a torch state dict readable with weights_only=True "
            f"({type(err).__name__}: {err}) (expected network {expected})"
        ) from err
    if not isinstance(state, dict):
        raise AuthorsModelError(
            f"{path}: holds a {type(state).__name__}, not a state dict (expected network {expected})"
        )
    layers = []
    try:
        for name in names:
            w, b = state[f"{name}.weight"], state[f"{name}.bias"]
            layers.append((w.detach().cpu().numpy().T.copy(), b.detach().cpu().numpy().copy()))
        found = network_string(layers)
        chained = all(w.ndim == 2 and b.shape == (w.shape[1],) for w, b in layers) and all(
            a[0].shape[1] == c[0].shape[0] for a, c in zip(layers, layers[1:])
        )
    except (KeyError, AttributeError, IndexError) as err:
        raise AuthorsModelError(f"{path}: lacks layer {err} (expected network {expected})") from err
    extra = sorted(set(state) - {f"{n}.{p}" for n in names for p in ("weight", "bias")})
    if not chained or found != expected or extra:
        raise AuthorsModelError(
            f"{path}: layers form {found}{f' plus {extra}' if extra else ''} (expected network {expected})"
        )
    return layers


_Converted = tuple[dict[str, np.ndarray], dict[str, Any]]  # npz arrays and the provenance record


def _convert_policy(src: Path, name: str, row: dict[str, str], commit: str) -> _Converted:
    policy_id, expected, layout, n_rv = POLICIES[name]
    folder = src / "policies" / name
    number = re.fullmatch(r"checkpoint_(\d+)", row["checkpoint"])
    if number is None:
        raise AuthorsModelError(
            f"{src / 'SOURCES.tsv'}: checkpoint {row['checkpoint']!r} of {name} is not checkpoint_N"
        )
    ckpt = folder / f"checkpoint-{int(number.group(1))}"
    if not ckpt.is_file():
        raise AuthorsModelError(f"{ckpt}: missing (expected network {expected})")
    weights = read_checkpoint(ckpt, expected)
    if policy_id not in weights:
        raise AuthorsModelError(
            f"{ckpt}: no policy {policy_id!r}, found {sorted(weights)} (expected network {expected})"
        )
    layers = policy_layers(weights, policy_id, expected=expected, source=ckpt)
    tune = read_tune_metadata(ckpt)
    if int(tune["iteration"]) != int(number.group(1)):
        raise AuthorsModelError(f"{ckpt}.tune_metadata: iteration {tune['iteration']} is not {number.group(1)}")
    record = {
        "name": name,
        "policy_id": policy_id,
        "obs_layout": layout,
        "obs_description": OBS_LAYOUTS[layout],
        "n_rv": n_rv,
        "source_repository": SOURCE_REPOSITORY,
        "source_commit": commit,
        "source_path": row["source_dir"],
        "checkpoint": row["checkpoint"],
        "source_file": ckpt.relative_to(src).as_posix(),
        "source_sha256": file_digest(ckpt),
        "iteration": int(tune["iteration"]),
        "timesteps_total": int(tune["timesteps_total"]),
        "ray_version": str(tune["ray_version"]),
        "network": expected,
        "activation": "tanh",
        "output": "mean and log_std of a diagonal Gaussian; actions clipped to [-1, 1]",
    }
    policy = AuthorsPolicy(layers, record)  # checks the (mean, log_std) output
    return npz_model_arrays(policy.layers, policy.input_mean, policy.input_std, record), record


def _convert_model(src: Path, name: str, commit: str) -> _Converted:
    rel, repo_path, names, expected = MODELS[name]
    source = src / rel
    layers = read_torch_layers(source, names, expected)
    record: dict[str, Any] = {
        "name": name.removesuffix(".npz"),
        "source_repository": SOURCE_REPOSITORY,
        "source_commit": commit,
        "source_path": repo_path,
        "source_file": rel,
        "source_sha256": file_digest(source),
        "network": expected,
        "parameters": int(sum(w.size + b.size for w, b in layers)),
    }
    if name == "classifier.npz":
        record |= {
            "layout": CLASSIFIER_LAYOUT,
            "activation": "relu",
            "labels": list(STAGES),
            "output": "logits of the six stages; the authors took the argmax",
        }
        mean, std = None, None
    else:
        record |= {"info": BC_INFO, "activation": "tanh", "input_scale": "(X - mean)/std = simulator scaling"}
        mean, std = np.zeros(3), np.array([150.0, 70.0, 70.0])
    return npz_model_arrays(layers, mean, std, record), record


CURVE_COLUMNS = ("timesteps_total", "episode_reward_mean")


def learning_curve(path: Path) -> dict[str, list[float]]:
    """The training curve of one policy from its RLlib ``progress.csv``: environment steps and mean episode return
    per training iteration."""
    if not path.is_file():
        raise AuthorsModelError(f"{path}: missing; each policy folder should hold its progress.csv")
    with path.open(newline="") as f:
        rows = list(csv.DictReader(f))
    try:
        return {c: [float(r[c]) for r in rows] for c in CURVE_COLUMNS}
    except (KeyError, ValueError) as err:
        raise AuthorsModelError(f"{path}: no numeric {CURVE_COLUMNS} columns ({err})") from None


def convert_all(src_dir: str | Path, out_dir: str | Path) -> dict[str, Any]:
    """Convert the 12 policies, the classifier and the BC model; copy LICENSE; write their learning curves
    (``curves.json``) and ``provenance.json``.

    Parameters
    ----------
    src_dir
        A copy of ``shared/data/carl_original`` (read only).
    out_dir
        Destination folder, created if needed; its files are replaced one by one, atomically, once every
        input has been read and checked.

    Returns
    -------
    dict
        The provenance written to ``provenance.json`` (sorted keys, no timestamps, no absolute paths).

    Raises
    ------
    AuthorsModelError
        If an input is missing, unreadable or not the expected network (one line, naming the file).
    """
    src, out = Path(src_dir), Path(out_dir)
    if not src.is_dir():
        raise AuthorsModelError(f"{src}: no such folder; it should be a copy of shared/data/carl_original")
    commit_file, licence = src / "SOURCE_COMMIT", src / "LICENSE"
    for needed in (commit_file, licence):
        if not needed.is_file():
            raise AuthorsModelError(f"{needed}: missing; {src} should be a copy of shared/data/carl_original")
    commit = commit_file.read_text().strip()
    if not re.fullmatch(r"[0-9a-f]{40}", commit):
        raise AuthorsModelError(f"{commit_file}: {commit[:60]!r} is not a 40-digit commit")
    sources = _sources(src)
    # read and check everything before writing anything, so a bad input leaves out_dir as it was
    converted: dict[str, _Converted] = {}
    for name in POLICIES:
        if name not in sources:
            raise AuthorsModelError(f"{src / 'SOURCES.tsv'}: no row for {name}")
        converted[f"{name}.npz"] = _convert_policy(src, name, sources[name], commit)
    for name in MODELS:
        converted[name] = _convert_model(src, name, commit)
    curves = {name: learning_curve(src / "policies" / name / "progress.csv") for name in POLICIES}
    files: dict[str, Any] = {}
    for name, (arrays, record) in converted.items():
        files[name] = {**record, "sha256": file_digest(save_npz_stable(out / name, arrays))}
    write_bytes_atomic(out / "LICENSE", licence.read_bytes())
    files["LICENSE"] = {
        "source_file": "LICENSE",
        "sha256": file_digest(out / "LICENSE"),
        "licence": "MIT; copied unchanged, it must travel with the weights",
    }
    write_json(out / "curves.json", curves)
    files["curves.json"] = {
        "source_file": "policies/<name>/progress.csv",
        "columns": list(CURVE_COLUMNS),
        "sha256": file_digest(out / "curves.json"),
    }
    provenance = {
        "source_repository": SOURCE_REPOSITORY,
        "source_commit": commit,
        "converted_by": "carl_lib.authors.convert.convert_all",
        "files": files,
    }
    write_json(out / "provenance.json", provenance)
    return provenance


if __name__ == "__main__":  # pragma: no cover - by hand: python -m carl_lib.authors.convert SRC OUT
    import sys

    convert_all(sys.argv[1], sys.argv[2])
