"""Every reader of a file handed to the suite is bounded before it allocates (:mod:`carl_lib.limits`), weights are
checked as data, no value is silently replaced by another, and each refusal is one line naming the file and the
entry (or the key, or the argument) and the bound."""

import io
import json
import struct
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from carl_lib import limits
from carl_lib.artifacts import ProductFileError, read_npz
from carl_lib.config import ConfigError, load_profile
from carl_lib.products import PRETRAINED_DIR
from carl_lib.rl.policy_file import PolicyFileError, load_actor_critic

WU = PRETRAINED_DIR / "wu_p05.zip"
CLASSIFIER = PRETRAINED_DIR / "classifier.npz"


def one_line(err) -> str:
    text = str(err.value)
    assert "\n" not in text and len(text) < 600, text
    return text


def zip_of(target, members: dict, compression=zipfile.ZIP_DEFLATED):
    with zipfile.ZipFile(target, "w", compression=compression) as zf:
        for name, data in members.items():
            zf.writestr(name, data)
    return target


def members_of(source) -> dict:
    with zipfile.ZipFile(source) as zf:
        return {name: zf.read(name) for name in zf.namelist()}


def npy(array) -> bytes:
    out = io.BytesIO()
    np.lib.format.write_array(out, np.asarray(array), allow_pickle=False)
    return out.getvalue()


def npy_claiming(shape, dtype="<f8", payload=b"\0" * 64) -> bytes:
    """An .npy entry whose header declares ``shape`` over a few bytes of data."""
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(header, {"descr": dtype, "fortran_order": False, "shape": shape})
    return header.getvalue() + payload


def classifier_arrays() -> dict:
    with np.load(CLASSIFIER) as data:
        return {k: data[k] for k in data.files}


def saved_classifier(tmp_path, **changes):
    arrays = classifier_arrays() | changes
    return zip_of(tmp_path / "classifier.npz", {f"{k}.npy": npy(v) for k, v in arrays.items()})


# --- zip members and npz arrays ---


def test_a_policy_entry_that_inflates_past_the_limit_is_refused_by_its_declared_size(tmp_path):
    members = members_of(WU) | {"policy.pth": b"\0" * (limits.MAX_MEMBER_BYTES + 1)}  # deflates to 64 kB
    bomb = zip_of(tmp_path / "wu_p05.zip", members)
    assert bomb.stat().st_size < 1_000_000
    with pytest.raises(PolicyFileError) as err:
        load_actor_critic(bomb, 3.0)
    assert f"{bomb}: entry 'policy.pth' inflates to {limits.MAX_MEMBER_BYTES + 1:,} bytes" in one_line(err)


def test_an_entry_that_lies_about_its_size_is_caught(tmp_path):
    """A member declaring fewer bytes than it inflates to: never read past what it declares, and refused."""
    members = members_of(WU)
    path = zip_of(tmp_path / "wu_p05.zip", members)
    blob = bytearray(path.read_bytes())
    # lower policy.pth's declared inflated size in its local header and in the central directory
    true = len(members["policy.pth"])
    for signature, at in ((b"PK\x03\x04", 22), (b"PK\x01\x02", 24)):
        k = -1
        while (k := blob.find(signature, k + 1)) >= 0:
            name_len = struct.unpack_from("<H", blob, k + (26 if signature == b"PK\x03\x04" else 28))[0]
            start = k + (30 if signature == b"PK\x03\x04" else 46)
            if blob[start : start + name_len] == b"policy.pth":
                struct.pack_into("<I", blob, k + at, true // 2)
    path.write_bytes(bytes(blob))
    with pytest.raises(PolicyFileError) as err:
        load_actor_critic(path, 3.0)
    assert str(path) in one_line(err) and "policy.pth" in one_line(err)


def test_an_npz_array_header_is_checked_before_the_array_is_allocated(tmp_path):
    from carl_lib.congestion.classifier import StageClassifier

    arrays = {f"{k}.npy": npy(v) for k, v in classifier_arrays().items()}
    arrays["W0.npy"] = npy_claiming((200_000, 200_000))  # 320 GB, in 200 bytes
    bad = zip_of(tmp_path / "classifier.npz", arrays)
    start = time.perf_counter()
    with pytest.raises(ProductFileError) as err:
        StageClassifier.load(bad)
    assert time.perf_counter() - start < 5.0
    assert f"{bad}: entry 'W0.npy' declares an array of shape (200000, 200000)" in one_line(err)
    arrays["W0.npy"] = npy_claiming((20, 32))  # 5 kB declared, 64 bytes there
    with pytest.raises(ProductFileError, match="entry 'W0.npy' holds 64 bytes of an array of 5,120"):
        read_npz(zip_of(tmp_path / "short.npz", arrays))


def test_an_npz_entry_over_the_limit_is_refused_by_its_declared_size(tmp_path):
    big = npy_claiming((limits.MAX_MEMBER_BYTES // 8 + 1,), payload=b"\0" * (limits.MAX_MEMBER_BYTES + 8))
    bad = zip_of(tmp_path / "bc_model.npz", {"W0.npy": big})
    with pytest.raises(ProductFileError) as err:
        read_npz(bad)
    assert f"{bad}: entry 'W0.npy' inflates to" in one_line(err)


def test_the_bounded_reader_gives_what_np_load_gives():
    for path in [CLASSIFIER, *sorted((PRETRAINED_DIR / "authors").glob("*.npz"))]:
        ours = limits.read_npz(path)
        with np.load(path, allow_pickle=False) as theirs:
            assert list(ours) == list(theirs.files)
            for k in ours:
                assert ours[k].dtype == theirs[k].dtype and ours[k].shape == theirs[k].shape
                assert ours[k].tobytes() == theirs[k].tobytes() and ours[k].flags.writeable


# --- JSON and YAML nesting ---


def test_a_policy_data_member_nested_100k_deep_is_one_line(tmp_path):
    deep = b'{"a": ' + b"[" * 100_000 + b"]" * 100_000 + b"}"
    bad = zip_of(tmp_path / "wu_p05.zip", members_of(WU) | {"data": deep})
    with pytest.raises(PolicyFileError) as err:
        load_actor_critic(bad, 3.0)
    assert f"{bad}: entry 'data': JSON nested more than {limits.MAX_JSON_DEPTH} levels deep" in one_line(err)


def test_json_depth_ignores_brackets_inside_strings_and_follows_pieces():
    text = b'{"k": "[[[[\\"[[[", "e": "\\\\", "v": [[1]]}'  # an escaped quote, then an escaped backslash
    for piece in (1, 2, 3, len(text)):
        depth = limits.JsonDepth(limit=3)
        assert all(depth.feed(text[i : i + piece]) is None for i in range(0, len(text), piece))
        assert depth.depth == 0 and not depth.in_string
    assert limits.JsonDepth(limit=2).feed(text) == text.index(b"[[1") + 1


def test_an_i24_document_nested_100k_deep_names_the_document_and_byte(tmp_path):
    from carl_lib.i24.reader import I24FormatError, iter_documents

    good = {
        "_id": {"$oid": "a"},
        "timestamp": [0.0, 0.1],
        "x_position": [1.0, 2.0],
        "y_position": [3.0, 3.0],
        "direction": 1,
        "coarse_vehicle_class": 0,
        "length": 15.0,
        "width": 6.0,
        "height": 5.0,
        "first_timestamp": 0.0,
        "last_timestamp": 0.1,
    }
    head = "[" + json.dumps(good) + ', {"_id": {"$oid": "b"}, "timestamp": '
    path = tmp_path / "day.json"
    path.write_text(head + "[" * 100_000 + "]" * 100_000 + "}]")
    start = time.perf_counter()
    with pytest.raises(I24FormatError) as err:
        list(iter_documents(path))
    assert time.perf_counter() - start < 5.0
    assert err.value.document == 1 and f"nested more than {limits.MAX_JSON_DEPTH} deep" in one_line(err)
    # the array, the document and 63 of its brackets make 65 levels: the 63rd bracket is where the file is refused
    assert err.value.offset == len(head) + limits.MAX_JSON_DEPTH - 2


def test_a_profile_of_300k_nested_brackets_is_refused_quickly(tmp_path):
    path = tmp_path / "deep.yaml"
    path.write_text("profile: deep\nconfig:\n  ring: " + "[" * 300_000 + "\n")
    assert path.stat().st_size < limits.MAX_PROFILE_BYTES
    start = time.perf_counter()
    with pytest.raises(ConfigError) as err:
        load_profile(str(path))
    assert time.perf_counter() - start < 5.0
    assert f"{path} line 3: collections nested more than {limits.MAX_YAML_DEPTH} deep" in one_line(err)


def test_a_key_given_twice_names_the_file_line_and_key(tmp_path):
    path = tmp_path / "twice.yaml"
    path.write_text("profile: twice\nconfig:\n  base: smoke\n  ring:\n    length_m: 250\n    length_m: 300\n")
    with pytest.raises(ConfigError) as err:
        load_profile(str(path))
    assert f"{path} line 6, column 5" in one_line(err) and "duplicate key 'length_m' (first given on line 5)" in (
        one_line(err)
    )
    path.write_text("profile: twice\nconfig:\n  base: smoke\n  ring: {n_vehicles: 22}\n  ring: {length_m: 300}\n")
    with pytest.raises(ConfigError, match="line 5, column 3.*duplicate key 'ring'"):
        load_profile(str(path))


def test_a_manifest_that_is_not_one_is_one_line(tmp_path, monkeypatch):
    from carl_lib import verify

    monkeypatch.setattr(verify, "MANIFEST_DIR", tmp_path)
    for text in ('{"products": ["a.csv", "b.csv"]}', '{"products": {"a.csv": 3}}', "[" * 100_000):
        (tmp_path / "smoke.json").write_text(text)
        with pytest.raises(ValueError) as err:
            verify.verify_report("smoke")
        assert f"{tmp_path / 'smoke.json'} is not a manifest" in one_line(err)


# --- the sizes a configuration allocates ---


def profile(tmp_path, text):
    path = tmp_path / "sized.yaml"
    path.write_text("profile: sized\nconfig:\n  base: smoke\n" + text)
    return str(path)


@pytest.mark.parametrize(
    "text, message",
    [
        ("  ring:\n    n_vehicles: 100000000\n", "ring.n_vehicles must be at most 10,000, got 100,000,000"),
        ("  rollout:\n    total_steps: 1.0e+10\n", "total_steps must be at most 10,000,000, got 10,000,000,000"),
        ("  fig4:\n    total_steps: 20000000\n", "fig4.total_steps must be at most 10,000,000"),
        ("  ring:\n    step_s: 1.0e-300\n", "ring.step_s must lie in [0.001, 1.0] s, got 1e-300"),
        (
            "  ring:\n    n_vehicles: 5000\n    length_m: 100000\n  rollout:\n    total_steps: 1000000\n"
            "    trajectory: full\n",
            "ring.n_vehicles 5,000 x rollout.total_steps 1,000,000 record 223.5 GiB per ring ('full' trajectory): "
            "at most 2 GiB",
        ),
    ],
)
def test_config_sizes_are_refused_at_load_with_their_limit(tmp_path, text, message):
    with pytest.raises(ConfigError) as err:
        load_profile(profile(tmp_path, text))
    assert message in one_line(err)


def test_the_twin_steps_fewer_rings_at_once_when_their_recordings_are_large(paper):
    from carl_lib.evaluation.grid import TWIN_BATCH_RINGS, batch_rings

    assert batch_rings(paper) == TWIN_BATCH_RINGS  # the paper's rings: 18 MB each
    large = paper.replace(ring={"n_vehicles": 1000, "length_m": 10_000.0}, rollout={"trajectory": "full"})
    assert batch_rings(large) == limits.MAX_RECORDING_BYTES // limits.recording_bytes(1000, 17_500, None) == 2


# --- weights checked as data ---


def rewritten_weights(tmp_path, change, name="wu_p05.zip"):
    import torch

    members = members_of(WU)
    state = torch.load(io.BytesIO(members["policy.pth"]), weights_only=True)
    change(state)
    out = io.BytesIO()
    torch.save(state, out)
    return zip_of(tmp_path / name, members | {"policy.pth": out.getvalue()})


def test_a_policy_weight_that_is_nan_names_the_file_and_entry(tmp_path):
    bad = rewritten_weights(tmp_path, lambda s: s["mlp_extractor.policy_net.2.weight"].__setitem__((0, 0), np.nan))
    with pytest.raises(PolicyFileError) as err:
        load_actor_critic(bad, 3.0)
    assert f"{bad}: entry 'mlp_extractor.policy_net.2.weight' of policy.pth holds NaN" in one_line(err)


def test_a_first_layer_of_the_wrong_width_names_the_file_and_entry(tmp_path, paper):
    import torch

    from carl_lib.rl.methods import WuDriver

    def wider(state):
        for net in ("policy_net", "value_net"):
            key = f"mlp_extractor.{net}.0.weight"
            state[key] = torch.zeros(state[key].shape[0], 4)

    folder = tmp_path / "policies"
    folder.mkdir()
    rewritten_weights(folder, wider)
    with pytest.raises(PolicyFileError) as err:  # not numpy's "cannot reshape array of size 3" at the first step
        WuDriver(paper.replace(rl={"policy_dir": str(folder)}), 0.05)
    text = one_line(err)
    assert "wu_p05.zip: entry 'mlp_extractor.policy_net.0.weight' of policy.pth has shape (32, 4)" in text
    assert "the network needs (n, 3)" in text


def test_layers_that_do_not_chain_name_the_entry(tmp_path):
    import torch

    def value_net_of_other_width(state):
        state["mlp_extractor.value_net.0.weight"] = torch.zeros(32, 5)

    bad = rewritten_weights(tmp_path, value_net_of_other_width)
    with pytest.raises(PolicyFileError, match="entry 'mlp_extractor.value_net.0.weight' of policy.pth has shape"):
        load_actor_critic(bad, 3.0)

    def two_actions(state):
        state["action_net.weight"] = torch.zeros(2, state["action_net.weight"].shape[1])

    bad = rewritten_weights(tmp_path, two_actions, "two.zip")
    with pytest.raises(PolicyFileError, match=r"entry 'action_net.weight' of policy.pth has shape \(2, 32\)"):
        load_actor_critic(bad, 3.0)


@pytest.mark.parametrize("bound", [1e6, 101.0])
def test_an_implausible_action_bound_is_refused(tmp_path, bound):
    members = members_of(WU)
    data = json.loads(members["data"]) | {"carl_action_bound": bound}
    bad = zip_of(tmp_path / "wu_p05.zip", members | {"data": json.dumps(data).encode()})
    with pytest.raises(PolicyFileError) as err:
        load_actor_critic(bad, 3.0)
    assert f"{bad}: its carl_action_bound is {bound}, more than {limits.MAX_ACTION_BOUND}" in one_line(err)


def test_a_classifier_with_a_zero_std_or_the_wrong_width_names_the_entry(tmp_path):
    from carl_lib.congestion.classifier import StageClassifier

    std = classifier_arrays()["std"].copy()
    std[3] = 0.0
    with pytest.raises(ProductFileError) as err:
        StageClassifier.load(saved_classifier(tmp_path, std=std))
    assert "classifier.npz: entry std is 0 at input(s) [3]" in one_line(err)
    rng = np.random.default_rng(0)
    narrow = dict(W0=rng.normal(size=(18, 32)), mean=np.zeros(18), std=np.ones(18))  # 9 rows, the layout says 10
    with pytest.raises(ProductFileError, match="entry W0 takes 18 inputs where the model's use gives 20"):
        StageClassifier.load(saved_classifier(tmp_path, **narrow))
    with pytest.raises(ProductFileError, match=r"entry W1 takes 31 inputs where W0 gives 32"):
        StageClassifier.load(saved_classifier(tmp_path, W1=rng.normal(size=(31, 16))))
    with pytest.raises(ProductFileError, match=r"entry b0 is float64 of shape \(3,\), W0 needs \(32,\) floats"):
        StageClassifier.load(saved_classifier(tmp_path, b0=np.zeros(3)))


def test_a_bc_model_of_the_wrong_width_names_the_entry(tmp_path):
    from carl_lib.models.imitation import BCModel

    with np.load(PRETRAINED_DIR / "authors" / "bc_model.npz") as data:
        arrays = {k: data[k] for k in data.files}
    arrays |= {"W0": np.zeros((4, 32), np.float32), "mean": np.zeros(4), "std": np.ones(4)}
    bad = zip_of(tmp_path / "bc_model.npz", {f"{k}.npy": npy(v) for k, v in arrays.items()})
    with pytest.raises(ProductFileError) as err:
        BCModel.load(bad)
    assert f"{bad}: entry W0 takes 4 inputs where the model's use gives 3" in one_line(err)


def test_the_shipped_models_pass_every_check():
    from carl_lib.authors.drivers import AuthorsClassifier
    from carl_lib.authors.networks import AuthorsPolicy
    from carl_lib.congestion.classifier import StageClassifier
    from carl_lib.models.imitation import BCModel

    StageClassifier.load(CLASSIFIER)
    StageClassifier.load(PRETRAINED_DIR / "original" / "classifier.npz")
    AuthorsClassifier.load(PRETRAINED_DIR / "authors" / "classifier.npz")
    BCModel.load(PRETRAINED_DIR / "authors" / "bc_model.npz")
    for path in sorted((PRETRAINED_DIR / "authors").glob("[ow]*.npz")):
        AuthorsPolicy.load(path)


# --- the command line: nothing silently replaced, one line ---


@pytest.mark.parametrize(
    "argv, message",
    [
        (["train", "--timesteps", "0", "--out", "x"], "argument --timesteps: must be at least 1, got 0"),
        (["train", "--timesteps", "-5", "--out", "x"], "argument --timesteps: must be at least 1, got -5"),
        (["synth-i24", "--out", "x", "--minutes", "-1"], "at most 1,440 minutes, got -1.0"),
        (["synth-i24", "--out", "x", "--minutes", "nan"], "at most 1,440 minutes, got nan"),
    ],
)
def test_arguments_out_of_their_rule_are_refused(capsys, argv, message):
    from carl_lib.__main__ import main

    with pytest.raises(SystemExit) as exit_:
        main(argv)
    assert exit_.value.code == 2 and message in capsys.readouterr().err


def test_a_training_budget_below_one_is_refused(tmp_path, paper):
    from carl_lib.rl.training import paper_policies, train_all

    spec = [s for s in paper_policies() if s.name == "wu_p05"]
    for budget in (0, -5):
        with pytest.raises(ValueError, match="at least 1 timestep"):
            train_all(paper, spec, tmp_path, {"wu": budget})
    assert not list(tmp_path.iterdir())


def test_only_values_must_name_a_notebook(capsys):
    from carl_lib.__main__ import main
    from carl_lib.notebooks import discover

    assert main(["run", "--profile", "smoke", "--only", "0"]) == 2
    assert "no notebook matches ['0']" in capsys.readouterr().err
    assert [p.name for p in discover(["07"])] == [p.name for p in discover(["07_res"])] == ["07_results.ipynb"]


def test_carl_artifacts_naming_a_file_is_one_line(tmp_path, monkeypatch, capsys):
    from carl_lib.__main__ import main

    (tmp_path / "afile").write_text("")
    monkeypatch.setenv("CARL_ARTIFACTS", str(tmp_path / "afile"))
    assert main(["verify", "--profile", "smoke"]) == 2
    err = capsys.readouterr().err.strip()
    afile = tmp_path / "afile"
    assert err == f"error: CARL_ARTIFACTS={afile} is not a folder: point it at a folder, or unset it for artifacts/"


def test_a_penetration_finer_than_its_folder_name_is_refused_never_written_over_another():
    from carl_lib.evaluation.grid import Task, penetration_tag

    assert [penetration_tag(p) for p in (0.0, 0.05, 0.2, 0.205, 1.0)] == ["p00", "p05", "p20", "p20.5", "p100"]
    for bad in (0.2000000001, float("nan")):
        with pytest.raises(ValueError, match="more digits than a rollout folder's name keeps"):
            Task("fs", bad, 0).folder(Path("out"))


@pytest.mark.sumo
@pytest.mark.parametrize("always", [False, True])
def test_a_killed_local_worker_is_retried_once_then_its_rollouts_named(tmp_path, monkeypatch, always):
    import importlib
    import sys

    from carl_lib.config import load_profile
    from carl_lib.controllers import CONTROLLERS
    from carl_lib.evaluation.grid import Task, run_grid

    cfg = load_profile("smoke").replace(
        ring={"warmup_steps": 300},
        perturbation={"start_step": 400, "end_step": 800},
        rollout={"total_steps": 900, "window_start_step": 400, "window_end_step": 800, "backend": "twin"},
    )
    monkeypatch.setenv("CARL_TEST_DIE_MARKER", str(tmp_path / "died"))
    if always:
        monkeypatch.setenv("CARL_TEST_DIE_ALWAYS", "1")
    sys.modules.pop("dying_worker", None)
    importlib.import_module("dying_worker")
    tasks = [Task("fs_dies_once", 0.2, 0)]
    try:
        if always:
            with pytest.raises(RuntimeError, match="a worker process died twice, running fs_dies_once 0.2 seed 0"):
                run_grid(cfg.replace(rollout={"sumo_check_seeds": 0}), tasks, tmp_path / "g", workers=1, progress=False)
        else:
            with pytest.warns(UserWarning, match="a worker process died; .* run once more: fs_dies_once 0.2 seed 0"):
                timing = run_grid(
                    cfg.replace(rollout={"sumo_check_seeds": 0}), tasks, tmp_path / "g", workers=1, progress=False
                )
            assert (
                timing["rollouts_run"] == 1
                and (tmp_path / "g" / "fs_dies_once" / "p20" / "seed_0" / "metrics.json").is_file()
            )
    finally:
        CONTROLLERS.pop("fs_dies_once")
        sys.modules.pop("dying_worker", None)


def test_a_copied_trees_environment_importing_another_checkouts_library_is_warned_about(tmp_path):
    import subprocess
    import sys

    from carl_lib.config import REPO_ROOT

    copy = tmp_path / "copy"
    (copy / "carl_lib").mkdir(parents=True)
    (copy / "carl_lib" / "__init__.py").write_text("")  # the copied checkout's own library
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(copy / ".venv")], check=True)
    code = f"import sys; sys.path.insert(0, {str(REPO_ROOT)!r}); import carl_lib"  # as its editable install finds it
    out = subprocess.run(
        [str(copy / ".venv" / "bin" / "python"), "-c", code], cwd=tmp_path, capture_output=True, text=True
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert f"belongs to the checkout {copy.resolve()}, but carl_lib was imported from {REPO_ROOT}" in out.stderr
    mine = subprocess.run([sys.executable, "-c", "import carl_lib"], cwd=tmp_path, capture_output=True, text=True)
    assert "belongs to the checkout" not in mine.stderr  # this checkout's own environment: nothing to say


def test_the_suites_own_json_files_are_read_bounded_with_one_line_errors(tmp_path):
    from carl_lib.artifacts import ProductFileError, read_json

    deep = tmp_path / "metrics.json"
    deep.write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(ProductFileError, match=r"metrics.json: JSON nested more than 64 levels deep \(at byte 64"):
        read_json(deep)
    big = tmp_path / "summary.json"
    big.write_text('{"a": "' + "x" * 2000 + '"}')
    with pytest.raises(ProductFileError, match="summary.json"):
        read_json(big, limit=1000)
    broken = tmp_path / "digests.json"
    broken.write_text('{"metrics.json": ')
    with pytest.raises(ProductFileError, match="digests.json: not readable JSON"):
        read_json(broken)
    assert read_json(tmp_path / "summary.json")["a"] == "x" * 2000
