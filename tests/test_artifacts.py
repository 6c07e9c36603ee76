"""Artifacts' JSON: byte-stable, and JSON's null for what is not a finite number."""

import json

import numpy as np

from carl_lib.artifacts import write_json


def test_json_holds_null_for_non_finite_numbers_and_plain_numbers_for_numpys(tmp_path):
    data = {
        "series": [1, 2.5, 3],  # plain numbers, kept as they are
        "gaps": [1.0, float("nan"), float("inf"), -float("inf")],
        "nested": {"pair": (np.float64(0.5), np.int64(4)), "flag": [True, None]},
        "ttc": float("inf"),
    }
    path = write_json(tmp_path / "m.json", data)
    assert json.loads(path.read_text()) == {
        "series": [1, 2.5, 3],
        "gaps": [1.0, None, None, None],
        "nested": {"pair": [0.5, 4], "flag": [True, None]},
        "ttc": None,
    }
    first = path.read_bytes()
    assert write_json(tmp_path / "m.json", dict(reversed(data.items()))).read_bytes() == first  # sorted keys
