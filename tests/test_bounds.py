"""Inputs are bounded before any work: seed ranges, grid sizes, profile files and their aliases, quoted values,
profile names and the folders they name, and the profile keys a run reads."""

import time

import pytest

from carl_lib.config import MAX_QUOTED_CHARS, ConfigError, check_profile_name, load_profile
from carl_lib.evaluation.grid import MAX_GRID_TASKS, MAX_SEEDS, grid_tasks, parse_seeds
from carl_lib.products import PRETRAINED_DIR


def test_a_huge_seed_range_is_refused_before_any_list_is_built():
    start = time.perf_counter()
    with pytest.raises(ValueError, match=f"more than {MAX_SEEDS:,} seeds"):
        parse_seeds("0-1000000000")
    assert time.perf_counter() - start < 1.0  # refused, not allocated (a bound on the check, not a benchmark)
    with pytest.raises(ValueError, match="0 <= N <= M"):
        parse_seeds("-5-3")
    with pytest.raises(ValueError, match="more than 1000: give ranges"):
        parse_seeds(",".join(str(k) for k in range(300)))  # refused whole, not cut to the first 1000 characters
    assert parse_seeds("0-9,20") == [*range(10), 20]


def test_a_grid_larger_than_a_run_holds_is_refused():
    seeds = range(MAX_SEEDS)
    with pytest.raises(ValueError, match=f"more than {MAX_GRID_TASKS:,} rollouts"):
        grid_tasks(["fs", "bcm"], [0.05 * k for k in range(1, 11)], seeds)


def write(tmp_path, text, name="mine.yaml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_yaml_aliases_that_would_expand_to_gigabytes_are_refused_in_a_line(tmp_path):
    levels = ["a0: &a0 [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]"]
    levels += [f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 10) + "]" for i in range(1, 10)]
    anchors = "anchors:\n" + "".join(f"  {line}\n" for line in levels)
    path = write(tmp_path, anchors + "profile: mine\nconfig:\n  rollout:\n    penetrations: *a9\n")
    start = time.perf_counter()
    with pytest.raises(ConfigError, match="uses 91 YAML aliases: a profile may use at most") as err:
        load_profile(str(path))
    assert time.perf_counter() - start < 5.0 and len(str(err.value)) < 300


def test_a_huge_profile_is_refused_by_its_size(tmp_path):
    path = write(tmp_path, "profile: mine\nconfig:\n  unknown_key: 1\n" + "# padding\n" * 200_000)
    with pytest.raises(ConfigError, match="a profile may hold at most"):
        load_profile(str(path))


def test_an_error_quotes_at_most_a_few_hundred_characters_of_a_value(tmp_path):
    path = write(tmp_path, "profile: mine\nconfig:\n  base: paper\n  ring:\n    n_vehicles: [" + "1, " * 5000 + "1]\n")
    with pytest.raises(ConfigError) as err:
        load_profile(str(path))
    assert "ring.n_vehicles" in str(err.value) and len(str(err.value)) < MAX_QUOTED_CHARS + 200


@pytest.mark.parametrize("name", ["../../t/escape", "/abs/name", "a/b", "..", "", "x" * 65, 3])
def test_a_profile_name_is_a_plain_name(tmp_path, name):
    with pytest.raises(ConfigError, match="not a plain name"):
        check_profile_name(name)
    path = write(tmp_path, f"profile: {name!r}\nconfig:\n  base: smoke\n")
    with pytest.raises(ConfigError, match="not a plain name"):
        load_profile(str(path))


def test_a_profile_named_outside_the_artifacts_writes_nothing(tmp_path, monkeypatch):
    from carl_lib import notebooks

    monkeypatch.setattr(notebooks, "RUNS_DIR", tmp_path / "runs")
    monkeypatch.setenv("CARL_ARTIFACTS", str(tmp_path / "artifacts"))
    path = write(tmp_path, "profile: ../../t/escape\nconfig:\n  base: smoke\n")
    with pytest.raises(ConfigError, match="not a plain name"):
        notebooks.run_notebooks(str(path), ["01"], progress=False)
    assert not (tmp_path / "t").exists() and not (tmp_path / "runs").exists()


def test_a_profiles_policy_dir_is_honoured_or_refused(tmp_path, paper):
    from carl_lib.stages.training import with_trained_policies

    mine = tmp_path / "my_policies"
    mine.mkdir()
    with pytest.warns(UserWarning, match="holds no classifier.npz"):
        cfg, note = with_trained_policies(paper.replace(rl={"policy_dir": str(mine)}), "paper")
    assert cfg.rl.policy_dir == str(mine) == note["policies"] and not note["pretrained"]
    (mine / "classifier.npz").write_bytes((PRETRAINED_DIR / "classifier.npz").read_bytes())
    cfg, note = with_trained_policies(paper.replace(rl={"policy_dir": "carl_lib/pretrained"}), "paper")
    assert cfg.rl.policy_dir == str(PRETRAINED_DIR)  # relative: to the repository, wherever the run starts
    with pytest.raises(FileNotFoundError, match="rl.policy_dir .*nowhere is not a folder"):
        with_trained_policies(paper.replace(rl={"policy_dir": str(tmp_path / "nowhere")}), "paper")
