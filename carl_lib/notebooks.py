"""Run the numbered notebooks headless through papermill, in order, with a profile's parameters."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from carl_lib.config import REPO_ROOT, profile_name, profile_parameters

NOTEBOOKS_DIR = REPO_ROOT / "notebooks"
RUNS_DIR = REPO_ROOT / "runs"


class NotebookFailed(RuntimeError):
    """A notebook stopped with an error; the message names the notebook, the cell and the error."""


@dataclass(frozen=True)
class NotebookRun:
    notebook: Path
    output: Path


def discover(only: list[str] | None = None) -> list[Path]:
    """The numbered notebooks (``NN_name.ipynb``) in order; ``only`` keeps those whose number or name matches."""
    found = sorted(p for p in NOTEBOOKS_DIR.glob("[0-9][0-9]_*.ipynb"))
    if not only:
        return found
    chosen = [p for p in found if any(p.name.startswith(o) or p.stem == o for o in only)]
    missing = [o for o in only if not any(p.name.startswith(o) or p.stem == o for p in found)]
    if missing:
        raise ValueError(f"no notebook matches {missing}; notebooks: {[p.name for p in found]}")
    return chosen


def run_notebooks(profile: str, only: list[str] | None = None, progress: bool = True) -> list[NotebookRun]:
    """Execute notebooks with ``params/<profile>.yaml`` as papermill parameters (what ``-f`` injects).

    Executed copies go to ``runs/<profile>/``; the first failure stops the run with a :class:`NotebookFailed`.
    """
    import papermill as pm

    parameters = profile_parameters(profile)
    parameters.setdefault("profile", profile_name(profile))  # a YAML file without a profile: key names itself
    out_dir = RUNS_DIR / str(parameters.get("profile", profile))
    out_dir.mkdir(parents=True, exist_ok=True)
    runs = []
    for nb in discover(only):
        output = out_dir / nb.name
        print(f"[carl] {nb.name} (profile {profile}) -> {output}", flush=True)
        try:
            pm.execute_notebook(
                str(nb),
                str(output),
                parameters=parameters,
                kernel_name="python3",
                cwd=str(NOTEBOOKS_DIR),
                progress_bar=progress,
            )
        except pm.PapermillExecutionError as err:
            raise NotebookFailed(
                f"{nb.name} failed in cell {err.exec_count} (index {err.cell_index}): {err.ename}: {err.evalue}\n"
                f"executed copy with the traceback: {output}"
            ) from None
        runs.append(NotebookRun(nb, output))
    return runs
