"""Bad files and values get one line that names the file or key and what to do."""

import json

import numpy as np
import pytest

from carl_lib.artifacts import ProductFileError
from carl_lib.config import ConfigError, load_profile
from carl_lib.products import PRETRAINED_DIR

AUTHORS = PRETRAINED_DIR / "authors"


def one_line(err) -> str:
    text = str(err.value)
    assert "\n" not in text
    return text


def test_an_authors_model_with_a_nan_weight_names_the_file_and_array(tmp_path):
    from carl_lib.authors.networks import AuthorsPolicy

    with np.load(AUTHORS / "wu_p05.npz") as data:
        arrays = {k: data[k] for k in data.files}
    arrays["W0"] = arrays["W0"].copy()
    arrays["W0"][0, 0] = np.nan
    bad = tmp_path / "wu_p05.npz"
    np.savez(bad, **arrays)
    with pytest.raises(ProductFileError) as err:
        AuthorsPolicy.load(bad)
    assert "wu_p05.npz: array W0 holds NaN" in one_line(err)


@pytest.mark.parametrize("loader", ["authors", "classifier", "bc_model"])
def test_a_truncated_npz_names_the_file(tmp_path, loader):
    from carl_lib.authors.networks import AuthorsPolicy
    from carl_lib.congestion.classifier import StageClassifier
    from carl_lib.models.imitation import BCModel

    source = {"authors": AUTHORS / "wu_p05.npz", "classifier": PRETRAINED_DIR / "classifier.npz"}.get(
        loader, AUTHORS / "bc_model.npz"
    )
    bad = tmp_path / source.name
    bad.write_bytes(source.read_bytes()[:300])
    load = {"authors": AuthorsPolicy.load, "classifier": StageClassifier.load, "bc_model": BCModel.load}[loader]
    with pytest.raises(ProductFileError) as err:
        load(bad)
    assert f"{bad}: not a readable .npz" in one_line(err)


@pytest.mark.parametrize(
    "section, values, message",
    [
        ("ring", {"length_m": 0}, "ring.length_m must be positive"),
        ("ring", {"length_m": float("nan")}, "ring.length_m must be a finite number"),
        ("ring", {"step_s": -0.1}, "ring.step_s must be positive"),
        ("rollout", {"total_steps": -5}, "0 <= window_start_step < window_end_step <= total_steps"),
        ("rollout", {"n_seeds": 0}, "rollout.n_seeds must be at least 1"),
    ],
)
def test_impossible_values_name_their_key(tmp_path, section, values, message):
    import yaml

    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump({"profile": "bad", "config": {"base": "smoke", section: values}}))
    with pytest.raises(ConfigError) as err:
        load_profile(str(path))
    assert message in one_line(err)


def test_a_truncated_notebook_or_executed_copy_names_its_file(tmp_path, monkeypatch):
    import carl_lib.notebooks as runner
    from carl_lib.book import BookInputError, prepare_notebook

    source = runner.NOTEBOOKS_DIR / "01_car_following_filter.ipynb"
    (tmp_path / source.name).write_text(source.read_text()[:500])
    monkeypatch.setattr(runner, "NOTEBOOKS_DIR", tmp_path)
    monkeypatch.setattr(runner, "RUNS_DIR", tmp_path / "runs")
    with pytest.raises(runner.NotebookFailed) as err:
        runner.run_notebooks("smoke", ["01"], progress=False)
    assert "01_car_following_filter.ipynb is not a readable notebook" in one_line(err)
    with pytest.raises(BookInputError) as err:
        prepare_notebook(tmp_path / source.name, tmp_path / "out.ipynb")
    assert "01_car_following_filter.ipynb is not a readable notebook" in one_line(err)


def test_a_ring_too_short_is_refused_before_any_worker_starts(tmp_path, monkeypatch):

    from carl_lib.evaluation.grid import grid_tasks, run_grid
    from carl_lib.sim.ring import RingSetupError

    def no_pool(*args, **kwargs):
        raise AssertionError("a worker pool was started for a ring that cannot run")

    monkeypatch.setattr("carl_lib.evaluation.grid.worker_pool", no_pool)
    short = load_profile("smoke").replace(ring={"length_m": 50.0})
    with pytest.raises(RingSetupError) as err:
        run_grid(short, grid_tasks(["fs"], [0.2], [0, 1]), tmp_path, progress=False)
    assert "too short for 22 vehicles" in one_line(err)


def test_a_shipped_policy_whose_bytes_are_not_the_recorded_ones_is_refused_unless_asked_for(tmp_path, monkeypatch):
    """A shipped model is used only as a manifest or this machine's notebook-06 run recorded it; CARL_SHIPPED=as_is
    uses another with a warning that says so."""
    import shutil

    from carl_lib import artifacts
    from carl_lib.artifacts import ProductFileError, file_digest
    from carl_lib.rl.policy_file import load_actor_critic

    real = artifacts.PRETRAINED_DIR
    shipped = tmp_path / "carl_lib" / "pretrained"
    shipped.mkdir(parents=True)
    policy = shipped / "wu_p05.zip"
    shutil.copy(real / "wu_p05.zip", policy)
    (tmp_path / "figures" / "manifests").mkdir(parents=True)
    manifest = {"products": {"carl_lib/pretrained/wu_p05.zip": {"sha256": file_digest(policy)}}}
    (tmp_path / "figures" / "manifests" / "paper.json").write_text(json.dumps(manifest))
    for name, value in {"REPO_ROOT": tmp_path, "PRETRAINED_DIR": shipped}.items():
        monkeypatch.setattr(artifacts, name, value)
    monkeypatch.setattr(artifacts, "MANIFESTS_DIR", tmp_path / "figures" / "manifests")
    monkeypatch.setenv("CARL_ARTIFACTS", str(tmp_path / "artifacts"))
    load_actor_critic(policy, 0.75)  # as recorded
    shutil.copy(real / "wu_p20.zip", policy)  # another policy's bytes under its name
    with pytest.raises(ProductFileError, match=r"carl_lib/pretrained/wu_p05.zip is not the file the manifests"):
        load_actor_critic(policy, 0.75)
    monkeypatch.setenv("CARL_SHIPPED", "as_is")
    with pytest.warns(UserWarning, match="used as it is"):
        load_actor_critic(policy, 0.75)
    monkeypatch.delenv("CARL_SHIPPED")
    record = tmp_path / "artifacts" / "paper" / "published.json"
    record.parent.mkdir(parents=True)
    record.write_text(json.dumps({"carl_lib/pretrained/wu_p05.zip": file_digest(policy)}))
    load_actor_critic(policy, 0.75)  # republished by a notebook-06 run here: accepted
