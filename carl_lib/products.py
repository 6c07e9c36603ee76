"""Where every notebook's products live: one name per product, used by the notebooks and the library alike.

Each notebook writes under ``artifacts/<profile>/<notebook>/``; :func:`path` names a product there. A run is
complete once its last cell writes ``summary.json``, which records the digest of every product; a notebook that
starts again removes its old summary first (:func:`output_dir`). Downstream, :func:`require` reads only products
of a complete run that still match it, and says which notebook to run otherwise, so a rerun that stopped half-way
never passes its half-written products on. The paper, original and original_head profiles also publish figures and
tables to ``figures/`` (:func:`published_dirs`).
"""

from __future__ import annotations

from pathlib import Path

from carl_lib.artifacts import (
    PRETRAINED_DIR,
    MissingArtifactError,
    artifacts_root,
    file_digest,
    notebook_dir,
    read_json,
)
from carl_lib.artifacts import require as require_file
from carl_lib.config import REPO_ROOT, check_profile_name

FILTER = "01_car_following_filter"
HISTOGRAM = "02_idm_vs_real"
IMITATION = "03_imitation_model"
PERTURBATIONS = "04_perturbations"
CLASSIFIER = "05_congestion_classifier"
TRAINING = "06_rv_training"
RESULTS = "07_results"
SWEEP = "08_beyond_the_paper"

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
    "rollouts_sweep": (SWEEP, "rollouts"),
}
"""Product name -> (notebook, file or folder inside its artifacts folder)."""

SUMMARY = "summary.json"

SHIPS_POLICIES = ("paper", "original")
"""Profiles whose notebook 06 ships its policies and classifier (:func:`pretrained_dir`), so that notebook 07 runs
without retraining."""

PUBLISHED: dict[str, tuple[str, tuple[str, ...] | None]] = {
    "paper": ("", None),
    "original": ("original", (TRAINING, RESULTS)),
    "original_head": ("original_head", (RESULTS,)),
}
"""Profiles that export to ``figures/``: their subfolder, and which notebooks do (None: all). Others never do."""


def folder(profile: str, notebook: str) -> Path:
    """``artifacts/<profile>/<notebook>/`` (not created)."""
    return artifacts_root() / check_profile_name(profile) / notebook


class IncompleteRunError(MissingArtifactError):
    """A product that is not the one its notebook's last complete run made."""


def output_dir(profile: str, notebook: str) -> Path:
    """The notebook's artifacts folder, created, at the start of a run: the summary of the previous run goes, so
    that until this run completes nothing downstream takes the folder's products for a complete run's."""
    folder = notebook_dir(profile, notebook)
    (folder / SUMMARY).unlink(missing_ok=True)
    return folder


def summary(profile: str, notebook: str) -> dict:
    """The summary of ``notebook``'s last complete run, or an error that says to run it."""
    path = summary_path(profile, notebook)
    if not path.is_file():
        raise IncompleteRunError(f"notebook {notebook} (profile {profile}) has no complete run: run it first")
    return read_json(path)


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
    """``path(profile, product)`` as its notebook's last complete run made it, or an error naming the notebook to
    run (missing, no complete run, or changed since: a later run stopped half-way)."""
    notebook, name = PRODUCTS[product]
    found = require_file(path(profile, product), f"notebook {notebook} (profile {profile})")
    recorded = summary(profile, notebook).get("products")
    stale = IncompleteRunError(
        f"{found} is not what notebook {notebook}'s last complete run made (a later run stopped half-way, or "
        f"the run predates product digests): rerun notebook {notebook} (profile {profile})"
    )
    if recorded is None:
        raise stale
    if found.is_dir():  # a folder product: every file the run recorded under it, unchanged
        inside = {k: v for k, v in recorded.items() if k.startswith(name + "/")}
        if any(not (found.parent / k).is_file() or file_digest(found.parent / k) != v for k, v in inside.items()):
            raise stale
    elif recorded.get(name) != file_digest(found):
        raise stale
    return found


def as_made(profile: str, notebook: str, name: str) -> Path | None:
    """``name`` in ``notebook``'s folder as its last complete run made it (its digest the one ``summary.json``
    records); None where the run made no such file; an error where the file differs from the record (edited by
    hand, or left by a later run that stopped half-way)."""
    found = folder(profile, notebook) / name
    if not found.is_file():
        return None
    recorded = summary(profile, notebook).get("products") or {}
    if recorded.get(name) != file_digest(found):
        raise IncompleteRunError(
            f"{found} is not what notebook {notebook}'s last complete run made (its digest differs from that run's "
            f"{SUMMARY}): rerun notebook {notebook} (profile {profile}), or restore the file"
        )
    return found


def complete(profile: str, product: str) -> Path | None:
    """The product of its notebook's last complete run, or None if the notebook never made it (optional inputs);
    a product that a later, unfinished run left behind is an error, not silently skipped."""
    if not path(profile, product).exists():
        return None
    return require(profile, product)


def published_dirs(profile: str, notebook: str = RESULTS) -> list[Path]:
    """Where ``notebook`` of ``profile`` also exports figures and tables (created): ``figures/`` for the paper
    profile, ``figures/<profile>/`` for the results of the original profile and of ``original_head``; none for
    other profiles, so that smoke runs never overwrite committed results."""
    if profile not in PUBLISHED:
        return []
    sub, notebooks = PUBLISHED[profile]
    if notebooks is not None and notebook not in notebooks:
        return []
    out = REPO_ROOT / "figures" / sub
    out.mkdir(parents=True, exist_ok=True)
    return [out]


def pretrained_dir(profile: str) -> Path | None:
    """Where ``profile``'s trained policies ship: ``carl_lib/pretrained`` for the paper profile, its own subfolder
    for the other profiles of :data:`SHIPS_POLICIES`, None for the rest (a smoke run never overwrites them)."""
    if profile not in SHIPS_POLICIES:
        return None
    return PRETRAINED_DIR if profile == "paper" else PRETRAINED_DIR / profile


def figure_dirs(profile: str, notebook: str, publish: bool = True) -> list[Path]:
    """The notebook's own folder, then :func:`published_dirs` unless ``publish`` is False (e.g. figures of
    synthetic stand-in data, which never go to ``figures/``)."""
    return [notebook_dir(profile, notebook)] + (published_dirs(profile, notebook) if publish else [])
