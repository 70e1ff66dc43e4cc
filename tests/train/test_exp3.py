"""Experiment 3: mission sampling by type, per-type results, Combined's picks (Observation's
policy in a type node that observes the type); the whole runner on a tiny budget under --slow."""

from __future__ import annotations

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _fight_obs import batch_obs, fake_fight_world
from flax import struct

from jaxbt.learning import observation_space
from train.envs.typed import TypedWorlds, inverse_length_weights, rotation_types
from train.envs.worlds import Pool
from train.nodes import policies as pol
from train.nodes.evaluate import EvalResult
from train.nodes.learners import NodeLearner
from train.nodes.policies import learning_nodes
from train.nodes.trainer import TreeConfig, TreeLearningSetup, make_tree_trainer
from train.thesis import exp1 as ex
from train.thesis import exp2, exp3
from train.thesis.budgets import ExperimentError, budget_of
from train.thesis.leaves import ENEMY_TYPES, ThesisTreeError
from train.thesis.rewards import fight_reward
from train.thesis.rows import TreeConfiguration, TreeResult

WORLD = fake_fight_world()
DQN = ex.dqn_algorithm(budget_of("tiny")).replace(widths=(16,), learning_starts=16,
                                                     batch_size=32)
CONFIG = TreeConfig(num_worlds=8, rollout_steps=4, total_steps=8 * 4 * 4, updates_per_call=4,
                    pool_size=8)


@struct.dataclass
class _State:
    mission: jax.Array
    key: jax.Array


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
    pool = Pool({"enemy_type": jnp.arange(size) % 3},
                _State(jnp.arange(size), jax.random.split(jax.random.key(1), size)))
    obs = {"enemy_type": jnp.full((n,), -1)}
    state = _State(jnp.full((n,), -1), jax.random.split(jax.random.key(2), n))
    done = jnp.arange(n) % 2 == 0
    new_obs, new_state = jax.jit(worlds.reset_done)(jax.random.key(0), pool, obs, state, done)
    kind, mission = np.asarray(new_obs["enemy_type"]), np.asarray(new_state.mission)
    d = np.asarray(done)
    assert (kind[~d] == -1).all() and (mission[~d] == -1).all()  # unfinished worlds kept
    np.testing.assert_array_equal(mission[d] % 3, kind[d])  # obs and world agree
    keys = np.asarray(jax.random.key_data(new_state.key))
    np.testing.assert_array_equal(keys[~d], np.asarray(jax.random.key_data(state.key))[~d])
    assert len({tuple(k) for k in keys[d]}) == d.sum()  # each drawn world its own key
    freq = np.bincount(kind[d], minlength=3) / d.sum()
    np.testing.assert_allclose(freq, weights, atol=0.03)


def test_rotation_types_cycle():
    np.testing.assert_array_equal(rotation_types(7, 3), [0, 1, 2, 0, 1, 2, 0])


def _result(name, kind, tree, health_by_type, params=None):
    types = rotation_types(9, 3)
    health = np.asarray([health_by_type[t] for t in types], np.float64)
    ev = EvalResult(reward=health * 10, health=health, steps=np.arange(9) + 1,
                    terminated=np.ones(9, bool))
    return TreeResult(TreeConfiguration(name, kind, tree), ev, params=params,
                           types=types)


def test_per_type_rows_split_the_missions_by_enemy():
    r = _result("3 types", "dqn", "3 types", [5.0, 10.0, 0.0])
    per = r.per_type()
    assert per["zombie"]["health"]["mean"] == 10.0
    assert per["skeleton"]["steps"] == {"max": 7.0, "min": 1.0, "mean": 4.0}
    row = r.row()
    assert set(row["per_type"]) == set(ENEMY_TYPES)
    md = exp3.per_type_markdown([r])
    assert md.count("| 3 types |") == 3 and "**creeper: evaluation missions**" in md


def _results():
    return [
        _result("2 types", "dqn", "2 types", [9.0, 3.0, 1.0],
                {"Control creeper": "2c", "Control skeleton zombie": "2sz"}),
        _result("3 types", "dqn", "3 types", [4.0, 8.0, 2.0],
                {"Control creeper": "3c", "Control zombie": "3z", "Control skeleton": "3s"}),
        _result("No type info", "dqn", "control turn", [9.0, 1.0, 0.5], {"Control": "n"}),
        _result("Observation", "dqn", "observation", [6.0, 12.0, 1.5], {"Control": "o"}),
        _result("Manual", "manual", "manual", [50.0, 50.0, 50.0]),
    ]


def test_combined_picks_per_type_among_all_trained_configurations():
    results = _results()
    sk = exp3.best_policy(results, "skeleton")
    # 2 types and No type info tie on health 9; 2 types' reward (90) ties too: the first wins
    assert (sk.configuration, sk.node, sk.params, sk.observes_type) == (
        "2 types", "Control skeleton zombie", "2sz", False)
    zo = exp3.best_policy(results, "zombie")
    assert (zo.configuration, zo.node, zo.params, zo.observes_type) == (
        "Observation", "Control", "o", True)
    assert zo.health == 12.0 and zo.reward == 120.0
    cr = exp3.best_policy(results, "creeper")
    assert (cr.configuration, cr.params) == ("3 types", "3c")
    # Manual is never a candidate (no policy); the candidates are the 4 trained rows
    assert [c.configuration for c in exp3.type_candidates(results, "zombie")] == [
        "2 types", "3 types", "No type info", "Observation"]
    with pytest.raises(ExperimentError, match="Combined needs at least one trained"):
        exp3.best_policy(results[4:], "zombie")


def test_newly_trained_creeper_policy_is_kept_only_when_its_selection_is_better():
    others = exp3.type_candidates(_results(), "creeper")  # best: 3 types, health 2.0
    worse = exp3.PolicyPick("Combined (new)", "Control creeper", "new", False, 1.9, 1e6)
    assert exp3.pick_policy([worse, *others], "creeper").params == "3c"
    better = exp3.PolicyPick("Combined (new)", "Control creeper", "new", False, 2.5, -1e6)
    assert exp3.pick_policy([better, *others], "creeper") is better
    same = exp3.PolicyPick("Combined (new)", "Control creeper", "new", False, 2.0, 20.0)
    assert exp3.pick_policy([same, *others], "creeper") is same  # a full tie keeps the first


def _obs_spaces(tree):
    return {n.name: observation_space(n) for n in learning_nodes(tree)}


def test_type_tree_observe_type_gives_those_nodes_observations_spaces():
    plain = observation_space(exp2.control_node(turn=True))
    typed = observation_space(exp2.control_node(turn=True, observe_type=True))
    assert plain != typed
    spaces3 = _obs_spaces(exp3.type_tree(3, observe_type=frozenset({"zombie", "creeper"})))
    assert spaces3 == {"Control creeper": typed, "Control zombie": typed,
                       "Control skeleton": plain}
    spaces2 = _obs_spaces(exp3.type_tree(2, observe_type={"zombie"}))
    assert spaces2 == {"Control creeper": plain, "Control skeleton zombie": typed}
    assert all(s == plain for s in _obs_spaces(exp3.type_tree(3)).values())
    with pytest.raises(ThesisTreeError, match=r"unknown enemy types \['spider'\]"):
        exp3.type_tree(3, observe_type={"spider", "zombie"})


def test_combined_tree_observes_the_type_where_its_pick_does():
    results = _results()
    picks = {e: exp3.best_policy(results, e) for e in ("skeleton", "zombie", "creeper")}
    spaces3 = _obs_spaces(exp3.combined_tree(picks))
    typed = observation_space(exp2.control_node(turn=True, observe_type=True))
    assert [n for n, s in spaces3.items() if s == typed] == ["Control zombie"]


def _setup(tree, names):
    return TreeLearningSetup(tree, WORLD, {n: NodeLearner(DQN, fight_reward) for n in names},
                             CONFIG, mission_reward=fight_reward)


def test_observation_policy_imports_into_a_type_node_that_observes_the_type(tmp_path):
    source = make_tree_trainer(_setup(exp2.control_tree(turn=True, observe_type=True),
                                      [exp2.CONTROL_NODE]))
    params = source.init_params(jax.random.key(3))[exp2.CONTROL_NODE]
    path = pol.export_policy(tmp_path / "observation.jbt", source, exp2.CONTROL_NODE, params,
                             configuration="Observation")
    target = make_tree_trainer(_setup(exp3.type_tree(3, observe_type={"zombie"}),
                                      exp3.type_node_names(3)))
    loaded = pol.import_policy(path, target, "Control zombie")
    for a, b in zip(jax.tree.leaves(loaded), jax.tree.leaves(params), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    with pytest.raises(pol.PolicyError,
                       match=r"does not fit node 'Control skeleton': observation space "
                             r"Box\(shape=\(15,\)\) in the file, node 'Control skeleton' has "
                             r"Box\(shape=\(12,\)\)"):
        pol.import_policy(path, target, "Control skeleton")
    # on zombie missions the imported node chooses exactly what Observation's node chooses
    n = 256
    obs = batch_obs(jax.random.key(1), n)
    keys = jax.random.split(jax.random.key(2), n)

    def chosen(trainer, p, node):
        tick = jax.vmap(trainer.tree.tick, in_axes=(None, 0, 0, 0))
        state = jax.vmap(lambda _: trainer.tree.init())(jnp.arange(n))
        out = tick(trainer.greedy_params(p), state, obs, keys)
        return (np.asarray(out.trace.learning[node].ticked),
                np.asarray(out.trace.learning[node].action))

    full = target.init_params(jax.random.key(4))
    full["Control zombie"] = loaded
    t_z, a_z = chosen(target, full, "Control zombie")
    t_o, a_o = chosen(source, {exp2.CONTROL_NODE: params}, exp2.CONTROL_NODE)
    zombie = np.asarray(obs["enemy_type"]) == ENEMY_TYPES.index("zombie")
    np.testing.assert_array_equal(t_z, t_o & zombie)
    assert t_z.any()
    np.testing.assert_array_equal(a_z[t_z], a_o[t_z])


def test_claims_say_whether_combined_has_the_best_health():
    def row(n, h):
        return {"configuration": n, "reward": {"max": 1, "min": 1, "mean": 1.0},
                "health": {"max": h, "min": h, "mean": h}, "steps": {"max": 1, "min": 1,
                                                                     "mean": 1}}
    md = exp3.claims_markdown([row("2 types", 12.0), row("Combined", 15.0)])
    assert "Combined's mean health 15.00 is at least every other configuration's" in md
    md = exp3.claims_markdown([row("2 types", 16.0), row("Combined", 15.0)])
    assert "below 2 types's" in md


@pytest.mark.slow
def test_run_exp3_tiny_writes_valid_tables(tmp_path):
    rows = exp3.run_exp3(tmp_path, "tiny", progress=False, steps_factor=1)
    table = json.loads((tmp_path / "table.json").read_text())
    assert [r["configuration"] for r in table["rows"]] == [c.name for c in exp3.EXP3]
    w = table["type_weights"]
    assert w["creeper"] > w["skeleton"]  # creeper missions are shorter
    for r in rows:
        assert set(r["per_type"]) == set(ENEMY_TYPES)
    note = rows[-1]["note"]  # the new creeper policy is kept or beaten; either way it is named
    assert "creeper: " in note and "selection health" in note
    assert "newly trained alone" in note or "over the newly trained creeper policy" in note
    for f in ("per_type.md", "per_type.json", "box_by_type_health.png", "table.md"):
        assert (tmp_path / f).exists()

    # cut before Combined: drop its row; --resume restores the four trained rows' policies from
    # the checkpoints and assembles the same Combined row
    for name in ("table.json", "episodes.json", "curves.json"):
        data = json.loads((tmp_path / name).read_text())
        if name == "table.json":
            data["rows"] = data["rows"][:-1]
        else:
            data.pop("Combined")
        (tmp_path / name).write_text(json.dumps(data))
    again = exp3.run_exp3(tmp_path, "tiny", progress=False, steps_factor=1, resume=True)
    for key in ("configuration", "reward", "health", "steps", "per_type", "note"):
        assert again[-1][key] == rows[-1][key]
    assert [r["configuration"] for r in again] == [c.name for c in exp3.EXP3]
