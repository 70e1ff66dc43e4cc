"""Training the "DQN 5 obs" Fight node through the compiled tree, beside Stable-Baselines3.

jaxbt: the node trained where it sits (`train.tree_train`), 1024 and 4096 worlds at once, the
whole update (tree tick -> simulator step -> reward, then DQN) jitted. SB3: its DQN with its
own defaults on one world, through a gymnasium Env that runs the same compiled tree with the
node's choice as the action (the thesis's setup: Stable-Baselines driving the tree in Malmö,
minus Minecraft). Both train in Experiment 1's arena (`train.experiments.exp1_worlds`).

Reported: environment steps (world ticks) per second of training, compilation excluded; and the
training wall time until the node's greedy evaluation over 50 missions first beats Manual's
(Figure 13's) mean reward, evaluation time excluded, null when it never does within the budget.

    python benchmarks/train_tree.py [--quick]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import _report  # noqa: E402

EVAL_EPISODES = 50
_T0 = time.perf_counter()


def log(message: str) -> None:
    print(f"[train_tree {time.perf_counter() - _T0:7.1f}s] {message}", file=sys.stderr,
          flush=True)


# ---------------------------------------------------------------- evaluation shared by both


def manual_mean(worlds: Any, key: Any) -> float:
    from train import experiments as ex

    result = ex.evaluate_fixed(ex.configuration("Manual"), worlds, EVAL_EPISODES, key)
    return float(result.reward.mean())


def mlp_policy():
    """Epsilon-greedy over a plain ReLU MLP: `params` = ([(W, b), ...], epsilon) (SB3's q_net at
    its final exploration rate, as SB3's `predict` acts by default and as jaxbt's rows are
    evaluated)."""
    import jax
    import jax.numpy as jnp

    def policy(params, obs, mask, key):
        weights, eps = params
        x = obs
        for i, (w, b) in enumerate(weights):
            x = x @ w + b
            if i < len(weights) - 1:
                x = jnp.maximum(x, 0.0)
        greedy = jnp.argmax(jnp.where(mask, x, -jnp.inf)).astype(jnp.int32)
        k_explore, k_pick = jax.random.split(key)
        uniform = jax.random.categorical(k_pick, jnp.where(mask, 0.0, -jnp.inf)).astype(jnp.int32)
        return jnp.where(jax.random.uniform(k_explore) < eps, uniform, greedy), {}

    return policy


# ---------------------------------------------------------------- SB3 through a gymnasium Env


def make_tree_gym_env(worlds: Any):
    """The Figure 15 tree as a gymnasium Env: the action is the Fight node's choice."""
    import gymnasium
    import jax
    import jax.numpy as jnp

    from jaxbt import action_space, flatten_observation, observation_space
    from train import thesis_trees as tt
    from train.rewards import fight_reward

    tree_desc = tt.learning_tree("5 obs", "9 actions")
    node = tree_desc.children[1]
    given = {tt.FIGHT_NODE: lambda params, obs, mask, key: (params, {})}
    tree = tt.compile_fight_tree(tree_desc, worlds.params, worlds.static, given)

    def node_obs(obs):
        return flatten_observation(node, [f.fn(obs, None) for f in node.observation])

    @jax.jit
    def reset(key):
        obs, world = worlds.reset(key)
        return node_obs(obs), obs, world, tree.init()

    @jax.jit
    def step(key, world, obs, state, action):
        out = tree.tick({tt.FIGHT_NODE: jnp.asarray(action, jnp.int32)}, state, obs, key)
        next_obs, world, term, trunc = worlds.step(key, world, out.command)
        reward = fight_reward(obs, next_obs, None)
        return node_obs(next_obs), next_obs, world, out.state, reward, term, trunc

    class TreeNodeEnv(gymnasium.Env):
        """One world; `step(a)` ticks the tree with the Fight node choosing `a`."""

        def __init__(self) -> None:
            self.observation_space = observation_space(node)
            self.action_space = action_space(node)
            self._key = None

        def reset(self, *, seed=None, options=None):
            super().reset(seed=seed)
            self._key = jax.random.key(int(self.np_random.integers(0, 2**31 - 1)))
            self._key, k = jax.random.split(self._key)
            vec, self._obs, self._world, self._state = reset(k)
            return np.asarray(vec), {}

        def step(self, action):
            self._key, k = jax.random.split(self._key)
            vec, self._obs, self._world, self._state, r, term, trunc = step(
                k, self._world, self._obs, self._state, int(action))
            return np.asarray(vec), float(r), bool(term), bool(trunc), {}

    return TreeNodeEnv()


def run_sb3(worlds: Any, total_steps: int, check_every: int, manual: float, seed: int
            ) -> dict[str, Any]:
    import jax
    import torch
    from stable_baselines3 import DQN

    from train import thesis_trees as tt
    from train.evaluate import make_evaluator
    from train.rewards import fight_reward

    torch.set_num_threads(1)
    env = make_tree_gym_env(worlds)
    model = DQN("MlpPolicy", env, seed=seed, device="cpu", verbose=0)  # SB3's defaults
    eval_tree = tt.compile_fight_tree(tt.learning_tree("5 obs", "9 actions"), worlds.params,
                                      worlds.static, {tt.FIGHT_NODE: mlp_policy()})
    evaluate = make_evaluator(eval_tree, worlds, fight_reward, EVAL_EPISODES)

    def eval_now() -> float:
        layers = [m for m in model.q_net.q_net if isinstance(m, torch.nn.Linear)]
        weights = [(m.weight.detach().numpy().T.copy(), m.bias.detach().numpy().copy())
                   for m in layers]
        eps = float(model.exploration_final_eps)
        reward, *_ = evaluate({tt.FIGHT_NODE: (weights, eps)}, jax.random.key(seed + 7))
        return float(np.mean(np.asarray(reward)))

    env.reset(seed=seed)
    env.step(0)  # compile the env's jitted step outside the timing
    eval_now()
    train_s, done, beat, best = 0.0, 0, None, -np.inf
    while done < total_steps:
        n = min(check_every, total_steps - done)
        start = time.perf_counter()
        model.learn(total_timesteps=n, reset_num_timesteps=(done == 0))
        train_s += time.perf_counter() - start
        done += n
        score = eval_now()
        best = max(best, score)
        log(f"sb3 {done} steps, {train_s:.1f} s: eval {score:.1f} (manual {manual:.1f})")
        if beat is None and score > manual:
            beat = train_s
    return {"steps": done, "train_s": train_s, "steps_per_s": done / train_s,
            "seconds_to_beat_manual": beat, "best_eval": best}


# ---------------------------------------------------------------- jaxbt


def run_jaxbt(worlds: Any, num_worlds: int, total_steps: int, eval_calls: int, manual: float,
              seed: int) -> dict[str, Any]:
    import jax

    from train import experiments as ex
    from train.evaluate import make_evaluator
    from train.rewards import fight_reward

    budget = ex.replace_budget("full", total_steps=total_steps, num_worlds=num_worlds,
                               pool_size=min(num_worlds, 1024))
    trainer = ex.make_tree_trainer(ex.learning_setup(ex.configuration("DQN 5 obs"), budget,
                                                     worlds))
    start = time.perf_counter()
    state = jax.jit(trainer.init)(jax.random.key(seed))
    update = jax.jit(trainer.update).lower(state).compile()
    evaluate = make_evaluator(trainer.tree, worlds, fight_reward, EVAL_EPISODES)
    jax.block_until_ready(evaluate(ex.evaluation_params(trainer, state.params),
                                   jax.random.key(1)))
    compile_s = time.perf_counter() - start
    calls = trainer.num_updates // trainer.config.updates_per_call
    per_call = trainer.config.steps_per_update * trainer.config.updates_per_call
    log(f"jaxbt {num_worlds} worlds: compiled in {compile_s:.1f} s; {calls} calls of "
        f"{per_call} ticks")
    train_s, beat, best = 0.0, None, -np.inf
    for i in range(calls):
        start = time.perf_counter()
        state, _ = update(state)
        jax.block_until_ready(state.env_steps)
        train_s += time.perf_counter() - start
        if (i + 1) % eval_calls == 0 or i + 1 == calls:
            reward, *_ = evaluate(ex.evaluation_params(trainer, state.params),
                                  jax.random.key(seed + 7))
            score = float(np.mean(np.asarray(reward)))
            best = max(best, score)
            log(f"jaxbt {num_worlds} worlds: {(i + 1) * per_call} ticks, {train_s:.1f} s: eval "
                f"{score:.1f} (manual {manual:.1f})")
            if beat is None and score > manual:
                beat = train_s
    steps = calls * per_call
    return {"steps": steps, "train_s": train_s, "steps_per_s": steps / train_s,
            "seconds_to_beat_manual": beat, "best_eval": best, "compile_s": compile_s}


# ---------------------------------------------------------------- main


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small budgets")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-write", action="store_true", help="do not touch BENCHMARKS.md")
    args = parser.parse_args()

    import jax

    from train import experiments as ex

    worlds = ex.exp1_worlds()
    if args.quick:
        sizes = {1024: 1024 * 8 * 8 * 8}
        sb3_steps, sb3_check = 4000, 2000
    else:
        sizes = {1024: 4 * 2**20, 4096: 8 * 2**20}
        sb3_steps, sb3_check = 100_000, 10_000
    manual = manual_mean(worlds, jax.random.key(args.seed + 3))
    log(f"manual mean reward over {EVAL_EPISODES} missions: {manual:.1f}")
    ours = {n: run_jaxbt(worlds, n, steps, 2 if args.quick else 4, manual, args.seed)
            for n, steps in sizes.items()}
    sb3 = run_sb3(worlds, sb3_steps, sb3_check, manual, args.seed)

    best_n = max(ours, key=lambda n: ours[n]["steps_per_s"])
    jaxbt_beat = [r["seconds_to_beat_manual"] for r in ours.values()
                  if r["seconds_to_beat_manual"] is not None]
    result = {
        "bench": "train_tree",
        "steps_per_s": {"jaxbt": round(ours[best_n]["steps_per_s"], 1),
                        "sb3": round(sb3["steps_per_s"], 1)},
        "seconds_to_beat_manual": {"jaxbt": round(min(jaxbt_beat), 2) if jaxbt_beat else None,
                                   "sb3": None if sb3["seconds_to_beat_manual"] is None
                                   else round(sb3["seconds_to_beat_manual"], 2)},
        "manual_mean_reward": round(manual, 1),
        "per_worlds": {str(n): {k: (None if v is None else round(v, 2)) for k, v in r.items()}
                       for n, r in ours.items()},
        "sb3_detail": {k: (None if v is None else round(v, 2)) for k, v in sb3.items()},
        "ratio_steps_per_s": round(ours[best_n]["steps_per_s"] / sb3["steps_per_s"], 1),
    }
    t_sb3, t_ours = result["seconds_to_beat_manual"]["sb3"], \
        result["seconds_to_beat_manual"]["jaxbt"]
    result["ratio_time_to_beat_manual"] = (round(t_sb3 / t_ours, 1) if t_sb3 and t_ours
                                           else None)
    print(f"steps/s: jaxbt {result['steps_per_s']['jaxbt']} ({best_n} worlds) vs SB3 "
          f"{result['steps_per_s']['sb3']}: {result['ratio_steps_per_s']}x (target 200x)")
    print(f"seconds to beat Manual ({manual:.1f}): jaxbt {t_ours}, SB3 {t_sb3} "
          f"(SB3 budget {sb3['steps']} steps)")
    if not args.no_write:
        rows = ["| run | worlds | ticks | train s | ticks/s | s to beat Manual | best eval |",
                "|---|---|---|---|---|---|---|"]
        for n, r in ours.items():
            rows.append(f"| jaxbt | {n} | {r['steps']:,} | {r['train_s']:.1f} | "
                        f"{r['steps_per_s']:,.0f} | {r['seconds_to_beat_manual']} | "
                        f"{r['best_eval']:.1f} |")
        rows.append(f"| SB3 DQN defaults | 1 | {sb3['steps']:,} | {sb3['train_s']:.1f} | "
                    f"{sb3['steps_per_s']:,.0f} | {sb3['seconds_to_beat_manual']} | "
                    f"{sb3['best_eval']:.1f} |")
        md = ("## Training the DQN 5 obs node through the tree (`benchmarks/train_tree.py`)\n\n"
              f"Manual (Figure 13) mean reward over {EVAL_EPISODES} missions: {manual:.1f}. "
              "Training time excludes compilation and evaluation.\n\n" + "\n".join(rows)
              + f"\n\nSteps/s ratio {result['ratio_steps_per_s']}x (target 200x); "
              f"time-to-beat-Manual ratio {result['ratio_time_to_beat_manual']} (target 20x).")
        _report.write_section("train_tree", md)
    _report.emit(result)


if __name__ == "__main__":
    main()
