"""Training the "DQN 5 obs" Fight node through the compiled tree, beside Stable-Baselines3.

jaxbt: the node trained where it sits (`train.nodes.trainer`), 1024 and 4096 worlds at once, the
whole update (tree tick -> simulator step -> reward, then DQN) jitted, with the wall-time-fast
DQN settings (`train.thesis.exp1.dqn_fast_algorithm`; `--settings exp1` for Experiment 1's).
SB3: its DQN with its own defaults on one world, through a gymnasium Env that runs the same
compiled tree with the node's choice as the action (the thesis's setup: Stable-Baselines
driving the tree in Malmö, minus Minecraft). Both train in Experiment 1's arena
(`train.thesis.arenas.exp1_worlds`), `--seeds` runs each (one at 4096 worlds).

Reported: environment steps (world ticks) per second of training, compilation excluded; and the
median over seeds of the training wall time until the node's evaluation over 50 missions
(softmax of its Q-values at `train.thesis.exp1.EXP1_TEMPERATURE`, as Experiment 1's rows are
evaluated) first beats Manual's (Figure 13's) mean reward, evaluation time excluded, null when
most runs never do within the budget. Each run stops at its first beat; SB3 trains for
`SB3_STEPS` steps (the thesis's length) or at least 20x jaxbt's time to beat Manual, whichever
ends first, so a miss is a bound.

    python benchmarks/train_tree.py [--quick] [--seeds 3] [--settings fast|exp1]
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
"""--quick --settings exp1: the 1024-world run's ticks (its exploration schedule; it stops at its
first beat)."""
FAST_TICKS = 1024 * 8 * 64
"""--quick (fast settings): the 1024-world run's ticks, 64 calls of one 8-tick update."""
FULL_TICKS = 4 * 2**20
_T0 = time.perf_counter()


def log(message: str) -> None:
    print(f"[train_tree {time.perf_counter() - _T0:7.1f}s] {message}", file=sys.stderr,
          flush=True)


# ---------------------------------------------------------------- evaluation shared by both


def manual_mean(worlds: Any, key: Any) -> float:
    from train.thesis import exp1 as ex

    result = ex.evaluate_fixed(ex.configuration("Manual"), worlds, EVAL_EPISODES, key)
    return float(result.reward.mean())


def mlp_policy():
    """Softmax sampling over a plain ReLU MLP's Q-values: `params` = ([(W, b), ...],
    temperature) (SB3's q_net, in reward units; the rule jaxbt's DQN rows are evaluated by,
    `train.thesis.exp1.evaluation_params` at `EXP1_TEMPERATURE`, so both sides are judged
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
    from train.thesis import exp1 as ex
    from train.thesis.leaves import compile_fight_tree
    from train.thesis.rewards import fight_reward

    tree_desc = ex.learning_tree("5 obs", "9 actions")
    node = tree_desc.children[1]
    given = {ex.FIGHT_NODE: lambda params, obs, mask, key: (params, {})}
    tree = compile_fight_tree(tree_desc, worlds.params, worlds.static, given)

    def node_obs(obs):
        return flatten_observation(node, [f.fn(obs, None) for f in node.observation])

    @jax.jit
    def reset(key):
        obs, world = worlds.reset(key)
        return node_obs(obs), obs, world, tree.init()

    @jax.jit
    def step(key, world, obs, state, action):
        out = tree.tick({ex.FIGHT_NODE: jnp.asarray(action, jnp.int32)}, state, obs, key)
        next_obs, world, _, term, trunc, _ = worlds.step(key, world, out.command)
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


SB3_STEPS = 25_000
"""SB3's `learn(total_timesteps=...)`: the thesis's training length (its epsilon schedule, SB3's
default 10% of the total, spans the first 2,500 steps)."""


def run_sb3(worlds: Any, budget_s: float, check_every: int, manual: float,
            seeds: list[int]) -> dict[str, Any]:
    """SB3's DQN (its defaults, `learn(SB3_STEPS)`) on one world, once per seed, evaluated by a
    callback every `check_every` steps (its time excluded); a run stops at its first
    evaluation that beats Manual, once `budget_s` seconds of training are spent, or at the end
    of `learn`."""
    import jax
    import jax.numpy as jnp
    import torch
    from stable_baselines3 import DQN
    from stable_baselines3.common.callbacks import BaseCallback

    from train.nodes.evaluate import make_evaluator
    from train.thesis import exp1 as ex
    from train.thesis.leaves import compile_fight_tree
    from train.thesis.rewards import fight_reward

    torch.set_num_threads(1)
    env = make_tree_gym_env(worlds)
    eval_tree = compile_fight_tree(ex.learning_tree("5 obs", "9 actions"), worlds.params,
                                   worlds.static, {ex.FIGHT_NODE: mlp_policy()})
    evaluate = make_evaluator(eval_tree, worlds, fight_reward, EVAL_EPISODES)

    def eval_now(model: Any, seed: int) -> float:
        layers = [m for m in model.q_net.q_net if isinstance(m, torch.nn.Linear)]
        weights = [(m.weight.detach().numpy().T.copy(), m.bias.detach().numpy().copy())
                   for m in layers]
        temperature = jnp.float32(ex.EXP1_TEMPERATURE)
        reward, *_ = evaluate({ex.FIGHT_NODE: (weights, temperature)}, jax.random.key(seed + 7))
        return float(np.mean(np.asarray(reward)))

    class EvalUntilBeat(BaseCallback):
        """Every `check_every` steps: evaluate (untimed); stop at a beat or past the budget."""

        def __init__(self, seed: int) -> None:
            super().__init__()
            self.seed, self.start, self.eval_s = seed, time.perf_counter(), 0.0
            self.beat, self.best, self.train_s = None, -np.inf, 0.0

        def _on_step(self) -> bool:
            if self.num_timesteps % check_every:
                return True
            paused = time.perf_counter()
            self.train_s = paused - self.start - self.eval_s
            score = eval_now(self.model, self.seed)
            self.best = max(self.best, score)
            log(f"sb3 seed {self.seed}: {self.num_timesteps} steps, {self.train_s:.1f} s "
                f"(budget {budget_s:.0f} s): eval {score:.1f} (manual {manual:.1f})")
            self.eval_s += time.perf_counter() - paused
            if score > manual:
                self.beat = self.train_s
            return self.beat is None and self.train_s < budget_s

    runs = []
    for seed in seeds:
        model = DQN("MlpPolicy", env, seed=seed, device="cpu", verbose=0)  # SB3's defaults
        env.reset(seed=seed)
        env.step(0)  # compile the env's jitted step outside the timing
        eval_now(model, seed)
        callback = EvalUntilBeat(seed)
        model.learn(total_timesteps=SB3_STEPS, callback=callback)
        train_s = time.perf_counter() - callback.start - callback.eval_s
        runs.append({"seed": seed, "steps": model.num_timesteps, "train_s": train_s,
                     "seconds_to_beat_manual": callback.beat, "best_eval": callback.best})
    return pooled(runs, budget_s=budget_s)


# ---------------------------------------------------------------- jaxbt


def median_time(times: list[float | None]) -> float | None:
    """The median of per-seed times to beat Manual, a run that never beat counting as
    infinite (None when that is the median)."""
    ranked = sorted(np.inf if t is None else t for t in times)
    mid = ranked[len(ranked) // 2] if len(ranked) % 2 else 0.5 * (
        ranked[len(ranked) // 2 - 1] + ranked[len(ranked) // 2])
    return None if not np.isfinite(mid) else float(mid)


def pooled(runs: list[dict[str, Any]], **extra: Any) -> dict[str, Any]:
    """One side's figures from its per-seed runs: steps/s over all of them and the median
    time to beat Manual."""
    steps = sum(r["steps"] for r in runs)
    train_s = sum(r["train_s"] for r in runs)
    return {"steps": steps, "train_s": train_s, "steps_per_s": steps / train_s,
            "seconds_to_beat_manual": median_time([r["seconds_to_beat_manual"] for r in runs]),
            "runs": runs, **extra}


def run_jaxbt(worlds: Any, num_worlds: int, total_steps: int, min_calls: int, manual: float,
              seeds: list[int], settings: str, replay_ratio: int | None = None
              ) -> dict[str, Any]:
    """The tree-trained node (`settings`: "fast", `train.thesis.exp1.dqn_fast_algorithm`, one
    update per jitted call; or "exp1", Experiment 1's, 8 updates per call), compiled once and
    run once per seed, evaluated after every call. A run stops at its first evaluation that
    beats Manual once `min_calls` calls have run (enough for a steps/s figure), or at
    `total_steps`."""
    import jax

    from train.nodes.evaluate import make_evaluator
    from train.nodes.trainer import make_tree_trainer
    from train.thesis import exp1 as ex
    from train.thesis.budgets import replace_budget
    from train.thesis.exp1 import FIGHT_NODE
    from train.thesis.rewards import fight_reward

    per_call_updates = 1 if settings == "fast" else 8
    budget = replace_budget("full", total_steps=total_steps, num_worlds=num_worlds,
                            pool_size=min(num_worlds, 1024), updates_per_call=per_call_updates)
    setup = ex.learning_setup(ex.configuration("DQN 5 obs"), budget, worlds, settings)
    if replay_ratio is not None:
        learner = setup.learners[FIGHT_NODE]
        chunk = num_worlds * budget.dqn_rollout_steps
        algorithm = learner.algorithm.replace(gradient_steps=ex.replay_gradient_steps(
            replay_ratio, chunk, learner.algorithm.batch_size))
        setup = replace(setup, learners={FIGHT_NODE: replace(learner, algorithm=algorithm)})
    trainer = make_tree_trainer(setup)
    start = time.perf_counter()
    init = jax.jit(trainer.init)
    state = init(jax.random.key(seeds[0]))
    update = jax.jit(trainer.update).lower(state).compile()
    evaluate = make_evaluator(trainer.tree, worlds, fight_reward, EVAL_EPISODES)

    def eval_params(params):
        return ex.evaluation_params(trainer, params, temperature=ex.EXP1_TEMPERATURE)

    jax.block_until_ready(evaluate(eval_params(state.params), jax.random.key(1)))
    compile_s = time.perf_counter() - start
    calls = trainer.num_updates // trainer.config.updates_per_call
    per_call = trainer.config.steps_per_update * trainer.config.updates_per_call
    learner = trainer.learners[FIGHT_NODE].config
    ratio = learner.gradient_steps * learner.batch_size / trainer.config.steps_per_update
    log(f"jaxbt {num_worlds} worlds ({settings} settings, replay ratio {ratio:g}): compiled in "
        f"{compile_s:.1f} s; up to {calls} calls of {per_call} ticks")
    runs = []
    for seed in seeds:
        state = init(jax.random.key(seed))
        train_s, beat, best, done = 0.0, None, -np.inf, 0
        for i in range(calls):
            start = time.perf_counter()
            state, _ = update(state)
            jax.block_until_ready(state.env_steps)
            train_s += time.perf_counter() - start
            done = i + 1
            if beat is None:
                reward, *_ = evaluate(eval_params(state.params), jax.random.key(seed + 7))
                score = float(np.mean(np.asarray(reward)))
                best = max(best, score)
                log(f"jaxbt {num_worlds} worlds seed {seed}: {done * per_call} ticks, "
                    f"{train_s:.2f} s: eval {score:.1f} (manual {manual:.1f})")
                if score > manual:
                    beat = train_s
            if beat is not None and done >= min_calls:
                break
        runs.append({"seed": seed, "steps": done * per_call, "train_s": train_s,
                     "seconds_to_beat_manual": beat, "best_eval": best})
    return pooled(runs, compile_s=compile_s, replay_ratio=ratio)


# ---------------------------------------------------------------- main


def _round(v: Any) -> Any:
    return None if v is None else round(v, 2)


def time_ratio(t_sb3: float | None, t_ours: float | None, sb3_budget_s: float
               ) -> tuple[float | None, str]:
    """SB3's time to beat Manual over ours, or, when SB3 never beat it within its training
    (`sb3_budget_s` seconds), the bound that time / ours (the true ratio is larger); with the
    text for the report."""
    if t_ours is None:
        return None, "None (jaxbt did not beat Manual within its budget)"
    if t_sb3 is not None:
        return round(t_sb3 / t_ours, 1), f"{t_sb3 / t_ours:.1f}x"
    bound = sb3_budget_s / t_ours
    return round(bound, 1), (f"> {bound:.1f}x (SB3 had not beaten Manual after {sb3_budget_s:.0f} "
                             "s of training, the median of its runs)")


def _seconds(v: float | None) -> str:
    return "never" if v is None else f"{v:.2f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small budgets")
    parser.add_argument("--seed", type=int, default=0, help="the first of the runs' seeds")
    parser.add_argument("--seeds", type=int, default=3,
                        help="runs per side at 1024 worlds and for SB3 (median time to beat)")
    parser.add_argument("--settings", choices=("fast", "exp1"), default="fast",
                        help="the node's DQN: train.thesis.exp1.dqn_fast_algorithm (default) "
                             "or Experiment 1's dqn_algorithm")
    parser.add_argument("--replay-ratio", type=int, default=None,
                        help="the node's sampled transitions per collected one (default: the "
                             "settings' own: 2 fast, DQN_REPLAY_RATIO exp1)")
    parser.add_argument("--no-write", action="store_true", help="do not touch BENCHMARKS.md")
    args = parser.parse_args()

    import jax

    from train.thesis.arenas import exp1_worlds

    worlds = exp1_worlds()
    seeds = list(range(args.seed, args.seed + max(args.seeds, 1)))
    # per worlds: the run's total ticks (the exploration schedule; a run stops at its first
    # beat), the calls it runs at least (for steps/s) and its seeds
    fast = args.settings == "fast"
    base = (FAST_TICKS if fast else QUICK_TICKS) if args.quick else FULL_TICKS
    sizes = {1024: (base, 4, seeds), 4096: (4 * base if fast else 2 * base, 4, seeds[:1])}
    sb3_floor_s, sb3_check = 90.0, 1000
    manual = manual_mean(worlds, jax.random.key(args.seed + 3))
    log(f"manual mean reward over {EVAL_EPISODES} missions: {manual:.1f}")
    ours = {n: run_jaxbt(worlds, n, steps, min_calls, manual, run_seeds, args.settings,
                         args.replay_ratio)
            for n, (steps, min_calls, run_seeds) in sizes.items()}
    jaxbt_beat = [r["seconds_to_beat_manual"] for r in ours.values()
                  if r["seconds_to_beat_manual"] is not None]
    t_ours = min(jaxbt_beat) if jaxbt_beat else None
    # SB3 gets at least 20x our time to beat Manual (the target ratio), so a miss is a bound
    sb3_budget_s = max(sb3_floor_s, 20.0 * (t_ours or 0.0) * 1.05)
    sb3 = run_sb3(worlds, sb3_budget_s, sb3_check, manual, seeds)

    best_n = max(ours, key=lambda n: ours[n]["steps_per_s"])
    t_sb3 = sb3["seconds_to_beat_manual"]
    sb3_spent = float(np.median([r["train_s"] for r in sb3["runs"]]))
    ratio, ratio_text = time_ratio(t_sb3, t_ours, sb3_spent)
    result = {
        "bench": "train_tree",
        "steps_per_s": {"jaxbt": round(ours[best_n]["steps_per_s"], 1),
                        "sb3": round(sb3["steps_per_s"], 1)},
        "seconds_to_beat_manual": {"jaxbt": _round(t_ours), "sb3": _round(t_sb3)},
        "manual_mean_reward": round(manual, 1),
        "settings": args.settings,
        "per_worlds": {str(n): _rounded(r) for n, r in ours.items()},
        "sb3_detail": _rounded(sb3),
        "ratio_steps_per_s": round(ours[best_n]["steps_per_s"] / sb3["steps_per_s"], 1),
        "ratio_time_to_beat_manual": ratio,
        "ratio_time_to_beat_manual_is_lower_bound": t_sb3 is None and t_ours is not None,
    }
    print(f"steps/s: jaxbt {result['steps_per_s']['jaxbt']} ({best_n} worlds) vs SB3 "
          f"{result['steps_per_s']['sb3']}: {result['ratio_steps_per_s']}x (target 200x)")
    print(f"median seconds to beat Manual ({manual:.1f}): jaxbt {_round(t_ours)}, SB3 "
          f"{_round(t_sb3)} (SB3 budget {sb3_budget_s:.0f} s a seed): {ratio_text} (target 20x)")
    if not args.no_write:
        rows = ["| run | worlds | seed | ticks | train s | ticks/s | s to beat Manual | "
                "best eval |", "|---|---|---|---|---|---|---|---|"]
        for n, r in ours.items():
            for run in r["runs"]:
                rows.append(f"| jaxbt | {n} | {run['seed']} | {run['steps']:,} | "
                            f"{run['train_s']:.2f} | {run['steps'] / run['train_s']:,.0f} | "
                            f"{_seconds(run['seconds_to_beat_manual'])} | "
                            f"{run['best_eval']:.1f} |")
        for run in sb3["runs"]:
            rows.append(f"| SB3 DQN defaults | 1 | {run['seed']} | {run['steps']:,} | "
                        f"{run['train_s']:.1f} | {run['steps'] / run['train_s']:,.0f} | "
                        f"{_seconds(run['seconds_to_beat_manual'])} | {run['best_eval']:.1f} |")
        ratio_used = ours[1024]["replay_ratio"]
        settings_text = ("`train.thesis.exp1.dqn_fast_algorithm` (plain DQN on the unscaled "
                         "reward, lr 1e-3, batches of 512, one update of 8 ticks per jitted "
                         "call)" if fast else "Experiment 1's `train.thesis.exp1.dqn_algorithm` "
                         "(8 updates of 8 ticks per jitted call)")
        md = ("## Training the DQN 5 obs node through the tree (`benchmarks/train_tree.py`)\n\n"
              f"Manual (Figure 13) mean reward over {EVAL_EPISODES} missions: {manual:.1f}. "
              f"The node trains with {settings_text}, at replay ratio {ratio_used:g}. "
              "Each run is evaluated (50 missions, softmax of Q at "
              "`train.thesis.exp1.EXP1_TEMPERATURE`, Experiment 1's rule) after every "
              f"jitted call (SB3, `learn({SB3_STEPS:,})` as the thesis trained: every {sb3_check} "
              "steps, by a callback) and stops at its first evaluation "
              "above Manual's mean. A side's time to beat Manual is the median over its seeds "
              "at its best world count (a run that never beat counts as infinite); SB3 trains "
              f"for its `learn` or up to 20x jaxbt's time per seed, whichever ends first (here "
              f"{sb3_budget_s:.0f} s). Training time "
              "excludes compilation and evaluation; steps/s pools a world count's runs.\n\n"
              + "\n".join(rows)
              + f"\n\nSteps/s ratio {result['ratio_steps_per_s']}x (jaxbt at {best_n} worlds; "
              f"target 200x); median time-to-beat-Manual ratio {ratio_text} (target 20x).")
        _report.write_section("train_tree", md)
    _report.emit(result)


def _rounded(r: dict[str, Any]) -> dict[str, Any]:
    return {k: ([_rounded(x) for x in v] if k == "runs" else _round(v)) for k, v in r.items()}


if __name__ == "__main__":
    main()
