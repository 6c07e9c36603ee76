"""A manifest of every product of a profile's run, and a check of a run against it, product by product.

The manifest (``figures/manifests/<profile>.json``, committed) holds the SHA-256 of every product, the package
versions and the numeric platform (:mod:`carl_lib.numeric_platform`) of the run that made it, and what a
comparison by number needs: the text of small tables, summary statistics of arrays, the size of figures.
Products: for the ``paper`` and ``original`` profiles the committed results (``figures/`` and
``carl_lib/pretrained/``); for any other profile the deterministic products under ``artifacts/<profile>/``
(figures, tables, models, samples, policies; not summaries, logs or rollouts, which hold wall times).

A run made on the manifest's platform is compared byte for byte. A run made on another (arm64, an x86-64 without
AVX2, ``CARL_NUMERIC_PLATFORM=native``) cannot give the same bits, and is compared by number instead, within the
tolerance of :data:`TOLERANCE`, and the report says so. Updating the manifest is deliberate: ``make verify
UPDATE=1``.
"""

from __future__ import annotations

import csv
import io
import json
import math
import re
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from carl_lib import numeric_platform
from carl_lib.artifacts import (
    artifacts_root,
    file_digest,
    product_files,
    read_json,
    regular_inside,
    stable_provenance,
    write_json,
)
from carl_lib.config import REPO_ROOT
from carl_lib.limits import LimitError, loads_json, read_npz

MANIFEST_DIR = REPO_ROOT / "figures" / "manifests"
COMMITTED = {
    "paper": ("figures/*", "figures/notebooks/*", "carl_lib/pretrained/*", "carl_lib/pretrained/authors/*"),
    "original": ("figures/original/*", "figures/notebooks/original/*", "carl_lib/pretrained/original/*"),
    "original_head": ("figures/original_head/*",),  # its policies are the original profile's
}
"""Profiles whose products are committed, as globs under the repository."""
MAX_TABLE_BYTES = 200_000
"""Text products (tables, JSON) up to this size keep their text in the manifest."""
TEXT_SUFFIXES = (".csv", ".md", ".tex", ".json")
TOLERANCE = 0.05
"""A comparison by number accepts ``|a - b| <= TOLERANCE * max(|a|, |b|, scale)``, ``scale`` being the largest
magnitude of the reference's column (a table's column, a text table's n-th number on each line, an array's
statistics), so that a number near zero in a column of large ones (a shift, a spread) is judged by its column.
Other CPUs' kernels round differently and the chaotic ring and the training amplify it: between this machine's
native AVX-512 kernels and the pinned AVX2 ones, the smoke profile's numbers moved by up to 1.1 % of their
column's scale (Table II's means by up to 0.8 % of their own value; README, "Reproducible to the byte"). Figures
are compared by their size (their data are the tables and arrays beside them), policies by their entries (their
numbers show in the tables of their rollouts)."""


def manifest_path(profile: str) -> Path:
    return MANIFEST_DIR / f"{profile}.json"


def products(profile: str, root: Path | None = None) -> dict[str, Path]:
    """The products of ``profile``'s run by their name in the manifest (a path relative to the repository, or to
    ``artifacts/<profile>/``)."""
    if profile in COMMITTED:
        found = {}
        for pattern in COMMITTED[profile]:
            for path in sorted(REPO_ROOT.glob(pattern)):
                if regular_inside(path, REPO_ROOT) and path.parent.name != "manifests":
                    found[str(path.relative_to(REPO_ROOT))] = path
        return found
    base = (root or artifacts_root()) / profile
    return {str(p.relative_to(base)): p for p in product_files(base)}


STATISTICS = ("mean", "std", "min", "max")
"""What the manifest keeps of an array (and of a parquet column) beside its shape and count of finite values."""


def _statistics(values) -> dict:
    a = np.asarray(values, dtype=float).ravel()
    a = a[np.isfinite(a)]
    if not len(a):
        return {"n": 0}
    return {"n": len(a), "mean": float(a.mean()), "std": float(a.std()), "min": float(a.min()), "max": float(a.max())}


def fingerprint(path: Path) -> dict:
    """What a comparison by number reads of a product, beside its digest."""
    suffix = path.suffix
    if (suffix in TEXT_SUFFIXES or not suffix) and path.stat().st_size <= MAX_TABLE_BYTES:  # tables, LICENSE
        return {"text": path.read_text()}
    if suffix == ".npz":
        data = read_npz(path)  # bounded, as every model reader
        return {
            "arrays": {
                k: {"shape": list(data[k].shape), **_statistics(data[k])}
                for k in sorted(data)
                if data[k].dtype.kind in "fiub"
            }
        }
    if suffix == ".parquet":
        import pyarrow.parquet as pq
        import pyarrow.types as pt

        table = pq.read_table(path)
        columns = {
            name: _statistics(table.column(name).to_numpy())
            for name, kind in zip(table.column_names, table.schema.types)
            if pt.is_integer(kind) or pt.is_floating(kind) or pt.is_boolean(kind)
        }
        return {"rows": table.num_rows, "arrays": columns}
    if suffix == ".png":
        with path.open("rb") as f:
            head = f.read(24)
        return {"size": [int.from_bytes(head[16:20], "big"), int.from_bytes(head[20:24], "big")]}
    if suffix == ".pdf":
        box = re.search(rb"/MediaBox\s*\[([^\]]*)\]", path.read_bytes())
        return {"size": box.group(1).decode("latin-1").split() if box else None}
    if suffix == ".zip":
        with zipfile.ZipFile(path) as z:
            return {"entries": sorted(z.namelist())}
    if suffix == ".ipynb":  # a published executed notebook: by its cells (its numbers are the products beside it)
        cells = loads_json(path.read_text(), str(path))["cells"]
        return {"cells": [f"{c['cell_type']} {len(c.get('outputs', []))}" for c in cells]}
    return {}


def make_manifest(profile: str, root: Path | None = None) -> dict:
    """The manifest of the products as they are, naming the platform they were made on: the one the run's
    notebooks recorded, else (committed products checked without a run here) the one the manifest named before;
    never merely the platform of the process that writes the manifest."""
    entries = {
        name: {"sha256": file_digest(path), **fingerprint(path)} for name, path in products(profile, root).items()
    }
    manifest = {"profile": profile, "products": entries, **stable_provenance()}
    made_on = run_platforms(profile, root)
    if len(made_on) > 1:
        raise ValueError(f"the products of {profile} were made on several platforms ({', '.join(sorted(made_on))})")
    manifest.pop("numeric_platform")
    if made_on and made_on != {"unrecorded"}:
        manifest["numeric_platform"] = _recorded_platform(profile, root)
    elif manifest_path(profile).is_file():
        previous = read_json(manifest_path(profile))
        if "numeric_platform" in previous:
            manifest["numeric_platform"] = previous["numeric_platform"]
    return manifest


def _recorded_platform(profile: str, root: Path | None = None) -> dict:
    """The numeric platform a run's notebooks recorded (one of their ``meta.json``)."""
    meta = sorted(((root or artifacts_root()) / profile).glob("*/meta.json"))[0]
    return read_json(meta)["numeric_platform"]


def write_manifest(profile: str, root: Path | None = None) -> Path:
    return write_json(manifest_path(profile), make_manifest(profile, root))


@dataclass(frozen=True)
class Finding:
    product: str
    status: str
    """"identical", "close" (not the same bytes, the same numbers within the tolerances: runs on another
    platform), "differs", "missing" (in the manifest, not made) or "new" (made, not in the manifest)."""
    detail: str = ""

    def __str__(self) -> str:
        return f"{self.status:>9}  {self.product}" + (f"  ({self.detail})" if self.detail else "")


@dataclass(frozen=True)
class Report:
    findings: list[Finding]
    comparison: str
    """"bytes" or "numbers"."""
    why: str

    @property
    def failed(self) -> list[Finding]:
        return [f for f in self.findings if f.status not in ("identical", "close")]


def first_cell_difference(reference: str, now: str, tolerance: float | None = None) -> str:
    """Where two CSV tables first differ: row, column, both values and, for numbers, by how much. With a
    ``tolerance`` (see :data:`TOLERANCE`), numbers that close count as equal; "" if nothing differs."""
    old, new = list(csv.reader(io.StringIO(reference))), list(csv.reader(io.StringIO(now)))
    if not old or not new or old[0] != new[0]:
        return "the columns differ"
    header = old[0]
    scales = [_scale(row[c] for row in old[1:] if c < len(row)) for c in range(len(header))]
    for i, (a, b) in enumerate(zip(old[1:], new[1:]), start=1):
        if len(a) != len(b):
            return f"row {i} ({', '.join(a[:2])}): {len(a)} cells -> {len(b)}"
        for column, x, y, scale in zip(header, a, b, scales):
            if x != y and not (tolerance is not None and _close_strings(x, y, tolerance, scale)):
                where = f"row {i} ({', '.join(a[:2])}), column {column}: {x} -> {y}"
                try:
                    return where + f" (by {float(y) - float(x):+.6g})"
                except ValueError:
                    return where
    if len(old) != len(new):
        return f"{len(old) - 1} rows -> {len(new) - 1} rows"
    return ""


def _scale(values) -> float:
    """The largest finite magnitude among ``values`` (strings or numbers; others ignored), 0 if none."""
    largest = 0.0
    for v in values:
        try:
            v = abs(float(v))
        except (TypeError, ValueError):
            continue
        if math.isfinite(v):
            largest = max(largest, v)
    return largest


def _close(a: float, b: float, tolerance: float, scale: float = 0.0) -> bool:
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    if math.isinf(a) or math.isinf(b):
        return a == b
    return abs(a - b) <= tolerance * max(abs(a), abs(b), scale)


def _close_strings(x: str, y: str, tolerance: float, scale: float = 0.0) -> bool:
    try:
        return _close(float(x), float(y), tolerance, scale)
    except ValueError:
        return x == y


NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")


def text_difference(reference: str, now: str, tolerance: float) -> str:
    """The first place two texts differ beyond ``tolerance`` in their numbers, or "" (the words must be equal).
    A number's scale is the largest magnitude at its place (its index on the line) over the reference's lines."""
    old_lines, new_lines = reference.splitlines(), now.splitlines()
    if len(old_lines) != len(new_lines):
        return f"{len(old_lines)} lines -> {len(new_lines)} lines"
    for i, (a, b) in enumerate(zip(old_lines, new_lines), start=1):
        if NUMBER.split(a) != NUMBER.split(b):
            return f"the text differs (line {i})"
    columns: dict[tuple, list[str]] = {}  # a column: the k-th number of the lines laid out alike (a table's rows)
    for line in old_lines:
        layout = tuple(NUMBER.split(line))
        for k, x in enumerate(NUMBER.findall(line)):
            columns.setdefault((layout, k), []).append(x)
    scales = {key: _scale(v) for key, v in columns.items()}
    for a, b in zip(old_lines, new_lines):
        layout = tuple(NUMBER.split(a))
        for k, (x, y) in enumerate(zip(NUMBER.findall(a), NUMBER.findall(b))):
            if not _close_strings(x, y, tolerance, scales[(layout, k)]):
                return f"{x} -> {y}"
    return ""


def json_difference(reference: str, now: str, tolerance: float, where: str = "") -> str:
    """The first value of two JSON texts that differs: numbers each beyond ``tolerance`` of their own size, any
    other value, key or length at all; "" if none."""
    return _json_values(json.loads(reference), json.loads(now), tolerance, where)


def _json_values(a, b, tolerance: float, where: str) -> str:
    if isinstance(a, dict) and isinstance(b, dict):
        if set(a) != set(b):
            return f"{where or 'top'}: keys {sorted(set(a) ^ set(b))[:5]} on one side only"
        return next((d for k in sorted(a) if (d := _json_values(a[k], b[k], tolerance, f"{where}.{k}"))), "")
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return f"{where}: {len(a)} items -> {len(b)}"
        return next(
            (d for i, (x, y) in enumerate(zip(a, b)) if (d := _json_values(x, y, tolerance, f"{where}[{i}]"))), ""
        )
    numbers = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in (a, b))
    if numbers and _close(float(a), float(b), tolerance):
        return ""
    return "" if a == b else f"{where}: {str(a)[:40]} -> {str(b)[:40]}"


def numeric_difference(entry: dict, path: Path, tolerance: float = TOLERANCE) -> str:
    """How a product differs from its manifest entry beyond ``tolerance``, or "" if it does not."""
    now = fingerprint(path)
    if "text" in entry:
        if "text" not in now:
            return "no longer a small text product"
        if path.suffix == ".csv":
            return first_cell_difference(entry["text"], now["text"], tolerance)
        if path.suffix == ".json":
            try:
                return json_difference(entry["text"], now["text"], tolerance)
            except json.JSONDecodeError as err:
                return f"not JSON ({err})"
        return text_difference(entry["text"], now["text"], tolerance)
    if "arrays" in entry:
        if entry.get("rows") != now.get("rows"):
            return f"{entry.get('rows')} rows -> {now.get('rows')} rows"
        if set(entry["arrays"]) != set(now.get("arrays", {})):
            return "other arrays or columns"
        for name, stats in entry["arrays"].items():
            made = now["arrays"][name]
            if stats.get("shape") != made.get("shape") or stats["n"] != made["n"]:
                return f"{name}: {stats.get('shape', stats['n'])} -> {made.get('shape', made['n'])} values"
            scale = _scale(stats[k] for k in STATISTICS if k in stats)
            for key in STATISTICS:
                if key in stats and not _close(stats[key], made[key], tolerance, scale):
                    return f"{name}: {key} {stats[key]:.6g} -> {made[key]:.6g}"
        return ""
    for key in ("size", "entries", "cells"):
        if key in entry:
            return f"{key} {entry[key]} -> {now.get(key)}" if entry[key] != now.get(key) else ""
    return "the manifest holds nothing to compare it by number: make the manifest again (make verify UPDATE=1)"


def run_platforms(profile: str, root: Path | None = None) -> set[str]:
    """The numeric platforms the run's notebooks recorded (their ``meta.json``); empty where none ran here."""
    found = set()
    for meta in sorted(((root or artifacts_root()) / profile).glob("*/meta.json")):
        recorded = read_json(meta).get("numeric_platform")
        found.add(recorded["id"] if recorded else "unrecorded")
    return found


def comparison_for(manifest: dict, profile: str, root: Path | None = None) -> tuple[str, str]:
    """ "bytes" where the run was made on the manifest's platform, else "numbers"; and why."""
    expected = (manifest.get("numeric_platform") or {}).get("id", "unrecorded")
    made_on = run_platforms(profile, root) or ({expected} if profile in COMMITTED else set())
    if not made_on:
        made_on = {numeric_platform.describe()["id"]}
    if made_on == {expected}:
        return "bytes", f"made on the manifest's platform, {expected}"
    return "numbers", (
        f"made on {', '.join(sorted(made_on))}, the manifest on {expected}: other kernels give other bits, so "
        f"numbers are compared within {TOLERANCE:.0%} of their column's scale; "
        "figures by their size, policies by their entries"
    )


def verify_report(profile: str, root: Path | None = None) -> Report:
    """Each product of the run beside the committed manifest, by bytes or by numbers (see :func:`comparison_for`)."""
    path = manifest_path(profile)
    if not path.is_file():
        raise FileNotFoundError(f"no manifest for profile {profile!r} ({path}): make one with make verify UPDATE=1")
    try:
        manifest = loads_json(path.read_bytes(), str(path))
        entries = manifest["products"]
    except (json.JSONDecodeError, UnicodeDecodeError, KeyError, TypeError, LimitError) as err:
        raise ValueError(f"{path} is not a manifest ({err}): restore it with git checkout, or remake it") from None
    records = isinstance(entries, dict) and all(
        isinstance(e, dict) and isinstance(e.get("sha256"), str) for e in entries.values()
    )
    platform = manifest.get("numeric_platform", {})
    if not records or not isinstance(platform, dict):
        what = (
            f"its products are a {type(entries).__name__}, not a mapping of each product to a record with its sha256"
            if not records
            else f"its numeric_platform is a {type(platform).__name__}, not a mapping"
        )
        raise ValueError(f"{path} is not a manifest ({what}): restore it with git checkout, or remake it")
    comparison, why = comparison_for(manifest, profile, root)
    made = products(profile, root)
    findings = []
    for name in sorted(set(entries) | set(made)):
        if name not in made:
            findings.append(Finding(name, "missing"))
        elif name not in entries:
            findings.append(Finding(name, "new"))
        elif file_digest(made[name]) == entries[name]["sha256"]:
            findings.append(Finding(name, "identical"))
        elif comparison == "numbers":
            detail = numeric_difference(entries[name], made[name])
            findings.append(Finding(name, "differs", detail) if detail else Finding(name, "close"))
        else:
            entry = entries[name]
            detail = (
                first_cell_difference(entry["text"], made[name].read_text())
                if ("text" in entry and made[name].suffix == ".csv")
                else ""
            )
            findings.append(Finding(name, "differs", detail))
    return Report(findings, comparison, why)


def verify(profile: str, root: Path | None = None) -> list[Finding]:
    """The findings of :func:`verify_report`."""
    return verify_report(profile, root).findings
