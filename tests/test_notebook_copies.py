"""The published executed notebooks (figures/notebooks/): what varies between runs is taken out, the results stay."""

import nbformat
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook, new_output

from carl_lib import notebook_copies
from carl_lib.config import REPO_ROOT


def executed(seconds: float, cell_id: str, root: str) -> nbformat.NotebookNode:
    """A notebook as papermill leaves it: its metadata, a parameter cell of a fresh id, stderr, paths."""
    params = new_code_cell('profile = "paper"', id=cell_id, metadata={"tags": ["injected-parameters"]})
    work = new_code_cell(
        "run()",
        id="work",
        metadata={"papermill": {"duration": seconds}, "execution": {"iopub.status.busy": f"2026-12-25T0{seconds:.0f}"}},
    )
    work.outputs = [
        new_output("stream", name="stdout", text=f"Table II -> {root}/figures/table2.md\n"),
        new_output("stream", name="stderr", text=f"rollouts: 100%| 410/410 [{seconds:.0f} s]\n"),
        new_output("execute_result", data={"text/plain": f"saved fig4.png in {root}/artifacts/paper/07"}),
    ]
    nb = new_notebook(cells=[new_markdown_cell("# 07", id="title"), params, work])
    nb.metadata["papermill"] = {"duration": seconds, "start_time": "2026-12-25"}
    return nb


def test_two_runs_publish_the_same_bytes_with_their_results_and_no_timings_or_paths(tmp_path, monkeypatch):
    monkeypatch.delenv("CARL_ARTIFACTS", raising=False)
    here = str(REPO_ROOT)
    a = nbformat.writes(notebook_copies.sanitised(executed(301.2, "a1b2c3", here)))
    b = nbformat.writes(notebook_copies.sanitised(executed(207.9, "f9e8d7", here)))
    assert a == b
    nb = nbformat.reads(a, as_version=4)
    assert "papermill" not in nb.metadata and "papermill" not in nb.cells[2].metadata
    assert nb.cells[1].id == "injected-parameters"
    outputs = nb.cells[2].outputs
    assert [o.get("name", o.output_type) for o in outputs] == ["stdout", "execute_result"]  # stderr left out
    assert outputs[0].text == "Table II -> figures/table2.md\n"
    assert outputs[1].data["text/plain"] == "saved fig4.png in artifacts/paper/07"
    assert here not in a


def test_a_cells_stdout_is_one_stream_however_the_kernel_split_it():
    """The kernel splits a cell's standard output by when it flushed, which varies from run to run."""
    split, whole = executed(1.0, "a", "/x"), executed(1.0, "a", "/x")
    split.cells[2].outputs[:1] = [new_output("stream", name="stdout", text=t) for t in ("Table II -> ", "/x/t.md\n")]
    whole.cells[2].outputs[0].text = "Table II -> /x/t.md\n"
    assert nbformat.writes(notebook_copies.sanitised(split)) == nbformat.writes(notebook_copies.sanitised(whole))
    outputs = notebook_copies.sanitised(split).cells[2].outputs
    assert [o.output_type for o in outputs] == ["stream", "execute_result"]


def test_only_the_published_profiles_notebooks_have_a_copy(tmp_path):
    assert notebook_copies.published_copy("paper", "05_congestion_classifier").name == "05_congestion_classifier.ipynb"
    assert notebook_copies.published_copy("original", "07_results").parent.name == "original"
    assert notebook_copies.published_copy("original", "05_congestion_classifier") is None
    assert notebook_copies.published_copy("smoke", "07_results") is None
    run = tmp_path / "07_results.ipynb"
    nbformat.write(executed(1.0, "x", str(REPO_ROOT)), run)
    assert notebook_copies.publish("smoke", run) is None  # nothing written for an unpublished profile


def test_the_committed_copies_are_the_paper_profiles_and_carry_no_run_details():
    copies = sorted(notebook_copies.PUBLISHED_DIR.glob("*.ipynb"))
    assert [c.stem for c in copies] == sorted(p.stem for p in (REPO_ROOT / "notebooks").glob("[0-9][0-9]_*.ipynb"))
    for copy in [*copies, notebook_copies.PUBLISHED_DIR / "original" / "07_results.ipynb"]:
        nb = nbformat.read(copy, as_version=4)
        text = copy.read_text()
        assert "papermill" not in nb.metadata, copy.name
        assert '"name": "stderr"' not in text, copy.name
        assert "/work/" not in text and "/tmp/" not in text and "/home/" not in text, copy.name
        assert any(c.get("outputs") for c in nb.cells if c.cell_type == "code"), f"{copy.name}: no outputs"


def test_each_notebook_opens_on_the_paper_profile_and_links_its_executed_copies_and_products():
    import re

    from carl_lib.notebooks import discover

    for path in discover():
        nb = nbformat.read(path, as_version=4)
        params = next(c for c in nb.cells if "parameters" in c.metadata.get("tags", []))
        assert params.source.startswith('profile = "paper"'), path.name
        first = nb.cells[0].source
        links = re.findall(r"\]\((\.\./[^)\s]+)\)", first)
        assert f"../figures/notebooks/{path.name}" in links, f"{path.name}: no link to its executed copy"
        for link in links:  # every link resolves once the paper profile has run (the copies are committed)
            assert (path.parent / link).resolve().exists(), f"{path.name}: {link} leads nowhere"
        assert f"--only {path.name[:2]}" in first, path.name
