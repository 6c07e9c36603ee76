"""The book: bookkeeping cells tagged away, a provenance page, a clear error without executed notebooks."""

import json

import pytest

from carl_lib.book import BookInputError, build_book, prepare_notebook


def test_no_executed_notebooks_is_a_clear_error(tmp_path):
    with pytest.raises(BookInputError, match="make reproduce PROFILE=nothing"):
        build_book("nothing", tmp_path / "out", runs=tmp_path)
    assert not (tmp_path / "out").exists()


def test_parameter_cells_are_removed_and_the_run_time_kept(tmp_path):
    nb = {
        "cells": [
            {"cell_type": "code", "metadata": {"tags": ["parameters"]}, "source": "profile = 'x'", "outputs": []},
            {"cell_type": "code", "metadata": {"tags": ["injected-parameters"]}, "source": "p = 1", "outputs": []},
            {"cell_type": "code", "metadata": {}, "source": "1 + 1", "outputs": []},
        ],
        "metadata": {"papermill": {"duration": 12.5}},
        "nbformat": 4,
        "nbformat_minor": 5,
    }
    source, target = tmp_path / "a.ipynb", tmp_path / "b.ipynb"
    source.write_text(json.dumps(nb))
    assert prepare_notebook(source, target) == 12.5
    tags = [c["metadata"]["tags"] for c in json.loads(target.read_text())["cells"]]
    assert tags == [["parameters", "remove-cell"], ["injected-parameters", "remove-cell"], []]


def test_a_folder_that_is_not_a_book_is_never_replaced(tmp_path):
    from carl_lib.book import check_replaceable

    docs = tmp_path / "docs"
    docs.mkdir()
    (docs / "thesis.tex").write_text("years of work")
    runs = tmp_path / "runs" / "smoke"
    runs.mkdir(parents=True)
    (runs / "01_x.ipynb").write_text("{}")
    with pytest.raises(FileExistsError, match="not a book"):
        build_book("smoke", docs, runs=tmp_path / "runs")
    assert (docs / "thesis.tex").read_text() == "years of work"
    check_replaceable(tmp_path / "new")  # absent or empty: fine


@pytest.mark.parametrize("content", ['{"cells": 5}', "[1, 2]", '{"cells": [1]}', '{"metadata": {}}'])
def test_a_file_that_is_not_a_notebook_is_a_one_line_error(tmp_path, content):
    source = tmp_path / "01_x.ipynb"
    source.write_text(content)
    with pytest.raises(BookInputError, match=r"01_x.ipynb is not a notebook \(no list of cells\)"):
        prepare_notebook(source, tmp_path / "out.ipynb")


def test_outputs_are_published_as_data_never_as_code_that_runs(tmp_path):
    from carl_lib.book import outputs_as_data

    table = "<table class='dataframe'><tr><td>1.0</td></tr></table>"
    cell = {
        "outputs": [
            {"output_type": "display_data", "data": {"application/javascript": "alert(1)", "text/plain": "x"}},
            {"output_type": "execute_result", "data": {"text/html": ["<b>hi</b><script>steal()</script>"]}},
            {"output_type": "display_data", "data": {"text/html": '<img src=x onerror="steal()">', "text/plain": "i"}},
            {"output_type": "display_data", "data": {"text/markdown": "<iframe src='http://x'></iframe>"}},
            {"output_type": "execute_result", "data": {"text/html": table, "text/plain": "frame"}},
            {"output_type": "stream", "name": "stdout", "text": "<script>not rendered anyway</script>"},
        ]
    }
    assert outputs_as_data(cell) == 4
    data = [o.get("data") for o in cell["outputs"]]
    assert data[0] == {"text/plain": "x"}
    assert data[1] == {"text/plain": "<b>hi</b><script>steal()</script>"}  # shown as text, escaped by the page
    assert data[2] == {"text/plain": "i"}
    assert data[3] == {"text/plain": "<iframe src='http://x'></iframe>"}
    assert data[4] == {"text/html": table, "text/plain": "frame"}  # a table of the suite's: kept as it is


def test_a_table_edited_after_its_run_is_not_published(tmp_path, monkeypatch):
    from carl_lib import products
    from carl_lib.artifacts import file_digest
    from carl_lib.book import tables_page

    monkeypatch.setenv("CARL_ARTIFACTS", str(tmp_path / "artifacts"))
    folder = products.folder("mine", products.RESULTS)
    folder.mkdir(parents=True)
    (folder / "table2.md").write_text("| a |\n|---|\n| 1 |\n")
    (folder / "summary.json").write_text(json.dumps({"products": {"table2.md": file_digest(folder / "table2.md")}}))
    assert "| 1 |" in tables_page("mine")
    (folder / "table2.md").write_text("| a |\n|---|\n| 1000 |\n")  # a better number, by hand
    with pytest.raises(products.IncompleteRunError, match="table2.md is not what notebook 07_results's last"):
        tables_page("mine")


def test_a_shared_table_is_published_only_as_its_manifest_records_it(tmp_path, monkeypatch):
    from carl_lib import book, verify
    from carl_lib.artifacts import file_digest

    (tmp_path / "figures" / "manifests").mkdir(parents=True)
    claims = tmp_path / "figures" / "claims.md"
    claims.write_text("| claim | verdict |\n")
    manifest = tmp_path / "figures" / "manifests" / "paper.json"
    manifest.write_text(json.dumps({"products": {"figures/claims.md": {"sha256": file_digest(claims)}}}))
    monkeypatch.setattr(book, "REPO_ROOT", tmp_path)
    monkeypatch.setattr(verify, "manifest_path", lambda profile: manifest)
    book.committed(claims)
    claims.write_text("| claim | reproduces, trust me |\n")
    with pytest.raises(BookInputError, match="figures/claims.md is not the file figures/manifests/paper.json records"):
        book.committed(claims)
