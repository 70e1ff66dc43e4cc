"""Training the "DQN 5 obs" Fight node through the compiled tree, beside Stable-Baselines3.

jaxbt: the node trained where it sits (`train.tree_train`), 1024 and 4096 worlds at once, the
whole update (tree tick -> simulator step -> reward, then DQN) jitted. SB3: its DQN with its
own defaults on one world, through a gymnasium Env that runs the same compiled tree with the
node's choice as the action (the thesis's setup: Stable-Baselines driving the tree in Malmö,
minus Minecraft). Both train in Experiment 1's arena (`train.experiments.exp1_worlds`).

Reported: environment steps (world ticks) per second of training, compilation excluded; and the
training wall time until the node's evaluation over 50 missions (softmax of its Q-values at
`train.experiments.EXP1_TEMPERATURE`, as Experiment 1's rows are evaluated) first beats
Manual's (Figure 13's) mean reward, evaluation time excluded, null when it never does within
the budget. Each run stops at its first beat; SB3 gets at least 20x jaxbt's time to beat
Manual, so a miss is a bound.

    python benchmarks/train_tree.py [--quick]
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import _report  # noqa: E402

EVAL_EPISODES = 50
QUICK_TICKS = 1024 * 8 * 8 * 32
"""--quick: the 1024-world run's ticks (its exploration schedule; it stops at its first beat)."""
FULL_TICKS = 4 * 2**20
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
    """Softmax sampling over a plain ReLU MLP's Q-values: `params` = ([(W, b), ...],
    temperature) (SB3's q_net, in reward units; the rule jaxbt's DQN rows are evaluated by,
    `train.experiments.evaluation_params` at `EXP1_TEMPERATURE`, so both sides are judged
    alike)."""
    import jax
    import jax.numpy as jnp

    def policy(params, obs, mask, key):
        weights, temperature = params
        x = obs
        for i, (w, b) in enumerate(weights):
            x = x @ w + b
            if i < len(weights) - 1:
                x = jnp.maximum(x, 0.0)
        logits = jnp.where(mask, x / temperature, -1e9)
        return jax.random.categorical(key, logits).astype(jnp.int32), {}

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


def run_sb3(worlds: Any, budget_s: float, max_steps: int, check_every: int, manual: float,
            seed: int) -> dict[str, Any]:
    """SB3's DQN (its defaults) on one world, evaluated every `check_every` steps; stops at the
    first evaluation that beats Manual, once `budget_s` seconds of training are spent, or at
    `max_steps`."""
    import jax
    import jax.numpy as jnp
    import torch
    from stable_baselines3 import DQN

    from train import experiments as ex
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
        temperature = jnp.float32(ex.EXP1_TEMPERATURE)
        reward, *_ = evaluate({tt.FIGHT_NODE: (weights, temperature)}, jax.random.key(seed + 7))
        return float(np.mean(np.asarray(reward)))

    env.reset(seed=seed)
    env.step(0)  # compile the env's jitted step outside the timing
    eval_now()
    train_s, done, beat, best = 0.0, 0, None, -np.inf
    while done < max_steps and train_s < budget_s and beat is None:
        n = min(check_every, max_steps - done)
        start = time.perf_counter()
        model.learn(total_timesteps=n, reset_num_timesteps=(done == 0))
        train_s += time.perf_counter() - start
        done += n
        score = eval_now()
        best = max(best, score)
        log(f"sb3 {done} steps, {train_s:.1f} s (budget {budget_s:.0f} s): eval {score:.1f} "
            f"(manual {manual:.1f})")
        if score > manual:
            beat = train_s
    return {"steps": done, "train_s": train_s, "steps_per_s": done / train_s,
            "seconds_to_beat_manual": beat, "best_eval": best, "budget_s": budget_s}


# ---------------------------------------------------------------- jaxbt


def run_jaxbt(worlds: Any, num_worlds: int, total_steps: int, min_calls: int, manual: float,
              seed: int, replay_ratio: int | None = None) -> dict[str, Any]:
    """The tree-trained node (Experiment 1's DQN 5 obs settings, `total_steps` setting its
    exploration schedule), evaluated after every jitted call of `updates_per_call` updates;
    stops at the first evaluation that beats Manual once `min_calls` calls have run (enough
    for a steps/s figure), or at `total_steps`."""
    import jax

    from train import experiments as ex
    from train.evaluate import make_evaluator
    from train.rewards import fight_reward

    budget = ex.replace_budget("full", total_steps=total_steps, num_worlds=num_worlds,
                               pool_size=min(num_worlds, 1024))
    setup = ex.learning_setup(ex.configuration("DQN 5 obs"), budget, worlds)
    if replay_ratio is not None:  # gradient steps per chunk as `dqn_algorithm` sizes them
        from train.thesis_trees import FIGHT_NODE

        learner = setup.learners[FIGHT_NODE]
        chunk = num_worlds * budget.dqn_rollout_steps
        algorithm = learner.algorithm.replace(
            gradient_steps=max(4, replay_ratio * chunk // learner.algorithm.batch_size))
        setup = replace(setup, learners={FIGHT_NODE: replace(learner, algorithm=algorithm)})
    trainer = ex.make_tree_trainer(setup)
    start = time.perf_counter()
    state = jax.jit(trainer.init)(jax.random.key(seed))
    update = jax.jit(trainer.update).lower(state).compile()
    evaluate = make_evaluator(trainer.tree, worlds, fight_reward, EVAL_EPISODES)

    def eval_params(params):
        return ex.evaluation_params(trainer, params, temperature=ex.EXP1_TEMPERATURE)

    jax.block_until_ready(evaluate(eval_params(state.params),
                                   jax.random.key(1)))
    compile_s = time.perf_counter() - start
    calls = trainer.num_updates // trainer.config.updates_per_call
    per_call = trainer.config.steps_per_update * trainer.config.updates_per_call
    log(f"jaxbt {num_worlds} worlds: compiled in {compile_s:.1f} s; up to {calls} calls of "
        f"{per_call} ticks")
    train_s, beat, best, done = 0.0, None, -np.inf, 0
    for i in range(calls):
        start = time.perf_counter()
        state, _ = update(state)
        jax.block_until_ready(state.env_steps)
        train_s += time.perf_counter() - start
        done = i + 1
        if beat is None:
            reward, *_ = evaluate(eval_params(state.params),
                                  jax.random.key(seed + 7))
            score = float(np.mean(np.asarray(reward)))
            best = max(best, score)
            log(f"jaxbt {num_worlds} worlds: {done * per_call} ticks, {train_s:.1f} s: eval "
                f"{score:.1f} (manual {manual:.1f})")
            if score > manual:
                beat = train_s
        if beat is not None and done >= min_calls:
            break
    steps = done * per_call
    return {"steps": steps, "train_s": train_s, "steps_per_s": steps / train_s,
            "seconds_to_beat_manual": beat, "best_eval": best, "compile_s": compile_s}


# ---------------------------------------------------------------- main


def _round(v: Any) -> Any:
    return None if v is None else round(v, 2)


def time_ratio(t_sb3: float | None, t_ours: float | None, sb3_budget_s: float
               ) -> tuple[float | None, str]:
    """SB3's time to beat Manual over ours, or, when SB3 never beat it within its budget, the
    bound budget / ours (the true ratio is larger); with the text for the report."""
    if t_ours is None:
        return None, "None (jaxbt did not beat Manual within its budget)"
    if t_sb3 is not None:
        return round(t_sb3 / t_ours, 1), f"{t_sb3 / t_ours:.1f}x"
    bound = sb3_budget_s / t_ours
    return round(bound, 1), (f"> {bound:.1f}x (SB3 had not beaten Manual after {sb3_budget_s:.0f} "
                             "s of training, its whole budget)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small budgets")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--replay-ratio", type=int, default=None,
                        help="the node's sampled transitions per collected one (default: "
                             "Experiment 1's train.experiments.DQN_REPLAY_RATIO)")
    parser.add_argument("--no-write", action="store_true", help="do not touch BENCHMARKS.md")
    args = parser.parse_args()

    import jax

    from train import experiments as ex

    worlds = ex.exp1_worlds()
    # per worlds: the run's total ticks (it sets the exploration schedule; the run stops at the
    # first beat) and the calls it runs at least (for steps/s)
    if args.quick:
        sizes = {1024: (QUICK_TICKS, 4), 4096: (2 * QUICK_TICKS, 2)}
        sb3_floor_s, sb3_check = 30.0, 2000
    else:
        sizes = {1024: (FULL_TICKS, 8), 4096: (4 * FULL_TICKS, 8)}
        sb3_floor_s, sb3_check = 120.0, 5000
    manual = manual_mean(worlds, jax.random.key(args.seed + 3))
    log(f"manual mean reward over {EVAL_EPISODES} missions: {manual:.1f}")
    ours = {n: run_jaxbt(worlds, n, steps, min_calls, manual, args.seed, args.replay_ratio)
            for n, (steps, min_calls) in sizes.items()}
    jaxbt_beat = [r["seconds_to_beat_manual"] for r in ours.values()
                  if r["seconds_to_beat_manual"] is not None]
    t_ours = min(jaxbt_beat) if jaxbt_beat else None
    # SB3 gets at least 20x our time to beat Manual (the target ratio), so a miss is a bound
    sb3_budget_s = max(sb3_floor_s, 20.0 * (t_ours or 0.0) * 1.05)
    sb3 = run_sb3(worlds, sb3_budget_s, 10_000_000, sb3_check, manual, args.seed)

    best_n = max(ours, key=lambda n: ours[n]["steps_per_s"])
    t_sb3 = sb3["seconds_to_beat_manual"]
    ratio, ratio_text = time_ratio(t_sb3, t_ours, sb3_budget_s)
    result = {
        "bench": "train_tree",
        "steps_per_s": {"jaxbt": round(ours[best_n]["steps_per_s"], 1),
                        "sb3": round(sb3["steps_per_s"], 1)},
        "seconds_to_beat_manual": {"jaxbt": _round(t_ours), "sb3": _round(t_sb3)},
        "manual_mean_reward": round(manual, 1),
        "per_worlds": {str(n): {k: _round(v) for k, v in r.items()} for n, r in ours.items()},
        "sb3_detail": {k: _round(v) for k, v in sb3.items()},
        "ratio_steps_per_s": round(ours[best_n]["steps_per_s"] / sb3["steps_per_s"], 1),
        "ratio_time_to_beat_manual": ratio,
        "ratio_time_to_beat_manual_is_lower_bound": t_sb3 is None and t_ours is not None,
    }
    print(f"steps/s: jaxbt {result['steps_per_s']['jaxbt']} ({best_n} worlds) vs SB3 "
          f"{result['steps_per_s']['sb3']}: {result['ratio_steps_per_s']}x (target 200x)")
    print(f"seconds to beat Manual ({manual:.1f}): jaxbt {_round(t_ours)}, SB3 {_round(t_sb3)} "
          f"(SB3 budget {sb3_budget_s:.0f} s, {sb3['steps']} steps): {ratio_text} (target 20x)")
    if not args.no_write:
        rows = ["| run | worlds | ticks | train s | ticks/s | s to beat Manual | best eval |",
                "|---|---|---|---|---|---|---|"]
        for n, r in ours.items():
            rows.append(f"| jaxbt | {n} | {r['steps']:,} | {r['train_s']:.1f} | "
                        f"{r['steps_per_s']:,.0f} | {_round(r['seconds_to_beat_manual'])} | "
                        f"{r['best_eval']:.1f} |")
        rows.append(f"| SB3 DQN defaults | 1 | {sb3['steps']:,} | {sb3['train_s']:.1f} | "
                    f"{sb3['steps_per_s']:,.0f} | {_round(t_sb3)} | {sb3['best_eval']:.1f} |")
        ratio = args.replay_ratio or ex.DQN_REPLAY_RATIO
        ratio_source = ("`--replay-ratio`" if args.replay_ratio else
                        "Experiment 1's, `train.experiments.DQN_REPLAY_RATIO`")
        md = ("## Training the DQN 5 obs node through the tree (`benchmarks/train_tree.py`)\n\n"
              f"Manual (Figure 13) mean reward over {EVAL_EPISODES} missions: {manual:.1f}. "
              f"The node trains at replay ratio {ratio} ({ratio_source}). "
              "Each run is evaluated (50 missions, softmax of Q at "
              "`train.experiments.EXP1_TEMPERATURE`, Experiment 1's rule) after every "
              "jitted call and stops at its first evaluation above Manual's mean; SB3 trains for "
              "up to 20x jaxbt's "
              f"time to beat Manual (here {sb3_budget_s:.0f} s). Training time excludes "
              "compilation and evaluation.\n\n" + "\n".join(rows)
              + f"\n\nSteps/s ratio {result['ratio_steps_per_s']}x (target 200x); "
              f"time-to-beat-Manual ratio {ratio_text} (target 20x).")
        _report.write_section("train_tree", md)
    _report.emit(result)


if __name__ == "__main__":
    main()
