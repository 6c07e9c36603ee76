"""Notebook 07, the results: a profile as its rollouts run (notebook 03's BC model and 04's perturbation model,
notebook 06's policies with 05's classifier, else the shipped ones), Table II, Fig. 4, the claims, the parity and
the attribution; :func:`evaluation_config` is that set-up for the command line too."""

from __future__ import annotations

from carl_lib import products
from carl_lib.config import Config
from carl_lib.stages.perturbations import with_hybrid_perturbations
from carl_lib.stages.stage import Stage
from carl_lib.stages.training import with_trained_policies

EVALUATION_INPUTS = ("bc_model", "perturbation_model", "policies", "classifier")
"""What a rollout of a profile reads of the earlier stages, when they ran (:func:`evaluation_config`)."""


def evaluation_config(cfg: Config, profile: str, rl: bool = True) -> tuple[Config, dict]:
    """``cfg`` as ``profile``'s rollouts run it: the BC model and perturbation model of notebooks 03 and 04 and,
    when ``rl``, notebook 06's policies with notebook 05's classifier, else the shipped ones; and a note of what
    was used (``perturbations``, ``policies``: None without ``rl``)."""
    cfg, perturbations = with_hybrid_perturbations(cfg, profile)
    policies = None
    if rl:
        cfg, policies = with_trained_policies(cfg, profile)
    return cfg, {"perturbations": perturbations, "policies": policies}


STAGE = Stage(products.RESULTS, products=("rollouts", "rollouts_fig4"), optional=EVALUATION_INPUTS)


def flow_window_summaries(cfg: Config, method: str, bc_model=None, backend: str = "twin") -> dict[int, dict]:
    """Our rollouts of one of the authors' 5 % policies (:data:`~carl_lib.reporting.flow_reference.POLICIES`) on
    FLOW's seeds' numbers, summarised per FLOW window (:func:`~carl_lib.reporting.flow_reference.window_summary`):
    by seed. CARL's leaders carry the classifier's stage of every step, as the authors' driver sees it."""
    import numpy as np

    from carl_lib.authors.drivers import AuthorsCarlDriver
    from carl_lib.evaluation.methods import get_method
    from carl_lib.evaluation.rollout import profile_bc_model, simulate_batch
    from carl_lib.reporting import flow_reference as ref

    seeds = list(ref.SEEDS)
    bc_model = bc_model if bc_model is not None else profile_bc_model(cfg)
    recs = simulate_batch(cfg, method, 0.05, seeds, bc_model=bc_model, backend=backend)
    carl = not get_method(method).wu_type  # CARL's leaders: the classifier's stages too
    stager = AuthorsCarlDriver(cfg, "safety", 0.05, np.random.default_rng(0)) if carl else None
    return {
        s: ref.window_summary(
            r.speed, r.gap, r.info.get("held_steps"), stager.stage(r.travelled, r.speed) if stager else None
        )
        for s, r in zip(seeds, recs)
    }


def publish_comparison(out=None, say=None) -> list:
    """The comparison of the committed Table II of every published profile (``figures/table2.csv``,
    ``figures/<profile>/table2.csv``, their flags and per-seed results) with the paper's and FLOW's: the claims
    judged with their evidence, the identification and the side-by-side table, into ``out`` (default
    ``figures/``); ``say`` hears what was missing. Notebook 07 of a published profile and ``python -m carl_lib
    compare`` both make it."""
    from pathlib import Path

    import pandas as pd

    from carl_lib.config import REPO_ROOT
    from carl_lib.reporting.compare import PROFILES, export
    from carl_lib.reporting.flow_reference import flow_seeds_table, flow_table2
    from carl_lib.reporting.tables import read_flags

    say = say or (lambda text: None)
    figures = REPO_ROOT / "figures"
    tables, flags, seeds = {}, {}, {}
    for profile in PROFILES:
        path = figures / ("" if profile == "paper" else profile) / "table2.csv"
        if not path.is_file():
            say(f"note: no {path} (the {profile} profile's notebook 07 has not published): no columns of it")
            continue
        tables[profile] = pd.read_csv(path)
        flags[profile] = read_flags(path.with_name("table2_flags.csv"))
        if path.with_name("table2_seeds.csv").is_file():
            seeds[profile] = pd.read_csv(path.with_name("table2_seeds.csv"))
        else:
            say(f"note: no per-seed results beside {path}: no claims or identification of {profile}")
    return export(tables, Path(out) if out else figures, flow_table2(), flags, seeds, flow_seeds_table())
