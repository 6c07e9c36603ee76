"""The manifest of a run's products and the check of a run against it."""

import json

import pytest

from carl_lib import verify as V
from carl_lib.numeric_platform import describe


@pytest.fixture()
def run(tmp_path, monkeypatch):
    monkeypatch.setattr(V, "MANIFEST_DIR", tmp_path / "manifests")
    root = tmp_path / "artifacts"
    out = root / "mine" / "07_results"
    out.mkdir(parents=True)
    (out / "table2.csv").write_text("method,penetration,ttc_s_mean\nfs,0.2,3.5\nbcm,0.2,1.25\n")
    (out / "fig.png").write_bytes(b"png")
    (out / "summary.json").write_text("{}")  # not a product: it holds wall times
    (out / "meta.json").write_text(json.dumps({"numeric_platform": describe()}))  # made here, on this platform
    (out / "rollouts" / "fs").mkdir(parents=True)
    (out / "rollouts" / "fs" / "x.parquet").write_bytes(b"working material")
    V.write_manifest("mine", root)
    return root, out


def test_an_unchanged_run_is_identical(run):
    root, _ = run
    findings = V.verify("mine", root)
    assert {f.product: f.status for f in findings} == {
        "07_results/table2.csv": "identical",
        "07_results/fig.png": "identical",
    }


def test_a_changed_table_names_its_first_differing_cell(run):
    root, out = run
    (out / "table2.csv").write_text("method,penetration,ttc_s_mean\nfs,0.2,3.5\nbcm,0.2,1.5\n")
    (out / "fig.png").unlink()
    (out / "new.pdf").write_bytes(b"pdf")
    found = {f.product: f for f in V.verify("mine", root)}
    table = found["07_results/table2.csv"]
    assert table.status == "differs"
    assert table.detail == "row 2 (bcm, 0.2), column ttc_s_mean: 1.25 -> 1.5 (by +0.25)"
    assert found["07_results/fig.png"].status == "missing" and found["07_results/new.pdf"].status == "new"


def test_no_manifest_says_how_to_make_one(tmp_path, monkeypatch):
    monkeypatch.setattr(V, "MANIFEST_DIR", tmp_path)
    with pytest.raises(FileNotFoundError, match="make verify UPDATE=1"):
        V.verify("nothing", tmp_path)


def test_the_committed_profiles_list_their_committed_files():
    names = set(V.products("paper"))
    assert {"figures/table2.csv", "carl_lib/pretrained/wu_p05.zip", "carl_lib/pretrained/authors/LICENSE"} <= names
    assert "figures/original/table2.csv" in set(V.products("original"))


@pytest.fixture()
def elsewhere(run):
    """The run with an array and a text table more, in the manifest, then recorded as made on arm64: the check
    compares numbers."""
    import json

    import numpy as np

    root, out = run
    np.savez(out / "model.npz", w=np.linspace(0, 1, 50))
    (out / "notes.md").write_text("| ttc | 3.500 |\n")
    V.write_manifest("mine", root)
    (out / "meta.json").write_text(json.dumps({"numeric_platform": {"id": "aarch64/native"}}))
    return root, out


def test_a_run_on_another_platform_is_compared_by_number(elsewhere):
    import numpy as np

    root, out = elsewhere
    # within the tolerance: other bits, the same numbers
    (out / "table2.csv").write_text("method,penetration,ttc_s_mean\nfs,0.2,3.51\nbcm,0.2,1.26\n")
    np.savez(out / "model.npz", w=np.linspace(0, 1, 50) * (1 + 1e-4))
    (out / "notes.md").write_text("| ttc | 3.502 |\n")
    report = V.verify_report("mine", root)
    assert report.comparison == "numbers" and "aarch64/native" in report.why
    statuses = {f.product: f.status for f in report.findings}
    assert statuses == {
        "07_results/table2.csv": "close",
        "07_results/fig.png": "identical",
        "07_results/model.npz": "close",
        "07_results/notes.md": "close",
    }
    assert not report.failed


def test_numbers_beyond_the_tolerance_name_the_cell_or_array(elsewhere):
    import numpy as np

    root, out = elsewhere
    (out / "table2.csv").write_text("method,penetration,ttc_s_mean\nfs,0.2,3.5\nbcm,0.2,1.5\n")
    np.savez(out / "model.npz", w=np.linspace(0, 2, 50))
    (out / "notes.md").write_text("| ttc and more | 3.500 |\n")
    found = {f.product: f for f in V.verify_report("mine", root).failed}
    assert found["07_results/table2.csv"].detail == "row 2 (bcm, 0.2), column ttc_s_mean: 1.25 -> 1.5 (by +0.25)"
    assert found["07_results/model.npz"].detail == "w: mean 0.5 -> 1"
    assert found["07_results/notes.md"].detail == "the text differs (line 1)"


def test_the_same_platform_is_compared_by_bytes(run):
    import json

    root, out = run
    platform = json.loads(V.manifest_path("mine").read_text())["numeric_platform"]
    (out / "meta.json").write_text(json.dumps({"numeric_platform": platform}))
    (out / "table2.csv").write_text("method,penetration,ttc_s_mean\nfs,0.2,3.5000001\nbcm,0.2,1.25\n")
    report = V.verify_report("mine", root)
    assert report.comparison == "bytes"
    assert [f.product for f in report.failed] == ["07_results/table2.csv"]


def test_a_malformed_manifest_names_its_file(tmp_path, monkeypatch):
    monkeypatch.setattr(V, "MANIFEST_DIR", tmp_path)
    (tmp_path / "mine.json").write_text("{not json")
    with pytest.raises(ValueError, match="mine.json is not a manifest"):
        V.verify("mine", tmp_path)


@pytest.mark.parametrize("profile", sorted(V.COMMITTED))
def test_the_committed_products_are_those_of_their_manifest(profile, tmp_path):
    """What is committed under figures/ and carl_lib/pretrained/ is byte for byte what the profile's manifest
    lists: a product changed (or a manifest left stale) after the other fails here."""
    report = V.verify_report(profile, tmp_path)  # no run here: the committed files as they are
    assert report.comparison == "bytes"
    assert not report.failed, "\n".join(str(f) for f in report.failed)


def test_a_manifest_names_the_platform_the_products_were_made_on(run):
    root, out = run
    assert json.loads(V.manifest_path("mine").read_text())["numeric_platform"] == describe()
    (out / "meta.json").unlink()  # products checked as they are, no run here: the platform named before stays
    manifest = json.loads(V.manifest_path("mine").read_text())
    V.write_json(V.manifest_path("mine"), {**manifest, "numeric_platform": {"id": "x86_64/native"}})
    V.write_manifest("mine", root)
    assert json.loads(V.manifest_path("mine").read_text())["numeric_platform"] == {"id": "x86_64/native"}


def test_numbers_are_judged_by_their_own_column_and_json_by_its_own_size(elsewhere):
    """A text table's scale is that of its own column (lines laid out alike); a JSON number is judged by its own
    size, not by a larger neighbour's; a CSV row that lost a cell differs."""
    root, out = elsewhere
    cases = {
        "m.json": ('{"n_events": 680, "corr": 0.37}', '{"n_events": 680, "corr": -20.5}', ".corr: 0.37 -> -20.5"),
        "t.md": ("| a | 1000 | 2000 |\n| b | 0.61 |\n", "| a | 1000 | 2000 |\n| b | 9.61 |\n", "0.61 -> 9.61"),
        "r.csv": ("k,x,y\na,1,5\n", "k,x,y\na,1\n", "row 1 (a, 1): 3 cells -> 2"),
    }
    for name, (before, _, _) in cases.items():
        (out / name).write_text(before)
    (out / "meta.json").write_text(json.dumps({"numeric_platform": describe()}))  # the manifest: made here
    V.write_manifest("mine", root)
    (out / "meta.json").write_text(json.dumps({"numeric_platform": {"id": "aarch64/native"}}))
    for name, (_, after, _) in cases.items():
        (out / name).write_text(after)
    found = {f.product.split("/")[-1]: f.detail for f in V.verify_report("mine", root).failed}
    assert found == {name: detail for name, (_, _, detail) in cases.items()}


def test_a_product_with_nothing_to_compare_by_number_fails_on_another_platform(elsewhere, monkeypatch):
    root, out = elsewhere
    (out / "plot.pdf").write_bytes(b"%PDF-1.4 no media box")
    (out / "meta.json").write_text(json.dumps({"numeric_platform": describe()}))  # the manifest: made here
    V.write_manifest("mine", root)
    manifest = json.loads(V.manifest_path("mine").read_text())
    manifest["products"]["07_results/plot.pdf"] = {"sha256": manifest["products"]["07_results/plot.pdf"]["sha256"]}
    V.write_json(V.manifest_path("mine"), manifest)
    (out / "meta.json").write_text(json.dumps({"numeric_platform": {"id": "aarch64/native"}}))
    (out / "plot.pdf").write_bytes(b"%PDF-1.4 other bytes")
    (detail,) = [f.detail for f in V.verify_report("mine", root).failed]
    assert detail.startswith("the manifest holds nothing to compare it by number")


def test_a_symlink_in_a_runs_folder_is_never_a_product(tmp_path):
    """A link planted in a run's folder (to the system's password file, say) is not read into a manifest or a
    book: only regular files inside the folder are products, through no linked file or folder."""
    from carl_lib.artifacts import product_files

    run, outside = tmp_path / "07_results", tmp_path / "elsewhere"
    run.mkdir()
    outside.mkdir()
    (run / "table2.md").write_text("| a |\n")
    (outside / "secret.md").write_text("root:x:0:0\n")
    (run / "passwd.md").symlink_to(outside / "secret.md")
    (run / "linked").symlink_to(outside, target_is_directory=True)
    assert product_files(run) == [run / "table2.md"]
