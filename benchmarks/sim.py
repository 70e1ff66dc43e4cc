"""World-steps per second of every sims scenario beside Craftax-Classic, at several batch sizes.

Protocol: each measurement runs T steps of a batch of worlds as one jitted `lax.scan` of
`vmap(step)`; the commands (sims) or actions (Craftax) are drawn inside the scan from one key
per step, the same way for every scenario. `<arena>_tree` (the three arenas) ticks the Figure 13
tree (`train.thesis.exp1.figure13`, compiled with `jaxbt.compile`) on each world's observation and
steps the world with its command (observe + tick + step). Craftax-Classic (symbolic observations) is
stepped through its inner `step_env`, without the per-step auto-reset that regenerates a world
for every env on every step (its faster mode), with uniform random actions.

Worlds: 256 generated worlds (sims: `sims.make_pool`; Craftax: its generator, `lax.map`ped),
tiled to the batch size with fresh keys, so generation is not timed and stays cheap at 16384.
Rates are medians over repeats after one warm-up call (compilation excluded).

    python benchmarks/sim.py [--quick] [--batches 256 4096] [--steps 50]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))


def _devices_from_argv(argv: list[str]) -> int:
    """`--devices N` must shape XLA's CPU client before jax is imported, so it is read here."""
    for i, arg in enumerate(argv):
        if arg == "--devices" and i + 1 < len(argv):
            return int(argv[i + 1])
        if arg.startswith("--devices="):
            return int(arg.split("=", 1)[1])
    return 1


DEVICES = _devices_from_argv(sys.argv)
# The tests' persistent compilation cache: compiles are not timed, but a warm cache keeps
# `--quick` under a minute.
os.environ.setdefault(
    "JAX_COMPILATION_CACHE_DIR", str(Path(__file__).resolve().parents[1] / ".cache" / "jax"))
if DEVICES > 1:  # N single-threaded CPU devices, one shard of the batch each
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " --xla_cpu_multi_thread_eigen="
                               f"false --xla_force_host_platform_device_count={DEVICES}").strip()

import _report  # noqa: E402
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

import sims  # noqa: E402
from sims import commands  # noqa: E402

SCENARIOS = ("skeleton_arena", "obstacle_arena", "mob_rotation", "house_building")
BATCHES = (256, 1024, 4096, 16384)
REPORT_BATCH = 4096
GENERATED = 256  # worlds generated per scenario; larger batches tile them
TREE_SCENARIOS = ("skeleton_arena", "obstacle_arena", "mob_rotation")  # Figure 13 drives these
TARGETS = {"skeleton_arena_tree": 1_000_000, "obstacle_arena_tree": 1_000_000,
           "mob_rotation_tree": 1_000_000, "house_building": 500_000}
"""The issue's targets at 4096 worlds: the arenas with the tree driving, house_building with
random commands (every rate is also held against >= 10x Craftax-Classic)."""


FLOOR_NOTES = """### Where a step's time goes (session 5)

Process CPU time per step at 4096 worlds, 20 scanned steps of random commands, median of 5
(`python benchmarks/sim_profile.py`, quiet machine): the whole step 8.48 ms at the session's
start -> 6.78 ms; step + observe 12.20 -> 10.34 ms. The `skeleton_arena_tree` run (observe +
Figure 13 tick + step, 10 steps per call) 8.1-8.3 -> 5.9-6.5 ms CPU and 4.4-4.5 -> 3.6-3.9 ms
wall: 910-920k -> 1.05-1.14M world-steps/s in interleaved A/B rounds of one process.

What changed, each measured that way and each with its test: the arrow pool holds the 2 arrows
one skeleton can have in flight (`sims.arrows.arrows_in_flight`: it shoots every interval + 1
ticks and an arrow lives 59; the pool was 4, and `make_scenario` now refuses a pool that would
lose shots): -0.7 ms CPU. The eye ray's walk emits one cell code, the distance and the axis
crossed (three loop outputs instead of six; hit cell and face follow from the axes crossed;
same results bit for bit): -0.3 to -0.5 ms. `sims.physics.arctan2`, a float32 polynomial
(~2 ulp), instead of XLA:CPU's atan2, a scalar libm call of ~30 ns a value (0.12 ms per batch
of 4096; the turning toward the enemy takes four): the turning kernels 214 -> 58 us. A fence on
the spawn decision of a drop and of an arrow, which XLA re-ran (the mining and the mobs' chains)
for each slot and axis of the pool's select: -0.3 ms.

Where the rest goes, from a kernel trace grouped by `jax.named_scope` (every subsystem of
`sims.step` has one; summed kernel time 5.7 ms a tick, ~940 kernels, on 2 threads): the eye ray
~1.2 ms (its 10-cell walk is a loop of ~13 kernels a cell; the gather of its 10 cells from the
19 MB batch of grids, fused with the transposes of the loop's [10, 4096] outputs, 0.34 ms),
arrows 0.8, mobs 0.6, the freeze of finished worlds (a select per leaf, fused with the last
producers) 0.6, agent motion 0.45, drops 0.4, mining and placing 0.4, copies between loop
iterations 0.4. What did not help (measured, reverted): the ray with the first hit carried
through the loop and one gather per cell (0.83 -> 1.65 ms alone), the walk unrolled or
`unroll=2`, the ray batch-explicit ([10, B] orientation behind `custom_vmap`: bit-identical, no
gain in the tree run), the worlds with the batch axis last (4x slower: the gathers), fences on
the mined / placed / hit decisions and on the agent's position, unrolled min/max in the slab
tests, the drops' update without its scatter. From session 4: XLA flags against XNNPACK or
YNNPACK fusions, select chains for table reads, and cache-resident masks for the ray (the
gathers are bound by XLA:CPU's scalar gather code, not by cache misses).

Two cores, two ways: XLA's own threads split each kernel of one device (above: ~6 ms of CPU for
~3.8 ms of wall time a tick, the rest is the thread pool's hand-offs), while `--devices 2` (the
section below) steps half the batch on each of two single-threaded devices, one per core:
1.56-1.63M world-steps/s with the tree, ~1.5x more on a quiet machine (session 4 measured it
slower, at load 1.5-2.8 beside other work)."""


def random_commands(key: jax.Array, n: int) -> commands.Command:
    """n random commands touching every field, from one draw of random bits for the batch (a
    key split per world would cost more than a world step), the same for every scenario:
    forward/strafe uniform over -1/0/1, attack 0/1, jump and place 1/8 of ticks, aim at the enemy
    1/4, select an item and craft a recipe 1/16 each, turn in [-30, 30) and pitch in [-10, 10)."""
    bits = jax.random.bits(key, (3, n), jnp.uint32)
    w = bits[0]

    def field(shift: int, width: int) -> jax.Array:
        return ((w >> shift) & ((1 << width) - 1)).astype(jnp.int32)

    unit = (bits[1:] >> 8).astype(jnp.float32) / float(1 << 24)  # uniform [0, 1)
    cmd = {k: jnp.broadcast_to(v, (n,)) for k, v in commands.noop().items()}
    cmd["forward"] = field(0, 8) % 3 - 1
    cmd["strafe"] = field(8, 8) % 3 - 1
    cmd["attack"] = field(16, 1)
    cmd["jump"] = field(17, 3) == 0
    cmd["place"] = field(20, 3) == 0
    cmd["look_at_enemy"] = field(23, 2) == 0
    cmd["select"] = jnp.where(field(25, 2) == 0, field(0, 16) % sims.constants.N_ITEMS, -1)
    cmd["craft"] = jnp.where(field(27, 2) == 0, field(8, 16) % sims.constants.N_RECIPES, -1)
    cmd["turn"] = unit[0] * 60.0 - 30.0
    cmd["pitch"] = unit[1] * 20.0 - 10.0
    return cmd


def tile(tree: Any, n: int) -> Any:
    """A batch of n worlds repeating the generated ones (leading axis) in order."""
    m = jax.tree.leaves(tree)[0].shape[0]
    idx = jnp.arange(n) % m
    return jax.tree.map(lambda a: a[idx], tree)


def state_bytes(tree: Any) -> int:
    """Bytes of one element of a batched state pytree (typed keys count their key data)."""
    total = 0
    for leaf in jax.tree.leaves(tree):
        if jax.dtypes.issubdtype(leaf.dtype, jax.dtypes.prng_key):
            leaf = jax.random.key_data(leaf)
        total += leaf.nbytes // leaf.shape[0]
    return total


# ----------------------------------------------------------------------------- sims
def sims_worlds(scenario: str, n: int) -> tuple[Any, Any]:
    params, static = sims.make_scenario(scenario)
    key = jax.random.key(0)
    pool = jax.jit(lambda k: sims.make_pool(k, params, static, GENERATED))(key)
    worlds = tile(pool, n)
    return worlds.replace(key=jax.random.split(jax.random.key(1), n)), params


def sims_random_run(params: Any, n: int, steps: int) -> Callable:
    """jit(worlds, key) -> worlds after `steps` steps under random commands."""

    def run(worlds, key):
        def body(worlds, k):
            cmd = random_commands(k, n)
            return jax.vmap(sims.step, in_axes=(0, 0, None))(worlds, cmd, params), None

        return jax.lax.scan(body, worlds, jax.random.split(key, steps))[0]

    return jax.jit(run)


def sims_tree_run(params: Any, n: int, steps: int, example_world: Any) -> Callable:
    """jit(worlds, key) -> worlds after `steps` ticks of Figure 13 driving each world."""
    import jaxbt
    from train.thesis.exp1 import figure13

    example_obs = sims.observe(jax.tree.map(lambda a: a[0], example_world), params)
    bt = jaxbt.compile(figure13(), obs=example_obs, command=commands.noop())
    tree_params: dict = {}

    def run(carry, key):
        def body(carry, k):
            worlds, tstate = carry
            with jax.named_scope("observe"):
                obs = jax.vmap(sims.observe, in_axes=(0, None))(worlds, params)
            with jax.named_scope("tick"):
                out = jax.vmap(bt.tick, in_axes=(None, 0, 0, 0))(tree_params, tstate, obs,
                                                                 jax.random.split(k, n))
            worlds = jax.vmap(sims.step, in_axes=(0, 0, None))(worlds, out.command, params)
            return (worlds, out.state), None

        return jax.lax.scan(body, carry, jax.random.split(key, steps))[0]

    tstate = jax.vmap(bt.init)(jax.random.split(jax.random.key(2), n))
    return jax.jit(run), tstate


# ----------------------------------------------------------------------------- Craftax-Classic
def craftax_setup(n: int, steps: int) -> tuple[Callable, Any]:
    """(jit(states, key) -> states, states): Craftax-Classic symbolic, inner step, no auto-reset."""
    from craftax.craftax_classic.envs.craftax_symbolic_env import (
        CraftaxClassicSymbolicEnvNoAutoReset,
    )

    env = CraftaxClassicSymbolicEnvNoAutoReset()
    params = env.default_params
    keys = jax.random.split(jax.random.key(0), GENERATED)
    gen = jax.jit(lambda ks: jax.lax.map(lambda k: env.reset_env(k, params)[1], ks,
                                         batch_size=64))
    states = tile(gen(keys), n)
    n_actions = env.action_space(params).n

    def run(states, key):
        def body(states, k):
            k_act, k_step = jax.random.split(k)
            actions = jax.random.randint(k_act, (n,), 0, n_actions)
            step = jax.vmap(env.step_env, in_axes=(0, 0, 0, None))
            _, states, reward, done, _ = step(jax.random.split(k_step, n), states, actions, params)
            return states, reward.sum()

        return jax.lax.scan(body, states, jax.random.split(key, steps))[0]

    return jax.jit(run), states


# ----------------------------------------------------------------------------- profile
def profile(scenario: str, n: int, warm_steps: int = 30) -> list[tuple[str, float]]:
    """Milliseconds of each subsystem of `sims.step` (and `observe`), each jitted and vmapped
    alone over n worlds, after `warm_steps` random steps (so arrows fly). Reads sims internals:
    a part whose signature changed is reported as failed, not fatal."""
    import importlib

    from sims import arrows as arrows_lib
    from sims import blocks
    from sims import mobs as mobs_lib
    from sims.agent import apply_settings, apply_turning, walk
    from sims.grid import write_cell

    step_mod = importlib.import_module("sims.step")
    obs_mod = importlib.import_module("sims.observe")
    worlds, params = sims_worlds(scenario, n)
    cmd = jax.jit(random_commands, static_argnums=1)(jax.random.key(1), n)
    stepper = jax.jit(jax.vmap(sims.step, in_axes=(0, 0, None)))
    for _ in range(warm_steps):
        worlds = stepper(worlds, cmd, params)
    V = jax.vmap
    box = step_mod.agent_box
    parts: dict[str, tuple[Callable, tuple]] = {
        "step (whole)": (V(sims.step, in_axes=(0, 0, None)), (worlds, cmd, params)),
        "observe (whole)": (V(sims.observe, in_axes=(0, None)), (worlds, params)),
        "observe: blocked": (V(lambda w: obs_mod.blocked(w, obs_mod.surroundings(w))),
                             (worlds,)),
        "observe: surroundings": (V(obs_mod.surroundings), (worlds,)),
        "eye ray + mob boxes (look)": (V(lambda w: step_mod.look(w, w.agent, params)), (worlds,)),
        "settings + turning": (V(lambda w, c: apply_turning(
            apply_settings(w.agent, c), c, params, mobs_lib.centre(w.mobs)[0], w.mobs.alive[0],
            step_mod.target_point(w, params))), (worlds, cmd)),
        "melee": (V(lambda w: step_mod._melee(w, w.agent, jnp.zeros(w.mobs.alive.shape),
                                              params)), (worlds,)),
        "agent motion (walk)": (V(lambda w, c: walk(w.columns, w.agent, c, params)), (worlds, cmd)),
        "dropped items": (V(lambda w: blocks.update_drops(w.columns, w.grid.shape[1], w.drops,
                                                   w.agent)), (worlds,)),
        "placement test": (V(lambda w, c: blocks.placement(
            w.grid, w.agent, w.aim, c["place"], box(w.agent), mobs_lib.boxes(w.mobs),
            w.mobs.alive)), (worlds, cmd)),
        "mobs": (V(lambda w: mobs_lib.act(w.columns, w.grid.shape[1], w.mobs, w.agent.pos,
                                          w.tick, params)),
                 (worlds,)),
        "arrows": (V(lambda w: arrows_lib.fly(w.columns, w.grid.shape[1], w.arrows,
                                              *box(w.agent), params)),
                   (worlds,)),
        "grid write (one cell)": (V(lambda w: write_cell(w.grid, w.aim.cell, jnp.int32(0),
                                                         w.aim.cell >= 0)), (worlds,)),
        "select over a whole world": (V(lambda a, b: jax.tree.map(
            lambda x, y: jnp.where(a.mission_over, x, y), a, b)), (worlds, worlds)),
        "grid copy (grid + 0)": (V(lambda w: w.grid + 0), (worlds,)),
    }
    out = []
    for name, (fn, args) in parts.items():
        try:
            f = jax.jit(fn)
            jax.block_until_ready(f(*args))
            ms = 1e3 * _report.median_seconds(lambda f=f, a=args: jax.block_until_ready(f(*a)), 7)
        except Exception as err:  # noqa: BLE001 - an internal signature changed
            print(f"  {name}: failed ({type(err).__name__}: {err})", flush=True)
            continue
        print(f"  {name:30s} {ms:9.2f} ms  {n / ms * 1e3:>14,.0f} worlds/s", flush=True)
        out.append((name, ms))
    return out


# ----------------------------------------------------------------------------- devices
def split_across_devices(run_local: Callable, devices: int) -> tuple[Callable, Any]:
    """(run, sharding): `run_local(state, key)` on each device's shard of the batch (leading
    axis), keys folded with the device index; nothing crosses devices (every world is
    independent), so this is the whole batch split over the cores."""
    from jax.sharding import NamedSharding
    from jax.sharding import PartitionSpec as P

    mesh = jax.make_mesh((devices,), ("worlds",))

    def body(state, key):
        return run_local(state, jax.random.fold_in(key, jax.lax.axis_index("worlds")))

    run = jax.jit(jax.shard_map(body, mesh=mesh, in_specs=(P("worlds"), P()),
                                out_specs=P("worlds"), check_vma=False))
    return run, NamedSharding(mesh, P("worlds"))


def on_devices(make: Callable[[int], tuple[Callable, Any]], n: int) -> tuple[Callable, Any]:
    """`make(n_local) -> (run, state)` for the whole batch of n: as is on one device, else split
    over `DEVICES` devices with the state placed shard by shard."""
    if DEVICES == 1:
        return make(n)
    if n % DEVICES:
        raise ValueError(f"--devices {DEVICES} must divide the batch size {n}")
    run_local, _ = make(n // DEVICES)
    _, state = make(n)
    run, sharding = split_across_devices(run_local, DEVICES)
    return run, jax.device_put(state, sharding)


# ----------------------------------------------------------------------------- timing
def rate(run: Callable, state: Any, n: int, steps: int, repeats: int) -> float:
    """World-steps per second: median over `repeats` timed calls after a warm-up call."""
    jax.block_until_ready(run(state, jax.random.key(10)))
    calls = iter(range(11, 11 + repeats))
    seconds = _report.median_seconds(
        lambda: jax.block_until_ready(run(state, jax.random.key(next(calls)))), repeats)
    return n * steps / seconds


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="batch 4096 only, few steps (< 1 min "
                    "with a warm compilation cache)")
    ap.add_argument("--batches", type=int, nargs="*", default=None)
    ap.add_argument("--steps", type=int, default=None)
    ap.add_argument("--repeats", type=int, default=None)
    ap.add_argument("--no-craftax", action="store_true", help="skip the peer")
    ap.add_argument("--devices", type=int, default=1, help="split every batch (ours and the "
                    "peer's) over N single-threaded CPU devices, one per core")
    ap.add_argument("--no-write", action="store_true", help="do not write BENCHMARKS.md")
    ap.add_argument("--profile", metavar="SCENARIO", help="time the subsystems of one step of "
                    "SCENARIO at the first batch size and exit")
    args = ap.parse_args()
    if args.profile:
        n = (args.batches or [REPORT_BATCH])[0]
        print(f"profile of {args.profile} at {n} worlds (each part jitted and vmapped alone)")
        profile(args.profile, n)
        return
    batches = args.batches or ([REPORT_BATCH] if args.quick else list(BATCHES))
    steps = args.steps or (10 if args.quick else 50)
    repeats = args.repeats or (3 if args.quick else 5)
    t_start = time.perf_counter()
    load_start = os.getloadavg()[0]

    rates: dict[str, dict[int, float]] = {}
    bytes_per_world: dict[str, int] = {}
    notes: list[str] = []

    def record(name: str, n: int, value: float) -> None:
        rates.setdefault(name, {})[n] = value
        print(f"{name:>22s}  batch {n:>6d}  {value:>14,.0f} world-steps/s", flush=True)

    for scenario in SCENARIOS:
        worlds, params = sims_worlds(scenario, max(batches))
        bytes_per_world[scenario] = state_bytes(worlds)
        for n in batches:
            run, batch = on_devices(
                lambda m, worlds=worlds, params=params: (sims_random_run(params, m, steps),
                                                          tile(worlds, m)), n)
            record(scenario, n, rate(run, batch, n, steps, repeats))
            if scenario in TREE_SCENARIOS:
                def tree_run(m, worlds=worlds, params=params):
                    batch = tile(worlds, m)
                    run, tstate = sims_tree_run(params, m, steps, batch)
                    return run, (batch, tstate)

                try:
                    run, carry = on_devices(tree_run, n)
                except ImportError as err:  # jaxbt's examples or compiler not there yet
                    notes.append(f"{scenario}_tree skipped: {err}")
                    continue
                record(f"{scenario}_tree", n, rate(run, carry, n, steps, repeats))
                bytes_per_world[f"{scenario}_tree"] = state_bytes(carry)
        del worlds

    if not args.no_craftax:
        try:
            for n in batches:
                run, states = on_devices(lambda m: craftax_setup(m, steps), n)
                bytes_per_world["craftax_classic"] = state_bytes(states)
                record("craftax_classic", n, rate(run, states, n, steps, repeats))
        except ImportError as err:
            notes.append(f"craftax_classic skipped (pip install craftax): {err}")

    names = [k for sc in SCENARIOS for k in (sc, f"{sc}_tree")] + ["craftax_classic"]
    names = [k for k in names if k in rates]
    peer = rates.get("craftax_classic", {})
    title = "## sims: world-steps per second" + (
        "" if DEVICES == 1 else f", the batch split over {DEVICES} single-threaded CPU devices")
    lines = [title, "",
             f"{steps} steps per timed call, median of {repeats}; random commands (sims) and "
             "random actions (Craftax-Classic, symbolic, inner step without auto-reset). "
             "`*_tree` = observe + Figure 13 tick + step in that arena.", "",
             "| | " + " | ".join(f"{n} worlds" for n in batches) + " | bytes/world |",
             "|---|" + "---|" * (len(batches) + 1)]
    for k in names:
        cells = [f"{rates[k][n]:,.0f}" for n in batches]
        lines.append(f"| {k} | " + " | ".join(cells) + f" | {bytes_per_world.get(k, 0):,} |")
    if peer:
        lines += ["", "Ratio to Craftax-Classic in the same run:", "",
                  "| | " + " | ".join(f"{n}" for n in batches) + " |",
                  "|---|" + "---|" * len(batches)]
        for k in names:
            if k != "craftax_classic":
                lines.append(f"| {k} | " + " | ".join(f"{rates[k][n] / peer[n]:.1f}x"
                                                      for n in batches) + " |")
    report_n = REPORT_BATCH if REPORT_BATCH in batches else max(batches)
    lines += ["", f"Targets at {report_n} worlds (world-steps/s, and >= 10x Craftax-Classic):", ""]
    for k, target in TARGETS.items():
        if k in rates:
            got = rates[k][report_n]
            vs = f", {got / peer[report_n]:.1f}x peer" if report_n in peer else ""
            lines.append(f"- {k}: {got:,.0f} vs {target:,} ({'met' if got >= target else 'MISSED'}"
                         f"{vs})")
    lines += [f"- note: {n}" for n in notes]
    lines += ["", f"Load average (1 min) at the start and end of the run: {load_start:.2f}, "
              f"{os.getloadavg()[0]:.2f} (2 cores)."]
    if DEVICES > 1:
        lines += ["", f"Both simulators ran with `--devices {DEVICES}`: XLA's CPU client split "
                  f"into {DEVICES} devices of one thread each "
                  f"(`--xla_force_host_platform_device_count={DEVICES} "
                  "--xla_cpu_multi_thread_eigen=false`), each stepping its 1/"
                  f"{DEVICES} of the batch under `jax.shard_map` (no communication)."]
    else:
        lines += ["", FLOOR_NOTES]
    print("\n".join(lines))
    if not args.no_write:
        _report.write_section("sim" if DEVICES == 1 else f"sim_{DEVICES}dev", "\n".join(lines))
    print(f"total {time.perf_counter() - t_start:.0f} s", flush=True)
    result = {"bench": "sim", "batch": report_n, "devices": DEVICES,
              "world_steps_per_s": {k: round(rates[k][report_n]) for k in names},
              "bytes_per_world": bytes_per_world}
    if report_n in peer:
        result["ratio_vs_craftax"] = {k: round(rates[k][report_n] / peer[report_n], 2)
                                      for k in names if k != "craftax_classic"}
    _report.emit(result)


if __name__ == "__main__":
    main()
