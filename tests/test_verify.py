"""The manifest of a run's products and the check of a run against it."""

import pytest

from carl_lib import verify as V


@pytest.fixture()
def run(tmp_path, monkeypatch):
    monkeypatch.setattr(V, "MANIFEST_DIR", tmp_path / "manifests")
    root = tmp_path / "artifacts"
    out = root / "mine" / "07_results"
    out.mkdir(parents=True)
    (out / "table2.csv").write_text("method,penetration,ttc_s_mean\nfs,0.2,3.5\nbcm,0.2,1.25\n")
    (out / "fig.png").write_bytes(b"png")
    (out / "summary.json").write_text("{}")  # not a product: it holds wall times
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
