"""Where every notebook's products live: one name per product, used by the notebooks and the library alike.

Each notebook writes under ``artifacts/<profile>/<notebook>/``; :func:`path` names a product there, and
:func:`require` also says which notebook to run when it is missing. The paper and original profiles also publish
figures and tables to ``figures/`` (:func:`published_dirs`).
"""

from __future__ import annotations

from pathlib import Path

from carl_lib.artifacts import artifacts_root, notebook_dir
from carl_lib.artifacts import require as require_file
from carl_lib.config import REPO_ROOT

FILTER = "01_car_following_filter"
HISTOGRAM = "02_idm_vs_real"
IMITATION = "03_imitation_model"
PERTURBATIONS = "04_perturbations"
CLASSIFIER = "05_congestion_classifier"
TRAINING = "06_rv_training"
RESULTS = "07_results"

PRODUCTS: dict[str, tuple[str, str]] = {
    "samples": (FILTER, "samples.parquet"),
    "bc_model": (IMITATION, "bc_model.npz"),
    "perturbation_model": (PERTURBATIONS, "perturbation_model.json"),
    "classifier": (CLASSIFIER, "classifier.npz"),
    "policies": (TRAINING, "policies"),
    "parity_policies": (TRAINING, "parity_policies"),
    "parity_rollouts": (TRAINING, "parity_rollouts"),
    "rollouts": (RESULTS, "rollouts"),
    "rollouts_fig4": (RESULTS, "rollouts_fig4"),
}
"""Product name -> (notebook, file or folder inside its artifacts folder)."""

SUMMARY = "summary.json"
META = "meta.json"

PRETRAINED_DIR = REPO_ROOT / "carl_lib" / "pretrained"
"""Policies and the classifier of the latest paper run, shipped so that notebook 07 runs without retraining."""

PUBLISHED: dict[str, tuple[str, tuple[str, ...] | None]] = {
    "paper": ("", None),
    "original": ("original", (TRAINING, RESULTS)),
}
"""Profiles that export to ``figures/``: their subfolder, and which notebooks do (None: all). Others never do."""


def folder(profile: str, notebook: str) -> Path:
    """``artifacts/<profile>/<notebook>/`` (not created)."""
    return artifacts_root() / profile / notebook


def output_dir(profile: str, notebook: str) -> Path:
    """The notebook's artifacts folder, created."""
    return notebook_dir(profile, notebook)


def path(profile: str, product: str) -> Path:
    """Where ``product`` (a key of :data:`PRODUCTS`) of ``profile`` lives."""
    try:
        notebook, name = PRODUCTS[product]
    except KeyError:
        raise KeyError(f"unknown product {product!r}; products: {sorted(PRODUCTS)}") from None
    return folder(profile, notebook) / name


def summary_path(profile: str, notebook: str) -> Path:
    return folder(profile, notebook) / SUMMARY


def require(profile: str, product: str) -> Path:
    """``path(profile, product)``, or an error naming the notebook that makes it."""
    notebook = PRODUCTS[product][0]
    return require_file(path(profile, product), f"notebook {notebook} (profile {profile})")


def published_dirs(profile: str, notebook: str = RESULTS) -> list[Path]:
    """Where ``notebook`` of ``profile`` also exports figures and tables (created): ``figures/`` for the paper
    profile, ``figures/original/`` for the original profile's results; none for other profiles, so that smoke runs
    never overwrite committed results."""
    if profile not in PUBLISHED:
        return []
    sub, notebooks = PUBLISHED[profile]
    if notebooks is not None and notebook not in notebooks:
        return []
    out = REPO_ROOT / "figures" / sub
    out.mkdir(parents=True, exist_ok=True)
    return [out]


def figure_dirs(profile: str, notebook: str, publish: bool = True) -> list[Path]:
    """The notebook's own folder, then :func:`published_dirs` unless ``publish`` is False (e.g. figures of
    synthetic stand-in data, which never go to ``figures/``)."""
    return [output_dir(profile, notebook)] + (published_dirs(profile, notebook) if publish else [])


def pct(penetration: float) -> str:
    """Folder and file tag of a penetration: 0.05 -> ``p05``, 0.2 -> ``p20``."""
    return f"p{round(penetration * 100):02d}"
