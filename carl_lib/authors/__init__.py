"""The original CARL authors' trained models, read without Ray and run in NumPy.

- :mod:`~carl_lib.authors.rllib`: restricted reading of RLlib 0.8 checkpoints.
- :mod:`~carl_lib.authors.networks`: :class:`AuthorsPolicy` and the byte-stable ``.npz`` layout.
- :mod:`~carl_lib.authors.observations`: the observations the networks expect, from ring state arrays.
- :mod:`~carl_lib.authors.convert`: :func:`convert_all`, a copy of ``shared/data/carl_original`` to ``.npz``.
"""

from carl_lib.authors.convert import convert_all
from carl_lib.authors.networks import AuthorsPolicy, forward_mlp, load_npz_model, save_npz_stable
from carl_lib.authors.observations import (
    follower_columns,
    follower_observation,
    follower_order,
    leader_observation,
    wu_observation,
    zone_matrix,
    zone_occupied,
)
from carl_lib.authors.rllib import AuthorsModelError, policy_layers, read_checkpoint, read_tune_metadata

__all__ = [
    "AuthorsModelError",
    "AuthorsPolicy",
    "convert_all",
    "follower_columns",
    "follower_observation",
    "follower_order",
    "forward_mlp",
    "leader_observation",
    "load_npz_model",
    "policy_layers",
    "read_checkpoint",
    "read_tune_metadata",
    "save_npz_stable",
    "wu_observation",
    "zone_matrix",
    "zone_occupied",
]
