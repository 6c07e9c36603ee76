"""One stage per notebook: each declares what it reads of the earlier notebooks and what it writes, its notebook
starts it, and a run reads and writes only what it declared."""

import importlib
import json
import pkgutil
import re

import pytest

import carl_lib.stages
from carl_lib import products
from carl_lib.config import REPO_ROOT
from carl_lib.notebooks import discover
from carl_lib.stages import classifier, imitation, results  # the stages some tests start
from carl_lib.stages.stage import Stage

MODULES = [importlib.import_module(f"carl_lib.stages.{m.name}") for m in pkgutil.iter_modules(carl_lib.stages.__path__)]
# every module of the package
STAGES = {m.STAGE.notebook: m for m in MODULES if isinstance(getattr(m, "STAGE", None), Stage)}
"""Every stage the package declares (a module with a ``STAGE``), by its notebook: read, not listed by hand."""
ORDER = [path.stem for path in discover()]
"""The notebooks in their numbered order: each one stage's."""


def code_of(notebook: str) -> str:
    nb = json.loads((REPO_ROOT / "notebooks" / f"{notebook}.ipynb").read_text())
    return "\n".join("".join(c["source"]) for c in nb["cells"] if c["cell_type"] == "code")


def test_every_notebook_starts_its_own_stage_and_no_other():
    assert sorted(STAGES) == sorted(ORDER)
    for notebook, module in STAGES.items():
        code = code_of(notebook)
        assert re.search(rf"from {module.__name__} import STAGE\b", code), notebook
        assert code.count("STAGE.start(") == 1, notebook
        # it reads and writes the products of the stages through its run, not around it
        assert not re.search(r"products\.(path|require|complete|output_dir)\(", code), notebook


def test_every_product_is_one_stages_and_read_only_downstream():
    declared = [p for m in STAGES.values() for p in m.STAGE.products]
    assert sorted(declared) == sorted(products.PRODUCTS)  # each product written by exactly one stage
    for notebook, module in STAGES.items():
        for name in (*module.STAGE.requires, *module.STAGE.optional):
            made_by = products.PRODUCTS[name][0]
            assert ORDER.index(made_by) < ORDER.index(notebook), f"{notebook} reads {name} of a later {made_by}"


def test_a_stage_declaring_what_does_not_exist_or_is_not_its_own_is_refused():
    with pytest.raises(KeyError, match="unknown products"):
        Stage(products.FILTER, products=("sampels",))
    with pytest.raises(ValueError, match="products of other notebooks"):
        Stage(products.FILTER, products=("classifier",))


@pytest.fixture
def artifacts(tmp_path, monkeypatch):
    monkeypatch.setenv("CARL_ARTIFACTS", str(tmp_path))
    return tmp_path


def test_a_run_refuses_what_its_stage_did_not_declare(artifacts):
    run = classifier.STAGE.start("smoke")
    assert run.product("classifier") == artifacts / "smoke" / products.CLASSIFIER / "classifier.npz"
    with pytest.raises(KeyError, match="does not declare the product 'policies'"):
        run.product("policies")
    with pytest.raises(KeyError, match="does not declare the input 'samples'"):
        run.input("samples")
    assert run.synthetic is None  # it reads no samples


def test_a_missing_input_stops_the_start_and_the_last_complete_run_stays(artifacts):
    from carl_lib.artifacts import write_summary

    folder = products.output_dir("smoke", products.IMITATION)
    (folder / "bc_model.npz").write_bytes(b"an earlier run's model")
    write_summary(folder, {"an": "earlier complete run"})
    with pytest.raises(Exception, match=r"notebook 01_car_following_filter \(profile smoke\)"):
        imitation.STAGE.start("smoke")  # notebook 01 never ran
    assert products.require("smoke", "bc_model") == folder / "bc_model.npz"  # still the last complete run's


def test_meta_records_each_input_it_read(artifacts):
    from carl_lib.artifacts import file_digest, write_summary

    folder = products.output_dir("smoke", products.FILTER)
    (folder / "samples.parquet").write_bytes(b"samples")
    write_summary(folder, {"synthetic": True})
    run = imitation.STAGE.start("smoke")
    assert run.synthetic is True
    meta = json.loads((run.out_dir / "meta.json").read_text())
    assert meta["inputs"]["samples"] == {
        "path": f"artifacts/smoke/{products.FILTER}/samples.parquet",  # relative: the same on every machine
        "sha256": file_digest(folder / "samples.parquet"),
    }


def test_the_evaluation_set_up_reads_only_the_declared_inputs(artifacts, monkeypatch):
    """Notebook 07's set-up (perturbations, policies) asks for products by name: every one is declared."""
    asked = []
    for fn in ("require", "complete"):
        real = getattr(products, fn)
        monkeypatch.setattr(products, fn, lambda profile, name, _real=real: asked.append(name) or _real(profile, name))
    run = results.STAGE.start("smoke", prepare=results.evaluation_config)
    assert set(asked) <= set(results.STAGE.optional) and {"bc_model", "perturbation_model", "policies"} <= set(asked)
    assert run.note["policies"]["policies"]  # the shipped ones: notebook 06 never ran here


def test_an_optional_input_is_read_when_asked_and_recorded_then(artifacts):
    """An optional input a notebook never reads is never looked at: a half-written one of an earlier notebook
    (here a classifier without its run's summary) does not stop a stage that goes without it."""
    from carl_lib.artifacts import file_digest, write_summary

    folder = products.output_dir("smoke", products.CLASSIFIER)
    (folder / "classifier.npz").write_bytes(b"half written")  # no summary: not a complete run's
    run = results.STAGE.start("smoke", prepare=results.evaluation_config)  # the shipped policies and classifier
    assert "classifier" not in json.loads((run.out_dir / "meta.json").read_text()).get("inputs", {})
    assert "untrained" in json.loads((run.out_dir / "meta.json").read_text())["set_up"]["policies"]  # said so
    with pytest.raises(Exception, match="notebook 05_congestion_classifier \\(profile smoke\\) has no complete run"):
        run.input("classifier")
    write_summary(folder, {})
    assert run.input("classifier") == folder / "classifier.npz"
    meta = json.loads((run.out_dir / "meta.json").read_text())
    assert meta["inputs"]["classifier"]["sha256"] == file_digest(folder / "classifier.npz")
    assert run.input("bc_model") is None  # notebook 03 never ran: recorded as not made
    assert json.loads((run.out_dir / "meta.json").read_text())["inputs"]["bc_model"] is None


def test_meta_json_names_no_path_of_this_checkout(artifacts):
    """Notebook 07's set-up points the profile at its policies (smoke: its own notebook 06's, none trained yet)
    and the shipped classifier by absolute path; its meta.json names them relative to the artifacts root and the
    repository (the same record on every machine)."""
    with pytest.warns(UserWarning, match="profile smoke has no trained policies of its own"):
        run = results.STAGE.start("smoke", prepare=results.evaluation_config)
    text = (run.out_dir / "meta.json").read_text()
    meta = json.loads(text)
    assert meta["parameters"]["rl"]["policy_dir"] == "artifacts/smoke/06_rv_training/policies"
    assert meta["parameters"]["rl"]["classifier_path"] == "carl_lib/pretrained/classifier.npz"
    assert str(REPO_ROOT) not in text and str(artifacts) not in text
