"""Every notebook runs headless through papermill with the smoke profile, and writes its summary."""

import json

import nbformat
import pytest

from carl_lib.notebooks import RUNS_DIR, discover, run_notebooks

pytestmark = [pytest.mark.notebook, pytest.mark.xdist_group("notebooks")]  # one worker runs them in order


NOTEBOOKS = [p.stem for p in discover()]


@pytest.fixture(scope="session")
def artifact_root(tmp_path_factory):
    return tmp_path_factory.mktemp("artifacts")


@pytest.mark.parametrize("notebook", NOTEBOOKS)
def test_notebook_runs_with_smoke_profile(notebook, artifact_root, monkeypatch):
    monkeypatch.setenv("CARL_ARTIFACTS", str(artifact_root))
    # later notebooks read earlier ones' artifacts: run whatever comes before and has not run yet
    for earlier in NOTEBOOKS[: NOTEBOOKS.index(notebook)]:
        if not (artifact_root / "smoke" / earlier / "summary.json").exists():
            run_notebooks("smoke", [earlier], progress=False)
    (run,) = run_notebooks("smoke", [notebook], progress=False)
    summary = json.loads((artifact_root / "smoke" / notebook / "summary.json").read_text())
    meta = json.loads((artifact_root / "smoke" / notebook / "meta.json").read_text())
    assert summary and meta["parameters"]
    executed = nbformat.read(run.output, as_version=4)
    assert all(c.get("execution_count") for c in executed.cells if c.cell_type == "code")


def test_the_smoke_products_are_those_of_the_manifest(artifact_root, monkeypatch):
    """CI's smoke verification: every product of the smoke run is byte for byte the one in
    figures/manifests/smoke.json (a change that alters a result names it here; accept it with make verify UPDATE=1)."""
    from carl_lib.verify import verify_report

    monkeypatch.setenv("CARL_ARTIFACTS", str(artifact_root))
    for notebook in NOTEBOOKS:
        if not (artifact_root / "smoke" / notebook / "summary.json").exists():
            run_notebooks("smoke", [notebook], progress=False)
    report = verify_report("smoke", artifact_root)  # by bytes on the manifest's platform, else by numbers
    changed = [str(f) for f in report.failed]
    assert not changed, f"products differ from figures/manifests/smoke.json ({report.why}):\n" + "\n".join(changed)


def test_one_changed_controller_parameter_names_exactly_the_products_it_feeds(artifact_root, monkeypatch, tmp_path):
    """make verify after FollowerStopper's desired speed changed: Table II and its seeds, the attribution (FS rows)
    and notebook 08's sweep differ, and Fig. 4's image, whose title names the profile; every other product (Fig. 4's
    numbers, the parity table, models, policies, 01-06) stays identical."""
    import shutil

    import yaml

    from carl_lib import verify as V
    from carl_lib.config import PARAMS_DIR

    monkeypatch.setenv("CARL_ARTIFACTS", str(artifact_root))
    for notebook in NOTEBOOKS:
        if not (artifact_root / "smoke" / notebook / "summary.json").exists():
            run_notebooks("smoke", [notebook], progress=False)
    # the smoke profile with one value changed, under a name of its own (a profile's name stands for its values),
    # starting from the smoke run's products; its products are then checked against the smoke manifest
    root = tmp_path / "artifacts"
    shutil.copytree(artifact_root / "smoke", root / "smoke_fs")
    profile = yaml.safe_load((PARAMS_DIR / "smoke.yaml").read_text())
    profile["profile"] = "smoke_fs"
    profile["config"]["follower_stopper"] = {"desired_speed_mps": 5.0}  # paper: 4.55
    changed_profile = tmp_path / "smoke_fs.yaml"
    changed_profile.write_text(yaml.safe_dump(profile))
    monkeypatch.setenv("CARL_ARTIFACTS", str(root))
    try:
        run_notebooks(str(changed_profile), ["07", "08"], progress=False)
    finally:
        shutil.rmtree(RUNS_DIR / "smoke_fs", ignore_errors=True)
    (root / "smoke_fs").rename(root / "smoke")
    # against a manifest of this session's own smoke run: bytes on any platform
    monkeypatch.setattr(V, "MANIFEST_DIR", tmp_path / "manifests")
    V.write_manifest("smoke", artifact_root)
    changed = {f.product for f in V.verify("smoke", root) if f.status != "identical"}
    table = {f"07_results/table2.{x}" for x in ("csv", "md", "tex")} | {"07_results/table2_seeds.csv"}
    attribution = {f"07_results/attribution.{x}" for x in ("csv", "md")}
    attribution |= {f"07_results/attribution_ranking.{x}" for x in ("md", "pdf", "png")}
    sweep = {"08_beyond_the_paper/sweep.csv"}
    sweep |= {f"08_beyond_the_paper/sweep_{f}.{x}" for f in ("costs", "wave_amplitude") for x in ("pdf", "png")}
    assert changed == table | attribution | sweep  # Fig. 4 (no FS RV, no profile in its title) stays


def test_every_exported_figure_is_one_or_two_columns_wide(artifact_root, monkeypatch):
    from PIL import Image

    monkeypatch.setenv("CARL_ARTIFACTS", str(artifact_root))
    for notebook in NOTEBOOKS:
        if not (artifact_root / "smoke" / notebook / "summary.json").exists():
            run_notebooks("smoke", [notebook], progress=False)
    pngs = sorted((artifact_root / "smoke").rglob("*.png"))
    assert pngs
    for png in pngs:
        with Image.open(png) as image:
            assert image.size[0] in (1050, 2148), f"{png.name} is {image.size[0] / 300:.2f} in wide"


def test_the_smoke_book_builds_with_warnings_as_errors(artifact_root, monkeypatch, tmp_path):
    from carl_lib.book import build_book

    monkeypatch.setenv("CARL_ARTIFACTS", str(artifact_root))
    for notebook in NOTEBOOKS:
        if not (artifact_root / "smoke" / notebook / "summary.json").exists():
            run_notebooks("smoke", [notebook], progress=False)
    index = build_book("smoke", tmp_path / "book")
    site = index.parent
    for notebook in NOTEBOOKS:
        page = (site / f"{notebook}.html").read_text()
        assert "config = {}" not in page, f"{notebook}: the parameters cell is shown"
        assert "minutes-long runs for CI" in page, f"{notebook}: no profile banner"
        assert "Provenance" in page, f"{notebook}: no provenance cell"
    assert any((site / "_images").glob("*.png"))
    assert "Table II" in (site / "tables.html").read_text()
    assert "wall time" in (site / "provenance.html").read_text()  # in a browser: tests/test_browser.py


def test_notebooks_are_committed_without_outputs_and_with_literal_parameters():
    for path in discover():
        nb = nbformat.read(path, as_version=4)
        code = [c for c in nb.cells if c.cell_type == "code"]
        assert all(not c.outputs and c.execution_count is None for c in code), path.name
        params = [c for c in code if "parameters" in c.metadata.get("tags", [])]
        assert len(params) == 1, path.name
        for line in params[0].source.splitlines():
            value = line.split("#")[0].split("=", 1)[1].strip() if "=" in line else ""
            assert not value or value[0] in "\"'{[0123456789-TFN", f"{path.name}: {line}"


def _write_notebook(folder, name: str, body: str) -> None:
    """A two-cell notebook (the parameters, then ``body``) for the runner's own tests."""
    nb = nbformat.v4.new_notebook()
    nb.cells = [
        nbformat.v4.new_code_cell("profile = 'smoke'\nconfig = {}", metadata={"tags": ["parameters"]}),
        nbformat.v4.new_code_cell(body),
    ]
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    nbformat.write(nb, folder / name)


def _run_notebooks_from(folder, monkeypatch):
    """Point the runner at ``folder``'s notebooks, its executed copies under ``folder/runs``."""
    import carl_lib.notebooks as runner

    monkeypatch.setattr(runner, "NOTEBOOKS_DIR", folder)
    monkeypatch.setattr(runner, "RUNS_DIR", folder / "runs")
    return runner


def test_a_failing_notebook_names_its_cell(tmp_path, monkeypatch):
    runner = _run_notebooks_from(tmp_path, monkeypatch)
    _write_notebook(tmp_path, "99_bad.ipynb", "raise ValueError('boom')")
    with pytest.raises(runner.NotebookFailed, match=r"99_bad.ipynb failed in cell .*ValueError: boom"):
        runner.run_notebooks("smoke", progress=False)


def test_a_run_that_stops_keeps_the_last_complete_copy(tmp_path, monkeypatch):
    """A notebook executes beside its last complete copy and replaces it only once it has run to its end: a run
    that fails (as one that is interrupted) leaves the complete copy as it was, and the book refuses to publish."""
    from carl_lib.book import IncompleteRunError, executed_notebooks

    runner = _run_notebooks_from(tmp_path, monkeypatch)

    def notebook(body):
        _write_notebook(tmp_path, "98_step.ipynb", body)

    notebook("print('complete')")
    (done,) = runner.run_notebooks("smoke", progress=False)
    complete = done.output.read_bytes()
    assert executed_notebooks("smoke", tmp_path / "runs") == [done.output]
    notebook("raise ValueError('stopped half-way')")
    with pytest.raises(runner.NotebookFailed, match=r"\.partial/98_step.ipynb \(the last complete run stays at"):
        runner.run_notebooks("smoke", progress=False)
    assert done.output.read_bytes() == complete
    with pytest.raises(IncompleteRunError, match="latest run of 98_step did not complete"):
        executed_notebooks("smoke", tmp_path / "runs")
    notebook("print('complete again')")
    runner.run_notebooks("smoke", progress=False)
    assert b"complete again" in done.output.read_bytes()
    assert executed_notebooks("smoke", tmp_path / "runs") == [done.output]  # the stopped copy was replaced


def test_a_copied_trees_notebooks_refuse_the_originals_carl_lib(tmp_path):
    from carl_lib.notebooks import NOTEBOOKS_DIR, ForeignCheckoutError, check_checkout

    check_checkout(NOTEBOOKS_DIR)  # its own: runs
    copy = tmp_path / "copy" / "notebooks"
    copy.mkdir(parents=True)
    (copy / "01_car_following_filter.ipynb").write_bytes((NOTEBOOKS_DIR / "01_car_following_filter.ipynb").read_bytes())
    with pytest.raises(ForeignCheckoutError, match=r"would run the carl_lib of .*make setup"):
        check_checkout(copy)
    check_checkout(tmp_path)  # a folder of the user's own notebooks: not a checkout, nothing to refuse


def test_the_runner_has_the_kernels_import_its_own_checkout(monkeypatch, tmp_path):
    import carl_lib.notebooks as runner

    seen = {}

    def fake_run_all(profile, only, progress, pm):
        import os

        seen["path"] = os.environ["PYTHONPATH"].split(os.pathsep)[0]
        return []

    monkeypatch.setattr(runner, "_run_all", fake_run_all)
    runner.run_notebooks("smoke")
    assert seen["path"] == str(runner.REPO_ROOT)


def test_each_run_records_its_notebooks_times_beside_the_run_before(tmp_path, monkeypatch):
    from carl_lib.timings import comparison, read_runs, timings_path

    runner = _run_notebooks_from(tmp_path, monkeypatch)
    _write_notebook(tmp_path, "97_quick.ipynb", "1 + 1")
    runner.run_notebooks("smoke", progress=False)
    runner.run_notebooks("smoke", progress=False)
    path = timings_path(tmp_path / "runs" / "smoke")
    runs = read_runs(path)
    assert len(runs) == 2 and all(r["notebooks"]["97_quick"] > 0 for r in runs)
    lines = comparison(path)
    assert lines[1].startswith("  97_quick: ") and ", before " in lines[1]
    path.write_text("{broken")
    assert comparison(path)[0].startswith("no notebook timings")  # advice, not a result: never an error
