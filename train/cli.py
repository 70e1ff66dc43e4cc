"""The `jaxbt` command line. Subcommands import their heavy dependencies (JAX) only when run.

    jaxbt demo [--worlds 4096] [--ticks 16] [--seed 0]
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence


def demo(args: argparse.Namespace) -> int:
    """Compile the Figure 13 tree, tick it over random worlds and print its picture and trace."""
    import time

    import jax
    import numpy as np

    import jaxbt
    from jaxbt import display, examples

    tree = examples.figure13()
    bt = jaxbt.compile(tree, obs=examples.figure13_obs(), command=examples.command_template(),
                       name="figure13")
    B, T = args.worlds, args.ticks
    tick = jax.vmap(bt.tick, in_axes=(None, 0, 0, 0))

    def step(state, key):
        k_obs, k_tick = jax.random.split(key)
        obs = examples.random_figure13_obs(k_obs, B)
        out = tick({}, state, obs, jax.random.split(k_tick, B))
        return out.state, (out.status, out.trace.status)

    @jax.jit
    def run(key):
        k_init, k_ticks = jax.random.split(key)
        state = jax.vmap(bt.init)(jax.random.split(k_init, B))
        return jax.lax.scan(step, state, jax.random.split(k_ticks, T))[1]

    key = jax.random.key(args.seed)
    start = time.perf_counter()
    status, trace_status = jax.block_until_ready(run(key))
    first = time.perf_counter() - start
    start = time.perf_counter()
    jax.block_until_ready(run(key))
    again = time.perf_counter() - start

    print("Figure 13, the manual fighting tree (thesis Section 4):\n")
    print(display.text(bt))
    print(f"\nTicked {T} times over {B} random worlds: {T * B / again:.3g} agent-ticks/s, "
          "random observations drawn in the loop "
          f"(first call, with compilation: {first:.2f} s).")
    root = np.asarray(status).ravel()
    names = {int(s): jaxbt.Status(s).name for s in (jaxbt.SUCCESS, jaxbt.FAILURE, jaxbt.RUNNING)}
    print("Root status: " + ", ".join(
        f"{names[s]} {np.mean(root == s):.1%}" for s in sorted(names)))
    print("\nPer node, over all world-ticks: the fraction ticked, and how those ticks ended:\n")
    print(display.summary(bt, trace_status))
    print("\nOne world's last tick (✓ success, ✗ failure, … running, · not ticked):\n")
    print(display.text(bt, np.asarray(trace_status)[-1], world=0))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="jaxbt", description="Behavior trees and learning nodes, compiled with JAX.")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("demo", help="tick the thesis's Figure 13 tree over random worlds")
    p.add_argument("--worlds", type=_positive, default=4096, help="worlds ticked at once")
    p.add_argument("--ticks", type=_positive, default=16, help="ticks per world")
    p.add_argument("--seed", type=int, default=0, help="seed of the random observations")
    p.set_defaults(handler=demo)
    return parser


def _positive(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the `jaxbt` command."""
    args = build_parser().parse_args(argv)
    return args.handler(args)


if __name__ == "__main__":
    sys.exit(main())
