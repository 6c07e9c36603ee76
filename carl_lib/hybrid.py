"""CARL's hybrid perturbations from the artifacts of notebooks 03 and 04.

Ring runs take the behavioural-cloning model (perturbed HVs at headway <= 5 m) and the data-derived duration and
frequency ranges when those notebooks have run for the profile; otherwise the profile's values and sampling at
every headway, and the returned note says so.
"""

from __future__ import annotations

import json

from carl_lib.artifacts import artifacts_root
from carl_lib.config import Config


def bc_model_file(profile: str):
    return artifacts_root() / profile / "03_imitation_model" / "bc_model.npz"


def perturbation_model_file(profile: str):
    return artifacts_root() / profile / "04_perturbations" / "perturbation_model.json"


def with_hybrid_perturbations(cfg: Config, profile: str) -> tuple[Config, dict]:
    """``cfg`` with the BC model path and the perturbation model of ``profile``'s artifacts, where they exist."""
    updates: dict = {}
    note = {"bc_model": None, "perturbation_model": None}
    bc = bc_model_file(profile)
    if bc.is_file():
        updates["bc_model_path"] = str(bc)
        note["bc_model"] = str(bc)
    model_path = perturbation_model_file(profile)
    if model_path.is_file():
        m = json.loads(model_path.read_text())
        used = {}
        if m.get("tau_min_s") is not None and m.get("tau_max_s") is not None and m["tau_min_s"] < m["tau_max_s"]:
            used.update(tau_min_s=m["tau_min_s"], tau_max_s=m["tau_max_s"])
        lo, hi = m.get("frequency_min_per_6min"), m.get("frequency_max_per_6min")
        if lo is not None and hi is not None:  # null when no vehicle was followed long enough
            used["frequency_range"] = [int(round(lo)), max(int(round(lo)), int(round(hi)))]
        updates.update(used)
        note["perturbation_model"] = {"path": str(model_path), "source": m.get("source", "data"), "used": used}
    return (cfg.replace(perturbation=updates) if updates else cfg), note
