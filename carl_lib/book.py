"""The executed notebooks of a profile as a static site (Sphinx + MyST-NB, the book theme), built offline.

``python -m carl_lib book --profile smoke`` (``make book PROFILE=smoke``) reads ``runs/<profile>/*.ipynb`` (what
``make reproduce`` executed) and the profile's tables in ``artifacts/<profile>/``, and writes
``build/book/<profile>/index.html``: one page per notebook with its figures (the parameter cells removed, the
banner and provenance cells shown by their output only), Table II, the comparison and attribution tables when they
exist, and a provenance page (commit, package versions, wall time per notebook). Notebooks are not re-executed.
"""

from __future__ import annotations

import json
import re
import shutil
import tempfile
from pathlib import Path

from carl_lib import products
from carl_lib.artifacts import ProductFileError, read_json
from carl_lib.config import REPO_ROOT
from carl_lib.notebooks import PARTIAL_DIR, RUNS_DIR
from carl_lib.products import PUBLISHED

BUILD_DIR = REPO_ROOT / "build" / "book"

HIDDEN = {"parameters": "remove-cell", "injected-parameters": "remove-cell"}
"""Papermill's bookkeeping cells, removed from the pages."""

TABLES = {
    "Table II": (products.RESULTS, "table2.md"),
    "Attribution of the paper-vs-code switches": (products.RESULTS, "attribution_ranking.md"),
    "Penetration x density (notebook 08)": (products.SWEEP, "sweep.csv"),
}

CONF = """
project = "CARL replication: profile {profile}"
author = "the CARL replication suite"
extensions = ["myst_nb"]
html_theme = "sphinx_book_theme"
html_title = "CARL replication ({profile})"
nb_execution_mode = "off"
nb_output_stderr = "remove"
myst_enable_extensions = ["dollarmath"]
suppress_warnings = ["mystnb.unknown_mime_type", "misc.highlighting_failure"]
exclude_patterns = ["_build"]
html_theme_options = {{"repository_url": "", "use_download_button": False}}
html_context = {{"default_mode": "light"}}  # the theme logs a console error without one
"""


class BookInputError(FileNotFoundError):
    """No executed notebooks for the profile: run them first."""


MARKER = ".carl_book"
"""Marks a folder as a book this module built, the only kind it replaces."""


def check_replaceable(out: Path) -> None:
    """Refuse to replace a non-empty folder that is not an earlier book (``--out ~/docs`` must not wipe it)."""
    if out.exists() and any(out.iterdir()) and not (out / MARKER).is_file():
        raise FileExistsError(f"{out} is not empty and not a book built here: choose another --out, or empty it")


class IncompleteRunError(RuntimeError):
    """The latest run of a notebook stopped before its end: the book would publish an older run as the latest."""


def executed_notebooks(profile: str, runs: Path = RUNS_DIR) -> list[Path]:
    """The executed copies of the profile's notebooks; refused while the latest run of one did not complete."""
    found = sorted((Path(runs) / profile).glob("[0-9][0-9]_*.ipynb"))
    if not found:
        raise BookInputError(
            f"no executed notebooks in {Path(runs) / profile}: run `make reproduce PROFILE={profile}` first"
        )
    stopped = sorted((Path(runs) / profile / PARTIAL_DIR).glob("[0-9][0-9]_*.ipynb"))
    if stopped:
        names = ", ".join(p.stem for p in stopped)
        raise IncompleteRunError(
            f"the latest run of {names} did not complete ({stopped[0].parent}): rerun it (make reproduce "
            f"PROFILE={profile} ONLY={stopped[0].name[:2]}), or delete its copy there to publish the last complete run"
        )
    return found


ACTIVE = re.compile(r"<\s*/?\s*(script|iframe|object|embed|link|meta|style|base|form)\b|\son\w+\s*=|javascript:", re.I)
"""What makes an HTML or Markdown output more than data: tags that run or load something, event handlers."""
CODE_MIMES = ("application/javascript", "text/javascript", "application/x-javascript")


def outputs_as_data(cell: dict) -> int:
    """Neutralise the cell's outputs that would run in a reader's browser: script outputs go, an HTML or Markdown
    output with active content is shown as its text instead (the suite's own outputs, tables and figures, have
    none). Returns how many outputs it changed."""
    changed = 0
    for output in cell.get("outputs", []):
        data = output.get("data") if isinstance(output, dict) else None
        if not isinstance(data, dict):
            continue
        before = set(data)
        for mime in CODE_MIMES:
            data.pop(mime, None)
        for mime in ("text/html", "text/markdown"):
            text = data.get(mime)
            text = "".join(text) if isinstance(text, list) else text
            if isinstance(text, str) and ACTIVE.search(text):
                del data[mime]
                data.setdefault("text/plain", text)  # plain text: shown escaped, never rendered
        changed += set(data) != before
    return changed


def read_notebook(source: Path) -> dict:
    """An executed notebook's JSON, checked to be one: a mapping whose ``cells`` are mappings (one-line error)."""
    try:
        nb = read_json(source)
    except ProductFileError as err:
        why = str(err).split(": ", 1)[-1].split("; remake it")[0]
        raise BookInputError(f"{source} is not a readable notebook ({why}): run it again with make reproduce") from None
    cells = nb.get("cells") if isinstance(nb, dict) else None
    if not isinstance(cells, list) or not all(isinstance(c, dict) for c in cells):
        raise BookInputError(f"{source} is not a notebook (no list of cells): run it again with make reproduce")
    return nb


REPOSITORY_LINK = re.compile(r"\[([^\]]+)\]\(\.\./([^)\s]+)\)")
"""A notebook's link to a file of the repository (``[Table II](../figures/table2.md)``), which GitHub follows."""


def repository_links_as_paths(text: str) -> str:
    """A notebook's links into the repository as the paths they name: the book is a site of its own, whose pages
    show those figures and tables already (and Sphinx would take the links for missing documents)."""
    return REPOSITORY_LINK.sub(lambda m: f"{m.group(1)} (`{m.group(2)}`)", text)


def prepare_notebook(source: Path, target: Path) -> float | None:
    """Copy an executed notebook with the bookkeeping cells tagged away and its outputs as data
    (:func:`outputs_as_data`); returns papermill's run time (s)."""
    nb = read_notebook(source)
    for cell in nb["cells"]:
        tags = cell.setdefault("metadata", {}).setdefault("tags", [])
        tags.extend(HIDDEN[t] for t in list(tags) if t in HIDDEN)
        outputs_as_data(cell)
        if cell.get("cell_type") == "markdown":
            cell["source"] = repository_links_as_paths("".join(cell.get("source", [])))
    target.write_text(json.dumps(nb, ensure_ascii=False))
    duration = nb.get("metadata", {}).get("papermill", {}).get("duration")
    return duration if isinstance(duration, (int, float)) else None


def provenance_page(profile: str, walls: dict[str, float | None]) -> str:
    """Markdown: the profile, the commit and packages of each notebook's run (its meta.json), wall times."""
    lines = [f"# Provenance ({profile})", "", "| notebook | commit | wall time |", "| --- | --- | --- |"]
    packages: dict[str, str] = {}
    python = ""
    for name, wall in walls.items():
        meta_path = products.folder(profile, name) / "meta.json"
        meta = read_json(meta_path) if meta_path.is_file() else {}
        packages.update(meta.get("packages", {}))
        python = meta.get("python", python)
        commit = (meta.get("git_commit") or "unknown")[:12]
        shown = f"{wall / 60:.1f} min" if wall is not None else "unknown"
        lines.append(f"| {name} | `{commit}` | {shown} |")
    lines += ["", f"Profile `{profile}` (`params/{profile}.yaml`), Python {python or 'unknown'}.", ""]
    lines += ["| package | version |", "| --- | --- |"] + [f"| {k} | {v} |" for k, v in sorted(packages.items())]
    return "\n".join(lines) + "\n"


def tables_page(profile: str) -> str | None:
    """Markdown with the profile's result tables that exist (Markdown tables as they are, CSV as a table)."""
    import pandas as pd

    parts = [f"# Tables ({profile})", ""]
    for title, (notebook, name) in TABLES.items():
        path = products.as_made(profile, notebook, name)  # refused where it is not the run's
        if path is None:
            continue
        text = path.read_text() if path.suffix == ".md" else pd.read_csv(path).round(3).to_markdown(index=False)
        parts += [f"## {title}", "", text, ""]
    shared = {
        "The paper's claims, with their evidence": "claims.md",
        "Which configuration made the paper's Table II": "table2_identification.md",
        "The paper, the profiles, FLOW and the authors' policies": "table2_compare.md",
    }
    for title, name in shared.items():
        path = REPO_ROOT / "figures" / name
        if profile in PUBLISHED and path.is_file():
            committed(path)
            text = path.read_text().replace("\n## ", "\n### ")  # its own headings below the page's
            parts += [f"## {title}", "", text, ""]
    return "\n".join(parts) if len(parts) > 2 else None


def committed(path: Path) -> None:
    """Refuse a shared table of ``figures/`` whose bytes are not the ones the paper profile's manifest records."""
    from carl_lib.artifacts import file_digest
    from carl_lib.verify import manifest_path

    manifest = manifest_path("paper")
    recorded = read_json(manifest).get("products", {}) if manifest.is_file() else {}
    key = path.relative_to(REPO_ROOT).as_posix()
    entry = recorded.get(key)
    if not isinstance(entry, dict) or entry.get("sha256") != file_digest(path):
        raise BookInputError(
            f"{key} is not the file {manifest.relative_to(REPO_ROOT)} records (edited since?): regenerate it with "
            "python -m carl_lib compare, or restore it"
        )


def build_book(profile: str, out: Path | None = None, runs: Path = RUNS_DIR, strict: bool = True) -> Path:
    """Build the site; returns its index.html. ``strict``: Sphinx warnings are errors (as CI builds it)."""
    from sphinx.cmd.build import build_main

    notebooks = executed_notebooks(profile, runs)
    out = Path(out) if out else BUILD_DIR / profile
    check_replaceable(out)
    with tempfile.TemporaryDirectory(prefix="carl_book_") as tmp:
        src = Path(tmp)
        (src / "conf.py").write_text(CONF.format(profile=profile))
        walls = {nb.stem: prepare_notebook(nb, src / nb.name) for nb in notebooks}
        pages = [nb.stem for nb in notebooks]
        table_text = tables_page(profile)
        if table_text:
            (src / "tables.md").write_text(table_text)
            pages.append("tables")
        (src / "provenance.md").write_text(provenance_page(profile, walls))
        pages.append("provenance")
        index = [
            f"# CARL replication: profile `{profile}`",
            "",
            "The numbered notebooks as `make reproduce` executed them, the result tables and the run's provenance.",
            "",
            "```{toctree}",
            ":maxdepth: 1",
            "",
            *pages,
            "```",
            "",
        ]
        (src / "index.md").write_text("\n".join(index))
        # built beside the book it replaces, which a failed build leaves as it was
        partial = out.parent / f".{out.name}.partial"
        shutil.rmtree(partial, ignore_errors=True)
        args = [str(src), str(partial), "-b", "html", "-q"] + (["-W", "--keep-going"] if strict else [])
        if build_main(args) != 0:
            shutil.rmtree(partial, ignore_errors=True)
            raise RuntimeError(f"the book of profile {profile} did not build (Sphinx warnings are errors)")
        (partial / MARKER).write_text(profile + "\n")
        shutil.rmtree(out, ignore_errors=True)
        partial.rename(out)
    return out / "index.html"
