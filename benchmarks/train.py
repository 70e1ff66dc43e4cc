"""PPO and DQN on CartPole-v1: our jitted trainers beside Stable-Baselines3 (PyTorch) and sbx (JAX).

Two comparisons, in one run:
(a) same hyperparameters, throughput, each library at exactly the same settings: PPO with 8
    environments at PureJaxRL's shape (128 steps, 4 epochs of 4 minibatches, 64-64 tanh) and at
    SB3's defaults (n_steps 2048, 10 epochs of minibatch 64), and DQN at the rl-zoo CartPole
    settings (256-256 ReLU, 128 gradient steps of 64 samples every 256 env steps). Env steps per
    second of training over a fresh run of N steps, in a warmed process (compilation excluded;
    reported apart), plus GFLOP/s of the gradient updates.
(b) each library at its best known CartPole settings: wall time to reach a mean greedy return of
    475 over 20 episodes (checked at regular intervals; evaluation time excluded, compilation and
    everything else included), null where the budget runs out first. Ours cold (empty compilation
    cache) and warm (persistent cache filled by the cold run); a peer that misses 475 in its
    usual step budget trains on until min(--peer-time-cap, 20x our cold time).
Final evaluation: 100 greedy episodes of the model trained in (b). Ours trains on gymnax's
CartPole-v1, SB3 and sbx on gymnasium's (same dynamics and 500-step limit).
Then a profile of our updates alone: time per update and per gradient step, model FLOPs, GFLOP/s
against the machine's fp32 peak estimated from /proc/cpuinfo.

    python benchmarks/train.py [--quick]      # needs the `bench` extra for SB3/sbx
    python benchmarks/train.py --purejaxrl    # only PPO at PureJaxRL's CartPole configuration
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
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
# PureJaxRL's CartPole PPO shape (8 envs, 128 steps, 4 epochs of 4 minibatches, 64-64 tanh),
# written as SB3 arguments so both libraries run exactly it (constant learning rate in both).
PUREJAX_PPO = dict(
    learning_rate=2.5e-4,
    n_steps=128,
    batch_size=256,
    n_epochs=4,
    gamma=0.99,
    gae_lambda=0.95,
    clip_range=0.2,
    ent_coef=0.01,
    vf_coef=0.5,
    max_grad_norm=0.5,
)
PPO_SETTINGS = {"128x4x4": PUREJAX_PPO, "sb3_defaults": SB3_PPO_DEFAULTS}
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

# PureJaxRL's own CartPole PPO configuration (its ppo.py: 4 envs x 128 steps, 4 epochs of 4
# minibatches, 64-64 tanh actor and critic, lr 2.5e-4 annealed, 500k steps). PureJaxRL is not a
# package, so its code stays out of this project; its rate is the figure measured on this kind
# of machine (2 cores; one jit of the whole run, compilation excluded, median of 3 seeds).
PUREJAXRL_STEPS_PER_S = (0.95e5, 1.17e5)
PUREJAXRL_SEEDS = 3


def purejaxrl_config():
    """Our PPOConfig at exactly PureJaxRL's CartPole settings."""
    from train.algos.ppo import PPOConfig

    return PPOConfig(
        total_timesteps=500_000, num_envs=4, n_steps=128, num_minibatches=4, update_epochs=4,
        learning_rate=2.5e-4, anneal_lr=True, gamma=0.99, gae_lambda=0.95, clip_eps=0.2,
        clip_value=0.2, ent_coef=0.01, vf_coef=0.5, max_grad_norm=0.5, adam_eps=1e-5,
        normalize_advantages=True, widths=(64, 64), activation="tanh", shared_torso=False,
    )


# PureJaxRL's own settings for `purejaxrl/ppo.py` on CartPole-v1 (its __main__ block, DEBUG off),
# for a side-by-side run when a checkout is given (`--purejaxrl-src`).
PUREJAXRL_CONFIG = {
    "LR": 2.5e-4, "NUM_ENVS": 4, "NUM_STEPS": 128, "TOTAL_TIMESTEPS": 500_000,
    "UPDATE_EPOCHS": 4, "NUM_MINIBATCHES": 4, "GAMMA": 0.99, "GAE_LAMBDA": 0.95,
    "CLIP_EPS": 0.2, "ENT_COEF": 0.01, "VF_COEF": 0.5, "MAX_GRAD_NORM": 0.5,
    "ACTIVATION": "tanh", "ENV_NAME": "CartPole-v1", "ANNEAL_LR": True, "DEBUG": False,
}


def purejaxrl_train(src: str):
    """PureJaxRL's `train(rng)` at PUREJAXRL_CONFIG, imported from a checkout at `src` (the folder
    holding its `purejaxrl` package; its code is not part of jaxbt and is never copied here)."""
    sys.path.insert(0, str(Path(src).resolve()))
    from purejaxrl.ppo import make_train as purejaxrl_make_train

    return purejaxrl_make_train(dict(PUREJAXRL_CONFIG))


def _timed(compiled, key, ready) -> tuple[Any, float]:
    start = time.perf_counter()
    out = compiled(key)
    ready(out)
    return out, time.perf_counter() - start


def bench_purejaxrl(seeds: int = PUREJAXRL_SEEDS, purejaxrl_src: str | None = None
                    ) -> dict[str, Any]:
    """Env steps/s of whole runs at PureJaxRL's configuration (one jit, compiled once, then one
    timed run per seed) and each seed's final greedy return over 100 episodes. With
    `purejaxrl_src`, PureJaxRL's own `ppo.py` runs in this process too, seed by seed alternately
    with ours, so the ratio is measured rather than taken from a recorded figure."""
    import jax

    from train.algos.ppo import make_train

    env, params = cartpole()
    trainer = make_train(purejaxrl_config(), env, params)
    start = time.perf_counter()
    compiled = jax.jit(trainer.train).lower(jax.random.key(0)).compile()
    compile_s = time.perf_counter() - start
    peer = None
    if purejaxrl_src is not None:
        start = time.perf_counter()
        peer = jax.jit(purejaxrl_train(purejaxrl_src)).lower(jax.random.PRNGKey(0)).compile()
        peer_compile_s = time.perf_counter() - start
    rates, returns, last_train, peer_rates, peer_last = [], [], [], [], []
    for seed in range(seeds):
        (state, metrics), seconds = _timed(compiled, jax.random.key(seed),
                                           lambda o: jax.block_until_ready(o[0].params))
        rates.append(int(state.env_steps) / seconds)
        returns.append(float(trainer.evaluate(state.params, jax.random.key(99),
                                              FINAL_EPISODES).mean()))
        ended = np.asarray(metrics["episodes"])[-20:] > 0
        last_train.append(float(np.asarray(metrics["episode_return"])[-20:][ended].mean()))
        if peer is not None:
            out, seconds = _timed(peer, jax.random.PRNGKey(seed), jax.block_until_ready)
            info = jax.tree.map(np.asarray, out["metrics"])
            done = info["returned_episode"][-20:]
            peer_rates.append(info["returned_episode"].size / seconds)
            peer_last.append(float(info["returned_episode_returns"][-20:][done].mean()))
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    result = {"steps_per_s": rates, "median": float(np.median(rates)), "compile_s": compile_s,
              "load_average": load,
              "eval_return": returns, "train_return_last_20_updates": last_train,
              "env_steps": int(state.env_steps)}
    if peer is not None:
        ratios = [a / b for a, b in zip(rates, peer_rates, strict=True)]
        result["purejaxrl"] = {
            "steps_per_s": peer_rates, "median": float(np.median(peer_rates)),
            "compile_s": peer_compile_s, "train_return_last_20_updates": peer_last,
            "ratio_per_seed": ratios, "ratio_median": float(np.median(ratios)),
        }
    return result


def purejaxrl_markdown(r: dict[str, Any]) -> str:
    lo, hi = PUREJAXRL_STEPS_PER_S
    rates = ", ".join(f"{x:.3g}" for x in r["steps_per_s"])
    rets = ", ".join(f"{x:.0f}" for x in r["eval_return"])
    trains = ", ".join(f"{x:.0f}" for x in r["train_return_last_20_updates"])
    lines = [
        "## PPO at PureJaxRL's CartPole configuration", "",
        "Configuration (PureJaxRL's `ppo.py` CartPole-v1 settings): 4 envs x 128 steps, 4 "
        "epochs of 4 minibatches, 64-64 tanh actor and separate critic, lr 2.5e-4 annealed "
        "linearly, clip 0.2 (value clipped too), GAE 0.95, gamma 0.99, ent 0.01, vf 0.5, grad "
        f"norm 0.5, Adam eps 1e-5, 500k steps ({r['env_steps']} env steps in 976 updates). "
        "The whole run is one jit, compiled once (excluded), then timed once per seed.", "",
        "| | env steps/s | training return, last 20 updates | final greedy return (100 "
        "episodes) |", "|---|---|---|---|",
        f"| ours, seeds 0-{len(r['steps_per_s']) - 1} | median {r['median']:.3g} ({rates}) | "
        f"{trains} | {rets} |",
    ]
    pj = r.get("purejaxrl")
    if pj is None:
        lines += [
            f"| PureJaxRL (figure measured on this kind of machine, same protocol) | {lo:.3g}-"
            f"{hi:.3g} | | 500 |", "",
            f"Ours / PureJaxRL: {r['median'] / hi:.2f}-{r['median'] / lo:.2f}x (target 1.5x). "
            f"Compile: {r['compile_s']:.1f} s. Load average at the end: "
            f"{r['load_average']:.1f} on {os.cpu_count()} cores (PureJaxRL's figure is not from "
            "this process: pass `--purejaxrl-src` to run it side by side).",
        ]
    else:
        peer_rates = ", ".join(f"{x:.3g}" for x in pj["steps_per_s"])
        ratios = ", ".join(f"{x:.2f}" for x in pj["ratio_per_seed"])
        peer_trains = ", ".join(f"{x:.0f}" for x in pj["train_return_last_20_updates"])
        lines += [
            f"| PureJaxRL's `ppo.py`, same process, seeds alternated with ours | median "
            f"{pj['median']:.3g} ({peer_rates}) | {peer_trains} | |", "",
            f"Ours / PureJaxRL, seed by seed: {ratios} (median {pj['ratio_median']:.2f}x; target "
            f"1.5x). Compile (persistent cache on, so a program compiled before loads "
            f"from it): ours {r['compile_s']:.1f} s, PureJaxRL {pj['compile_s']:.1f} s. Load "
            f"average at the end: {r['load_average']:.1f} on {os.cpu_count()} cores.",
        ]
        if r.get("purejaxrl_note"):
            lines += ["", f"PureJaxRL's source: {r['purejaxrl_note']}"]
    return "\n".join(lines)


def ours_ppo_same(steps: int, d: dict = SB3_PPO_DEFAULTS):
    """Our PPOConfig at SB3-style settings `d` with 8 environments."""
    from train.algos.ppo import PPOConfig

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
    from train.algos.dqn import DQNConfig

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
    from train.envs.gymnax import make_gymnax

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


FAST_COMPILE = {"xla_backend_optimization_level": 1}
"""XLA options for the `_o1` runs: LLVM at O1, about a fifth less compiling and the same run
time, but other float rounding (a chaotic run can end elsewhere: DQN's CartPole key 1 solves at
the default level, not at O1), so it is reported beside the default, never instead of it."""


def ours_to_target(make_train, config, eval_every_updates: int,
                   compiler_options: dict | None = None) -> Result:
    """Train chunk by chunk, checking the greedy return; the clock stops during evaluations."""
    import jax

    env, params = cartpole()
    config = config.replace(updates_per_call=eval_every_updates)
    trainer = make_train(config, env, params)
    evaluate = trainer.evaluate
    start = time.perf_counter()
    state = jax.jit(trainer.init, compiler_options=compiler_options)(jax.random.key(0))
    update = jax.jit(trainer.update, donate_argnums=0, compiler_options=compiler_options)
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

    from train.algos import dqn, ppo
    from train.core import ActionSpec, Transition

    env, params = cartpole()
    spec = ActionSpec.from_space(env.action_space(params))
    repeats = 5 if quick else 9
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

    ppo_configs = {
        "ppo_128x4x4": ours_ppo_same(8 * 128, PUREJAX_PPO),
        "ppo_sb3_defaults": ours_ppo_same(8 * 2048),
    }
    variants = [
        (name, config, flat)
        for name, config in ppo_configs.items()
        for flat in (True, False)
    ]
    runs: dict[str, tuple[Any, Any]] = {}
    for name, config, flat in variants:
        if not flat:  # clipping and Adam leaf by leaf instead of on one raveled vector
            config, name = config.replace(flat_optimizer=False), f"{name}_per_leaf_adam"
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
        runs[name] = (config, lambda fn=fn, net=net, opt=opt, rollout=rollout: (
            jax.block_until_ready(fn(net, opt, rollout, jax.random.key(2)))))
    # Variants take turns, so that a change in the machine's load hits each of them alike.
    times: dict[str, list[float]] = {name: [] for name in runs}
    for _ in range(repeats):
        for name, (_, call) in runs.items():
            times[name].append(_report.median_seconds(call, 1))
    for name, (config, _) in runs.items():
        seconds = float(np.median(times[name]))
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

    dqn_runs: dict[str, tuple[Any, Any, Any]] = {}
    for flat in (False, True):
        config = ours_dqn_same(256 * 8).replace(flat_optimizer=flat)
        name = "dqn_zoo_flat_adam" if flat else "dqn_zoo"
        network, tx = dqn.make_network(config, spec), dqn.make_optimizer(config)
        net = network.init(jax.random.key(0), jnp.zeros(4))
        opt = tx.init(net)
        batches = transitions(jax.random.key(3), (config.gradient_steps, config.batch_size))

        def dqn_steps(net, opt, batches, network=network, tx=tx, config=config):
            def step(carry, batch):
                p, o = carry
                p, o, m = dqn.update_from_batch(network, spec, config, tx, p, net, o, batch)
                return (p, o), m["loss"]

            return jax.lax.scan(step, (net, opt), batches)

        fn = jax.jit(dqn_steps)
        jax.block_until_ready(fn(net, opt, batches))
        dqn_runs[name] = (config, lambda fn=fn, net=net, opt=opt, batches=batches: (
            jax.block_until_ready(fn(net, opt, batches))), (network, tx, net, opt, batches))
    dqn_times: dict[str, list[float]] = {name: [] for name in dqn_runs}
    for _ in range(repeats):
        for name, (_, call, _) in dqn_runs.items():
            dqn_times[name].append(_report.median_seconds(call, 1))
    for name, (config, _, (network, tx, net, opt, batches)) in dqn_runs.items():
        seconds = float(np.median(dqn_times[name]))
        flops = config.gradient_steps * dqn_flops_per_grad_step(config.batch_size)
        one = jax.tree.map(lambda x: x[0], batches)
        xla = _xla_flops(
            lambda n, o, b, network=network, tx=tx, config=config: dqn.update_from_batch(
                network, spec, config, tx, n, n, o, b), net, opt, one
        ) if name == "dqn_zoo" else None
        out[name] = {
            "grad_steps": config.gradient_steps,
            "batch": config.batch_size,
            "update_ms": seconds * 1e3,
            "us_per_grad_step": seconds / config.gradient_steps * 1e6,
            "gflops": flops / seconds / 1e9,
            "model_mflop_per_grad_step": flops / config.gradient_steps / 1e6,
            "xla_mflop_per_grad_step": None if xla is None else xla / 1e6,
            "env_steps_per_s_bound": config.train_freq / seconds,
        }
    # The dense layers' products alone at the same shapes: what no XLA update can go below.
    for name, nets, extra in (
        ("ppo_128x4x4", [[4, 64, 64, 2], [4, 64, 64, 1]], 0),
        ("dqn_zoo", [[4, 256, 256, 2]], 1),
    ):
        p = out[name]
        mb = p.get("minibatch", p.get("batch"))
        seconds = dense_floor_seconds(nets, mb, p["grad_steps"], repeats, extra)
        samples = p.get("samples", config.train_freq)
        out[f"{name}_matmuls_only"] = {
            "grad_steps": p["grad_steps"],
            "minibatch": mb,
            "update_ms": seconds * 1e3,
            "us_per_grad_step": seconds / p["grad_steps"] * 1e6,
            "gflops": p["gflops"] * p["update_ms"] / (seconds * 1e3),
            "env_steps_per_s_bound": samples / seconds,
        }
    return out


def compile_breakdown() -> dict[str, float]:
    """CPU seconds XLA spends compiling the pieces of our best-settings PPO run (fresh process
    state aside, each lowered program compiled once, no persistent cache): CartPole's own step
    with auto-reset in a scan (gymnax's code alone, the least any trainer on it compiles), our
    init, our update chunk, and a trivial program (the fixed cost of one compile)."""
    import gymnax
    import jax
    import jax.numpy as jnp

    from train.algos import ppo

    env, params = cartpole()
    config = ppo.PPOConfig.cartpole()
    trainer = ppo.make_train(config, env, params)
    state = jax.eval_shape(trainer.init, jax.random.key(0))
    raw, raw_params = gymnax.make("CartPole-v1")
    n, t = config.num_envs, config.n_steps

    def env_alone(key):
        _, s = jax.vmap(raw.reset, (0, None))(jax.random.split(key, n), raw_params)

        def body(s, key):
            _, s, r, *_ = jax.vmap(raw.step, (0, 0, 0, None))(
                jax.random.split(key, n), s, jnp.zeros(n, jnp.int32), raw_params)
            return s, r

        return jax.lax.scan(body, s, jax.random.split(key, t))

    programs = {
        "trivial program": (lambda x: x + 1, (1.0,)),
        "gymnax CartPole step+reset scan alone": (env_alone, (jax.random.key(0),)),
        "our init (network, optimiser, envs)": (trainer.init, (jax.random.key(0),)),
        "our update chunk (rollout + GAE + epochs)": (trainer.update, (state,)),
    }
    out = {}
    for name, (fn, args) in programs.items():
        lowered = jax.jit(fn).trace(*args).lower()
        start = time.process_time()
        lowered.compile()
        out[name] = time.process_time() - start
    return out


def compile_breakdown_in_subprocess() -> dict[str, float]:
    """`compile_breakdown` in a fresh process without a persistent cache (this one has one)."""
    import json
    import subprocess

    env = {k: v for k, v in os.environ.items() if k != "JAX_COMPILATION_CACHE_DIR"}
    done = subprocess.run([sys.executable, __file__, "--compile-breakdown"], env=env,
                          capture_output=True, text=True, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def dense_floor_seconds(nets: list[list[int]], batch: int, grad_steps: int, repeats: int,
                        extra_forward: int = 0) -> float:
    """Seconds for just the matrix products of `grad_steps` gradient steps: each net's forward
    and backward (dW and, below the first layer, dX) at `batch` rows, plus `extra_forward` more
    forward passes of the first net (DQN's target), nothing else: no activations, loss or Adam.
    XLA's own rate on these shapes, so a floor for any XLA implementation of the update."""
    import jax

    keys = jax.random.split(jax.random.key(5), 2 * len(nets) + 1)
    weights = [[jax.random.normal(keys[i], (a, b)) / np.sqrt(a) for a, b in zip(s[:-1], s[1:],
                                                                                 strict=False)]
               for i, s in enumerate(nets)]
    x = jax.random.normal(keys[-1], (batch, nets[0][0]))

    def grad_step(ws, _):
        new = []
        for net_ws in ws:
            acts, h = [], x
            for w in net_ws:
                acts.append(h)
                h = h @ w
            d, grads = h * 1e-3, []
            for i in reversed(range(len(net_ws))):
                grads.append(acts[i].T @ d)
                if i:
                    d = d @ net_ws[i].T
            new.append([w - 1e-9 * g for w, g in zip(net_ws, reversed(grads), strict=True)])
        h = x
        for _ in range(extra_forward):
            for w in ws[0]:
                h = h @ w
            new[0][0] = new[0][0] + 1e-12 * h.sum()
        return new, None

    fn = jax.jit(lambda ws: jax.lax.scan(grad_step, ws, None, length=grad_steps)[0])
    jax.block_until_ready(fn(weights))
    return _report.median_seconds(lambda: jax.block_until_ready(fn(weights)), repeats)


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
            elapsed = time.perf_counter() - clock["start"] - clock["paused"]
            if mean >= TARGET:
                clock["reached"] = elapsed
                clock["steps"] = self.num_timesteps
                return False
            return elapsed < clock.get("deadline", float("inf"))

    return StopAt475()


def peer_model(lib: str, algo: str, settings: str, seed: int = 0):
    """A fresh SB3 or sbx model of CartPole-v1: PPO at one of `PPO_SETTINGS` or "best" (rl-zoo),
    DQN at the rl-zoo settings (the same for "same" and "best")."""
    from stable_baselines3.common.env_util import make_vec_env

    module, _ = peer_module(lib)
    extra = {"device": "cpu"} if lib == "sb3" else {}
    if algo == "ppo":
        env = make_vec_env("CartPole-v1", n_envs=8, seed=seed)
        if settings in PPO_SETTINGS:
            kwargs = dict(PPO_SETTINGS[settings])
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


def peer_throughput(lib: str, algo: str, settings: str, steps: int, warmup_steps: int) -> Result:
    """Time a fresh model's run of `steps`; for sbx, after a throwaway model compiled its jits."""
    start = time.perf_counter()
    if lib == "sbx":
        peer_model(lib, algo, settings, seed=1).learn(warmup_steps)
    warm = time.perf_counter() - start
    model = peer_model(lib, algo, settings)
    t = time.perf_counter()
    model.learn(steps)
    train_s = time.perf_counter() - t
    res = Result(steps=steps, train_s=train_s, compile_s=warm, wall_s=warm + train_s)
    res.eval_return = _evaluate(model, _eval_env(FINAL_EPISODES), FINAL_EPISODES)
    return res


def peer_to_target(
    lib: str, algo: str, budget: int, check_every: int, time_budget: float
) -> Result:
    """Train at the best settings until 475, or until both the library's usual step budget and
    `time_budget` seconds (evaluations excluded) are spent: past the step budget, training
    continues in further `learn` calls of `budget` steps (SB3 restarts its schedules there)."""
    clock = {"start": time.perf_counter(), "paused": 0.0, "reached": None, "steps": None,
             "deadline": float("inf")}
    model = peer_model(lib, algo, "best")
    callback = _threshold_callback(check_every, clock)
    first = True
    while clock["reached"] is None:
        model.learn(budget, callback=callback, reset_num_timesteps=first)
        first, clock["deadline"] = False, time_budget
        if time.perf_counter() - clock["start"] - clock["paused"] >= time_budget:
            break
    res = Result(steps=int(model.num_timesteps))
    res.wall_s = time.perf_counter() - clock["start"] - clock["paused"]
    res.seconds_to_475, res.steps_to_475 = clock["reached"], clock["steps"]
    res.notes.append(f"time budget {time_budget:.0f} s")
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
    same: dict, best: dict, profile: dict, peak: tuple[float, str], budgets: dict, notes: list[str],
    compiles: dict[str, float] | None = None,
) -> str:
    lines = [
        "## Training: PPO and DQN on CartPole-v1 beside Stable-Baselines3 and sbx",
        "",
        "(a) Same hyperparameters, each library at exactly these settings. PPO `128x4x4`: "
        "PureJaxRL's shape, 8 envs x 128 steps, 4 epochs of 4 minibatches of 256, 64-64 tanh, "
        "lr 2.5e-4, clip 0.2, GAE 0.95, ent 0.01. PPO `sb3_defaults`: SB3's defaults with 8 envs "
        "(n_steps 2048, 10 epochs of minibatch 64: 2,560 serial Adam steps per 16,384 env steps). "
        "DQN `zoo`: rl-zoo CartPole (256-256 ReLU, 128 gradient steps of 64 every 256 env steps). "
        "Env steps/s over a fresh run, compilation excluded (it is in `wall s`).",
        "",
        "| run | settings | env steps | steps/s | wall s (incl. compile) | compile/warm-up s | "
        "update GFLOP/s | eval return |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, r in same.items():
        lines.append(
            f"| {name} | {r.notes[0] if r.notes else ''} | {r.steps} | {fmt(r.steps_per_s)} | "
            f"{fmt(r.wall_s)} | {fmt(round(r.compile_s, 2))} | {fmt(r.gflops)} | "
            f"{fmt(r.eval_return)} |"
        )
    lines += [
        "",
        f"(b) Best known settings, time to a greedy mean return of {TARGET:g} over "
        f"{CHECK_EPISODES} episodes (evaluation off the clock; compilation on it). Ours: "
        "`PPOConfig.cartpole()`, `DQNConfig.cartpole()`, seed 0, `cold` = empty compilation "
        "cache, `warm` = the same run again in a fresh trainer with the persistent XLA cache "
        "filled by the cold run (tracing and lowering still on the clock), `cold_o1` = cold "
        f"again with XLA options {FAST_COMPILE} (new cache entries). SB3/sbx: rl-zoo "
        "CartPole-v1, run past their usual step budget until the time budget when 475 is not "
        f"reached. Budgets: {budgets}. Eval return: {FINAL_EPISODES} greedy episodes after "
        "training.",
        "",
        "| run | seconds to 475 | env steps to 475 | env steps run | wall s | eval return | note |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, r in best.items():
        lines.append(
            f"| {name} | {fmt(r.seconds_to_475)} | {fmt(r.steps_to_475)} | {r.steps} | "
            f"{fmt(r.wall_s)} | {fmt(r.eval_return)} | {'; '.join(r.notes)} |"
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
    lines += floors_text(same, best, profile, peak, compiles or {})
    if notes:
        lines += ["", "Notes: " + " ".join(notes)]
    return "\n".join(lines)


def floors_text(same: dict, best: dict, profile: dict, peak: tuple[float, str],
                compiles: dict[str, float]) -> list[str]:
    """What bounds each target, from this run's measurements."""
    lines = ["", "Floors (what bounds each target, from the figures above):", ""]
    for algo, name, peer, goal, flops_per_env_step in (
        ("PPO", "ppo_128x4x4", "sb3_ppo", 50, 4 * ppo_flops_per_sample_step()),
        ("DQN", "dqn_zoo", "sb3_dqn", 3, 128 * dqn_flops_per_grad_step(64) / 256),
    ):
        mm, full, sb3 = profile.get(f"{name}_matmuls_only"), profile.get(name), same.get(peer)
        if not (mm and full and sb3):
            continue
        need = goal * sb3.steps_per_s
        mm_ratio = mm["env_steps_per_s_bound"] / sb3.steps_per_s
        lines.append(
            f"- {algo} at {goal}x SB3 needs {fmt(need)} env steps/s. Its update alone allows "
            f"{fmt(full['env_steps_per_s_bound'])}; the dense layers' matrix products alone, at "
            f"XLA's own rate on these shapes ({fmt(mm['gflops'])} GFLOP/s), allow "
            f"{fmt(mm['env_steps_per_s_bound'])} = {mm_ratio:.0f}x SB3, with the rollout, "
            f"activations, loss and Adam free; at the machine's fp32 "
            f"peak they would allow {fmt(peak[0] * 1e9 / flops_per_env_step)}."
        )
    if compiles:
        parts = ", ".join(f"{k} {v:.1f} s" for k, v in compiles.items())
        lines.append(f"- Cold time to 475 is compile-bound. CPU seconds of XLA compiling "
                     f"(empty cache): {parts}.")
        for algo in ("ppo", "dqn"):
            peer = best.get(f"sb3_{algo}")
            if peer and peer.seconds_to_475:
                lines.append(
                    f"  SB3 {algo.upper()} reached 475 in {fmt(peer.seconds_to_475)} s, so 20x "
                    f"shorter is {fmt(peer.seconds_to_475 / 20)} s."
                )
    return lines


def ratio_text(same: dict, best: dict) -> str:
    parts = []
    for ours_key, peer_key, goal in (
        ("ppo", "sb3_ppo", 50),
        ("ppo_sb3_defaults", "sb3_ppo_sb3_defaults", 50),
        ("dqn", "sb3_dqn", 3),
    ):
        ours, peer = same.get(ours_key), same.get(peer_key)
        if ours and peer:
            parts.append(
                f"{ours_key} steps/s vs SB3 = {ours.steps_per_s / peer.steps_per_s:.1f}x "
                f"(target >= {goal}x)"
            )
    for algo in ("ppo", "dqn"):
        ours, peer = best.get(f"{algo}_cold"), best.get(f"sb3_{algo}")
        if not (ours and peer):
            continue
        if ours.seconds_to_475 and peer.seconds_to_475:
            text = (f"{algo} time to 475: SB3 / ours(cold) = "
                    f"{peer.seconds_to_475 / ours.seconds_to_475:.1f}x")
            for variant in ("warm", "cold_o1"):
                other = best.get(f"{algo}_{variant}")
                if other and other.seconds_to_475:
                    text += (f", SB3 / ours({variant}) = "
                             f"{peer.seconds_to_475 / other.seconds_to_475:.1f}x")
            parts.append(text + " (target >= 20x)")
        elif ours.seconds_to_475:
            parts.append(
                f"{algo} time to 475: ours(cold) {fmt(ours.seconds_to_475)} s, SB3 not within "
                f"{fmt(peer.wall_s)} s = {peer.wall_s / ours.seconds_to_475:.1f}x ours (a lower "
                "bound on the ratio; target >= 20x)"
            )
        else:
            parts.append(f"{algo} time to 475: ours not reached (target >= 20x shorter)")
    return "; ".join(parts)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="fewer steps, under a minute")
    parser.add_argument("--peer-time-cap", type=float, default=300.0,
                        help="full mode: most seconds a peer gets to reach 475 (its budget is "
                             "min(this, max(20x our time, its usual step budget's time)))")
    parser.add_argument("--profile-only", action="store_true",
                        help="only the profile of our updates, printed (BENCHMARKS.md untouched)")
    parser.add_argument("--compile-breakdown", action="store_true",
                        help="only print compile_breakdown() as JSON (run without a cache)")
    parser.add_argument("--purejaxrl", action="store_true",
                        help="only PPO at PureJaxRL's CartPole configuration (its own section)")
    parser.add_argument("--purejaxrl-src", default=None,
                        help="a folder holding PureJaxRL's `purejaxrl` package: run its ppo.py "
                             "side by side with ours (--purejaxrl)")
    parser.add_argument("--purejaxrl-note", default=None,
                        help="where the --purejaxrl-src checkout came from (printed with it)")
    parser.add_argument("--seeds", type=int, default=PUREJAXRL_SEEDS,
                        help="--purejaxrl: seeds timed (one run each)")
    args = parser.parse_args()
    quick = args.quick
    if args.purejaxrl:
        result = bench_purejaxrl(args.seeds, args.purejaxrl_src)
        if args.purejaxrl_note:
            result["purejaxrl_note"] = args.purejaxrl_note
        _report.write_section("train_purejaxrl", purejaxrl_markdown(result))
        _report.emit({"bench": "train_purejaxrl", **result})
        return
    if args.compile_breakdown:
        import json

        print(json.dumps(compile_breakdown()))
        return
    if args.profile_only:
        import json

        print(json.dumps({"profile": profile_ours(quick), "peak_gflops": cpu_peak_gflops()[0]}))
        return

    import jax

    cache_dir = tempfile.mkdtemp(prefix="jaxbt_train_bench_cache_")
    # An empty persistent cache: the first (cold) compiles are real and fill it for the warm runs.
    jax.config.update("jax_compilation_cache_dir", cache_dir)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    try:
        import torch

        # One intra-op thread: faster for 64-unit MLPs than two, and robust to a busy machine.
        torch.set_num_threads(1)
    except ImportError:
        pass

    from train.algos import dqn, ppo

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
        "peer_dqn": 50_000,
    }
    algos = {"ppo": (ppo.make_train, ppo.PPOConfig.cartpole(), 5)}
    if quick:
        notes.append("--quick: DQN's and the peers' time to 475 not run (null).")
    else:
        dqn_best = dqn.DQNConfig.cartpole()
        algos["dqn"] = (dqn.make_train, dqn_best, dqn_best.updates_per_call)
    for algo, (make_train, config, every) in algos.items():
        for cache in ("cold", "warm", "cold_o1"):
            log(f"(b) ours {algo} {cache}")
            options = FAST_COMPILE if cache.endswith("o1") else None
            best[f"{algo}_{cache}"] = ours_to_target(make_train, config, every, options)
    if not quick:
        for algo, check_every in (("ppo", 4096), ("dqn", 2048)):
            ours_s = best[f"{algo}_cold"].seconds_to_475 or best[f"{algo}_cold"].wall_s
            time_budget = min(args.peer_time_cap, 20 * ours_s)
            budgets[f"peer_{algo}_seconds"] = round(time_budget, 1)
            for lib in libs[:1]:
                log(f"(b) {lib} {algo}, time budget {time_budget:.0f} s")
                best[f"{lib}_{algo}"] = peer_to_target(
                    lib, algo, budgets[f"peer_{algo}"], check_every, time_budget
                )
        if len(libs) > 1:
            notes.append(f"{', '.join(libs[1:])}: time to 475 not run (keeps the full run "
                         "under 10 minutes).")

    # (a) same hyperparameters.
    ppo_runs = {"128x4x4": 8 * 128 * (16 if quick else 48),
                "sb3_defaults": 8 * 2048 * (1 if quick else 3)}
    dqn_steps = 256 * (8 if quick else 40)
    same: dict[str, Result] = {}
    log(f"(b) done: {best}; (a) ours")
    for settings, steps in ppo_runs.items():
        name = "ppo" if settings == "128x4x4" else f"ppo_{settings}"
        config = ours_ppo_same(steps, PPO_SETTINGS[settings])
        same[name] = ours_throughput(ppo.make_train, config, 1 if quick else 3)
        same[name].notes.append(settings)
    same["dqn"] = ours_throughput(dqn.make_train, ours_dqn_same(dqn_steps), 1 if quick else 3)
    same["dqn"].notes.append("zoo")
    for lib in libs:
        log(f"(a) {lib}; so far {same}")
        for settings, steps in ppo_runs.items():
            if lib == "sbx" and quick and settings != "128x4x4":
                continue
            name = f"{lib}_ppo" if settings == "128x4x4" else f"{lib}_ppo_{settings}"
            same[name] = peer_throughput(lib, "ppo", settings, steps, warmup_steps=8 * 2048)
            same[name].notes.append(settings)
        same[f"{lib}_dqn"] = peer_throughput(lib, "dqn", "zoo", dqn_steps,
                                             warmup_steps=1024 + 256)
        same[f"{lib}_dqn"].notes.append("zoo")
    if quick and "sbx" in libs:
        notes.append("--quick: sbx at sb3_defaults not run.")
    for r in same.values():
        if r.notes[0] in PPO_SETTINGS:
            # every sample of a rollout goes through n_epochs forward+backward passes
            flops = r.steps * PPO_SETTINGS[r.notes[0]]["n_epochs"] * ppo_flops_per_sample_step()
        else:
            learning = max(r.steps - ZOO_DQN["learning_starts"], 0) // 256
            flops = learning * 128 * dqn_flops_per_grad_step(64)
        r.gflops = flops / r.train_s / 1e9

    log(f"(a) done: {same}; profile")
    if hasattr(os, "getloadavg"):
        notes.append(f"Load average at the end of (a): {os.getloadavg()[0]:.1f} on "
                     f"{os.cpu_count()} cores (ratios are taken within this one process).")
    profile = profile_ours(quick)
    peak = cpu_peak_gflops()
    log("compile breakdown")
    compiles = compile_breakdown_in_subprocess()
    _report.write_section("train", markdown(same, best, profile, peak, budgets, notes, compiles))
    if not quick:
        log("PPO at PureJaxRL's configuration")
        _report.write_section("train_purejaxrl", purejaxrl_markdown(bench_purejaxrl()))

    keys = list(same)
    for lib in ("sb3",):
        for k in (f"{lib}_ppo", f"{lib}_dqn"):
            if k not in keys:
                keys.append(k)

    def get(table, key, attr):
        r = table.get(key)
        value = None if r is None else getattr(r, attr)
        return None if value is None or not np.isfinite(value) else round(float(value), 3)

    def best_key(k):
        return f"{k}_cold" if k in ("ppo", "dqn") else k

    result = {
        "bench": "train",
        "steps_per_s": {k: get(same, k, "steps_per_s") for k in keys},
        # From the best-settings runs (b); where (b) was not run (--quick), from the runs of (a).
        "eval_return": {
            k: get(best, best_key(k), "eval_return") if best_key(k) in best
            else get(same, k, "eval_return")
            for k in keys
        },
        "seconds_to_475": {k: get(best, best_key(k), "seconds_to_475") for k in keys},
        "wall_s_same_hparams": {k: get(same, k, "wall_s") for k in keys if k in same},
        "gflops_same_hparams": {k: get(same, k, "gflops") for k in keys if k in same},
        "ratios": {},
        "profile": {
            k: {n: (round(v, 3) if isinstance(v, float) else v) for n, v in p.items()}
            for k, p in profile.items()
        },
        "peak_gflops": round(peak[0], 1),
        "quick": quick,
    }
    for ours_key, peer_key in (("ppo", "sb3_ppo"), ("ppo_sb3_defaults", "sb3_ppo_sb3_defaults"),
                               ("dqn", "sb3_dqn")):
        ours, sb3 = result["steps_per_s"].get(ours_key), result["steps_per_s"].get(peer_key)
        if ours and sb3:
            result["ratios"][f"{ours_key}_steps_per_s_vs_sb3"] = round(ours / sb3, 2)
    for algo in ("ppo", "dqn"):
        t_sb3 = result["seconds_to_475"].get(f"sb3_{algo}")
        for cache in ("cold", "warm"):
            t_ours = get(best, f"{algo}_{cache}", "seconds_to_475")
            if t_ours and t_sb3:
                result["ratios"][f"{algo}_time_to_475_sb3_over_ours_{cache}"] = round(
                    t_sb3 / t_ours, 2
                )
    print(ratio_text(same, best))
    _report.emit(result)


if __name__ == "__main__":
    main()
