"""PPO and DQN on CartPole-v1: our jitted trainers beside Stable-Baselines3 (PyTorch) and sbx (JAX).

Two comparisons, in one run:
(a) same hyperparameters, throughput: SB3's PPO defaults with 8 environments (n_steps 2048,
    10 epochs of minibatch 64, 64-64 tanh actor and critic) and SB3's DQN with the rl-zoo CartPole
    settings (256-256 ReLU, 128 gradient steps of 64 samples every 256 env steps), each library at
    exactly those settings. Env steps per second of training over a fresh run of N steps, in a
    warmed process (compilation excluded; reported apart), plus GFLOP/s of the gradient updates.
(b) each library at its best known CartPole settings: wall time to reach a mean greedy return of
    475 over 20 episodes (checked at regular intervals; evaluation time excluded, compilation and
    everything else included), null where the budget runs out first.
Final evaluation: 100 greedy episodes of the model trained in (b). Ours trains on gymnax's
CartPole-v1, SB3 and sbx on gymnasium's (same dynamics and 500-step limit).
Then a profile of our updates alone: time per update and per gradient step, model FLOPs, GFLOP/s
against the machine's fp32 peak estimated from /proc/cpuinfo.

    python benchmarks/train.py [--quick]      # needs the `bench` extra for SB3/sbx
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import _report  # noqa: E402

TARGET = 475.0
CHECK_EPISODES = 20
FINAL_EPISODES = 100
PEERS = ("sb3", "sbx")
_T0 = time.perf_counter()


def log(message: str) -> None:
    """Progress on stderr (the JSON line stays the last line of stdout)."""
    print(f"[train bench {time.perf_counter() - _T0:7.1f}s] {message}", file=sys.stderr, flush=True)


@dataclass
class Result:
    """One library's run: what the JSON line and the tables report."""

    steps: int = 0
    train_s: float = float("nan")  # timed training, compilation excluded
    wall_s: float = float("nan")  # including compilation / model construction
    compile_s: float = 0.0
    eval_return: float | None = None
    seconds_to_475: float | None = None
    steps_to_475: int | None = None
    gflops: float | None = None
    notes: list[str] = field(default_factory=list)

    @property
    def steps_per_s(self) -> float:
        return self.steps / self.train_s


# ---------------------------------------------------------------------------- configurations
# SB3 PPO defaults (stable_baselines3.PPO signature), as run with 8 environments.
SB3_PPO_DEFAULTS = dict(
    learning_rate=3e-4,
    n_steps=2048,
    batch_size=64,
    n_epochs=10,
    gamma=0.99,
    gae_lambda=0.95,
    clip_range=0.2,
    ent_coef=0.0,
    vf_coef=0.5,
    max_grad_norm=0.5,
)
# rl-baselines3-zoo hyperparams/dqn.yml, CartPole-v1 (n_timesteps 5e4).
ZOO_DQN = dict(
    learning_rate=2.3e-3,
    batch_size=64,
    buffer_size=100_000,
    learning_starts=1000,
    gamma=0.99,
    target_update_interval=10,
    train_freq=256,
    gradient_steps=128,
    exploration_fraction=0.16,
    exploration_final_eps=0.04,
)
ZOO_DQN_NET = [256, 256]
# rl-baselines3-zoo hyperparams/ppo.yml, CartPole-v1 (8 envs, n_timesteps 1e5, lin_ schedules).
ZOO_PPO = dict(
    n_steps=32,
    batch_size=256,
    gae_lambda=0.8,
    gamma=0.98,
    n_epochs=20,
    ent_coef=0.0,
)
ZOO_PPO_LR, ZOO_PPO_CLIP = 1e-3, 0.2


def ours_ppo_same(steps: int):
    from train.ppo import PPOConfig

    d = SB3_PPO_DEFAULTS
    rollout = 8 * d["n_steps"]
    return PPOConfig(
        total_timesteps=steps,
        num_envs=8,
        n_steps=d["n_steps"],
        num_minibatches=rollout // d["batch_size"],
        update_epochs=d["n_epochs"],
        learning_rate=d["learning_rate"],
        anneal_lr=False,
        gamma=d["gamma"],
        gae_lambda=d["gae_lambda"],
        clip_eps=d["clip_range"],
        clip_value=None,
        ent_coef=d["ent_coef"],
        vf_coef=d["vf_coef"],
        max_grad_norm=d["max_grad_norm"],
        adam_eps=1e-5,
        widths=(64, 64),
        activation="tanh",
        shared_torso=False,
    )


def ours_dqn_same(steps: int):
    from train.dqn import DQNConfig

    z = ZOO_DQN
    return DQNConfig(
        total_timesteps=steps,
        num_envs=1,
        buffer_size=z["buffer_size"],
        learning_rate=z["learning_rate"],
        batch_size=z["batch_size"],
        gamma=z["gamma"],
        learning_starts=z["learning_starts"],
        train_freq=z["train_freq"],
        gradient_steps=z["gradient_steps"],
        target_update_interval=z["target_update_interval"],
        tau=1.0,
        exploration_fraction=z["exploration_fraction"],
        exploration_initial_eps=1.0,
        exploration_final_eps=z["exploration_final_eps"],
        double_q=False,
        dueling=False,
        max_grad_norm=10.0,
        adam_eps=1e-8,
        widths=tuple(ZOO_DQN_NET),
        activation="relu",
        updates_per_call=1,
    )


# ---------------------------------------------------------------------------- FLOP model
def mlp_macs(sizes: list[int]) -> int:
    """Multiply-accumulates of one sample through dense layers of these sizes."""
    return sum(a * b for a, b in zip(sizes[:-1], sizes[1:], strict=False))


def ppo_flops_per_sample_step(widths=(64, 64), obs=4, actions=2) -> float:
    """Forward + backward (3x forward) of actor and critic for one sample of one minibatch."""
    macs = mlp_macs([obs, *widths, actions]) + mlp_macs([obs, *widths, 1])
    return 3 * 2 * macs


def dqn_flops_per_grad_step(batch: int, widths=(256, 256), obs=4, actions=2, double=False):
    """Online forward+backward on obs (3 passes), target forward on next obs (1), and for double
    Q an online forward on next obs (1, no gradient)."""
    passes = 3 + 1 + int(double)
    return passes * 2 * batch * mlp_macs([obs, *widths, actions])


def cpu_peak_gflops() -> tuple[float, str]:
    """fp32 FMA peak of all cores: cores x FMA units x lanes x 2 x clock, from /proc/cpuinfo."""
    info = Path("/proc/cpuinfo").read_text() if Path("/proc/cpuinfo").exists() else ""
    first = info.split("\n\n")[0]
    fields = dict(
        (k.strip(), v.strip()) for k, _, v in (line.partition(":") for line in first.splitlines())
    )
    flags = set(fields.get("flags", "").split())
    mhz = float(fields.get("cpu MHz", "2000"))
    cores = os.cpu_count() or 1
    vendor, family = fields.get("vendor_id", ""), int(fields.get("cpu family", "0") or 0)
    model = int(fields.get("model", "0") or 0)
    if "avx512f" in flags:
        lanes, units, what = 16, 2, "AVX-512"
    elif "fma" in flags and "avx2" in flags:
        lanes, units, what = 8, 2, "AVX2"
        if vendor == "AuthenticAMD" and family == 23 and model < 0x30:
            lanes, what = 4, "AVX2 on Zen 1's 128-bit FMA pipes"
    else:
        lanes, units, what = 4, 1, "SSE"
    peak = cores * units * lanes * 2 * mhz / 1e3
    return (
        peak,
        f"{cores} cores x {units} FMA x {lanes} fp32 lanes x 2 x {mhz / 1e3:.2f} GHz ({what})",
    )


# ---------------------------------------------------------------------------- ours
def cartpole():
    from train.envs import make_gymnax

    return make_gymnax("CartPole-v1")


def ours_throughput(make_train, config, repeats: int) -> Result:
    """Compile the whole run ahead of time, then time complete runs from fresh keys."""
    import jax

    env, params = cartpole()
    start = time.perf_counter()
    trainer = make_train(config, env, params)
    compiled = jax.jit(trainer.train).lower(jax.random.key(0)).compile()
    compile_s = time.perf_counter() - start
    times, state = [], None
    for i in range(repeats):
        t = time.perf_counter()
        state, _ = compiled(jax.random.key(i))
        jax.block_until_ready(state.params)
        times.append(time.perf_counter() - t)
    res = Result(steps=int(state.env_steps), train_s=float(np.median(times)), compile_s=compile_s)
    res.wall_s = compile_s + times[0]
    res.eval_return = float(
        trainer.evaluate(state.params, jax.random.key(99), FINAL_EPISODES).mean()
    )
    return res


def ours_to_target(make_train, config, eval_every_updates: int) -> Result:
    """Train chunk by chunk, checking the greedy return; the clock stops during evaluations."""
    import jax

    env, params = cartpole()
    config = config.replace(updates_per_call=eval_every_updates)
    trainer = make_train(config, env, params)
    evaluate = trainer.evaluate
    start = time.perf_counter()
    state = jax.jit(trainer.init)(jax.random.key(0))
    update = jax.jit(trainer.update, donate_argnums=0)
    paused, res = 0.0, Result()
    for chunk in range(trainer.num_updates // eval_every_updates):
        state, _ = update(state)
        jax.block_until_ready(state.params)
        t = time.perf_counter()
        mean = float(
            evaluate(
                state.params, jax.random.fold_in(jax.random.key(1), chunk), CHECK_EPISODES
            ).mean()
        )
        paused += time.perf_counter() - t
        if mean >= TARGET and res.seconds_to_475 is None:
            res.seconds_to_475 = time.perf_counter() - start - paused
            res.steps_to_475 = int(state.env_steps)
            break
    res.wall_s = time.perf_counter() - start - paused
    res.steps = int(state.env_steps)
    res.eval_return = float(evaluate(state.params, jax.random.key(99), FINAL_EPISODES).mean())
    return res


def profile_ours(quick: bool) -> dict[str, Any]:
    """Time the gradient updates alone on fixed data: PPO's epochs over one rollout, DQN's
    128 gradient steps; FLOPs from the MLP sizes, cross-checked with XLA's count of one step."""
    import jax
    import jax.numpy as jnp

    from train import dqn, ppo
    from train.envs import ActionSpec
    from train.types import Transition

    env, params = cartpole()
    spec = ActionSpec.from_space(env.action_space(params))
    repeats = 2 if quick else 7
    out: dict[str, Any] = {}

    def transitions(key, shape):
        k1, k2, k3 = jax.random.split(key, 3)
        obs = jax.random.normal(k1, (*shape, 4))
        flag = jnp.zeros(shape, bool)
        mask = jnp.ones((*shape, 2), bool)
        return Transition(
            obs,
            jax.random.randint(k2, shape, 0, 2),
            jax.random.normal(k3, shape),
            flag,
            flag,
            obs[..., ::-1],
            mask,
            mask,
        )

    ppo_configs = {"ppo_sb3_defaults": ours_ppo_same(8 * 2048)}
    if not quick:
        ppo_configs["ppo_128x4x4"] = ours_ppo_same(8 * 2048).replace(
            n_steps=128, num_minibatches=4, update_epochs=4, total_timesteps=8 * 128
        )
    for name, config in ppo_configs.items():
        network, tx = ppo.make_network(config, spec), ppo.make_optimizer(config)
        net = network.init(jax.random.key(0), jnp.zeros(4))
        opt = tx.init(net)
        tr = transitions(jax.random.key(1), (config.n_steps, config.num_envs))
        shape = (config.n_steps, config.num_envs)
        rollout = ppo.Rollout(tr, -jnp.ones(shape) * 0.69, jnp.zeros(shape))

        def update(net, opt, rollout, key, network=network, tx=tx, config=config):
            return ppo.update_from_rollout(network, spec, config, tx, net, opt, rollout, key)

        fn = jax.jit(update)
        jax.block_until_ready(fn(net, opt, rollout, jax.random.key(2)))
        seconds = _report.median_seconds(
            lambda fn=fn, net=net, opt=opt, rollout=rollout: jax.block_until_ready(
                fn(net, opt, rollout, jax.random.key(2))
            ),
            repeats,
        )
        grad_steps = config.update_epochs * config.num_minibatches
        flops = grad_steps * config.minibatch_size * ppo_flops_per_sample_step()
        out[name] = {
            "samples": config.batch_size,
            "grad_steps": grad_steps,
            "minibatch": config.minibatch_size,
            "update_ms": seconds * 1e3,
            "us_per_grad_step": seconds / grad_steps * 1e6,
            "gflops": flops / seconds / 1e9,
            "env_steps_per_s_bound": config.batch_size / seconds,
        }

    config = ours_dqn_same(256 * 8)
    network, tx = dqn.make_network(config, spec), dqn.make_optimizer(config)
    net = network.init(jax.random.key(0), jnp.zeros(4))
    opt = tx.init(net)
    batches = transitions(jax.random.key(3), (config.gradient_steps, config.batch_size))

    def dqn_steps(net, opt, batches):
        def step(carry, batch):
            p, o = carry
            p, o, m = dqn.update_from_batch(network, spec, config, tx, p, net, o, batch)
            return (p, o), m["loss"]

        return jax.lax.scan(step, (net, opt), batches)

    fn = jax.jit(dqn_steps)
    jax.block_until_ready(fn(net, opt, batches))
    seconds = _report.median_seconds(lambda: jax.block_until_ready(fn(net, opt, batches)), repeats)
    flops = config.gradient_steps * dqn_flops_per_grad_step(config.batch_size)
    one = jax.tree.map(lambda x: x[0], batches)
    xla = _xla_flops(
        lambda n, o, b: dqn.update_from_batch(network, spec, config, tx, n, n, o, b), net, opt, one
    )
    out["dqn_zoo"] = {
        "grad_steps": config.gradient_steps,
        "batch": config.batch_size,
        "update_ms": seconds * 1e3,
        "us_per_grad_step": seconds / config.gradient_steps * 1e6,
        "gflops": flops / seconds / 1e9,
        "model_mflop_per_grad_step": flops / config.gradient_steps / 1e6,
        "xla_mflop_per_grad_step": None if xla is None else xla / 1e6,
        "env_steps_per_s_bound": config.train_freq / seconds,
    }
    return out


def _xla_flops(fn, *args) -> float | None:
    import jax

    try:
        cost = jax.jit(fn).lower(*args).compile().cost_analysis()
    except Exception:  # cost analysis is best-effort across jax versions
        return None
    if isinstance(cost, list | tuple):
        cost = cost[0] if cost else {}
    return float(cost.get("flops", 0.0)) or None


# ---------------------------------------------------------------------------- SB3 / sbx
def peer_module(lib: str):
    try:
        if lib == "sb3":
            import stable_baselines3 as module
        else:
            import sbx as module
    except ImportError as err:
        return None, f"{lib} not installed ({err.name}); `pip install -e .[bench]`"
    return module, None


def _eval_env(n: int):
    from stable_baselines3.common.env_util import make_vec_env

    return make_vec_env("CartPole-v1", n_envs=min(n, 10), seed=123)


def _evaluate(model, env, n_episodes: int) -> float:
    from stable_baselines3.common.evaluation import evaluate_policy

    mean, _ = evaluate_policy(model, env, n_eval_episodes=n_episodes, deterministic=True)
    return float(mean)


def _threshold_callback(check_every: int, clock: dict):
    from stable_baselines3.common.callbacks import BaseCallback

    eval_env = _eval_env(CHECK_EPISODES)

    class StopAt475(BaseCallback):
        """Evaluate every `check_every` env steps, off the clock; stop once the mean hits 475."""

        def __init__(self):
            super().__init__()
            self.last = 0

        def _on_step(self) -> bool:
            if self.num_timesteps - self.last < check_every:
                return True
            self.last = self.num_timesteps
            t = time.perf_counter()
            mean = _evaluate(self.model, eval_env, CHECK_EPISODES)
            clock["paused"] += time.perf_counter() - t
            if mean >= TARGET:
                clock["reached"] = time.perf_counter() - clock["start"] - clock["paused"]
                clock["steps"] = self.num_timesteps
                return False
            return True

    return StopAt475()


def peer_model(lib: str, algo: str, settings: str, seed: int = 0):
    """A fresh SB3 or sbx model of CartPole-v1 with the named settings ("same" or "best")."""
    from stable_baselines3.common.env_util import make_vec_env

    module, _ = peer_module(lib)
    extra = {"device": "cpu"} if lib == "sb3" else {}
    if algo == "ppo":
        env = make_vec_env("CartPole-v1", n_envs=8, seed=seed)
        if settings == "same":
            kwargs = dict(SB3_PPO_DEFAULTS)
        else:
            kwargs = dict(
                ZOO_PPO,
                learning_rate=lambda p: p * ZOO_PPO_LR,
                clip_range=lambda p: p * ZOO_PPO_CLIP,
            )
        return module.PPO("MlpPolicy", env, seed=seed, verbose=0, **kwargs, **extra)
    env = make_vec_env("CartPole-v1", n_envs=1, seed=seed)
    return module.DQN(
        "MlpPolicy",
        env,
        seed=seed,
        verbose=0,
        **ZOO_DQN,
        policy_kwargs={"net_arch": ZOO_DQN_NET},
        **extra,
    )


def peer_throughput(lib: str, algo: str, steps: int, warmup_steps: int) -> Result:
    """Time a fresh model's run of `steps`; for sbx, after a throwaway model compiled its jits."""
    start = time.perf_counter()
    if lib == "sbx":
        peer_model(lib, algo, "same", seed=1).learn(warmup_steps)
    warm = time.perf_counter() - start
    model = peer_model(lib, algo, "same")
    t = time.perf_counter()
    model.learn(steps)
    train_s = time.perf_counter() - t
    res = Result(steps=steps, train_s=train_s, compile_s=warm, wall_s=warm + train_s)
    res.eval_return = _evaluate(model, _eval_env(FINAL_EPISODES), FINAL_EPISODES)
    return res


def peer_to_target(lib: str, algo: str, budget: int, check_every: int) -> Result:
    clock = {"start": time.perf_counter(), "paused": 0.0, "reached": None, "steps": None}
    model = peer_model(lib, algo, "best")
    model.learn(budget, callback=_threshold_callback(check_every, clock))
    res = Result(steps=int(model.num_timesteps))
    res.wall_s = time.perf_counter() - clock["start"] - clock["paused"]
    res.seconds_to_475, res.steps_to_475 = clock["reached"], clock["steps"]
    res.eval_return = _evaluate(model, _eval_env(FINAL_EPISODES), FINAL_EPISODES)
    return res


# ---------------------------------------------------------------------------- report
def fmt(x, digits=3) -> str:
    if x is None or (isinstance(x, float) and not np.isfinite(x)):
        return "—"
    if isinstance(x, int):
        return str(x)
    return f"{x:.{digits}g}"


def markdown(
    same: dict, best: dict, profile: dict, peak: tuple[float, str], budgets: dict, notes: list[str]
) -> str:
    lines = [
        "## Training: PPO and DQN on CartPole-v1 beside Stable-Baselines3 and sbx",
        "",
        "(a) Same hyperparameters: SB3's PPO defaults with 8 envs (n_steps 2048, 10 epochs of "
        "minibatch 64, 64-64 tanh) and the rl-zoo DQN settings (256-256 ReLU, 128 gradient steps "
        "of 64 every 256 env steps). Env steps/s over a fresh run, compilation excluded "
        "(it is in `wall s`).",
        "",
        "| run | env steps | steps/s | wall s (incl. compile) | compile/warm-up s | "
        "update GFLOP/s | eval return |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, r in same.items():
        lines.append(
            f"| {name} | {r.steps} | {fmt(r.steps_per_s)} | {fmt(r.wall_s)} | "
            f"{fmt(round(r.compile_s, 2))} | {fmt(r.gflops)} | {fmt(r.eval_return)} |"
        )
    lines += [
        "",
        f"(b) Best known settings, time to a greedy mean return of {TARGET:g} over "
        f"{CHECK_EPISODES} episodes (evaluation off the clock; compilation on it). Ours: "
        "`PPOConfig.cartpole()`, `DQNConfig.cartpole()`; SB3/sbx: rl-zoo CartPole-v1. "
        f"Budgets: {budgets}. Eval return: {FINAL_EPISODES} greedy episodes after training.",
        "",
        "| run | seconds to 475 | env steps to 475 | env steps run | wall s | eval return |",
        "|---|---|---|---|---|---|",
    ]
    for name, r in best.items():
        lines.append(
            f"| {name} | {fmt(r.seconds_to_475)} | {fmt(r.steps_to_475)} | {r.steps} | "
            f"{fmt(r.wall_s)} | {fmt(r.eval_return)} |"
        )
    lines += [
        "",
        f"Ratios: {ratio_text(same, best)}",
        "",
        f"Profile of our updates alone (fp32 peak estimate {peak[0]:.0f} GFLOP/s = {peak[1]}):",
        "",
        "| update | grad steps x minibatch | ms per update | us per grad step | "
        "GFLOP/s | % of peak | env steps/s bound |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, p in profile.items():
        mb = p.get("minibatch", p.get("batch"))
        lines.append(
            f"| {name} | {p['grad_steps']} x {mb} | {fmt(p['update_ms'])} | "
            f"{fmt(p['us_per_grad_step'])} | {fmt(p['gflops'])} | "
            f"{100 * p['gflops'] / peak[0]:.1f} | {fmt(p['env_steps_per_s_bound'])} |"
        )
    dq = profile.get("dqn_zoo", {})
    if dq.get("xla_mflop_per_grad_step"):
        lines.append(
            f"\nDQN FLOP model: {dq['model_mflop_per_grad_step']:.1f} MFLOP per gradient "
            f"step (4 MLP passes of 64 samples: forward+backward on obs, target on next obs); "
            f"XLA counts "
            f"{dq['xla_mflop_per_grad_step']:.1f}."
        )
    if notes:
        lines += ["", "Notes: " + " ".join(notes)]
    return "\n".join(lines)


def ratio_text(same: dict, best: dict) -> str:
    parts = []
    for algo, goal in (("ppo", 50), ("dqn", 3)):
        ours, peer = same.get(algo), same.get(f"sb3_{algo}")
        if ours and peer:
            parts.append(
                f"{algo} steps/s vs SB3 = {ours.steps_per_s / peer.steps_per_s:.1f}x "
                f"(target >= {goal}x)"
            )
    for algo in ("ppo", "dqn"):
        ours, peer = best.get(algo), best.get(f"sb3_{algo}")
        if ours and peer:
            if ours.seconds_to_475 and peer.seconds_to_475:
                parts.append(
                    f"{algo} time to 475: SB3 / ours = "
                    f"{peer.seconds_to_475 / ours.seconds_to_475:.1f}x (target >= 20x)"
                )
            else:
                parts.append(
                    f"{algo} time to 475: ours {fmt(ours.seconds_to_475)} s, "
                    f"SB3 {fmt(peer.seconds_to_475)} s (target >= 20x shorter)"
                )
    return "; ".join(parts)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="fewer steps, under a minute")
    args = parser.parse_args()
    quick = args.quick

    import jax

    jax.config.update("jax_enable_compilation_cache", False)  # compile times must be real
    try:
        import torch

        # One intra-op thread: faster for 64-unit MLPs than two, and robust to a busy machine.
        torch.set_num_threads(1)
    except ImportError:
        pass

    from train import dqn, ppo

    notes: list[str] = []
    libs = []
    for lib in PEERS:
        module, why = peer_module(lib)
        if module is None:
            notes.append(why + ".")
        else:
            libs.append(lib)

    # (b) first, so that (a)'s warm-up cannot hide anyone's compilation in (b).
    best: dict[str, Result] = {}
    budgets = {
        "ours_ppo": ppo.PPOConfig.cartpole().total_timesteps,
        "ours_dqn": dqn.DQNConfig.cartpole().total_timesteps,
        "peer_ppo": 100_000,
        "peer_dqn": 100_000,
    }
    log("(b) ours ppo")
    best["ppo"] = ours_to_target(ppo.make_train, ppo.PPOConfig.cartpole(), eval_every_updates=5)
    log(f"(b) ours ppo done: {best['ppo']}")
    if quick:
        notes.append("--quick: DQN's and the peers' time to 475 not run (null).")
    else:
        dqn_best = dqn.DQNConfig.cartpole()
        best["dqn"] = ours_to_target(dqn.make_train, dqn_best, dqn_best.updates_per_call)
        for lib in libs:
            log(f"(b) {lib}")
            best[f"{lib}_ppo"] = peer_to_target(lib, "ppo", budgets["peer_ppo"], 4096)
            best[f"{lib}_dqn"] = peer_to_target(lib, "dqn", budgets["peer_dqn"], 2048)

    # (a) same hyperparameters.
    ppo_steps = 8 * 2048 * (1 if quick else 3)
    dqn_steps = 256 * (8 if quick else 40)
    same: dict[str, Result] = {}
    log(f"(b) done: {best}; (a) ours")
    same["ppo"] = ours_throughput(ppo.make_train, ours_ppo_same(ppo_steps), 1 if quick else 3)
    same["dqn"] = ours_throughput(dqn.make_train, ours_dqn_same(dqn_steps), 1 if quick else 3)
    for lib in libs:
        log(f"(a) {lib}; so far {same}")
        same[f"{lib}_ppo"] = peer_throughput(lib, "ppo", ppo_steps, warmup_steps=8 * 2048)
        same[f"{lib}_dqn"] = peer_throughput(lib, "dqn", dqn_steps, warmup_steps=1024 + 256)
    for name, r in same.items():
        if name.endswith("ppo"):
            rollouts = r.steps / (8 * 2048)
            flops = rollouts * 10 * 8 * 2048 * ppo_flops_per_sample_step()
        else:
            learning = max(r.steps - ZOO_DQN["learning_starts"], 0) // 256
            flops = learning * 128 * dqn_flops_per_grad_step(64)
        r.gflops = flops / r.train_s / 1e9

    log(f"(a) done: {same}; profile")
    profile = profile_ours(quick)
    peak = cpu_peak_gflops()
    _report.write_section("train", markdown(same, best, profile, peak, budgets, notes))

    keys = ["ppo", "dqn"] + [f"{lib}_{a}" for lib in libs for a in ("ppo", "dqn")]
    for lib in ("sb3",):
        if lib not in libs:
            keys += [f"{lib}_ppo", f"{lib}_dqn"]

    def get(table, key, attr):
        r = table.get(key)
        value = None if r is None else getattr(r, attr)
        return None if value is None or not np.isfinite(value) else round(float(value), 3)

    result = {
        "bench": "train",
        "steps_per_s": {k: get(same, k, "steps_per_s") for k in keys},
        # From the best-settings runs (b); where (b) was not run (--quick), from the runs of (a).
        "eval_return": {
            k: get(best, k, "eval_return") if k in best else get(same, k, "eval_return")
            for k in keys
        },
        "seconds_to_475": {k: get(best, k, "seconds_to_475") for k in keys},
        "wall_s_same_hparams": {k: get(same, k, "wall_s") for k in keys},
        "gflops_same_hparams": {k: get(same, k, "gflops") for k in keys},
        "ratios": {},
        "profile": {
            k: {n: (round(v, 3) if isinstance(v, float) else v) for n, v in p.items()}
            for k, p in profile.items()
        },
        "peak_gflops": round(peak[0], 1),
        "quick": quick,
    }
    for algo in ("ppo", "dqn"):
        ours, sb3 = result["steps_per_s"].get(algo), result["steps_per_s"].get(f"sb3_{algo}")
        if ours and sb3:
            result["ratios"][f"{algo}_steps_per_s_vs_sb3"] = round(ours / sb3, 2)
        t_ours = result["seconds_to_475"].get(algo)
        t_sb3 = result["seconds_to_475"].get(f"sb3_{algo}")
        if t_ours and t_sb3:
            result["ratios"][f"{algo}_time_to_475_sb3_over_ours"] = round(t_sb3 / t_ours, 2)
    print(ratio_text(same, best))
    _report.emit(result)


if __name__ == "__main__":
    main()
