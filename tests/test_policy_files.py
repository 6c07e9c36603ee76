"""Policy files load as data: a zip whose entries would run code is refused before anything runs, and a
legitimate one drives exactly as SB3's own loader would have it drive."""

import base64
import json
import os
import pickle
import zipfile

import numpy as np
import pytest

from carl_lib.products import PRETRAINED_DIR
from carl_lib.rl.policies import load_policy
from carl_lib.rl.policy_file import PolicyFileError, load_actor_critic, read_data


class Payload:
    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def rewritten(source, target, **members):
    """A copy of the zip ``source`` with some members replaced (bytes, or a function of the old bytes)."""
    with zipfile.ZipFile(source) as zf:
        contents = {name: zf.read(name) for name in zf.namelist()}
    for name, new in members.items():
        contents[name] = new(contents[name]) if callable(new) else new
    with zipfile.ZipFile(target, "w") as zf:
        for name, data in contents.items():
            zf.writestr(name, data)
    return target


def with_payload(entry, marker):
    def change(data: bytes) -> bytes:
        parsed = json.loads(data)
        parsed[entry] = {
            ":type:": "<class 'numpy.ndarray'>",
            ":serialized:": base64.b64encode(pickle.dumps(Payload(marker))).decode(),
        }
        return json.dumps(parsed).encode()

    return change


@pytest.mark.parametrize("entry", ["_last_episode_starts", "observation_space", "a_new_entry"])
def test_a_policy_zip_that_would_run_code_is_refused_and_runs_nothing(tmp_path, entry):
    marker = tmp_path / "owned"
    bad = rewritten(PRETRAINED_DIR / "wu_p05.zip", tmp_path / "wu_p05.zip", data=with_payload(entry, marker))
    with pytest.raises(PolicyFileError, match=rf"wu_p05.zip: entry '{entry}' .* import posix.system.* refused"):
        load_policy(bad, 3.0)
    assert not marker.exists()


def test_a_rollout_with_a_planted_policy_refuses_it_and_runs_nothing(tmp_path, paper):
    from carl_lib.evaluation.rollout import simulate

    marker = tmp_path / "owned"
    folder = tmp_path / "policies"
    folder.mkdir()
    rewritten(PRETRAINED_DIR / "wu_p05.zip", folder / "wu_p05.zip", data=with_payload("_last_episode_starts", marker))
    cfg = paper.replace(rl={"policy_dir": str(folder)})
    with pytest.raises(PolicyFileError, match="refused"):
        simulate(cfg, "wu", 0.05, seed=0, backend="twin")
    assert not marker.exists()


def test_weights_that_are_more_than_tensors_are_refused(tmp_path):
    marker = tmp_path / "owned"
    bad = rewritten(PRETRAINED_DIR / "wu_p05.zip", tmp_path / "p.zip", **{"policy.pth": pickle.dumps(Payload(marker))})
    with pytest.raises(PolicyFileError, match="policy.pth holds more than weights"):
        load_policy(bad, 3.0)
    assert not marker.exists()


@pytest.mark.parametrize(
    "members, message",
    [
        ({"data": b"{not json"}, "data member is not JSON"),
        ({"data": b"[1, 2]"}, "not a JSON object"),
    ],
)
def test_broken_policy_files_say_what_is_wrong(tmp_path, members, message):
    bad = rewritten(PRETRAINED_DIR / "wu_p05.zip", tmp_path / "p.zip", **members)
    with pytest.raises(PolicyFileError, match=message):
        read_data(bad)


def test_a_truncated_or_foreign_file_is_named(tmp_path):
    truncated = tmp_path / "wu_p05.zip"
    truncated.write_bytes((PRETRAINED_DIR / "wu_p05.zip").read_bytes()[:500])
    with pytest.raises(PolicyFileError, match="wu_p05.zip: not a readable zip"):
        load_policy(truncated, 3.0)
    other = tmp_path / "other.zip"
    with zipfile.ZipFile(other, "w") as zf:
        zf.writestr("readme.txt", "hello")
    with pytest.raises(PolicyFileError, match="other.zip: not a policy file"):
        load_policy(other, 3.0)


def test_a_plain_entry_that_sb3_would_act_on_is_never_read(tmp_path):
    """SB3's loader hands a plain ``env`` entry to gym.make, which imports the module it names; the suite's loader
    reads no entry but the action bound, so a planted module never loads."""
    module = tmp_path / "planted_module.py"
    marker = tmp_path / "owned"
    module.write_text(f"open({str(marker)!r}, 'w').write('imported')\n")

    def with_env(data: bytes) -> bytes:
        return json.dumps(dict(json.loads(data), env="planted_module:Env")).encode()

    planted = rewritten(PRETRAINED_DIR / "wu_p05.zip", tmp_path / "wu_p05.zip", data=with_env)
    import sys

    sys.path.insert(0, str(tmp_path))
    try:
        load_policy(planted, 3.0)
    finally:
        sys.path.remove(str(tmp_path))
    assert not marker.exists()


def test_the_action_bound_is_the_one_the_policy_trained_with(tmp_path):
    """A policy recorded as trained at +-1 clips at 1 under a profile of +-3 (as its own action space did)."""

    def bound(value):
        return lambda data: json.dumps(dict(json.loads(data), carl_action_bound=value)).encode()

    one = rewritten(PRETRAINED_DIR / "wu_p05.zip", tmp_path / "one.zip", data=bound(1.0))
    assert float(load_actor_critic(one, 3.0).action_space.high[0]) == 1.0
    with pytest.raises(PolicyFileError, match="carl_action_bound is 'x', not a positive number"):
        load_actor_critic(rewritten(one, tmp_path / "bad.zip", data=bound("x")), 3.0)

    def unrecorded(data):
        return json.dumps({k: v for k, v in json.loads(data).items() if k != "carl_action_bound"}).encode()

    old = rewritten(one, tmp_path / "old.zip", data=unrecorded)
    with pytest.warns(UserWarning, match="records no action bound: taking the profile's"):
        assert float(load_actor_critic(old, 3.0).action_space.high[0]) == 3.0


def test_a_policy_loaded_as_data_acts_as_sb3s_own_loader_has_it_act():
    from stable_baselines3 import PPO

    rng = np.random.default_rng(0)
    for name in ("wu_p05", "safety_leader", "efficiency_follower_p40"):
        path = PRETRAINED_DIR / f"{name}.zip"
        theirs = PPO.load(path, device="cpu")  # the suite's own shipped file: trusted here, to compare
        bound = float(theirs.action_space.high[0])
        assert json.loads(zipfile.ZipFile(path).read("data"))["carl_action_bound"] == bound
        obs = rng.normal(size=(16, *theirs.observation_space.shape)).astype(np.float32)
        expected = theirs.predict(obs, deterministic=True)[0].reshape(-1)
        assert np.array_equal(load_policy(path, 99.0)(obs), expected), name  # its own bound, not the profile's
        ours = load_actor_critic(path, 99.0)
        assert np.array_equal(ours.predict(obs, deterministic=True)[0].reshape(-1), expected), name


def test_nothing_in_the_suite_loads_a_policy_zip_through_sb3():
    """Every load of a policy goes through carl_lib.rl.policy_file: no SB3 loader in the library or notebooks."""
    from pathlib import Path

    import carl_lib

    root = Path(carl_lib.__file__).parent
    sources = [*root.rglob("*.py"), *(root.parent / "notebooks").glob("*.ipynb")]
    callers = [p.name for p in sources if any(call in p.read_text() for call in ("PPO.load(", ".load_from_zip"))]
    assert not callers
