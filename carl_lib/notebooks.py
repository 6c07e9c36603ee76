"""Run the numbered notebooks headless through papermill, in order, with a profile's parameters."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from carl_lib.artifacts import read_json
from carl_lib.config import REPO_ROOT, check_profile_name, profile_name, profile_parameters

NOTEBOOKS_DIR = REPO_ROOT / "notebooks"
RUNS_DIR = REPO_ROOT / "runs"


PARTIAL_DIR = ".partial"
"""Where a notebook executes (``runs/<profile>/.partial/NN_name.ipynb``) until it has run to its end."""


def partial_copy(output: Path) -> Path:
    """Where the run that will replace the executed copy ``output`` executes; it stays there if the run stops."""
    return Path(output).parent / PARTIAL_DIR / Path(output).name


def readable(path: Path) -> None:
    """Refuse a notebook file that is not a notebook (truncated, hand-edited), naming it."""
    import nbformat

    try:
        nbformat.read(path, as_version=4)
    except Exception as err:  # nbformat raises JSON, schema and encoding errors of several kinds
        raise NotebookFailed(
            f"{path} is not a readable notebook ({str(err)[:150]}): restore it (git checkout)"
        ) from None


class NotebookFailed(RuntimeError):
    """A notebook stopped with an error; the message names the notebook, the cell and the error."""


@dataclass(frozen=True)
class NotebookRun:
    notebook: Path
    output: Path


def discover(only: list[str] | None = None) -> list[Path]:
    """The numbered notebooks (``NN_name.ipynb``) in order; ``only`` keeps those it names, each by its number
    (``07``), its name (``07_results``, ``07_results.ipynb``) or the start of its name past the number
    (``07_res``). A value that names no notebook is an error: ``0`` (the start of every number) or ``""`` would
    otherwise run them all."""
    found = sorted(p for p in NOTEBOOKS_DIR.glob("[0-9][0-9]_*.ipynb"))
    if not only:
        return found

    def names(p: Path, o: str) -> bool:
        return o in (p.name[:2], p.stem, p.name) or (len(o) >= 3 and p.name.startswith(o))

    chosen = [p for p in found if any(names(p, o) for o in only)]
    missing = [o for o in only if not any(names(p, o) for p in found)]
    if missing:
        raise ValueError(f"no notebook matches {missing}; notebooks: {[p.name for p in found]}")
    return chosen


def run_notebooks(profile: str, only: list[str] | None = None, progress: bool = True) -> list[NotebookRun]:
    """Execute notebooks with ``params/<profile>.yaml`` as papermill parameters (what ``-f`` injects).

    Executed copies go to ``runs/<profile>/``; the first failure stops the run with a :class:`NotebookFailed`.
    """
    import os

    import papermill as pm

    from carl_lib.progress import BATCH_ENV

    previous = {name: os.environ.get(name) for name in (BATCH_ENV, "PYTHONPATH")}
    os.environ[BATCH_ENV] = "1"  # the kernels inherit it: progress bars as plain text in the executed notebooks
    # the kernels import this checkout's carl_lib, not the one the venv was installed from (a copied tree's own)
    os.environ["PYTHONPATH"] = os.pathsep.join(p for p in (str(REPO_ROOT), previous["PYTHONPATH"]) if p)
    try:
        return _run_all(profile, only, progress, pm)
    finally:
        for name, value in previous.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


def _run_all(profile: str, only: list[str] | None, progress: bool, pm) -> list[NotebookRun]:
    import os
    import time

    from carl_lib import notebook_copies, timings

    notebooks = discover(only)  # a value naming no notebook is refused before anything is written
    parameters = profile_parameters(profile)
    parameters.setdefault("profile", profile_name(profile))  # a YAML file without a profile: key names itself
    out_dir = RUNS_DIR / check_profile_name(parameters.get("profile", profile))
    out_dir.mkdir(parents=True, exist_ok=True)
    runs = []
    timing = timings.start_run(out_dir)
    for nb in notebooks:
        output = out_dir / nb.name
        # executed beside the last complete copy, which it replaces only once it has run to its end
        partial = partial_copy(output)
        partial.parent.mkdir(exist_ok=True)
        readable(nb)
        print(f"[carl] {nb.name} (profile {profile}) -> {output}", flush=True)
        start = time.perf_counter()
        try:
            pm.execute_notebook(
                str(nb),
                str(partial),
                parameters=parameters,
                kernel_name="python3",
                cwd=str(NOTEBOOKS_DIR),
                progress_bar=progress,
            )
        except pm.PapermillExecutionError as err:
            raise NotebookFailed(
                f"{nb.name} failed in cell {err.exec_count} (index {err.cell_index}): {err.ename}: {err.evalue}\n"
                f"executed copy with the traceback: {partial}"
                + (f" (the last complete run stays at {output})" if output.exists() else "")
            ) from None
        os.replace(partial, output)
        notebook_copies.publish(out_dir.name, output)  # the paper's, for readers on GitHub
        timings.record(out_dir, timing, nb.stem, time.perf_counter() - start)
        runs.append(NotebookRun(nb, output))
    return runs


BANNERS = {
    "smoke": "minutes-long runs for CI and quick checks (few seeds, short rollouts, tiny training budgets): its "
    "numbers show that the pipeline runs, not what the paper measured",
    "original": "the original code's choices where it and the paper disagree (params/original.yaml)",
    "original_head": "the original at its repository's last commit, as FLOW's own reference runs ran it "
    "(params/original_head.yaml)",
}


class ForeignCheckoutError(RuntimeError):
    """A notebook of one checkout would run the ``carl_lib`` of another."""


def check_checkout(cwd: Path | None = None) -> None:
    """Refuse to run a notebook of one checkout against another checkout's ``carl_lib`` (a copied tree whose venv
    was built in the original): its results would be the other code's."""
    here = Path(cwd or Path.cwd()).resolve()
    if here.name == "notebooks" and (here / "01_car_following_filter.ipynb").is_file() and here != NOTEBOOKS_DIR:
        raise ForeignCheckoutError(
            f"these notebooks ({here}) would run the carl_lib of {REPO_ROOT}: run `make setup` in "
            f"{here.parent} (it installs that checkout's own), or run them with `python -m carl_lib run` from there"
        )


def banner(profile: str) -> None:
    """A line at the top of a notebook run with any profile but ``paper``, saying what its numbers are; first, the
    check that the notebook runs its own checkout's ``carl_lib``."""
    check_checkout()
    if profile == "paper":
        return
    what = BANNERS.get(profile, "a profile of its own, not the paper's")
    _show_markdown(f"**Profile `{profile}`**: {what}.")


def log(*parts) -> None:
    """A line about how this run went (wall times, rollouts reused, the commit) to stderr: the executed copies in
    ``runs/`` keep it, the published ones (:mod:`carl_lib.notebook_copies`) leave it out, so that theirs are the
    results alone and reproduce to the byte."""
    import sys

    print(*parts, file=sys.stderr, flush=True)


def provenance_note(profile: str, notebook: str) -> None:
    """The last cell's record of this run: profile, Python, seed and the key packages (from ``meta.json``); the
    commit goes to :func:`log` (a published copy is committed with the commit after the one that made it)."""

    from carl_lib.products import folder

    meta = read_json(folder(profile, notebook) / "meta.json")
    packages = ", ".join(f"{k} {v}" for k, v in sorted(meta["packages"].items()))
    log(f"commit {(meta.get('git_commit') or 'unknown')[:12]}")
    _show_markdown(f"*Provenance*: profile `{profile}`, Python {meta['python']}, seed {meta['seed']}; {packages}.")


def _show_markdown(text: str) -> None:
    try:
        from IPython.display import Markdown, display

        display(Markdown(text))
    except ImportError:  # outside IPython
        print(text)
