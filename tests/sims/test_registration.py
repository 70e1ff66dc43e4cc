"""gymnasium registration of the scenarios, and imports that print nothing."""

from __future__ import annotations

import subprocess
import sys
import warnings

import gymnasium
import numpy as np
from gymnasium.utils.env_checker import check_env

import sims
from sims.adapters import SimGymEnv, SimVectorEnv


def test_every_scenario_has_an_id() -> None:
    assert [sims.registration.env_id(s) for s in sims.SCENARIOS] == sims.registration.ENV_IDS
    assert "jaxbt/SkeletonArena-v0" in sims.registration.ENV_IDS
    for env_id in sims.registration.ENV_IDS:
        spec = gymnasium.spec(env_id)
        assert spec.entry_point == "sims.adapters:SimGymEnv"
        assert spec.vector_entry_point == "sims.adapters:SimVectorEnv"


def test_make_gives_a_checked_env_with_a_spec_and_render_modes() -> None:
    env = gymnasium.make("jaxbt/SkeletonArena-v0", render_mode="rgb_array")
    assert isinstance(env.unwrapped, SimGymEnv) and env.spec.id == "jaxbt/SkeletonArena-v0"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)  # with a spec, the checker also remakes it per render mode
    messages = [str(w.message) for w in caught]
    assert not any("spec" in m.lower() for m in messages), messages
    env.reset(seed=0)
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3


def test_make_vec_gives_the_batched_vector_env() -> None:
    envs = gymnasium.make_vec("jaxbt/SkeletonArena-v0", num_envs=3,
                              vectorization_mode="vector_entry_point")
    assert isinstance(envs, SimVectorEnv) and envs.num_envs == 3
    obs, _ = envs.reset(seed=0)
    assert obs.shape == (3,) + envs.single_observation_space.shape
    obs, reward, term, trunc, _ = envs.step(np.zeros(3, np.int64))
    assert reward.shape == (3,) and term.dtype == bool and trunc.dtype == bool


def test_importing_the_packages_prints_nothing_and_imports_no_brax_or_torch() -> None:
    code = ("import sys, jaxbt, sims, sims.adapters, train; "
            "print(sorted(m for m in ('brax', 'torch') if m in sys.modules))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True)
    assert done.stderr == ""
    assert done.stdout == "[]\n"
