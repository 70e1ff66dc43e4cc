"""The brax Env, gymnasium VectorEnv and single gymnasium Env views of SimEnv."""

from __future__ import annotations

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import sims
from sims.adapters import BraxEnv, InvalidActionError, SimGymEnv, SimVectorEnv
from sims.env import SimEnv, jit_step

N = 4


@pytest.fixture(scope="module")
def env() -> SimEnv:
    return SimEnv("skeleton_arena")


@pytest.fixture(scope="module")
def short_params(env):
    return env.default_params.replace(time_limit=jnp.int32(3))


@pytest.fixture(scope="module")
def venv(env):
    return SimVectorEnv(env, num_envs=N, pool_size=8)


def test_vector_env_spaces_reset_and_step(venv):
    assert venv.num_envs == N
    assert venv.single_action_space == gymnasium.spaces.Discrete(9)
    assert venv.action_space == gymnasium.spaces.MultiDiscrete([9] * N)
    assert venv.observation_space.shape == (N, *venv.single_observation_space.shape)
    assert venv.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    obs, infos = venv.reset(seed=1)
    assert infos == {}
    assert isinstance(obs, np.ndarray) and obs.dtype == np.float32
    assert venv.observation_space.contains(obs)
    obs, rew, term, trunc, infos = venv.step(np.array([0, 1, 6, 7]))
    assert venv.observation_space.contains(obs)
    assert rew.shape == (N,) and rew.dtype == np.float32
    assert term.dtype == bool and trunc.dtype == bool and term.shape == trunc.shape == (N,)
    assert set(infos) >= {"damage_dealt", "damage_taken"}


def test_vector_env_matches_single_world_steps(venv, env):
    venv.reset(seed=2)
    worlds = venv.worlds
    actions = np.array([0, 3, 6, 7])
    obs, rew, *_ = venv.step(actions)
    for i in range(N):
        world = jax.tree.map(lambda a, i=i: a[i], worlds)
        o, _, r, _, _, _ = jit_step(env, jax.random.key(0), world, jnp.int32(actions[i]),
                                    env.default_params)
        np.testing.assert_allclose(obs[i], np.asarray(o), rtol=1e-5, atol=1e-5)
        assert rew[i] == pytest.approx(float(r))


def test_same_seed_same_episode(venv):
    runs = []
    for _ in range(2):
        obs, _ = venv.reset(seed=7)
        out = [obs] + [venv.step(np.array([0, 4, 6, 7]))[0] for _ in range(3)]
        runs.append(np.stack(out))
    np.testing.assert_array_equal(runs[0], runs[1])


@pytest.mark.parametrize("actions, match", [
    (np.array([0, 1, 9, 2]), r"action 9 of env 2 is outside Discrete\(9\)"),
    (np.array([0, -1, 2, 2]), r"action -1 of env 1"),
    (np.array([0, 1, 2]), r"shape \(4,\)"),
    (np.array([0.5, 1, 2, 3]), r"integers"),
])
def test_vector_env_refuses_actions_outside_its_space(venv, actions, match):
    venv.reset(seed=0)
    with pytest.raises(InvalidActionError, match=match):
        venv.step(actions)


def test_next_step_autoreset(env, short_params):
    venv = SimVectorEnv(env, num_envs=N, params=short_params, pool_size=8)
    venv.reset(seed=3)
    flags = [venv.step(np.full(N, 2))[2:4] for _ in range(3)]
    assert not any(f.any() for f in flags[0] + flags[1])
    term, trunc = flags[2]
    assert trunc.all() and not term.any()  # the time limit, not an event
    assert bool(np.all(venv.worlds.mission_over))
    obs, rew, term, trunc, _ = venv.step(np.full(N, 0))  # the reset step ignores its action
    assert not (term.any() or trunc.any())
    np.testing.assert_array_equal(rew, np.zeros(N, np.float32))
    worlds = venv.worlds
    np.testing.assert_array_equal(worlds.tick, np.zeros(N))
    np.testing.assert_array_equal(worlds.agent.forward, np.zeros(N))  # move forward was ignored
    assert not bool(np.any(worlds.mission_over))
    expected = jax.vmap(env.observe, in_axes=(0, None))(worlds, short_params)
    # atol: the jitted step's fused arithmetic (XLA:CPU contracts a * b + c into FMAs) and this
    # eager observe differ by an ulp, which a relative tolerance cannot absorb at 0
    np.testing.assert_allclose(obs, np.asarray(expected), rtol=1e-6, atol=1e-6)
    _, _, term, trunc, _ = venv.step(np.full(N, 0))
    np.testing.assert_array_equal(venv.worlds.tick, np.ones(N))


def test_same_step_autoreset(env, short_params):
    venv = SimVectorEnv(env, num_envs=N, params=short_params, pool_size=8,
                        autoreset_mode=AutoresetMode.SAME_STEP)
    venv.reset(seed=4)
    for _ in range(2):
        _, _, term, trunc, infos = venv.step(np.full(N, 2))
        assert "final_obs" not in infos
    obs, _, term, trunc, infos = venv.step(np.full(N, 2))
    assert trunc.all()
    assert infos["_final_obs"].all() and infos["final_obs"].shape == obs.shape
    np.testing.assert_array_equal(venv.worlds.tick, np.zeros(N))  # replaced at once
    assert not np.allclose(infos["final_obs"], obs)  # the last observation, not the new one


def test_gymnasium_checker_passes_on_the_single_env(env):
    from gymnasium.utils.env_checker import check_env

    single = SimGymEnv(env, render_mode="rgb_array")
    check_env(single, skip_render_check=False)
    obs, _ = single.reset(seed=0)
    assert single.observation_space.contains(obs)
    obs, reward, term, trunc, info = single.step(6)
    assert isinstance(reward, float) and isinstance(term, bool) and isinstance(trunc, bool)
    frame = single.render()
    assert frame.ndim == 3 and frame.dtype == np.uint8
    with pytest.raises(InvalidActionError, match="outside Discrete"):
        single.step(9)


def test_stable_baselines3_checker_passes_on_the_single_env(env):
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    sb3_checker.check_env(SimGymEnv(env), warn=True)


def test_brax_env_under_training_wrappers(env, short_params):
    from brax.envs.wrappers.training import AutoResetWrapper, EpisodeWrapper, VmapWrapper

    base = BraxEnv(env, params=short_params)
    assert base.observation_size == env.observation_space().shape[0]
    assert base.action_size == 9 and base.backend == "sims"
    wrapped = AutoResetWrapper(EpisodeWrapper(VmapWrapper(base), episode_length=100,
                                              action_repeat=1))
    reset = jax.jit(wrapped.reset)
    step = jax.jit(wrapped.step)
    state = reset(jax.random.split(jax.random.PRNGKey(0), N))  # brax's legacy keys
    assert state.obs.shape == (N, base.observation_size)
    first_obs = np.asarray(state.obs)
    action = jax.nn.one_hot(jnp.full((N,), 0), 9)  # scores: argmax is "move forward"
    dones = []
    for _ in range(3):
        state = step(state, action)
        dones.append(np.asarray(state.done))
    assert not dones[0].any() and not dones[1].any()
    assert dones[2].all()  # the sim's 3-tick time limit
    np.testing.assert_array_equal(np.asarray(state.info["time_limit"]), np.ones(N))
    # AutoResetWrapper put back the first state
    np.testing.assert_allclose(np.asarray(state.obs), first_obs)
    np.testing.assert_array_equal(np.asarray(state.pipeline_state.tick), np.zeros(N))
    state = step(state, jnp.full((N,), 0))  # integer actions work as well
    assert np.asarray(state.pipeline_state.agent.forward).tolist() == [1] * N


def test_brax_env_rejects_wrong_action_shape(env):
    base = BraxEnv(env)
    # the check runs while tracing, so abstract shapes suffice (no world is compiled or built)
    state = jax.eval_shape(base.reset, jax.random.PRNGKey(1))
    with pytest.raises(InvalidActionError, match="9 scores"):
        jax.eval_shape(base.step, state, jnp.zeros((3,)))


def test_unknown_scenario_is_refused():
    with pytest.raises(sims.ScenarioError, match="unknown scenario"):
        SimVectorEnv("lava_lake")
