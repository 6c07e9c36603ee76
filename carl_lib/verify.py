"""A manifest of every product of a profile's run, and a check of a run against it, product by product.

The manifest (``figures/manifests/<profile>.json``, committed) holds the SHA-256 of every product, the package
versions of the run that made it, and the text of small tables, so that a differing table names its first
differing cell. Products: for the ``paper`` and ``original`` profiles the committed results (``figures/`` and
``carl_lib/pretrained/``); for any other profile the deterministic products under ``artifacts/<profile>/``
(figures, tables, models, samples, policies; not summaries, logs or rollouts, which hold wall times).
Updating the manifest is deliberate: ``make verify UPDATE=1``.
"""

from __future__ import annotations

import csv
import io
import json
from dataclasses import dataclass
from pathlib import Path

from carl_lib.artifacts import artifacts_root, file_digest, product_files, stable_provenance, write_json
from carl_lib.config import REPO_ROOT

MANIFEST_DIR = REPO_ROOT / "figures" / "manifests"
COMMITTED = {
    "paper": ("figures/*", "carl_lib/pretrained/*", "carl_lib/pretrained/authors/*"),
    "original": ("figures/original/*", "carl_lib/pretrained/original/*"),
}
"""Profiles whose products are committed, as globs under the repository."""
MAX_TABLE_BYTES = 200_000
"""CSV products up to this size keep their text in the manifest."""


def manifest_path(profile: str) -> Path:
    return MANIFEST_DIR / f"{profile}.json"


def products(profile: str, root: Path | None = None) -> dict[str, Path]:
    """The products of ``profile``'s run by their name in the manifest (a path relative to the repository, or to
    ``artifacts/<profile>/``)."""
    if profile in COMMITTED:
        found = {}
        for pattern in COMMITTED[profile]:
            for path in sorted(REPO_ROOT.glob(pattern)):
                if path.is_file() and path.parent.name != "manifests":
                    found[str(path.relative_to(REPO_ROOT))] = path
        return found
    base = (root or artifacts_root()) / profile
    return {str(p.relative_to(base)): p for p in product_files(base)}


def make_manifest(profile: str, root: Path | None = None) -> dict:
    entries = {}
    for name, path in products(profile, root).items():
        entry = {"sha256": file_digest(path)}
        if path.suffix == ".csv" and path.stat().st_size <= MAX_TABLE_BYTES:
            entry["csv"] = path.read_text()
        entries[name] = entry
    return {"profile": profile, "products": entries, **stable_provenance()}


def write_manifest(profile: str, root: Path | None = None) -> Path:
    return write_json(manifest_path(profile), make_manifest(profile, root))


@dataclass(frozen=True)
class Finding:
    product: str
    status: str
    """"identical", "differs", "missing" (in the manifest, not made) or "new" (made, not in the manifest)."""
    detail: str = ""

    def __str__(self) -> str:
        return f"{self.status:>9}  {self.product}" + (f"  ({self.detail})" if self.detail else "")


def first_cell_difference(reference: str, now: str) -> str:
    """Where two CSV tables first differ: row, column, both values and, for numbers, by how much."""
    old, new = list(csv.reader(io.StringIO(reference))), list(csv.reader(io.StringIO(now)))
    if not old or not new or old[0] != new[0]:
        return "the columns differ"
    header = old[0]
    for i, (a, b) in enumerate(zip(old[1:], new[1:]), start=1):
        for column, x, y in zip(header, a, b):
            if x != y:
                where = f"row {i} ({', '.join(a[:2])}), column {column}: {x} -> {y}"
                try:
                    return where + f" (by {float(y) - float(x):+.6g})"
                except ValueError:
                    return where
    return f"{len(old) - 1} rows -> {len(new) - 1} rows"


def verify(profile: str, root: Path | None = None) -> list[Finding]:
    """Each product of the run beside the committed manifest."""
    path = manifest_path(profile)
    if not path.is_file():
        raise FileNotFoundError(f"no manifest for profile {profile!r} ({path}): make one with make verify UPDATE=1")
    manifest = json.loads(path.read_text())["products"]
    made = products(profile, root)
    findings = []
    for name in sorted(set(manifest) | set(made)):
        if name not in made:
            findings.append(Finding(name, "missing"))
        elif name not in manifest:
            findings.append(Finding(name, "new"))
        elif file_digest(made[name]) == manifest[name]["sha256"]:
            findings.append(Finding(name, "identical"))
        else:
            detail = (
                first_cell_difference(manifest[name]["csv"], made[name].read_text()) if "csv" in manifest[name] else ""
            )
            findings.append(Finding(name, "differs", detail))
    return findings
