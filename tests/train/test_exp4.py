"""Experiment 4: the house trees' figures on hand-made observations, Table 7's rewards, and the
learned tree's two nodes trained in one rollout."""

from __future__ import annotations

import json
from types import SimpleNamespace

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sims import constants
from sims.constants import Block, Item, Recipe
from train.nodes.rewards import NodeTrace
from train.nodes.trainer import make_tree_trainer
from train.thesis import exp4
from train.thesis.budgets import ExperimentError
from train.thesis.house_leaves import (
    AIMING,
    FORGET_LOG,
    GOAL,
    HANDOVER,
    LOG,
    STRAY,
    at_stand,
    manual_move,
)
from train.thesis.house_worlds import StagedHouseWorlds, training_worlds
from train.thesis.rewards import (
    movement_reward,
    shaped_targeting_reward,
    targeting_reward,
)


@pytest.fixture(scope="module")
def env():
    return exp4.worlds("walls")


@pytest.fixture(scope="module")
def stepped(env):
    """The walls worlds' reset and step, each compiled once for the tests that play them."""
    return jax.jit(env.reset), jax.jit(env.step)


@pytest.fixture(scope="module")
def manual(env):
    tree = exp4.compile_house(exp4.manual_tree(), env)
    return tree, jax.jit(lambda state, obs: tree.tick({}, state, obs, jax.random.key(0)))


def _obs(env, **fields):
    obs = dict(env.example_obs())
    obs.update(target_exists=jnp.asarray(True), target_cell=jnp.asarray([10, 4, 10]),
               target_block=jnp.asarray(int(Block.PLANKS)), blocks_left=jnp.asarray(31),
               face_distance=jnp.asarray(100.0), target_xz_distance=jnp.asarray(10.0),
               nearest_log_cell=jnp.asarray([3, 4, 3]), nearest_log_found=jnp.asarray(True),
               nearest_log_distance=jnp.asarray(9.0), agent_position=jnp.asarray([12.5, 4., 5.]))
    for k, v in fields.items():
        obs[k] = jnp.asarray(v, obs[k].dtype).reshape(obs[k].shape)
    return obs


def _inventory(**items):
    inv = np.zeros(constants.N_ITEMS, np.int32)
    for name, n in items.items():
        inv[Item[name.upper()]] = n
    return inv


def _entry(tree, state, name):
    del tree
    return state.blackboard[name], state.known[name]


def test_finds_remembers_and_forgets_a_log(env, manual):
    tree, tick = manual
    out = tick(tree.init(), _obs(env))  # no logs held, a log seen 9 blocks away
    value, known = _entry(tree, out.state, LOG)
    assert bool(known) and value.tolist() == [3, 4, 3]
    state = out.state
    obs = _obs(env, nearest_log_found=False)
    for _ in range(FORGET_LOG):
        out = tick(state, obs)  # the known log: move toward it
        state = out.state
    assert not bool(_entry(tree, state, LOG)[1])  # forgotten FORGET_LOG ticks after Find


def test_gathers_a_log_it_sees(env, manual):
    tree, tick = manual
    near = tick(tree.init(), _obs(env, nearest_log_in_reach=True, nearest_log_distance=2.0,
                                  nearest_log_yaw=10.0, nearest_log_pitch=-5.0))
    assert int(near.command["attack"]) == 1 and int(near.command["forward"]) == 0
    assert float(near.command["turn"]) == pytest.approx(10.0)
    pos = np.zeros((constants.N_ITEMS, 3), np.float32)
    pos[Item.LOG] = (12.5, 4.0, 7.0)
    drop = np.zeros(constants.N_ITEMS, bool)
    drop[Item.LOG] = True
    out = tick(tree.init(), _obs(env, drop_near=drop, drop_position=pos, agent_yaw=0.0))
    goal, known = _entry(tree, out.state, GOAL)
    assert bool(known) and goal[:3].tolist() == [12.5, 4.0, 7.0]
    assert int(out.command["forward"]) == 1 and int(out.command["attack"]) == 0


def test_crafts_a_door_from_six_planks(env, manual):
    tree, tick = manual
    out = tick(tree.init(), _obs(env, inventory=_inventory(planks=6, log=9)))
    assert int(out.command["craft"]) == Recipe.DOOR
    out = tick(tree.init(), _obs(env, inventory=_inventory(planks=2, log=9)))
    assert int(out.command["craft"]) == Recipe.PLANKS


def test_places_at_the_target(env, manual):
    tree, tick = manual
    inv = _inventory(planks=40, door=3)
    out = tick(tree.init(), _obs(env, inventory=inv, selected=int(Item.PLANKS),
                                 target_xz_distance=0.2, agent_pitch=0.0))
    assert bool(out.command["jump"]) and not bool(out.command["place"])  # still looking down
    assert float(out.command["pitch"]) == pytest.approx(constants.TURN_LIMIT)
    down = tick(tree.init(), _obs(env, inventory=inv, selected=int(Item.PLANKS),
                                  target_xz_distance=0.2, agent_pitch=90.0))
    assert bool(down.command["place"]) and bool(down.command["jump"])
    far = tick(tree.init(), _obs(env, inventory=inv, selected=int(Item.PLANKS),
                                 target_xz_distance=1.0))
    assert not bool(far.command["place"]) and bool(far.command["slow"])  # close: slowly


def test_places_a_block_on_the_face_it_aims_at(stepped):
    """The simulator places the selected block against the aimed face: aim the learned Place's
    way (the face of `sims.house`) from the start of a real world and place."""
    reset, step = stepped
    obs, world = reset(jax.random.key(3))
    world = world.replace(agent=world.agent.replace(
        pos=jnp.asarray([10.5, float(obs["target_cell"][1]), 8.6], jnp.float32),
        inventory=world.agent.inventory.at[Item.PLANKS].set(5),
        selected=jnp.asarray(int(Item.PLANKS), world.agent.selected.dtype)))
    from sims.commands import make
    for _ in range(12):  # turn and pitch onto the face's centre
        cmd = make(turn=jnp.clip(obs["face_yaw"], -30, 30), pitch=jnp.clip(obs["face_pitch"],
                                                                             -30, 30))
        obs, world, *_ = step(jax.random.key(0), world, cmd)
    assert bool(obs["target_aimed"])
    left = int(obs["blocks_left"])
    obs, world, *_ = step(jax.random.key(0), world, make(place=True))
    assert int(obs["blocks_left"]) == left - 1


def test_oracle_targeting_aims_onto_a_real_face_in_the_ticks_its_turn_allows(stepped):
    """`house_oracle`'s Targeting rule, stepped on a real world as the test above steps it (the
    same compiled reset and step), is aimed within ceil(|yaw| / 5) + ceil(|pitch| / 5) ticks."""
    import math

    from sims.commands import make, noop
    from train.thesis.house_oracle import oracle_targeting
    from train.thesis.spaces import TARGETING_TURN

    reset, step = stepped

    obs, world = reset(jax.random.key(3))
    world = world.replace(agent=world.agent.replace(
        pos=jnp.asarray([10.5, float(obs["target_cell"][1]), 8.6], jnp.float32),
        inventory=world.agent.inventory.at[Item.PLANKS].set(5),
        selected=jnp.asarray(int(Item.PLANKS), world.agent.selected.dtype)))
    obs, world, *_ = step(jax.random.key(0), world, make())
    bound = math.ceil(abs(float(obs["face_yaw"])) / TARGETING_TURN) + math.ceil(
        abs(float(obs["face_pitch"])) / TARGETING_TURN)
    aim = oracle_targeting()
    for tick in range(bound + 1):
        if bool(obs["target_aimed"]):
            break
        command = dict(noop(), **aim.fn(obs, _Board({})).command)
        obs, world, *_ = step(jax.random.key(0), world, command)
    assert bool(obs["target_aimed"]), (tick, float(obs["face_yaw"]), float(obs["face_pitch"]))
    assert tick <= bound


def _trace():
    return NodeTrace(jnp.asarray(True), jnp.asarray(1), jnp.asarray(0), None)


def test_movement_reward_is_table7(env):
    obs = _obs(env, inventory=_inventory(planks=40, door=3), agent_position=[10.5, 4.0, 4.5],
               target_stand=[9.0, 4.0, 10.5])
    nxt = dict(obs, agent_position=jnp.asarray([10.5, 4.0, 5.5]))  # nearer the stand point
    d0 = np.linalg.norm([1.5, 0.0, 6.0])
    d1 = np.linalg.norm([1.5, 0.0, 5.0])
    assert float(movement_reward(obs, nxt, _trace())) == pytest.approx(-0.5 + 25 * (d0 - d1),
                                                                       rel=1e-5)
    short = dict(obs, inventory=jnp.asarray(_inventory()))  # no planks: the goal is the log
    log = np.asarray([3.5, 4.5, 3.5])
    e0 = np.linalg.norm(log - [10.5, 4.0, 4.5])
    e1 = np.linalg.norm(log - [10.5, 4.0, 5.5])
    assert float(movement_reward(short, dict(short, agent_position=nxt["agent_position"]),
                                 _trace())) == pytest.approx(-0.5 + 25 * (e0 - e1), rel=1e-5)
    assert float(movement_reward(obs, obs, _trace())) == pytest.approx(-0.5)


def test_targeting_reward_is_table7(env):
    base = _obs(env, face_distance=2.0, agent_position=[12.5, 4.0, 5.0],
                target_stand=[12.5, 4.0, 5.5])
    on = dict(base, target_aimed=jnp.asarray(True))
    far = dict(base, face_distance=jnp.asarray(4.5))
    away = dict(base, agent_position=jnp.asarray([12.5, 4.0, 5.5 - STRAY - 0.1]))
    assert float(targeting_reward(base, base, _trace())) == pytest.approx(-0.5)
    assert float(targeting_reward(base, on, _trace())) == pytest.approx(999.5)
    assert float(targeting_reward(base, far, _trace())) == pytest.approx(-3000.5)
    assert float(targeting_reward(base, away, _trace())) == pytest.approx(-3000.5)
    inside = dict(on, agent_position=jnp.asarray([10.5, 4.0, 10.5]),  # standing in the cell
                  target_stand=jnp.asarray([10.5, 4.0, 10.5]))
    assert float(targeting_reward(base, inside, _trace())) == pytest.approx(-0.5)


@pytest.mark.slow  # ~90 s of compiling; notebook 06 trains this tree in the suite, and the
# probe of tests/train/test_two_nodes.py checks that each node gets exactly its own ticks
def test_learned_tree_trains_both_nodes_in_one_rollout(env):
    """One TreeLearningSetup with two NodeLearners: each node gets only its own ticks."""
    setup = exp4.learning_setup("tiny")
    assert set(setup.learners) == {exp4.MOVEMENT, exp4.TARGETING}
    trainer = make_tree_trainer(setup)
    state = jax.jit(trainer.init)(jax.random.key(0))
    params = trainer.act_params(state.params, {n: 1.0 for n in trainer.learners})
    _, (emitted, _) = jax.jit(trainer.rollout.run)(params, state.carry, state.pool,
                                                   jax.random.key(1))
    move = np.asarray(emitted[exp4.MOVEMENT].valid)
    assert move.any()
    both = move & np.asarray(emitted[exp4.TARGETING].valid)
    # both may act in one tick only where the plan set the goal and the aim: it never does
    assert not both.any()


class _Board(dict):
    """A blackboard view for calling a leaf's function directly."""

    def __init__(self, values, known=()):
        super().__init__(values)
        self._known = set(known)

    def known(self, name):
        return jnp.asarray(name in self._known)


def _move(env, goal, **fields):
    obs = _obs(env, agent_yaw=0.0, agent_pitch=0.0, **fields)
    return manual_move().fn(obs, _Board({GOAL: jnp.asarray(goal, jnp.float32)})).command


def _around(**cells):
    """A 3x4x3 surroundings window (x, y from feet-1, z) of air over a dirt floor; the agent at
    (12.5, 4, 5.5) looks +z, so the cell ahead is (1, ., 2)."""
    s = np.zeros((3, 4, 3), np.int32)
    s[:, 0, :] = Block.DIRT
    for where, block in cells.items():
        x, y, z = (int(c) for c in where[1:])
        s[x, y, z] = block
    return s


def test_manual_move_jumps_a_step_and_mines_where_a_jump_cannot_clear(env):
    goal = [12.5, 4.0, 12.0, 0.0]  # straight ahead
    at = dict(agent_position=[12.5, 4.0, 5.5])
    feet = np.zeros(8, bool)
    feet[0] = True  # a block ahead of the feet
    step = _move(env, goal, blocked=feet, surroundings=_around(c112=Block.DIRT), **at)
    assert bool(step["jump"]) and int(step["attack"]) == 0
    # leaves overhead: a jump cannot clear the step, so it mines the block ahead of the feet
    roofed = _move(env, goal, blocked=feet, aimed_block=int(Block.DIRT),
                   surroundings=_around(c112=Block.DIRT, c131=Block.LEAVES), **at)
    assert not bool(roofed["jump"]) and int(roofed["attack"]) == 1
    assert float(roofed["pitch"]) == pytest.approx(constants.TURN_LIMIT)  # toward 45 down
    # a block at head height ahead: mined at eye level
    head = _move(env, goal, aimed_block=int(Block.LEAVES),
                 surroundings=_around(c122=Block.LEAVES), **at)
    assert int(head["attack"]) == 1 and float(head["pitch"]) == pytest.approx(0.0)
    # the house's own blocks are never mined: it side-steps toward the goal's side instead
    wall = _move(env, [14.5, 4.0, 12.0, 0.0], blocked=feet, aimed_block=int(Block.PLANKS),
                 surroundings=_around(c112=Block.PLANKS, c122=Block.PLANKS), **at)
    assert int(wall["attack"]) == 0 and int(wall["strafe"]) != 0


def test_the_learned_place_hands_over_near_the_stand_point_with_slack(env):
    stand = [9.0, 4.0, 10.5]
    near = _obs(env, agent_position=[9.0 + 0.8 * HANDOVER, 4.0, 10.5], target_stand=stand,
                face_distance=2.0)
    slack = _obs(env, agent_position=[9.0 + 0.5 * (HANDOVER + STRAY), 4.0, 10.5],
                 target_stand=stand, face_distance=2.0)
    gone = _obs(env, agent_position=[9.0 + 1.1 * STRAY, 4.0, 10.5], target_stand=stand,
                face_distance=2.0)
    fresh, aiming = _Board({}), _Board({}, known=[AIMING])
    assert bool(at_stand(near, fresh)) and bool(at_stand(near, aiming))
    assert not bool(at_stand(slack, fresh)) and bool(at_stand(slack, aiming))
    assert not bool(at_stand(gone, aiming))
    out_of_reach = dict(near, face_distance=jnp.asarray(4.0))
    assert not bool(at_stand(out_of_reach, fresh))


def test_training_worlds_start_at_random_stages_of_the_house():
    staged = training_worlds("roof", max_logs=5)
    assert isinstance(staged, StagedHouseWorlds) and staged.time_limit < exp4.worlds().time_limit
    pool = jax.jit(staged.make_pool, static_argnums=1)(jax.random.key(0), 16)  # one compile
    left = np.asarray(pool.obs["blocks_left"])
    logs = np.asarray(pool.obs["inventory"][:, Item.LOG])
    n = int(np.sum(np.asarray(staged.params.blueprint_cells) >= 0))
    assert left.min() >= 1 and left.max() <= n and len(set(left.tolist())) > 4
    assert logs.min() >= 0 and logs.max() <= 5 and len(set(logs.tolist())) > 1
    with pytest.raises(ValueError, match="max_logs"):
        training_worlds("roof", max_logs=-1)


@pytest.mark.parametrize("targeting", [False, True])
def test_every_node_action_sets_the_walk(targeting):
    """No action leaves the walk at "no change": the agent's walk persists in the simulator, and
    neither node observes it (Targeting would inherit Movement's walk and stray)."""
    from sims.commands import noop
    from train.thesis.spaces import house_actions

    obs = _obs(exp4.worlds("walls"))
    template = noop()
    for action in house_actions(targeting):
        command = action.fn(obs, {}).command
        for field in ("forward", "strafe"):
            assert field in command, (action.name, field)
            assert int(command[field]) != int(template[field]), (action.name, field)


def test_the_aim_shaping_pays_per_degree_closed_on_the_face(env):
    base = _obs(env, face_distance=2.0, agent_position=[12.5, 4.0, 5.0],
                target_stand=[12.5, 4.0, 5.5], face_yaw=-20.0, face_pitch=10.0)
    turned = dict(base, face_yaw=jnp.asarray(-15.0), face_pitch=jnp.asarray(12.0))  # 30 -> 27
    aim = shaped_targeting_reward.aim
    assert aim > 0 and targeting_reward.aim == 0.0  # Table 7's row has none
    assert float(shaped_targeting_reward(base, turned, _trace())) == pytest.approx(
        -0.5 + aim * 3.0)
    assert float(targeting_reward(base, turned, _trace())) == pytest.approx(-0.5)
    assert float(shaped_targeting_reward(turned, base, _trace())) == pytest.approx(
        -0.5 - aim * 3.0)


def _eval(finished, steps, placed):
    return exp4.HouseEval(np.asarray(finished, bool), np.asarray(steps, np.int64),
                          np.asarray(placed, np.int64), np.zeros(len(steps), bool))


def test_rows_over_seeds_give_per_seed_figures_intervals_and_the_conclusions(tmp_path):
    """Manual once, Learned over two seeds: per-seed figures computed by hand, the pooled row,
    and the thesis's three claims judged on made-up missions where each holds."""
    manual = {"walls": [_eval([1, 1, 1], [100, 110, 120], [31, 31, 31])],
              "roof": [_eval([0, 0, 0], [900, 900, 900], [31, 30, 31])]}
    learned = {"walls": [_eval([1, 1, 0], [300, 500, 900], [31, 31, 10]),
                         _eval([1, 1, 1], [400, 410, 420], [31, 31, 31])],
               "roof": [_eval([1, 1, 1], [700, 800, 600], [56, 56, 56]),
                        _eval([1, 1, 1], [650, 640, 630], [56, 56, 56])]}
    rows = []
    for house in exp4.HOUSES:
        rows.append(exp4.house_row("Manual", house, manual[house]))
        rows.append(exp4.house_row("Learned", house, learned[house]))
    walls = rows[1]
    assert walls["seeds"] == 2 and walls["missions"] == 3
    assert walls["finished"] == pytest.approx(5 / 6)
    assert walls["per_seed"]["finished"] == [pytest.approx(2 / 3, abs=1e-3), 1.0]
    assert walls["per_seed"]["finished_steps"] == [400.0, 410.0]
    assert walls["steps"]["mean"] == pytest.approx((300 + 500 + 400 + 410 + 420) / 5)
    assert walls["interval"]["steps"]["mean"] == pytest.approx(np.mean([1700 / 3, 410]),
                                                               abs=1e-3)
    assert rows[2]["per_seed"]["finished_steps"] == [None]
    done = walls["interval"]["finished_steps"]  # the mean of the seeds' finished-step means
    assert done["mean"] == pytest.approx(405.0) and 300 <= done["low"] <= done["high"] <= 500
    assert "finished_steps" not in rows[2]["interval"]  # Manual finished no roof mission
    exp4.write_results(tmp_path, rows, {"command": "jaxbt experiment exp4 --seeds 2"})
    table = json.loads((tmp_path / "table.json").read_text())
    verdicts = [c["verdict"] for c in table["conclusions"]]
    assert verdicts == ["holds"] * 3
    text = (tmp_path / "table.md").read_text()
    assert "**Over seeds**" in text and "| Learned | walls | 2 |" in text and "holds" in text
    assert "| Learned | walls | 6 | 0.83 |" in text  # every seed's missions
    assert "| 405 [" in text and "| 0.00 [0.00, 0.00] | 900 [900, 900] | - |" in text


@pytest.mark.parametrize("learned", [False, True])
def test_phase_tally_names_the_phase_each_tick_is_in(env, learned):
    from types import SimpleNamespace

    tree = exp4.compile_house(exp4.learned_tree() if learned else exp4.manual_tree(), env)
    names = [n.name for n in tree.nodes]
    mover = exp4.MOVEMENT if learned else "move to goal"
    to_place = "move to stand" if learned else "move to p"
    aim = exp4.TARGETING if learned else "look down"
    tally = exp4.phase_tally(tree)

    def phases(*ticked):
        flags = np.zeros(len(names), bool)
        for name in ticked:
            flags[[i for i, n in enumerate(names) if n == name][-1]] = True  # the last copy
        out = SimpleNamespace(trace=SimpleNamespace(ticked=jnp.asarray(flags)))
        return np.asarray(tally(out, None)).tolist()

    assert phases(mover, "move to known log") == [1, 0, 0, 0]
    assert phases(mover, to_place) == [0, 1, 0, 0]
    assert phases(aim) == [0, 0, 1, 0]
    assert phases("mine block") == [0, 0, 0, 1]  # the Build sub-tree's Gather, not the first
    assert phases("craft planks") == [0, 0, 0, 0]


def test_phase_ticks_average_finished_missions_and_refuse_a_tree_without_the_phases(env):
    tallies = np.asarray([[10, 20, 30, 40], [0, 0, 0, 0], [30, 40, 50, 60]])
    ev = exp4.HouseEval(np.asarray([True, False, True]), np.asarray([200, 900, 300]),
                        np.asarray([31, 2, 31]), np.zeros(3, bool), tallies)
    none = exp4.HouseEval(*ev[:4], tallies=np.zeros((3, 4), int))._replace(
        finished=np.zeros(3, bool))
    got = exp4.phase_ticks([ev, none])
    assert {p: got[p] for p in exp4.PHASES} == dict(zip(exp4.PHASES, [20.0, 30.0, 40.0, 50.0],
                                                        strict=True))
    assert got["per_seed"][1] is None
    assert exp4.phase_ticks([_eval([1], [10], [31])]) is None
    row = exp4.house_row("Learned", "walls", [ev])
    assert row["phase_ticks"]["aim"] == 40.0
    assert "| Learned | walls | 20 | 30 | 40 | 50 | 110 | 250 |" in exp4.phases_markdown([row])
    from jaxbt import Action, Sequence, act

    bare = exp4.compile_house(Sequence([Action("wait", lambda o, b: act(1))]), env)
    with pytest.raises(ExperimentError, match="no node named any of"):
        exp4.phase_tally(bare)


def test_cli_passes_seeds_to_exp4_and_resume_keeps_a_finished_folder(tmp_path, monkeypatch,
                                                                     capsys):
    from train import cli

    calls = []

    def fake(out, budget, seed, missions, progress, command, max_steps, seeds):
        calls.append((seed, seeds, max_steps))
        rows = [exp4.house_row(c, h, [_eval([1], [10], [31])] * seeds)
                for h in exp4.HOUSES for c in exp4.CONFIGURATIONS]
        exp4.write_results(out, rows, {"seed": seed, "seeds": seeds,
                                       "budget": budget.__dict__})
        return rows

    monkeypatch.setattr(exp4, "run_experiment", fake)
    argv = ["experiment", "exp4", "--budget", "tiny", "--seeds", "2", "--out", str(tmp_path),
            "--no-progress"]
    assert cli.main(argv) == 0
    assert calls == [(0, 2, exp4.EVAL_STEPS["tiny"])]
    assert cli.main([*argv, "--resume"]) == 0 and len(calls) == 1  # finished: kept
    assert "kept" in capsys.readouterr().out
    assert cli.main([*argv, "--resume", "--seeds", "3"]) == 0 and len(calls) == 2  # not it


def test_evaluator_tallies_sum_a_tick_function_over_each_missions_live_ticks(env):
    """A tally of (1, the tree returned RUNNING) sums to each mission's ticks: the evaluator
    adds it on live ticks only, so a mission cut at its limit stops counting there."""
    from jaxbt import RUNNING, Action, act

    tree = exp4.compile_house(Action("wait", lambda o, b: act(RUNNING)), env)

    def tally(out, obs):
        del obs
        return jnp.stack([jnp.int32(1), (out.status == RUNNING).astype(jnp.int32)])

    result = exp4.evaluate(tree, {}, env, 3, jax.random.key(0), max_steps=7, tally=tally)
    np.testing.assert_array_equal(result.steps, [7, 7, 7])
    np.testing.assert_array_equal(result.tallies, [[7, 7]] * 3)
    assert exp4.evaluate(tree, {}, env, 2, jax.random.key(0), max_steps=3).tallies is None


def test_run_experiment_refuses_an_unknown_house_before_training(tmp_path):
    from train.thesis.budgets import ExperimentError

    with pytest.raises(ExperimentError, match="castle"):
        exp4.run_experiment(tmp_path, budget="tiny", houses=("walls", "castle"))
    with pytest.raises(ExperimentError, match="houses"):
        exp4.run_experiment(tmp_path, budget="tiny", houses=())
    with pytest.raises(ExperimentError, match="temperature"):
        exp4.run_experiment(tmp_path, budget="tiny", temperature=0.0)
    one_seed = exp4.Trained(trainer=None, params={}, curves={}, steps=0, seconds=0.0)
    with pytest.raises(ExperimentError, match="1 seed"):
        exp4.run_experiment(tmp_path, budget="tiny", seeds=2, trained=one_seed)
    assert not any(tmp_path.iterdir())


def test_best_temperature_takes_most_finished_then_fewest_steps_then_the_lowest():
    def tried(*rows):
        return [{"temperature": t, "finished": f, "steps": s} for t, f, s in rows]

    assert exp4.best_temperature(tried((1, 0.6, 4000), (2, 0.9, 5000), (4, 0.8, 3000))) == 2
    assert exp4.best_temperature(tried((1, 0.9, 4000), (2, 0.9, 3500), (4, 0.9, 3600))) == 2
    assert exp4.best_temperature(tried((8, 0.5, 3000), (2, 0.5, 3000), (4, 0.5, 3000))) == 2


def test_best_temperature_by_censored_steps_weighs_a_failure_at_the_limit():
    def tried(*rows):
        return [{"temperature": t, "finished": f, "steps": 0.0, "censored_steps": c}
                for t, f, c in rows]

    slow = {"Movement": 8.0, "Targeting": 8.0}  # finishes more, slowly
    quick = {"Movement": 2.0, "Targeting": 8.0}
    assert exp4.best_temperature(tried((slow, 0.9, 6000), (quick, 0.84, 4900)),
                                 "censored_steps") == quick
    assert exp4.best_temperature(tried((slow, 0.9, 6000), (quick, 0.84, 4900))) == slow
    tie = tried(({"Movement": 4.0, "Targeting": 2.0}, 0.8, 5000), (quick, 0.8, 5000))
    assert exp4.best_temperature(tie, "censored_steps") == quick  # then the lowest, per node
    with pytest.raises(ExperimentError, match="objective"):
        exp4.best_temperature(tie, "fastest")


def test_temperature_grid_combines_each_nodes_candidates():
    grid = exp4.temperature_grid({"A": (1.0, 2.0), "B": (3.0,)})
    assert grid == ({"A": 1.0, "B": 3.0}, {"A": 2.0, "B": 3.0})
    default = exp4.temperature_grid()
    assert len(default) == np.prod([len(v) for v in exp4.NODE_TEMPERATURES.values()])
    assert set(default[0]) == {exp4.MOVEMENT, exp4.TARGETING}


def test_choose_temperature_plays_each_candidate_and_seed_on_the_validation_missions(
        monkeypatch):
    """Each candidate plays every seed on the same missions and key; the summaries average
    over seeds and the rule picks from them."""
    calls = []

    def fake_evaluator(tree, env, n, max_steps):
        assert tree == "tree" and env == "env"

        def run(params, key):
            calls.append((params["seed"], params["temperature"], int(jax.random.key_data(
                key).sum()), n, max_steps))
            t, s = params["temperature"], params["seed"]
            built = np.arange(n) < (n if t == 4.0 else n // 2 + s)  # T=4 finishes them all
            return built, np.full(n, 100 * t), np.zeros(n), np.zeros(n, bool)
        return run

    run = fake_evaluator("tree", "env", 4, 50)
    key = jax.random.key(3)

    def params_at(seed, temperature):
        return {"seed": seed, "temperature": temperature}

    chosen, tried = exp4.choose_temperature(run, params_at, 2, key, 50, (1.0, 4.0, 2.0))
    assert chosen == 4.0
    k = int(jax.random.key_data(key).sum())
    assert calls == [(s, t, k, 4, 50) for t in (1.0, 4.0, 2.0) for s in (0, 1)]
    assert [r["temperature"] for r in tried] == [1.0, 4.0, 2.0]
    assert tried[0]["per_seed_finished"] == [0.5, 0.75] and tried[0]["finished"] == 0.625
    assert tried[1]["finished"] == 1.0 and tried[2]["steps"] == 200.0
    with pytest.raises(Exception, match="temperatures"):
        exp4.choose_temperature(run, params_at, 2, key, 50, (1.0, -2.0))
    # per-node candidates, ranked by steps with an unfinished mission counted at the limit
    calls.clear()
    grid = ({"m": 1.0}, {"m": 4.0})
    chosen, tried = exp4.choose_temperature(
        run, lambda s, t: {"seed": s, "temperature": t["m"]}, 2, key, 50, grid,
        "censored_steps")
    assert chosen == {"m": 1.0} and [r["temperature"] for r in tried] == list(grid)
    # T=1: seed 0 finishes 2 of 4 at 100 steps, seed 1 3 of 4; the others count 50 each
    assert tried[0]["censored_steps"] == pytest.approx(((2 * 100 + 2 * 50) / 4
                                                        + (3 * 100 + 50) / 4) / 2)
    assert tried[1]["censored_steps"] == pytest.approx(400.0)



def test_named_budgets_train_the_house_over_its_own_worlds(tmp_path, monkeypatch):
    """`exp4.house_budget`: a named budget over TRAIN_WORLDS worlds ('tiny' and a Budget as
    given), and the CLI builds on it, so `--worlds` still overrides it."""
    from train import cli
    from train.thesis.budgets import BUDGETS, replace_budget

    quick = exp4.house_budget("quick")
    assert (quick.num_worlds, quick.pool_size) == (exp4.TRAIN_WORLDS, exp4.TRAIN_WORLDS)
    assert quick.total_steps == BUDGETS["quick"].total_steps
    assert exp4.house_budget("tiny") == BUDGETS["tiny"]
    mine = replace_budget("quick", num_worlds=64)
    assert exp4.house_budget(mine) is mine
    assert exp4.learning_setup("quick").config.num_worlds == exp4.TRAIN_WORLDS
    seen = []

    def fake(out, budget, seed, missions, progress, command, max_steps, seeds):
        seen.append(budget)
        return []

    monkeypatch.setattr(exp4, "run_experiment", fake)
    monkeypatch.setattr(exp4, "table_markdown", lambda rows: "")
    base = ["experiment", "exp4", "--out", str(tmp_path), "--no-progress"]
    assert cli.main([*base, "--quick"]) == 0
    assert cli.main([*base, "--budget", "demo", "--worlds", "256"]) == 0
    assert seen[0] == quick
    assert (seen[1].num_worlds, seen[1].total_steps) == (256, BUDGETS["demo"].total_steps)


FAKE_TRAINER = SimpleNamespace(tree=SimpleNamespace(policies={}),
                               config=SimpleNamespace(steps_per_update=64))


def _fake_trees(monkeypatch):
    """Houses, trees and their compile as names: `make_house_evaluator` gets "Manual" or
    "Learned" and the house."""
    monkeypatch.setattr(exp4, "worlds", lambda house: house)
    monkeypatch.setattr(exp4, "manual_tree", lambda: "Manual")
    monkeypatch.setattr(exp4, "learned_tree", lambda: "Learned")
    monkeypatch.setattr(exp4, "compile_house", lambda tree, env, policies=None: tree)


def test_each_house_is_evaluated_at_the_temperature_its_own_validation_chose(tmp_path,
                                                                             monkeypatch):
    """run_experiment validates the temperature on each house's missions (the roof's inner
    blocks are aimed at from below) and plays Learned there at that house's choice; a given
    temperature is used for every house without validating."""
    chosen = {"walls": {"Movement": 2.0, "Targeting": 2.0},
              "roof": {"Movement": 2.0, "Targeting": 8.0}}
    validated, played, objectives = [], [], {}

    built = []

    def choose(run, params_at, seeds, key, max_steps, grid, objective):
        _, tree, env = run  # the table's evaluator, compiled once
        assert tree == "Learned"
        validated.append(env)
        objectives[env] = objective
        return chosen[env], [{"temperature": chosen[env], "finished": 1.0,
                              "censored_steps": 10.0}]

    def make_evaluator(tree, env, missions, max_steps, tally):
        built.append((tree, env))
        return ("run", tree, env)

    def play(run, ticks, key):
        _, tree, env = run
        played.append((env, tree, ticks))
        return [_eval([1], [10], [31]) for _ in ticks]

    _fake_trees(monkeypatch)
    monkeypatch.setattr(exp4, "choose_temperature", choose)
    monkeypatch.setattr(exp4, "learned_params", lambda trained, i, mode, t: {"t": t})
    monkeypatch.setattr(exp4, "make_house_evaluator", make_evaluator)
    monkeypatch.setattr(exp4, "play_each", play)
    monkeypatch.setattr(exp4, "phase_tally", lambda tree: None)
    trained = exp4.Trained(trainer=FAKE_TRAINER, params={}, curves={}, steps=0, seconds=0.0)
    exp4.run_experiment(tmp_path, budget="tiny", trained=trained, progress=False)
    assert validated == ["walls", "roof"]
    assert sorted(built) == sorted((t, h) for t in ("Manual", "Learned") for h in ("walls", "roof"))
    assert objectives == {"walls": "censored_steps", "roof": "finished"}  # each house's target
    learned = {env: ticks[0]["t"] for env, tree, ticks in played if tree == "Learned"}
    assert learned == chosen
    meta = json.loads((tmp_path / "table.json").read_text())["meta"]
    assert meta["eval_temperature"] == chosen
    assert set(meta["temperature_validation"]) == {"walls", "roof"}
    validated.clear(), played.clear()
    exp4.run_experiment(tmp_path, budget="tiny", trained=trained, progress=False,
                        temperature=4.0)
    assert not validated
    assert {ticks[0]["t"] for env, tree, ticks in played if tree == "Learned"} == {4.0}


@pytest.fixture(scope="module")
def tiny_trained():
    """The learned tree's trainer at the tiny budget and two seeds' initial parameters (built
    once: the validation and the save/load tests share them)."""
    trainer = make_tree_trainer(exp4.learning_setup(exp4.house_budget("tiny")))
    init = jax.jit(trainer.init)
    return trainer, [init(jax.random.key(i)).params for i in (3, 4)]


def test_house_score_ranks_by_missions_finished_then_by_fewer_steps():
    limit = 100
    score = exp4.house_score
    # 1 - mean(10, 100) / 100 / 3, computed by hand
    assert score([True, False], [10, 60], limit) == pytest.approx(0.5 - 0.55 / 3)
    # one more mission finished outweighs any steps
    assert score([True, True], [99, 99], limit) > score([True, False], [1, 1], limit)
    # as many finished: fewer steps wins; an unfinished one counts the limit, not its steps
    assert score([True, False], [10, 5], limit) > score([True, False], [20, 5], limit)
    assert score([True, False], [10, 5], limit) == score([True, False], [10, 99], limit)


def test_house_validation_plays_each_seeds_learned_tree_on_the_roofs_validation_missions(
        monkeypatch, tiny_trained):
    """The score compiles the learned tree over the validation house, plays each seed's tick
    parameters (at the validation temperature, as the table evaluates) on the given key's
    missions and ranks them by `house_score`; a budget that validates nothing gives None."""
    from train.nodes.seeds import stack_seeds, take_seed
    from train.thesis.budgets import replace_budget
    from train.thesis.exp1 import evaluation_params

    assert exp4.house_validation(exp4.house_budget("tiny"), jax.random.key(0), 4, 50) is None
    with pytest.raises(ExperimentError, match="house"):
        exp4.house_validation(replace_budget("tiny", validation_episodes=4), jax.random.key(0),
                              4, 50, house="attic")
    budget = replace_budget("tiny", validation_episodes=4)
    built = {0: ([True, False, True], [30, 50, 40]), 1: ([True, True, False], [45, 45, 50])}
    made, played = [], []

    def make_evaluator(tree, env, n, max_steps, tally=None):
        made.append((env.params.blueprint_cells.shape, n, max_steps, tally))

        def run(tick, key):
            played.append((tick, key))
            b, s = built[len(played) - 1]
            return np.asarray(b), np.asarray(s), np.zeros(3), np.zeros(3, bool)
        return run

    monkeypatch.setattr(exp4, "make_house_evaluator", make_evaluator)
    key = jax.random.key(7)
    validation = exp4.house_validation(budget, key, 3, 50)
    assert validation.schedule == budget.validation_schedule()
    trainer, per_seed = tiny_trained
    params = stack_seeds(per_seed)
    scores = validation.make_score(trainer)(params)
    roof = exp4.worlds(exp4.VALIDATION_HOUSE)
    assert [m[:3] for m in made] == [(roof.params.blueprint_cells.shape, 3, 50)]
    assert made[0][3] is not None  # the table's program: phase_tally's tallies too
    np.testing.assert_allclose(scores, [exp4.house_score(*built[i], 50) for i in (0, 1)])
    assert scores[0] > scores[1]  # as many finished, in fewer steps
    for i, (tick, k) in enumerate(played):
        assert jax.random.key_data(k).tolist() == jax.random.key_data(key).tolist()
        want = evaluation_params(trainer, take_seed(params, i), "predict",
                                 exp4.VALIDATION_TEMPERATURE)
        jax.tree.map(np.testing.assert_array_equal, tick, want)


def test_run_experiment_trains_with_the_house_validation_and_reports_the_picked_updates(
        tmp_path, monkeypatch):
    """Without a trained tree, run_experiment trains with `house_validation` on its validation
    missions (the temperature's: never the table's) and writes which update each seed's
    parameters come from into table.json and table.md."""
    from train.nodes.validation import ValidationRecord
    from train.thesis.budgets import replace_budget
    from train.thesis.exp1 import VALIDATION_STREAM

    budget = replace_budget("tiny", validation_episodes=3)
    seen = {}
    record = ValidationRecord(np.asarray([4, 8]), np.asarray([[0.2, 0.5], [0.4, 0.1]]),
                              np.asarray([1, 0]))

    def house_validation(b, key, missions, max_steps, evaluator):
        seen["validation"] = (b, jax.random.key_data(key).tolist(), missions, max_steps)
        seen["validation run"] = evaluator(FAKE_TRAINER)  # as make_score does while training
        return "validation"

    def train(b, keys, log_dir, progress, validation):
        seen["train"] = validation
        return exp4.Trained(trainer=FAKE_TRAINER, params={}, curves={}, steps=512, seconds=1.0,
                            seeds=2, validation=record)

    built, played = [], []

    def make_evaluator(tree, env, missions, max_steps, tally):
        built.append((tree, env))
        return ("run", tree, env)

    def play(run, ticks, key):
        played.append(run)
        return [_eval([1], [10], [31]) for _ in ticks]

    monkeypatch.setattr(exp4, "house_validation", house_validation)
    monkeypatch.setattr(exp4, "train", train)
    monkeypatch.setattr(exp4, "save_policies", lambda out, trained: seen.update(saved=trained))
    _fake_trees(monkeypatch)
    monkeypatch.setattr(exp4, "learned_params", lambda trained, i, mode, t: {"t": t})
    monkeypatch.setattr(exp4, "make_house_evaluator", make_evaluator)
    monkeypatch.setattr(exp4, "play_each", play)
    monkeypatch.setattr(exp4, "phase_tally", lambda tree: None)
    exp4.run_experiment(tmp_path, budget=budget, progress=False, seeds=2, missions=5,
                        max_steps=40, temperature=2.0)
    k_validate = jax.random.fold_in(exp4.eval_key(0), VALIDATION_STREAM)
    assert (jax.random.key_data(exp4.validation_key(0)).tolist()
            == jax.random.key_data(k_validate).tolist())
    assert seen["validation"] == (budget, jax.random.key_data(k_validate).tolist(), 5, 40)
    assert seen["train"] == "validation"
    # the validation plays the Learned roof's evaluator the table plays: compiled once
    assert seen["validation run"] == ("run", "Learned", exp4.VALIDATION_HOUSE)
    assert sorted(built) == sorted((t, h) for t in ("Manual", "Learned") for h in exp4.HOUSES)
    assert seen["validation run"] in played
    assert seen["saved"].validation is record  # the trained nodes are saved
    v = json.loads((tmp_path / "table.json").read_text())["meta"]["validation"]
    assert (v["house"], v["missions"], v["temperature"]) == (
        exp4.VALIDATION_HOUSE, 5, exp4.VALIDATION_TEMPERATURE)
    assert v["updates"] == [4, 8] and v["chosen_updates"] == [8, 4]
    assert v["env_steps"] == [4 * 64, 8 * 64]
    md = (tmp_path / "table.md").read_text()
    assert "Parameters picked on validation missions" in md and "| 8, 4 |" in md


def test_saved_policies_load_back_as_every_seeds_parameters(tmp_path, tiny_trained):
    """run_experiment's saved policies (`save_policies`) rebuild the trained tree
    (`load_trained`) seed by seed, to evaluate again without training; a missing one is
    named."""
    from train.nodes.seeds import stack_seeds

    budget = exp4.house_budget("tiny")
    trainer, per_seed = tiny_trained
    trained = exp4.Trained(trainer, per_seed[0], {}, 0, 0.0, stack_seeds(per_seed), 2)
    paths = exp4.save_policies(tmp_path, trained)
    assert [p.name for p in paths] == ["movement.jbt", "targeting.jbt", "movement.seed1.jbt",
                                       "targeting.seed1.jbt"]
    loaded = exp4.load_trained(tmp_path, budget, seeds=2)
    assert loaded.seeds == 2
    for i in (0, 1):
        jax.tree.map(np.testing.assert_array_equal, loaded.seed_params(i), per_seed[i])
    with pytest.raises(ExperimentError, match="seed2"):
        exp4.load_trained(tmp_path, budget, seeds=3)
