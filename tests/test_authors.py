"""carl_lib.authors: reading, converting and running the original authors' models, and their observations."""

from __future__ import annotations

import pickle
import shutil
from pathlib import Path

import numpy as np
import pytest

from carl_lib.authors import (
    AuthorsModelError,
    AuthorsPolicy,
    follower_columns,
    follower_observation,
    follower_order,
    forward_mlp,
    leader_observation,
    load_npz_model,
    policy_layers,
    read_checkpoint,
    read_tune_metadata,
    save_npz_stable,
    wu_observation,
    zone_matrix,
    zone_occupied,
)
from carl_lib.authors.convert import convert_all, read_torch_layers

DATA = Path(__file__).resolve().parent / "data" / "carl_original"
"""The authors' raw checkpoints and models (MIT, their LICENSE beside them), shipped with the tests."""

# Written out independently of convert.POLICIES: folder -> (checkpoint, policy id, network, timesteps_total)
EXPECTED = {
    "ours_safety_leader": (168, "default_policy", "9 -> 64 -> 32 -> 16 -> 2", 7_560_000),
    "ours_efficiency_leader": (200, "default_policy", "9 -> 64 -> 32 -> 16 -> 2", 4_520_000),
    "ours_safety_followers_p20": (140, "follower", "8 -> 64 -> 32 -> 16 -> 2", 6_300_000),
    "ours_efficiency_followers_p20": (140, "follower", "8 -> 64 -> 32 -> 16 -> 2", 6_300_000),
    "ours_safety_followers_p40": (60, "follower", "18 -> 64 -> 32 -> 16 -> 2", 2_700_000),
    "ours_efficiency_followers_p40": (140, "follower", "18 -> 64 -> 32 -> 16 -> 2", 6_300_000),
    "ours_safety_followers_p60": (200, "follower", "26 -> 64 -> 32 -> 16 -> 2", 9_000_000),
    "ours_efficiency_followers_p60": (200, "follower", "26 -> 64 -> 32 -> 16 -> 2", 9_000_000),
    "wu_p05": (50, "default_policy", "3 -> 32 -> 32 -> 32 -> 2", 6_000_000),
    "wu_p20": (174, "av", "3 -> 3 -> 3 -> 2", 10_440_000),
    "wu_p40": (92, "av", "3 -> 3 -> 3 -> 2", 6_219_200),
    "wu_p60": (130, "av", "3 -> 3 -> 3 -> 2", 7_020_000),
}


@pytest.fixture(scope="module")
def converted(tmp_path_factory):
    pytest.importorskip("torch")
    out = tmp_path_factory.mktemp("authors")
    return out, convert_all(DATA, out)


def _one_line_naming(err: pytest.ExceptionInfo, *parts: str) -> None:
    message = str(err.value)
    assert "\n" not in message
    for part in parts:
        assert part in message, (part, message)


# --------------------------------------------------------------------------------------------- conversion


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_converted_policy_equals_raw_checkpoint(converted, name):
    out, provenance = converted
    number, pid, network, steps = EXPECTED[name]
    raw = read_checkpoint(DATA / "policies" / name / f"checkpoint-{number}")[pid]
    n_hidden = network.count("->") - 1
    obs_dim = int(network.split()[0])
    X = np.random.default_rng(number).uniform(-1.5, 1.5, (64, obs_dim))
    z = X  # the reference: RLlib's fcnet written out, tanh hidden layers, linear fc_out
    for i in range(1, n_hidden + 1):
        z = np.tanh(z @ raw[f"{pid}/fc_{i}/kernel"].astype(np.float64) + raw[f"{pid}/fc_{i}/bias"])
    ref = z @ raw[f"{pid}/fc_out/kernel"].astype(np.float64) + raw[f"{pid}/fc_out/bias"]

    policy = AuthorsPolicy.load(out / f"{name}.npz")
    assert policy.network == network and policy.obs_dim == obs_dim and policy.act_dim == 1
    np.testing.assert_allclose(policy.forward(X), ref, rtol=0, atol=1e-12)
    np.testing.assert_allclose(policy.mean(X), ref[:, 0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(policy.log_std(X), ref[:, 1], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(policy.act(X), np.clip(ref[:, 0], -1, 1))
    with np.load(out / f"{name}.npz", allow_pickle=False) as npz:
        members = [f"{k}{i}" for i in range(n_hidden + 1) for k in ("W", "b")] + ["mean", "std", "meta"]
        assert npz.files == members
        assert npz["W0"].dtype == np.float32  # stored as in the checkpoint, no rounding
        np.testing.assert_array_equal(npz["mean"], np.zeros(obs_dim))
        np.testing.assert_array_equal(npz["std"], np.ones(obs_dim))
    meta, record = policy.meta, provenance["files"][f"{name}.npz"]
    assert (meta["policy_id"], meta["network"], meta["iteration"], meta["timesteps_total"]) == (
        pid,
        network,
        number,
        steps,
    )
    assert meta["ray_version"] == "0.8.0" and meta["checkpoint"] == f"checkpoint_{number}"
    assert record["timesteps_total"] == steps and record["network"] == network
    assert record["source_sha256"] and record["source_path"].startswith("ring/")


def test_tune_metadata_and_layers_ignore_value_net():
    meta = read_tune_metadata(DATA / "policies" / "wu_p40")
    assert (meta["iteration"], meta["timesteps_total"], meta["ray_version"]) == (92, 6_219_200, "0.8.0")
    weights = read_checkpoint(DATA / "policies" / "wu_p40")
    assert set(weights) == {"av"} and any("value_out" in k for k in weights["av"])
    layers = policy_layers(weights, "av", expected="3 -> 3 -> 3 -> 2")
    assert [w.shape for w, _ in layers] == [(3, 3), (3, 3), (3, 2)]


def test_conversion_is_byte_stable(converted, tmp_path):
    out, provenance = converted
    again = tmp_path / "again"
    assert convert_all(DATA, again) == provenance
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted(p.name for p in again.iterdir())
    assert {"classifier.npz", "bc_model.npz", "LICENSE", "provenance.json", "wu_p05.npz"} <= set(names)
    for name in names:
        assert (out / name).read_bytes() == (again / name).read_bytes(), name
    text = (out / "provenance.json").read_text()
    assert str(DATA) not in text and str(out) not in text and "/work" not in text
    assert provenance["source_commit"] == (DATA / "SOURCE_COMMIT").read_text().strip()
    assert (out / "LICENSE").read_bytes() == (DATA / "LICENSE").read_bytes()


def test_save_npz_stable_is_a_plain_npz(tmp_path):
    arrays = {"b": np.arange(3.0), "a": np.array("text"), "c": np.eye(2, dtype=np.float32)}
    first, second = save_npz_stable(tmp_path / "1.npz", arrays), save_npz_stable(tmp_path / "2.npz", arrays)
    assert first.read_bytes() == second.read_bytes()
    with np.load(first, allow_pickle=False) as npz:
        assert npz.files == ["b", "a", "c"] and npz["a"].shape == () and str(npz["a"]) == "text"
        np.testing.assert_array_equal(npz["c"], np.eye(2))


def test_classifier_and_bc_equal_torch(converted):
    torch = pytest.importorskip("torch")
    out, provenance = converted
    rng = np.random.default_rng(3)
    for name, source, keys, X, hidden in [
        ("classifier", "ring_best_csc_model.pt", 3, rng.uniform(-1, 1.2, (50, 20)), torch.relu),
        ("bc_model", "imitation_best_model.pth", 4, rng.uniform(0, 10, (50, 3)) * [15, 1, 1], torch.tanh),
    ]:
        state = torch.load(DATA / "models" / source, weights_only=True)
        layers, mean, std, meta = load_npz_model(out / f"{name}.npz")
        scaled = torch.from_numpy((X - mean) / std)
        for dtype, tol in ((torch.float64, 1e-12), (torch.float32, 1e-5)):
            z = scaled.to(dtype)
            for i in range(1, keys + 1):
                z = z @ state[f"fc{i}.weight"].to(dtype).T + state[f"fc{i}.bias"].to(dtype)
                z = hidden(z) if i < keys else z
            ours = forward_mlp(layers, X, hidden=meta["activation"], mean=mean, std=std)
            # logits reach 1e4: float32's rounding is relative to the largest values summed, not to a small result
            np.testing.assert_allclose(ours, z.numpy(), rtol=tol, atol=tol * max(1.0, float(np.abs(ours).max())))
    _, _, _, meta = load_npz_model(out / "classifier.npz")
    assert meta["layout"] == {
        "zone_m": 50.0,
        "max_rows": 10,
        "speed_scale_mps": 10.0,
        "activation": "relu",
        "input": "authors: absolute speeds / 10, positions / zone",
    }
    layers, mean, std, meta = load_npz_model(out / "bc_model.npz")
    assert meta["parameters"] == 801 and "9.99785" in meta["info"]["training_scaling"]
    np.testing.assert_array_equal(std, [150.0, 70.0, 70.0])
    # carl_facts §3: the model brakes mildly in ring-like states
    bc = forward_mlp(layers, [[2.0, 3.0, 3.0], [5.0, 0.0, 0.0]], mean=mean, std=std)[:, 0]
    np.testing.assert_allclose(bc, [-1.15, -1.34], atol=0.01)


def test_classifier_zone_50_vs_55_on_a_uniform_ring(converted):
    out, _ = converted
    layers, _, _, _ = load_npz_model(out / "classifier.npz")
    x, v = np.arange(22.0)[None] * 260 / 22, np.full((1, 22), 4.0)
    stage = {
        z: forward_mlp(layers, zone_matrix(x, v, 21, 260.0, zone_m=z), hidden="relu").argmax(1)[0] for z in (50.0, 55.0)
    }
    assert stage == {50.0: 2, 55.0: 4}  # Free flow with the training zone, Undefined with the deployed 55 m
    policy = AuthorsPolicy.load(out / "ours_safety_leader.npz")
    obs = leader_observation(x, v, np.array([stage[50.0]]), 260.0)
    assert obs.shape == (1, 9) and policy.act(obs).shape == (1,) and abs(policy.act(obs)[0]) <= 1


# --------------------------------------------------------------------------------------------- act()


def _toy_policy(mean_bias: float, log_std_bias: float) -> AuthorsPolicy:
    w0, b0 = np.array([[1.0, 0.0], [0.0, 1.0]]), np.zeros(2)
    w1, b1 = np.array([[2.0, 0.0], [0.0, 0.0]]), np.array([mean_bias, log_std_bias])
    return AuthorsPolicy([(w0, b0), (w1, b1)])


def test_act_mean_sample_and_clip():
    obs = np.array([[0.1, 0.0], [0.0, 0.0], [3.0, 0.0], [-3.0, 0.0]])
    policy = _toy_policy(0.0, np.log(0.5))
    mean = 2 * np.tanh(obs[:, 0])
    np.testing.assert_allclose(policy.mean(obs), mean)  # unclipped
    np.testing.assert_allclose(policy.act(obs), np.clip(mean, -1, 1))
    assert policy.act(obs)[2] == 1.0 and policy.act(obs)[3] == -1.0
    draw = policy.act(obs, mode="sample", rng=np.random.default_rng(7))
    z = np.random.default_rng(7).standard_normal((4, 1))[:, 0]
    np.testing.assert_allclose(draw, np.clip(mean + 0.5 * z, -1, 1))
    np.testing.assert_array_equal(draw, policy.act(obs, mode="sample", rng=np.random.default_rng(7)))
    assert not np.allclose(draw, policy.act(obs))
    many = _toy_policy(0.0, np.log(5.0)).act(np.zeros((2000, 2)), mode="sample", rng=np.random.default_rng(0))
    assert many.min() == -1.0 and many.max() == 1.0 and 0.3 < np.mean(np.abs(many) == 1.0) < 0.95
    assert np.ndim(policy.act(obs[0])) == 0 and policy.act(obs[0]) == policy.act(obs)[0]
    with pytest.raises(ValueError, match="mode"):
        policy.act(obs, mode="greedy")
    with pytest.raises(ValueError, match="shape"):
        policy.act(np.zeros((2, 3)))


def test_policy_save_load_round_trip(tmp_path):
    policy = _toy_policy(0.25, -1.0)
    policy.meta = {"name": "toy"}
    loaded = AuthorsPolicy.load(policy.save(tmp_path / "toy.npz"))
    assert loaded.meta == {"name": "toy", "network": "2 -> 2 -> 2"}
    obs = np.random.default_rng(1).normal(size=(5, 2))
    np.testing.assert_array_equal(loaded.forward(obs), policy.forward(obs))


# --------------------------------------------------------------------------------------------- bad input


def test_missing_folder_and_checkpoint(tmp_path):
    with pytest.raises(AuthorsModelError) as err:
        convert_all(tmp_path / "nowhere", tmp_path / "out")
    _one_line_naming(err, "nowhere", "shared/data/carl_original")
    with pytest.raises(AuthorsModelError) as err:
        read_checkpoint(tmp_path / "no_policy", expected="9 -> 64 -> 32 -> 16 -> 2")
    _one_line_naming(err, "no_policy", "9 -> 64 -> 32 -> 16 -> 2")


def test_truncated_pickles(tmp_path):
    data = (DATA / "policies" / "wu_p05" / "checkpoint-50").read_bytes()
    cut = tmp_path / "checkpoint-50"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(AuthorsModelError) as err:
        read_checkpoint(cut, expected="3 -> 32 -> 32 -> 32 -> 2")
    _one_line_naming(err, str(cut), "truncated", "3 -> 32 -> 32 -> 32 -> 2")
    worker = pickle.loads(data)["worker"]  # plain pickle is safe here: the outer dict names no class
    inner_cut = tmp_path / "checkpoint-7"
    inner_cut.write_bytes(pickle.dumps({"worker": worker[: len(worker) - 40]}, protocol=3))
    with pytest.raises(AuthorsModelError) as err:
        read_checkpoint(inner_cut)
    _one_line_naming(err, str(inner_cut), "truncated")


def test_forbidden_class_is_refused(tmp_path):
    evil = tmp_path / "checkpoint-1"
    evil.write_bytes(b"\x80\x03cos\nsystem\nX\x04\x00\x00\x00echo\x85R.")  # os.system("echo") if executed
    with pytest.raises(AuthorsModelError) as err:
        read_checkpoint(evil)
    _one_line_naming(err, str(evil), "forbidden class os.system")
    nested = tmp_path / "checkpoint-2"
    worker = pickle.dumps({"state": {"av": {}}, "hook": shutil.rmtree}, protocol=3)
    nested.write_bytes(pickle.dumps({"worker": worker}, protocol=3))
    with pytest.raises(AuthorsModelError) as err:
        read_checkpoint(nested)
    _one_line_naming(err, str(nested), "forbidden class shutil.rmtree")


def _fake_checkpoint(path: Path, pid: str, shapes: list[tuple[int, int]]) -> None:
    rng = np.random.default_rng(0)
    state = {}
    for i, (n_in, n_out) in enumerate(shapes):
        name = "fc_out" if i == len(shapes) - 1 else f"fc_{i + 1}"
        state[f"{pid}/{name}/kernel"] = rng.normal(size=(n_in, n_out)).astype(np.float32)
        state[f"{pid}/{name}/bias"] = np.zeros(n_out, dtype=np.float32)
    worker = pickle.dumps({"filters": {}, "state": {pid: state}}, protocol=3)
    path.write_bytes(pickle.dumps({"worker": worker, "optimizer": [], "trainer_state": {}}, protocol=3))


def test_wrong_layer_shapes(tmp_path):
    ckpt = tmp_path / "checkpoint-3"
    _fake_checkpoint(ckpt, "av", [(3, 3), (4, 3), (3, 2)])
    with pytest.raises(AuthorsModelError) as err:
        policy_layers(read_checkpoint(ckpt), "av", expected="3 -> 3 -> 3 -> 2", source=ckpt)
    _one_line_naming(err, str(ckpt), "fc_2", "3 -> 3 -> 3 -> 2")
    _fake_checkpoint(ckpt, "av", [(3, 4), (4, 3), (3, 2)])
    with pytest.raises(AuthorsModelError) as err:
        policy_layers(read_checkpoint(ckpt), "av", expected="3 -> 3 -> 3 -> 2", source=ckpt)
    _one_line_naming(err, str(ckpt), "is 3 -> 4 -> 3 -> 2", "expected network 3 -> 3 -> 3 -> 2")


def test_wrong_network_in_a_copy_stops_conversion(tmp_path):
    src = tmp_path / "carl_original"
    shutil.copytree(DATA, src)
    for path in [src, *src.rglob("*")]:  # the shared copy is read-only; make ours writable (and removable)
        path.chmod(0o755 if path.is_dir() else 0o644)
    bad = src / "policies" / "wu_p20" / "checkpoint-174"
    _fake_checkpoint(bad, "av", [(3, 8), (8, 3), (3, 2)])
    with pytest.raises(AuthorsModelError) as err:
        convert_all(src, tmp_path / "out")
    _one_line_naming(err, "wu_p20", "checkpoint-174", "3 -> 3 -> 3 -> 2")
    assert not (tmp_path / "out").exists()  # nothing is written before every input has been checked


def test_torch_files_wrong_shape_or_module_pickle(tmp_path):
    torch = pytest.importorskip("torch")
    state = torch.load(DATA / "models" / "ring_best_csc_model.pt", weights_only=True)
    state["fc2.weight"] = torch.zeros(16, 31)
    wrong = tmp_path / "wrong.pt"
    torch.save(state, wrong)
    with pytest.raises(AuthorsModelError) as err:
        read_torch_layers(wrong, ("fc1", "fc2", "fc3"), "20 -> 32 -> 16 -> 6")
    _one_line_naming(err, str(wrong), "20 -> 32 -> 16 -> 6")
    module = tmp_path / "module.pth"
    torch.save(torch.nn.Linear(3, 1), module)  # a whole pickled module: refused, never executed
    with pytest.raises(AuthorsModelError) as err:
        read_torch_layers(module, ("fc1",), "3 -> 1")
    _one_line_naming(err, str(module), "weights_only", "3 -> 1")


# --------------------------------------------------------------------------------------------- observations

# A ring of L = 100 m with N = 5: the RV (column 4) at 90 m; vehicle 0 lies 15 m ahead of it, across the wrap.
X5 = np.array([[5.0, 20.0, 40.0, 70.0, 90.0]])
V5 = np.array([[1.0, 2.0, 3.0, 4.0, 5.0]])


def test_zone_matrix_by_hand():
    z = zone_matrix(X5, V5, 4, 100.0)  # ahead of the RV: 15 (v 1), 30 (v 2), 50 (v 3, on the edge), 80 m
    expected = [0.0, 0.5, 0.3, 0.1, 0.6, 0.2, 1.0, 0.3] + [-1.0] * 12
    np.testing.assert_allclose(z, [expected])
    # unwrapped positions (laps added) and a per-ring L give the same rows
    shifted = X5 + np.array([[300.0, 300.0, 200.0, 0.0, 100.0]])
    np.testing.assert_allclose(
        zone_matrix(np.vstack([shifted, X5 * 2]), np.vstack([V5, V5]), -1, np.array([100.0, 200.0]), zone_m=50.0)[0],
        expected,
    )
    # from column 1 (x = 20): 40 is 20 m ahead, 70 is 50 m ahead; 90 is 70 m, outside
    np.testing.assert_allclose(
        zone_matrix(X5, V5, 1, 100.0, zone_m=50.0, max_rows=4, speed_scale=2.0),
        [[0.0, 1.0, 0.4, 1.5, 1.0, 2.0, -1.0, -1.0]],
    )


def test_zone_matrix_empty_and_truncated():
    lonely = np.array([[0.0, 10.0, 20.0, 30.0, 200.0]])  # the RV at 200 m on a 260 m ring: next is 60 m ahead
    z = zone_matrix(lonely, np.full((1, 5), 3.0), 4, 260.0)
    np.testing.assert_allclose(z, [[0.0, 0.3] + [-1.0] * 18])
    assert not zone_occupied(lonely, 4, 260.0)[0] and zone_occupied(X5, 4, 100.0)[0]
    dense = np.arange(15.0)[None] * 4.0  # RV at column 14 (56 m); columns 0..14 at 4 m spacing, ring 60 m
    z = zone_matrix(dense, np.arange(15.0)[None], 14, 60.0).reshape(10, 2)
    np.testing.assert_allclose(z[1:, 0], np.arange(4, 40, 4) / 50)  # nine vehicles, nearest first
    np.testing.assert_allclose(z[1:, 1], np.arange(9) / 10)  # columns 0..8, absolute speeds
    np.testing.assert_allclose(
        zone_matrix(dense, np.arange(15.0)[None], 14, 60.0, max_rows=3), [[0.0, 1.4, 0.08, 0.0, 0.16, 0.1]]
    )


def test_leader_observation_by_hand():
    obs = leader_observation(
        np.vstack([X5, X5]), np.vstack([V5, V5]), np.array([3, 0]), 100.0, zone_has_vehicle=np.array([True, False])
    )
    np.testing.assert_allclose(obs[0], [5 / 15, (1 - 5) / 15, 15 / 260, 0, 0, 0, 1, 0, 0])
    np.testing.assert_allclose(obs[1], [-1, -1, -1, 1, 0, 0, 0, 0, 0])
    lonely = np.array([[0.0, 10.0, 20.0, 30.0, 200.0]])
    np.testing.assert_allclose(
        leader_observation(lonely, np.ones((1, 5)), np.array([5]), 260.0), [[-1, -1, -1, 0, 0, 0, 0, 0, 1]]
    )  # zone computed: 60 m to the next
    with pytest.raises(ValueError):
        leader_observation(X5, V5, np.array([6]), 100.0)


def test_follower_order_at_60_percent():
    order = follower_order(13)
    assert order[:6] == ["rl_leader", "rl_0", "rl_1", "rl_10", "rl_11", "rl_2"]
    assert order[6:] == [f"rl_{k}" for k in range(3, 10)] and len(order) == 13
    assert follower_order(4) == ["rl_leader", "rl_0", "rl_1", "rl_2"]
    assert follower_columns(22, 13).tolist() == [21, 9, 10, 19, 20] + list(range(11, 19))
    x, v = np.arange(22.0)[None] * 10.0, np.arange(22.0)[None]
    obs = follower_observation(x, v, 13, 220.0)
    assert obs.shape == (1, 12, 26)
    me = obs[0, 0].reshape(13, 2)  # rl_0, column 9: sees rl_10 (column 19) third, 100 m and 10 m/s ahead
    np.testing.assert_allclose(me[:, 0] * 220, [120, 0, 10, 100, 110] + list(range(20, 100, 10)))
    np.testing.assert_allclose(me[3], [100 / 220, 1.0])


def test_follower_observation_by_hand():
    obs = follower_observation(X5, V5, 3, 100.0)  # followers rl_0 (column 2) and rl_1 (3), leader column 4
    np.testing.assert_allclose(obs[0], [[0.5, 0.2, 0.0, 0.0, 0.3, 0.1], [0.2, 0.1, 0.7, -0.1, 0.0, 0.0]])
    with pytest.raises(ValueError):
        follower_observation(X5, V5, 1, 100.0)


def test_wu_observation_by_hand():
    obs = wu_observation(np.vstack([X5, X5]), np.vstack([V5, V5]), [2, 4], 100.0)
    np.testing.assert_allclose(obs[0], [[3 / 15, 1 / 15, 25 / 260], [5 / 15, -4 / 15, 10 / 260]])
    np.testing.assert_allclose(
        wu_observation(X5, V5, 4, 100.0, gap_norm_m=270.0, vehicle_length_m=0.0), [[5 / 15, -4 / 15, 15 / 270]]
    )


def test_the_authors_evaluated_checkpoints_add_up_to_facts_budgets():
    """Facts §8: the evaluated checkpoints' steps, from the shipped provenance and training curves (81.36 M)."""
    from carl_lib.bench import authors_checkpoint_steps

    steps = authors_checkpoint_steps()
    assert steps["ours_safety_leader"] == ("safety", 7_560_000)
    assert steps["ours_efficiency_leader"] == ("efficiency", 4_520_000)
    assert steps["ours_safety_followers_p40"] == ("follower", 2_700_000)
    assert steps["wu_p20"] == ("wu", 10_440_000)
    assert len(steps) == 12 and sum(s for _, s in steps.values()) == 81_359_200
