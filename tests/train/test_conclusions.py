"""The conclusion checker (train.thesis.conclusions) against hand-made tables."""

from __future__ import annotations

import pytest

from train.thesis import conclusions as cc


def _row(name, reward, health=(10, 9, 11), kind="dqn", steps=1000):
    def iv(t):
        return {"mean": t[0], "low": t[1], "high": t[2], "seeds": 5, "missions": 50}

    return {"configuration": name, "kind": kind,
            "training_steps": 0 if kind in ("manual", "random") else steps,
            "interval": {"reward": iv(reward), "health": iv(health)}}


def _by_claim(result):
    return {c["claim"]: c["verdict"] for c in result}


def test_above_below_and_overlap():
    table = {r["configuration"]: r for r in (_row("A", (10, 8, 12)), _row("B", (5, 4, 7)),
                                             _row("C", (11, 7, 13)))}
    assert cc.Above("A", "B").judge(table)[0] == cc.HOLDS
    assert cc.Above("B", "A").judge(table)[0] == cc.FAILS
    assert cc.Above("A", "C").judge(table)[0] == cc.INCONCLUSIVE
    assert cc.Above("B", "A", lower=True).judge(table)[0] == cc.HOLDS
    assert cc.Above("A", "B", lower=True).judge(table)[0] == cc.FAILS
    # touching intervals overlap
    table["D"] = _row("D", (14, 12, 15))
    assert cc.Above("D", "A").judge(table)[0] == cc.INCONCLUSIVE


def test_combinations():
    table = {r["configuration"]: r for r in (_row("A", (10, 8, 12)), _row("B", (5, 4, 7)),
                                             _row("C", (11, 7, 13)))}
    up, down, unsure = cc.Above("A", "B"), cc.Above("B", "A"), cc.Above("A", "C")
    assert cc.every(up, up).judge(table)[0] == cc.HOLDS
    assert cc.every(up, unsure).judge(table)[0] == cc.INCONCLUSIVE
    assert cc.every(up, unsure, down).judge(table)[0] == cc.FAILS
    assert cc.some(down, up).judge(table)[0] == cc.HOLDS
    assert cc.some(down, down).judge(table)[0] == cc.FAILS
    assert cc.some(down, unsure).judge(table)[0] == cc.INCONCLUSIVE
    assert cc.most(up, up, down).judge(table)[0] == cc.HOLDS  # 2 of 3
    assert cc.most(up, down, down).judge(table)[0] == cc.FAILS  # at most 1 of 3 can
    assert cc.most(up, unsure, down).judge(table)[0] == cc.INCONCLUSIVE  # 1 or 2 of 3
    assert cc.most(up, down).judge(table)[0] == cc.FAILS  # half is not most


def test_exp2_claims_on_a_hand_made_table():
    rows = [_row("DQN", (1200, 1100, 1300)), _row("DQN+turn", (900, 700, 1100)),
            _row("DQN+reuse", (1000, 950, 1050), kind="reuse", steps=0),
            _row("DQN+reuse+turn", (800, 600, 990), kind="reuse", steps=0),
            _row("Manual", (1036, 1000, 1070), kind="manual"),
            _row("Random", (-344, -400, -300), kind="random")]
    got = _by_claim(cc.judge("exp2", rows))
    assert got[next(k for k in got if k.startswith("All configurations"))] == cc.HOLDS
    assert got[next(k for k in got if k.startswith("The learned control-flow"))] == \
        cc.INCONCLUSIVE  # DQN above, DQN+turn overlaps
    assert got[next(k for k in got if k.startswith("The reused Experiment 1"))] == cc.HOLDS
    assert got[next(k for k in got if k.startswith("The reused policy also"))] == cc.FAILS
    assert got[next(k for k in got if k.startswith("The newly trained"))] == cc.INCONCLUSIVE
    evidence = cc.judge("exp2", rows)[0]["evidence"]
    assert "DQN reward 1200.00 [1100.00, 1300.00] (5 seeds) above Random" in evidence


def test_exp3_health_claims_and_missing_rows_left_out():
    rows = [_row("2 types", (1300, 1250, 1350), (14, 13, 15)),
            _row("3 types", (1500, 1400, 1600), (10, 9, 11)),
            _row("No type info", (700, 600, 800), (5, 4, 6)),
            _row("Observation", (1500, 1450, 1550), (12, 11, 12.5))]
    got = _by_claim(cc.judge("exp3", rows))
    assert not any("Combined" in k for k in got)  # no Combined row: its claims are left out
    assert got[next(k for k in got if "without type" in k)] == cc.HOLDS
    assert got[next(k for k in got if "observing the type" in k)] == cc.FAILS  # 2 types below
    assert got[next(k for k in got if "best overall" in k)] == cc.HOLDS
    assert got[next(k for k in got if "dies most often" in k)] == cc.HOLDS
    rows.append(_row("Combined", (1100, 1000, 1200), (17, 16, 18), kind="combined"))
    got = _by_claim(cc.judge("exp3", rows))
    assert got["Combined gives the best results with respect to health"] == cc.HOLDS
    assert got[next(k for k in got if k.startswith("Combined loses"))] == cc.HOLDS


def test_exp1_learned_rows_and_markdown():
    rows = [_row("DQN", (1500, 1400, 1600)), _row("DQN 5 obs", (1700, 1650, 1750)),
            _row("PPO", (-100, -300, 0), kind="ppo"), _row("Manual", (1650, 1600, 1700),
                                                           kind="manual"),
            _row("Random", (-700, -800, -600), kind="random")]
    result = cc.judge("exp1", rows)
    got = _by_claim(result)
    assert got[next(k for k in got if k.startswith("Most configurations"))] == cc.HOLDS
    assert got["DQN 5 obs surpasses the manually designed agent"] == cc.INCONCLUSIVE
    assert got[next(k for k in got if "DQN 5 obs above DQN" in k)] == cc.HOLDS
    assert not any("PPO 5 obs above PPO" in k for k in got)  # PPO 5 obs was not run
    text = cc.conclusions_markdown(result)
    assert text.count("\n| ") == len(result) + 1 and "**holds**" in text
    assert cc.judge("appendix_a", rows) == []


def test_a_row_without_interval_is_named():
    rows = [_row("DQN 5 obs", (1, 0, 2)), {"configuration": "Manual", "kind": "manual"}]
    with pytest.raises(cc.ConclusionError, match="'Manual' has no interval"):
        cc.judge("exp1", rows)
