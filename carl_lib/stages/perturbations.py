"""The perturbations a ring run of a profile takes from notebooks 03 and 04: the behavioural-cloning model (HVs
perturbed at headway <= 5 m) when notebook 03 has run for the profile, else sampling at every headway, and notebook
04's measured ranges as ``perturbation.data_ranges`` says (:mod:`carl_lib.perturbation.hybrid`). The returned note
says what was used.
"""

from __future__ import annotations

from carl_lib import products
from carl_lib.artifacts import read_json
from carl_lib.config import Config
from carl_lib.perturbation.hybrid import data_ranges, ranges_apply
from carl_lib.stages.stage import Stage


def perturbation_model_file(profile: str):
    """Where notebook 04 writes the perturbation model (before its ring run, which reads it)."""
    return products.path(profile, "perturbation_model")


def with_hybrid_perturbations(cfg: Config, profile: str, perturbation_model: dict | None = None) -> tuple[Config, dict]:
    """``cfg`` with the BC model path and the perturbation model of ``profile``'s artifacts, where the last complete
    runs of notebooks 03 and 04 made them; ``perturbation_model`` instead of notebook 04's (its own run uses it)."""
    rule = cfg.perturbation.data_ranges  # the loader checked it is one of hybrid.DATA_RANGES
    updates: dict = {}
    note = {"bc_model": None, "perturbation_model": None}
    bc = products.complete(profile, "bc_model")
    if cfg.perturbation.bc_model_path:  # the profile names its model (e.g. the authors'): it stays
        note["bc_model"] = cfg.perturbation.bc_model_path
    elif bc is not None:
        updates["bc_model_path"] = str(bc)
        note["bc_model"] = str(bc)
    model_path = (
        perturbation_model_file(profile)
        if perturbation_model is not None
        else products.complete(profile, "perturbation_model")
    )
    if model_path is not None:
        m = perturbation_model if perturbation_model is not None else read_json(model_path)
        used = data_ranges(m) if ranges_apply(rule, m) else {}
        updates.update(used)
        note["perturbation_model"] = {
            "path": str(model_path),
            "source": m.get("source", "data"),
            "ranges_used": bool(used),
            "used": used,
        }
    return (cfg.replace(perturbation=updates) if updates else cfg), note


STAGE = Stage(products.PERTURBATIONS, products=("perturbation_model",), optional=("samples", "bc_model"))
"""Notebook 04: the perturbation model (from the samples when notebook 01 ran), and one perturbed ring run with
notebook 03's BC model when it ran."""
