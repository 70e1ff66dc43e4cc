"""Experiment 3: mission sampling by type, per-type results, Combined's picks; the whole runner
on a tiny budget under --slow."""

from __future__ import annotations

import json
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from train import experiments as ex
from train import experiments_exp23 as ex23
from train import thesis_trees2 as t2
from train.evaluate import EvalResult
from train.mob_worlds import TypedWorlds, inverse_length_weights, rotation_types
from train.tree_env import Pool


class _State(NamedTuple):
    mission: jax.Array


def test_inverse_length_weights_equalise_expected_ticks():
    lengths = [600.0, 650.0, 65.0]
    w = np.asarray(inverse_length_weights(lengths))
    assert abs(w.sum() - 1) < 1e-12
    ticks = w * np.asarray(lengths)
    np.testing.assert_allclose(ticks, ticks[0])
    with pytest.raises(ValueError, match="must be positive"):
        inverse_length_weights([1.0, 0.0, 2.0])


def test_typed_worlds_refuse_bad_weights():
    with pytest.raises(ValueError, match="3 non-negative numbers summing to 1"):
        TypedWorlds("mob_rotation", type_weights=(0.5, 0.5))


def test_finished_worlds_get_pool_worlds_of_types_drawn_by_weight():
    weights = (0.1, 0.2, 0.7)
    worlds = TypedWorlds("mob_rotation", type_weights=weights)
    size, n = 30, 4000
    pool = Pool({"enemy_type": jnp.arange(size) % 3}, _State(jnp.arange(size)))
    obs = {"enemy_type": jnp.full((n,), -1)}
    state = _State(jnp.full((n,), -1))
    done = jnp.arange(n) % 2 == 0
    new_obs, new_state = jax.jit(worlds.reset_done)(jax.random.key(0), pool, obs, state, done)
    kind, mission = np.asarray(new_obs["enemy_type"]), np.asarray(new_state.mission)
    d = np.asarray(done)
    assert (kind[~d] == -1).all() and (mission[~d] == -1).all()  # unfinished worlds kept
    np.testing.assert_array_equal(mission[d] % 3, kind[d])  # obs and world agree
    freq = np.bincount(kind[d], minlength=3) / d.sum()
    np.testing.assert_allclose(freq, weights, atol=0.03)


def test_rotation_types_cycle():
    np.testing.assert_array_equal(rotation_types(7, 3), [0, 1, 2, 0, 1, 2, 0])


def _result(name, kind, tree, health_by_type, params=None):
    types = rotation_types(9, 3)
    health = np.asarray([health_by_type[t] for t in types], np.float64)
    ev = EvalResult(reward=health * 10, health=health, steps=np.arange(9) + 1,
                    terminated=np.ones(9, bool))
    return ex23.TreeResult(ex23.TreeConfiguration(name, kind, tree), ev, params=params,
                           types=types)


def test_per_type_rows_split_the_missions_by_enemy():
    r = _result("3 types", "dqn", "3 types", [5.0, 10.0, 0.0])
    per = r.per_type()
    assert per["zombie"]["health"]["mean"] == 10.0
    assert per["skeleton"]["steps"] == {"max": 7.0, "min": 1.0, "mean": 4.0}
    row = r.row()
    assert set(row["per_type"]) == set(t2.ENEMY_TYPES)
    md = ex23.per_type_markdown([r])
    assert md.count("| 3 types |") == 3 and "**creeper: evaluation missions**" in md


def test_combined_picks_the_best_fitting_policy_per_type():
    results = [
        _result("2 types", "dqn", "2 types", [9.0, 3.0, 1.0],
                {"Control creeper": "2c", "Control skeleton zombie": "2sz"}),
        _result("3 types", "dqn", "3 types", [4.0, 8.0, 2.0],
                {"Control creeper": "3c", "Control zombie": "3z", "Control skeleton": "3s"}),
        _result("Observation", "dqn", "observation", [20.0, 20.0, 20.0], {"Control": "o"}),
    ]
    assert ex23._best_policy(results, "skeleton") == ("2 types", "Control skeleton zombie",
                                                      "2sz")
    assert ex23._best_policy(results, "zombie") == ("3 types", "Control zombie", "3z")
    with pytest.raises(ex.ExperimentError, match="Combined needs at least one"):
        ex23._best_policy(results[2:], "zombie")


def test_claims_say_whether_combined_has_the_best_health():
    def row(n, h):
        return {"configuration": n, "reward": {"max": 1, "min": 1, "mean": 1.0},
                "health": {"max": h, "min": h, "mean": h}, "steps": {"max": 1, "min": 1,
                                                                     "mean": 1}}
    md = ex23.claims_markdown("exp3", [row("2 types", 12.0), row("Combined", 15.0)])
    assert "Combined's mean health 15.00 is at least every other configuration's" in md
    md = ex23.claims_markdown("exp3", [row("2 types", 16.0), row("Combined", 15.0)])
    assert "below 2 types's" in md


@pytest.mark.slow
def test_run_exp3_tiny_writes_valid_tables(tmp_path):
    rows = ex23.run_exp3(tmp_path, "tiny", progress=False, steps_factor=1)
    table = json.loads((tmp_path / "table.json").read_text())
    assert [r["configuration"] for r in table["rows"]] == [c.name for c in ex23.EXP3]
    w = table["type_weights"]
    assert w["creeper"] > w["skeleton"]  # creeper missions are shorter
    for r in rows:
        assert set(r["per_type"]) == set(t2.ENEMY_TYPES)
    assert "creeper: newly trained alone" in rows[-1]["note"]
    for f in ("per_type.md", "per_type.json", "box_by_type_health.png", "table.md"):
        assert (tmp_path / f).exists()
