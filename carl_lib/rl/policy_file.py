"""Reading a saved policy (a stable-baselines3 zip) as data: nothing in the file runs.

SB3's own ``PPO.load`` unpickles the ``:serialized:`` entries of the zip's ``data`` member with cloudpickle, and
passes some plain entries on (an ``env`` id reaches ``gym.make``, which imports the module it names), so a zip
handed to a user could run code on load. Here SB3's loader is never called: the suite builds the policy itself (an
``ActorCriticPolicy`` with tanh MLPs, the layer sizes read from the weights, the observation size from the first
layer, the action bound the file records in plain JSON, ``carl_action_bound``, written by
:func:`make_sb3_zip_stable`, this module's writer) and loads ``policy.pth`` into it with
``torch.load(weights_only=True)``. Of ``data`` only that number is read. A zip whose pickled entries would import
anything the suite's own policy files never import (an ``os.system`` payload) is refused all the same, with one
line naming the file and the entry, so that a tampered file is not used as if nothing were wrong.
"""

from __future__ import annotations

import base64
import binascii
import io
import json
import pickletools
import warnings
import zipfile
from pathlib import Path

import gymnasium as gym
import numpy as np

from carl_lib.artifacts import check_shipped, write_bytes_atomic, zip_bytes_stable
from carl_lib.limits import MAX_ACTION_BOUND, LimitError, check_file_size, checked_zip, loads_json, read_member

ALLOWED_GLOBALS = {
    ("numpy", "dtype"),
    ("numpy._core.numeric", "_frombuffer"),
    ("numpy.random._pickle", "__generator_ctor"),
    ("numpy.random._pickle", "__bit_generator_ctor"),
    ("numpy.random._pcg64", "PCG64"),
    ("numpy.random.bit_generator", "__pyx_unpickle_SeedSequence"),
    ("numpy.random.bit_generator", "SeedSequence"),
    ("gymnasium.spaces.box", "Box"),
    ("stable_baselines3.common.utils", "FloatSchedule"),
    ("stable_baselines3.common.utils", "ConstantSchedule"),
    ("stable_baselines3.common.policies", "ActorCriticPolicy"),
    ("stable_baselines3.common.buffers", "RolloutBuffer"),
    ("collections", "deque"),
    ("torch.nn.modules.activation", "Tanh"),
}
"""What the pickled entries of the suite's own policy files import (spaces, schedules, buffers, the policy
class). They are never unpickled; an entry that imports anything else marks a file that is not what it claims."""
REQUIRED_MEMBERS = ("data", "policy.pth")


class PolicyFileError(ValueError):
    """A policy file that is not one, or carries more than a policy needs; the message names the file."""


def spaces(bound: float, obs_dim: int, n_agents: int | None = None) -> tuple[gym.spaces.Box, gym.spaces.Box]:
    """Observation and action spaces of one agent, or of ``n_agents`` stacked (shapes (n, obs_dim) and (n,))."""
    obs_shape, act_shape = ((obs_dim,), (1,)) if n_agents is None else ((n_agents, obs_dim), (n_agents,))
    obs = gym.spaces.Box(-np.inf, np.inf, shape=obs_shape, dtype=np.float32)
    return obs, gym.spaces.Box(-bound, bound, shape=act_shape, dtype=np.float32)


STRING_OPS = ("SHORT_BINUNICODE", "BINUNICODE", "BINUNICODE8", "UNICODE", "STRING", "SHORT_BINSTRING", "BINSTRING")


def _pickle_globals(blob: bytes) -> set[tuple[str, str]]:
    """The (module, name) pairs a pickle imports, read from its opcodes without running it: the stack and the memo
    are followed symbolically (strings as themselves, anything else as None), as pickle's machine would fill them."""
    found: set[tuple[str, str]] = set()
    stack: list = []
    memo: dict = {}
    mark = pickletools.markobject
    for op, arg, _ in pickletools.genops(blob):
        if op.name == "STACK_GLOBAL":
            name, module = (stack.pop() if stack else None), (stack.pop() if stack else None)
            found.add((str(module), str(name)))
            stack.append(None)
            continue
        if op.name in ("GLOBAL", "INST"):
            module, _, name = str(arg).partition(" ")
            found.add((module, name))
        if op.name == "MEMOIZE":
            memo[len(memo)] = stack[-1] if stack else None
            continue
        if op.name in ("PUT", "BINPUT", "LONG_BINPUT"):
            memo[arg] = stack[-1] if stack else None
            continue
        if op.name in ("GET", "BINGET", "LONG_BINGET"):
            stack.append(memo.get(arg))
            continue
        for item in reversed(op.stack_before):  # pop what the opcode takes, to its mark if it takes one
            if item is mark:
                while stack and stack[-1] is not mark:
                    stack.pop()
            if stack:
                stack.pop()
        for item in op.stack_after:
            stack.append(mark if item is mark else (arg if op.name in STRING_OPS else None))
    return found


def read_data(path: Path) -> dict:
    """The ``data`` member of a policy zip as JSON, after checking what its pickled entries would import."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such policy file")
    try:
        check_file_size(path)
        with zipfile.ZipFile(path) as zf:
            checked_zip(zf, path)  # every entry's declared size, before any is read
            missing = [m for m in REQUIRED_MEMBERS if m not in zf.namelist()]
            if missing:
                raise PolicyFileError(f"{path}: not a policy file (no {', '.join(missing)} in the zip)")
            data = loads_json(read_member(zf, "data", path), f"{path}: entry 'data'")
    except LimitError as err:
        raise PolicyFileError(str(err)) from None
    except (zipfile.BadZipFile, OSError) as err:
        raise PolicyFileError(f"{path}: not a readable zip ({err}); retrain it or restore it") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise PolicyFileError(f"{path}: its data member is not JSON ({err})") from None
    if not isinstance(data, dict):
        raise PolicyFileError(f"{path}: its data member is not a JSON object")
    for key, value in data.items():
        if not (isinstance(value, dict) and ":serialized:" in value):
            continue
        try:
            blob = base64.b64decode(value[":serialized:"], validate=True)
            imported = _pickle_globals(blob)
        except (binascii.Error, ValueError, TypeError) as err:
            raise PolicyFileError(f"{path}: entry {key!r} of its data is not a readable pickle ({err})") from None
        foreign = sorted(f"{m}.{n}" for m, n in imported - ALLOWED_GLOBALS)
        if foreign:
            raise PolicyFileError(
                f"{path}: entry {key!r} of its data would import {', '.join(foreign)[:200]}, which the suite's policy "
                "files never import: refused as tampered (nothing in it was run; a file saved by another SB3 or "
                "NumPy: train it again here)"
            )
    return data


def _weights(path: Path) -> dict:
    import torch

    try:
        with zipfile.ZipFile(path) as zf:
            blob = read_member(zf, "policy.pth", path)
    except LimitError as err:
        raise PolicyFileError(str(err)) from None
    except (zipfile.BadZipFile, OSError) as err:  # a damaged entry: its CRC or its inflated size
        raise PolicyFileError(f"{path}: not a readable zip ({err}); retrain it or restore it") from None
    try:
        return torch.load(io.BytesIO(blob), map_location="cpu", weights_only=True)
    except Exception as err:  # torch raises its own unpickling errors for anything but tensors
        raise PolicyFileError(f"{path}: policy.pth holds more than weights ({str(err)[:200]})") from None


def _layer_sizes(state: dict, prefix: str) -> list[int]:
    """Hidden layer widths of one of an SB3 MLP's nets (``mlp_extractor.policy_net`` or ``value_net``)."""
    return [int(state[key].shape[0]) for key in _layer_keys(state, prefix)]


def _layer_keys(state: dict, prefix: str) -> list[str]:
    """The weight entries of one of an SB3 MLP's nets, in layer order."""
    keys = [k for k in state if k.startswith(prefix) and k.endswith(".weight")]
    index = {k: k[len(prefix) : -len(".weight")] for k in keys}
    if not all(i.isdigit() for i in index.values()):
        raise PolicyFileError(f"entries {sorted(keys)[:4]} are not the layers of an MLP")
    return sorted(keys, key=lambda k: int(index[k]))


def _check_weights(path: Path, state: dict, obs_dim: int | None) -> None:
    """Refuse weights that are not the data of a tanh MLP actor-critic of one action: every entry a finite float
    tensor, each layer taking what the one before gives, the heads one output each, and the first layers taking
    ``obs_dim`` observations (None: the file's own); one line naming the file and the entry."""
    import torch

    for key, value in state.items():
        if not isinstance(value, torch.Tensor) or not value.is_floating_point():
            raise PolicyFileError(f"{path}: entry {key!r} of policy.pth is not a float tensor")
        if not torch.isfinite(value).all():
            raise PolicyFileError(f"{path}: entry {key!r} of policy.pth holds NaN or infinite values")

    def shape(key: str, expected: tuple[int | None, ...]) -> None:
        found = tuple(state[key].shape)
        if len(found) != len(expected) or any(e is not None and f != e for f, e in zip(found, expected)):
            want = "(" + ", ".join("n" if e is None else str(e) for e in expected) + ")"
            raise PolicyFileError(f"{path}: entry {key!r} of policy.pth has shape {found}, the network needs {want}")

    first = state["mlp_extractor.policy_net.0.weight"]
    width = obs_dim if obs_dim is not None else (int(first.shape[1]) if first.ndim == 2 else None)
    last = {}
    for net in ("policy_net", "value_net"):
        prefix = f"mlp_extractor.{net}."
        try:
            keys = _layer_keys(state, prefix)
        except PolicyFileError as err:
            raise PolicyFileError(f"{path}: {err}") from None
        given: int | None = width
        for key in keys:
            shape(key, (None, given))
            given = int(state[key].shape[0])
            bias = key[: -len("weight")] + "bias"
            if bias in state:  # a missing one: load_state_dict names it
                shape(bias, (given,))
        last[net] = given
    for key, expected in (
        ("action_net.weight", (1, last["policy_net"])),
        ("action_net.bias", (1,)),
        ("value_net.weight", (1, last["value_net"])),
        ("value_net.bias", (1,)),
        ("log_std", (1,)),
    ):
        if key in state:
            shape(key, expected)


def action_bound(path: Path, data: dict, profile_bound: float) -> float:
    """The action bound the policy trained with, as its file records it; a file without one (made before the
    suite recorded it) is taken to have trained with the profile's, and a warning says so."""
    recorded = data.get("carl_action_bound")
    if recorded is None:
        warnings.warn(f"{path} records no action bound: taking the profile's, +-{profile_bound}", stacklevel=3)
        return float(profile_bound)
    if isinstance(recorded, bool) or not isinstance(recorded, (int, float)) or not 0 < recorded < float("inf"):
        raise PolicyFileError(f"{path}: its carl_action_bound is {str(recorded)[:40]!r}, not a positive number")
    if recorded > MAX_ACTION_BOUND:  # no car accelerates at that: a file damaged or made for something else
        raise PolicyFileError(
            f"{path}: its carl_action_bound is {recorded}, more than {MAX_ACTION_BOUND} m/s2, no vehicle's bound"
        )
    return float(recorded)


def load_actor_critic(path: Path, profile_bound: float, obs_dim: int | None = None):
    """The policy of a zip as an SB3 ``ActorCriticPolicy`` built by the suite around the file's weights, in eval
    mode; nothing in the file is unpickled or imported. ``profile_bound``: the profile's RV acceleration bound,
    used for a file that does not record the bound it trained with; ``obs_dim``: the size of the observations it
    will be given, which its first layers must take (None: whatever they take)."""
    import torch
    from stable_baselines3.common.policies import ActorCriticPolicy

    path = Path(path)
    check_shipped(path)
    data = read_data(path)
    state = _weights(path)
    needed = ("mlp_extractor.policy_net.0.weight", "action_net.weight")
    if not isinstance(state, dict) or any(key not in state for key in needed):
        raise PolicyFileError(f"{path}: its weights are not an MLP actor-critic's")
    _check_weights(path, state, obs_dim)
    obs_dim = int(state["mlp_extractor.policy_net.0.weight"].shape[1])
    observation_space, action_space = spaces(action_bound(path, data, profile_bound), obs_dim)
    arch = dict(pi=_layer_sizes(state, "mlp_extractor.policy_net."), vf=_layer_sizes(state, "mlp_extractor.value_net."))
    policy = ActorCriticPolicy(
        observation_space, action_space, lambda _: 0.0, net_arch=arch, activation_fn=torch.nn.Tanh
    )
    try:
        policy.load_state_dict(state)
    except (RuntimeError, KeyError) as err:  # a state dict that does not fit the network its shapes describe
        raise PolicyFileError(f"{path}: its weights do not fit an MLP actor-critic ({str(err)[:200]})") from None
    policy.set_training_mode(False)
    return policy


# The writer: what training saves, in the form the reader above takes.

VOLATILE_SB3_DATA = ("start_time", "tensorboard_log", "lr_schedule")
"""Fields of a saved SB3 model's ``data`` member that name the run, not the model: wall clock, log folder, and
the learning-rate schedule (a pickled function, with its source path; SB3 rebuilds it from ``learning_rate``)."""


def make_sb3_zip_stable(path: Path, action_bound: float) -> Path:
    """Rewrite a saved stable-baselines3 model so that equal weights give equal bytes: fixed entry dates, no
    wall-clock fields in ``data``, no ``system_info.txt`` (host and versions; provenance records the versions);
    and record in plain JSON the action bound it trained with (``carl_action_bound``), which the suite's loader
    reads instead of the pickled action space. Applied twice, the same bytes."""
    import zipfile

    with zipfile.ZipFile(path) as zf:
        members = {name: zf.read(name) for name in zf.namelist() if name != "system_info.txt"}
    if "data" in members:
        data = json.loads(members["data"])
        for key in VOLATILE_SB3_DATA:
            data.pop(key, None)
        for key, value in data.items():  # pickled objects: SB3 reads ":serialized:" only; the rest is a description
            if isinstance(value, dict) and ":serialized:" in value:  # whose reprs hold memory addresses
                data[key] = {k: value[k] for k in (":type:", ":serialized:") if k in value}
        data["carl_action_bound"] = float(action_bound)
        members["data"] = json.dumps(data, indent=4, sort_keys=True).encode()
    return write_bytes_atomic(Path(path), zip_bytes_stable(members))
