"""The executed notebooks where readers look: the paper profile's (and the original's notebook 07) under
``figures/notebooks/``, with their outputs and figures, which GitHub renders.

A published copy is the executed one with what varies from run to run taken out, so that its bytes reproduce and
``make verify`` checks it like any product: its standard output as one stream a cell (the kernel splits it by
when it flushed), the standard-error stream (progress bars, warnings, the lines of
:func:`carl_lib.notebooks.log`: wall times, rollouts reused, the commit), papermill's and the kernel's metadata
(timings, kernel ids), the random id of papermill's parameter cell and this checkout's path
(``/home/me/carl/artifacts/...`` becomes ``artifacts/...``). The full executed copy stays in ``runs/<profile>/``.
"""

from __future__ import annotations

from pathlib import Path

from carl_lib.artifacts import write_text_atomic
from carl_lib.config import REPO_ROOT

PUBLISHED_DIR = REPO_ROOT / "figures" / "notebooks"
PUBLISHED = {"paper": None, "original": ("07_results",)}
"""Profiles whose executed notebooks are published, and which (None: all); the paper's at the top of
:data:`PUBLISHED_DIR`, another profile's in its own folder."""
CELL_METADATA_DROPPED = ("papermill", "execution")
NOTEBOOK_METADATA_DROPPED = ("papermill",)


def published_copy(profile: str, notebook: str) -> Path | None:
    """Where the executed ``notebook`` (its stem, e.g. ``07_results``) of ``profile`` is published; None if not."""
    if profile not in PUBLISHED or (PUBLISHED[profile] is not None and notebook not in PUBLISHED[profile]):
        return None
    folder = PUBLISHED_DIR if profile == "paper" else PUBLISHED_DIR / profile
    return folder / f"{notebook}.ipynb"


def _relative(text: str, prefixes: dict[str, str]) -> str:
    """``text`` with each folder prefix (longest first) replaced: a path reads the same on every machine."""
    for prefix in sorted(prefixes, key=len, reverse=True):
        text = text.replace(prefix, prefixes[prefix])
    return text


def machine_prefixes(root: Path = REPO_ROOT) -> dict[str, str]:
    """This machine's folders as the published copies write them: the artifacts (``$CARL_ARTIFACTS`` too) as
    ``artifacts/``, the checkout's files relative to it."""
    from carl_lib.artifacts import artifacts_root

    return {f"{artifacts_root()}/": "artifacts/", f"{root}/": "", str(root): "."}


def sanitised(nb, root: Path = REPO_ROOT):
    """``nb`` (an nbformat notebook, changed in place and returned) without what varies between runs."""
    for key in NOTEBOOK_METADATA_DROPPED:
        nb.metadata.pop(key, None)
    where = machine_prefixes(root)
    for cell in nb.cells:
        for key in CELL_METADATA_DROPPED:
            cell.metadata.pop(key, None)
        if "injected-parameters" in cell.metadata.get("tags", []):
            cell.id = "injected-parameters"  # papermill draws a new id each run
        if cell.cell_type != "code":
            continue
        kept = []
        for output in cell.outputs:
            if output.output_type == "stream":
                if output.name == "stderr":
                    continue
                output.text = _relative(output.text, where)
            elif "data" in output:
                for mime, value in output.data.items():
                    if mime.startswith("text/") and isinstance(value, str):  # tables, reprs, Markdown
                        output.data[mime] = _relative(value, where)
            elif output.output_type == "error":
                output.traceback = [_relative(line, where) for line in output.traceback]
            if kept and output.output_type == "stream" and kept[-1].output_type == "stream":
                kept[-1].text += output.text  # the kernel splits a cell's stdout by when it flushed: one stream
                continue
            kept.append(output)
        cell.outputs = kept
    return nb


def publish(profile: str, executed: Path) -> Path | None:
    """The published copy of an executed notebook (``runs/<profile>/NN_name.ipynb``), if its profile publishes it."""
    import nbformat

    target = published_copy(profile, Path(executed).stem)
    if target is None:
        return None
    nb = sanitised(nbformat.read(executed, as_version=4))
    target.parent.mkdir(parents=True, exist_ok=True)
    return write_text_atomic(target, nbformat.writes(nb) + "\n")
