"""Attribution: each paper-vs-code switch moves only the rows it can, by what it changes."""

import pytest

from carl_lib.config import load_profile
from carl_lib.reporting.attribution import ranking
from carl_lib.stages.attribution import SWITCHES, attribute, switched

pytestmark = pytest.mark.sumo

SHORT = {
    "ring": {"warmup_steps": 300},
    "perturbation": {"start_step": 400, "end_step": 600},
    "rollout": {"total_steps": 700, "window_start_step": 400, "window_end_step": 600, "trajectory": "none"},
}


def test_a_switch_takes_the_other_profiles_values():
    original, paper = load_profile("original"), load_profile("paper")
    cfg = switched(original, paper, SWITCHES["LACC gains and lag"])
    assert (cfg.lacc.k1, cfg.lacc.command_delay_steps) == (paper.lacc.k1, paper.lacc.command_delay_steps)
    assert cfg.rv == original.rv and cfg.perturbation == original.perturbation


def test_attribution_reruns_only_the_rows_a_switch_can_move(tmp_path):
    original, paper = (load_profile(p).replace(**SHORT) for p in ("original", "paper"))
    chosen = {k: SWITCHES[k] for k in ("LACC gains and lag", "IDM* safety vehicles", "DRAC factor")}
    records = attribute(original, paper, ["idm", "lacc"], [0.2], [0], tmp_path, workers=1, switches=chosen)
    moved = {(r["switch"], r["method"]) for r in records}
    assert moved == {("LACC gains and lag", "lacc"), ("IDM* safety vehicles", "idm")}  # DRAC factor: both use 1
    idm = {r["metric"]: r for r in records if r["switch"] == "IDM* safety vehicles"}
    assert idm["fuel_economy_mpg"]["shift"] == 0.0  # which vehicles count for safety leaves fuel alone
    assert idm["ttc_s"]["switched"] <= idm["ttc_s"]["base"]  # the worst case over all vehicles, not vehicle 0
    assert list(ranking(records).index)[0] in chosen


def test_the_ranking_change_is_bounded_and_hand_computed():
    from carl_lib.reporting.attribution import change

    assert list(change([2.0, 0.0, 0.001, -1.0], [3.0, 0.0, 1.0, 1.0])) == pytest.approx(
        [0.4, 0.0, 1.996, 2.0], abs=1e-3
    )
    records = [  # a near-zero base cannot carry a switch to the top
        {
            "switch": "tiny base",
            "method": "m",
            "penetration": 0.2,
            "metric": "drac_mps2",
            "base": 1e-6,
            "switched": 1.0,
        },
        {"switch": "tiny base", "method": "m", "penetration": 0.2, "metric": "ttc_s", "base": 1.0, "switched": 1.0},
        {"switch": "real move", "method": "m", "penetration": 0.2, "metric": "drac_mps2", "base": 1.0, "switched": 4.0},
        {"switch": "real move", "method": "m", "penetration": 0.2, "metric": "ttc_s", "base": 1.0, "switched": 0.25},
    ]
    table = ranking(records)
    assert list(table.index) == ["real move", "tiny base"]
    assert table.loc["real move", "mean"] == pytest.approx((1.2 + 1.2) / 2)


def test_the_ranking_says_its_direction_penetrations_and_seeds(tmp_path):
    from carl_lib.reporting.attribution import RANKING_NOTE, caption, export

    title = caption("original", "paper", [0.2], 2)
    assert title == (
        "From the original profile, each switch set to the paper profile's value alone; 20 % penetration, "
        "2 seeds a cell"
    )
    records = [{"switch": "DRAC factor", "method": "fs", "penetration": 0.2, "metric": "drac_mps2", "base": 1.0}]
    records[0] |= {"switched": 0.5, "shift": -0.5}
    export(records, [tmp_path], "attribution", title)
    assert (tmp_path / "attribution_ranking.md").read_text().startswith(title + ".\n\n" + RANKING_NOTE + "| switch |")


def test_the_key_names_each_switched_setting_with_both_values(tmp_path):
    from carl_lib.reporting.attribution import export, switch_key
    from carl_lib.stages.attribution import SWITCHES

    paper, original = load_profile("paper"), load_profile("original")
    key = switch_key(original, paper, SWITCHES)
    window = key[key.switch == "perturbation window"].iloc[0]
    assert window.setting == "perturbation.end_step"
    assert (window["from"], window["to"]) == (original.perturbation.end_step, paper.perturbation.end_step)
    assert window["from"] != window["to"]
    assert "DRAC factor" not in set(key.switch)  # the two profiles agree on it: not in the key
    assert switch_key(paper, paper, SWITCHES).empty  # a profile against itself: nothing to switch
    records = [{"switch": "perturbation window", "method": "fs", "penetration": 0.2, "metric": "drac_mps2"}]
    records[0] |= {"base": 1.0, "switched": 0.5, "shift": -0.5}
    export(records, [tmp_path], "attribution", "a title", key)
    text = (tmp_path / "attribution_ranking.md").read_text()
    assert f"| perturbation window | perturbation.end_step | {window['from']} | {window['to']} |" in text
