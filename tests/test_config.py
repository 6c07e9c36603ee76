import pytest

from carl_lib.config import ConfigError, from_dict, load_profile, profile_parameters


def test_paper_profile_holds_the_papers_numbers(paper):
    assert paper.ring.length_m == 260.0 and paper.ring.n_vehicles == 22 and paper.ring.step_s == 0.1
    assert (paper.idm.a, paper.idm.b, paper.idm.T, paper.idm.delta, paper.idm.s0, paper.idm.v0) == (1, 1.5, 1, 4, 2, 30)
    assert paper.rv.accel_bound_mps2 == 3.0
    assert (paper.lacc.k1, paper.lacc.k2, paper.lacc.h_s, paper.lacc.tau_s) == (0.3, 0.4, 1.0, 0.1)
    assert paper.rollout.penetrations == (0.05, 0.2, 0.4, 0.6)


def test_smoke_inherits_everything_it_does_not_change(paper):
    smoke = load_profile("smoke")
    assert smoke.rollout.total_steps < paper.rollout.total_steps
    assert smoke.idm == paper.idm and smoke.follower_stopper == paper.follower_stopper


def test_original_profile_changes_model_choices_not_run_lengths(paper):
    original = load_profile("original")
    assert original.rv.accel_bound_mps2 == 1.0 and (original.lacc.k1, original.lacc.k2, original.lacc.h_s) == (
        0.4,
        0.7,
        1.4,
    )
    assert original.rl.safety_forming_needs_nonneg_accel and original.rl.efficiency_speed == "mean"
    assert original.perturbation.frequency_scope == "shared_total" and original.perturbation.end_step == 11000
    for section in ("idm", "rollout", "fig4"):
        assert getattr(original, section) == getattr(paper, section)
    assert original.ring.length_m == paper.ring.length_m and original.ring.warmup_steps == paper.ring.warmup_steps
    # facts §1 as FLOW's own runs show it: an even start, SUMO's IDM capping every command and driving RL RVs in
    # warm-up, Wu's RVs with SUMO's default minGap; the leaders' hold at test (facts §2.7, §2.8)
    assert original.ring.bunching_m == 0.0
    assert (original.failsafe.model, original.failsafe.wu_rv_min_gap_m, original.rv.warmup_driver) == (
        "sumo_idm",
        2.5,
        "sumo_idm",
    )
    assert (original.rl.free_flow_hold_factor, original.rl.platoon_hold_factor) == (0.8, 0.7)
    assert (original.rv.wu_placement, paper.rv.wu_placement) == ("dispersed", "platoon")
    assert (paper.failsafe.model, paper.rv.warmup_driver, paper.rl.free_flow_hold_factor) == ("krauss", "idm", 0.0)
    assert original.rl.n_steps == paper.rl.n_steps
    # at least the budgets of the authors' evaluated checkpoints (facts §8)
    assert (original.rl.timesteps_leader, original.rl.timesteps_follower, original.rl.timesteps_wu) == (
        7_560_000,
        9_000_000,
        10_440_000,
    )
    assert original.wu_ppo.own_values and not paper.wu_ppo.own_values


def test_original_head_is_the_original_at_its_last_commit():
    original, head = load_profile("original"), load_profile("original_head")
    assert head.perturbation.frequency_multiplier == 5 and original.perturbation.frequency_multiplier == 1
    assert (head.authors.zone_m, original.authors.zone_m) == (55.0, 50.0)
    assert (head.rl.free_flow_hold_factor, original.rl.free_flow_hold_factor) == (0.6, 0.8)
    assert head.perturbation.bc_model_path == "carl_lib/pretrained/authors/bc_model.npz"
    same = {"ring", "idm", "rv", "failsafe", "lacc", "follower_stopper", "congestion", "metrics"}
    assert all(getattr(head, s) == getattr(original, s) for s in same)
    # every profile's rollouts run on the twin, with SUMO's standing check (the same rollouts as SUMO's)
    assert {head.rollout.backend, original.rollout.backend, load_profile("paper").rollout.backend} == {"twin"}
    assert head.rollout.sumo_check_seeds == original.rollout.sumo_check_seeds == 1
    assert head.rollout == original.rollout


def test_papermill_parameters_are_the_file():
    params = profile_parameters("smoke")
    assert params["profile"] == "smoke" and params["config"]["base"] == "paper"


def test_unknown_key_names_the_valid_ones():
    with pytest.raises(ConfigError, match=r"unknown key\(s\) \['lenght_m'\] in config.ring; valid keys: .*length_m"):
        from_dict({"ring": {"lenght_m": 100}})


def test_unknown_section_and_wrong_types_are_refused():
    with pytest.raises(ConfigError, match="unknown key"):
        from_dict({"rings": {}})
    with pytest.raises(ConfigError, match="must be a number"):
        from_dict({"ring": {"length_m": "long"}})
    with pytest.raises(ConfigError, match="whole number"):
        from_dict({"ring": {"n_vehicles": 21.5}})


def test_missing_profile_lists_the_profiles():
    with pytest.raises(ConfigError, match=r"no profile 'papr'.*'paper'"):
        load_profile("papr")


def test_replace_round_trips(paper):
    changed = paper.replace(ring={"length_m": 300.0})
    assert changed.ring.length_m == 300.0 and changed.ring.n_vehicles == 22
    assert from_dict(paper.to_dict()) == paper


def _profile(tmp_path, name, text):
    path = tmp_path / f"{name}.yaml"
    path.write_text(text)
    return str(path)


def test_a_base_cycle_is_named(tmp_path, monkeypatch):
    import carl_lib.config.loader as loader

    monkeypatch.setattr(loader, "PARAMS_DIR", tmp_path)
    _profile(tmp_path, "a", "profile: a\nconfig:\n  base: b\n")
    _profile(tmp_path, "b", "profile: b\nconfig:\n  base: a\n")
    with pytest.raises(ConfigError, match="cycle: a -> b -> a"):
        load_profile("a")


@pytest.mark.parametrize(
    "text, message",
    [
        ("profile: x\nconfig: null\n", "a 'config:' mapping"),
        ("profile: x\nconfig:\n  base: 5\n", "base must name a profile"),
        ("profile: x\nconfig:\n  ring: [1, 2\n", r"line \d+, column \d+: malformed YAML"),
        (
            "profile: x\nconfig:\n  base: paper\n  rollout:\n    penetrations: [0.2, fast]\n",
            r"rollout.penetrations\[1\] must be a number, got 'fast'",
        ),
        ("profile: x\nconfig:\n  base: paper\n  rollout:\n    methods: [fs, 3]\n", r"methods\[1\] must be a string"),
        ("profile: x\nconfig:\n  base: paper\n  histogram:\n    window_steps: [1, 2, 3]\n", "must hold 2 items"),
    ],
)
def test_malformed_profiles_give_one_line_errors(tmp_path, text, message):
    with pytest.raises(ConfigError, match=message) as err:
        load_profile(_profile(tmp_path, "x", text))
    assert "\n" not in str(err.value)


def test_a_notebook_refuses_a_config_that_is_not_its_profiles():
    from carl_lib.config import resolve

    smoke = profile_parameters("smoke")["config"]
    assert resolve("smoke", smoke).rollout.n_seeds == load_profile("smoke").rollout.n_seeds
    with pytest.raises(ConfigError, match="profile parameter is 'paper' but its config is not"):
        resolve("paper", smoke)


def test_a_profile_may_be_a_path(tmp_path):
    from carl_lib.config import profile_name

    path = _profile(tmp_path, "mine", "profile: mine\nconfig:\n  base: smoke\n  rollout:\n    n_seeds: 1\n")
    assert load_profile(path).rollout.n_seeds == 1 and profile_name(path) == "mine"


@pytest.mark.parametrize(
    "change, message",
    [
        ({"rl": {"ring_length_range_m": [1, 2, 3]}}, r"ring_length_range_m must be empty or \[lo, hi\]"),
        ({"perturbation": {"rl_intensity_range_mps2": [-1, -3]}}, "lo <= hi"),
        ({"perturbation": {"frequency_range": []}}, "must not be empty"),
        ({"rl": {"policy_dir": 5}}, "policy_dir must be a string"),
    ],
)
def test_ranges_and_strings_are_checked(change, message):
    with pytest.raises(ConfigError, match=message):
        from_dict({"base": "paper", **change})


def test_every_config_field_says_what_it_is():
    """Each field of every profile section carries a docstring (the string right after it), so that a profile key
    is explained where it is defined."""
    import ast
    import inspect

    from carl_lib.config import loader, sections

    classes = [
        n for m in (sections, loader) for n in ast.parse(inspect.getsource(m)).body if isinstance(n, ast.ClassDef)
    ]
    assert len(classes) > 20  # the sections and the whole profile
    undocumented = []
    for cls in classes:
        for field_node, after in zip(cls.body, [*cls.body[1:], None]):
            if isinstance(field_node, ast.AnnAssign) and isinstance(field_node.target, ast.Name):
                documented = isinstance(after, ast.Expr) and isinstance(getattr(after, "value", None), ast.Constant)
                if not (documented and isinstance(after.value.value, str)):
                    undocumented.append(f"{cls.name}.{field_node.target.id}")
    assert not undocumented, f"{len(undocumented)} fields without a docstring: {', '.join(undocumented)}"


def test_every_consumer_declares_every_section_read_or_not_and_names_only_real_keys():
    from carl_lib.config import ROLLOUT_READS, TRAINING_READS, Reads
    from carl_lib.config.reads import ALL, AllBut

    assert ROLLOUT_READS.undeclared() == [] and TRAINING_READS.undeclared() == []
    forgetful = Reads("a consumer", {**ROLLOUT_READS.sections, "ring": AllBut(("lenght_m",))}, ("engine",))
    found = forgetful.undeclared()
    assert "a consumer: no key ring.lenght_m" in found
    assert "a consumer: section 'fig4' must be read or not read, once" in found
    twice = Reads("twice", {**ROLLOUT_READS.sections, "engine": ALL}, ROLLOUT_READS.not_read)
    assert twice.undeclared() == ["twice: section 'engine' must be read or not read, once"]


def test_a_rollouts_identity_follows_its_declaration():
    from carl_lib.evaluation.rollout import rollout_identity

    cfg = load_profile("smoke")
    base = rollout_identity(cfg, "fs", 0.2, 0)
    assert rollout_identity(cfg.replace(rollout={"workers": 1, "sumo_check_seeds": 3}), "fs", 0.2, 0) == base
    assert rollout_identity(cfg.replace(sweep={"n_seeds": 1}), "fs", 0.2, 0) == base  # a section not read
    assert rollout_identity(cfg.replace(rl={"learning_rate": 0.1}), "fs", 0.2, 0) == base  # training's, not a rollout's
    assert rollout_identity(cfg.replace(rl={"free_flow_hold_factor": 0.5}), "fs", 0.2, 0) != base
    assert rollout_identity(cfg.replace(lacc={"k1": 0.9}), "fs", 0.2, 0) != base  # whole sections are read
