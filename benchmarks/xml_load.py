"""Seconds to load a 1,000-node BehaviorTree.CPP XML tree and compile it (jaxbt.compile, then
XLA's compile of the jitted tick vmapped over 4096 worlds), median over repeats.

The tree is generated (seeded): BT.CPP's Sequence, ReactiveSequence, Fallback, ReactiveFallback
and Inverter over custom conditions and actions from a `leaves` registry. Every repeat reads
the text afresh and builds a new tree, so nothing is reused between repeats; the persistent
compilation cache is off.

    python benchmarks/xml_load.py [--quick] [--nodes 1000] [--no-write]
"""

from __future__ import annotations

import argparse
import random
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import _report  # noqa: E402
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

import jaxbt  # noqa: E402
from jaxbt import xml  # noqa: E402

N_SLOTS = 64
WORLDS = 4096
CONTROLS = ["Sequence", "ReactiveSequence", "Fallback", "ReactiveFallback"]


def generate(n_nodes: int, seed: int = 0) -> tuple[str, int]:
    """BT.CPP v4 text of a random tree of exactly n_nodes nodes."""
    rng = random.Random(seed)
    count = [0]

    def node(budget: int, depth: int) -> str:
        count[0] += 1
        if budget <= 1 or depth > 12:
            k = rng.randrange(N_SLOTS)
            return f'<Check slot="{k}"/>' if rng.random() < 0.5 else f'<Act slot="{k}"/>'
        if rng.random() < 0.1:
            return f"<Inverter>{node(budget - 1, depth + 1)}</Inverter>"
        rest, kids = budget - 1, []
        while rest > 0:
            size = min(rest, rng.randint(1, max(1, budget // 3)))
            kids.append(node(size, depth + 1))
            rest -= size
        tag = rng.choice(CONTROLS)
        return f"<{tag}>{''.join(kids)}</{tag}>"

    body = node(n_nodes, 0)
    model = ('<TreeNodesModel><Condition ID="Check"><input_port name="slot"/></Condition>'
             '<Action ID="Act"><input_port name="slot"/></Action></TreeNodesModel>')
    return (f'<root BTCPP_format="4" main_tree_to_execute="Main"><BehaviorTree ID="Main">'
            f"{body}</BehaviorTree>{model}</root>"), count[0]


LEAVES = {
    "Check": lambda a: jaxbt.Condition(
        a["name"], lambda o, b, k=int(a["slot"]): o["flag"][k]),
    "Act": lambda a: jaxbt.Action(
        a["name"], lambda o, b, k=int(a["slot"]): jaxbt.act(o["status"][k], c=k)),
}


def obs_example() -> dict:
    return {"flag": jnp.zeros(N_SLOTS, bool), "status": jnp.ones(N_SLOTS, jnp.int32)}


def once(text: str) -> tuple[float, float, float, int]:
    """(load, jaxbt.compile, XLA compile) seconds for one fresh tree, and its node count."""
    t0 = time.perf_counter()
    tree = xml.load(text, leaves=LEAVES)
    t1 = time.perf_counter()
    compiled = jaxbt.compile(tree, obs=obs_example(), command={"c": jnp.int32(-1)})
    t2 = time.perf_counter()
    tick = jax.jit(jax.vmap(compiled.tick, in_axes=(None, 0, 0, None)))
    batch = jax.tree.map(lambda x: jnp.zeros((WORLDS,) + x.shape, x.dtype), obs_example())
    state = jax.vmap(compiled.init)(jnp.zeros(WORLDS))
    tick.lower(None, state, batch, None).compile()
    t3 = time.perf_counter()
    return t1 - t0, t2 - t1, t3 - t2, len(compiled.nodes)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="3 repeats instead of 7")
    ap.add_argument("--nodes", type=int, default=1000)
    ap.add_argument("--no-write", action="store_true", help="do not write BENCHMARKS.md")
    args = ap.parse_args()
    jax.config.update("jax_enable_compilation_cache", False)
    text, n = generate(args.nodes)
    repeats = 3 if args.quick else 7
    once(text)  # warm up Python and JAX's own caches of primitives, not this tree's program
    runs = [once(text) for _ in range(repeats)]
    med = {k: sorted(r[i] for r in runs)[len(runs) // 2]
           for i, k in enumerate(("load", "jaxbt_compile", "xla_compile"))}
    total = sorted(sum(r[:3]) for r in runs)[len(runs) // 2]
    nodes = runs[0][3]
    print(f"{nodes}-node BT.CPP XML tree ({len(text) / 1024:.0f} KiB), median of {repeats}:")
    print(f"  xml.load        {med['load']:.3f} s")
    print(f"  jaxbt.compile   {med['jaxbt_compile']:.3f} s")
    print(f"  XLA compile     {med['xla_compile']:.3f} s   (tick vmapped over {WORLDS} worlds)")
    print(f"  load + compile  {total:.3f} s")
    if not args.no_write:
        _report.write_section("xml_load", "\n".join([
            "## Loading BehaviorTree.CPP XML", "",
            f"A generated {nodes}-node BT.CPP v4 tree ({len(text) / 1024:.0f} KiB of XML), median "
            f"of {repeats} fresh loads:", "",
            "| xml.load | jaxbt.compile | XLA compile (4096 worlds) | load + compile |",
            "|---|---|---|---|",
            f"| {med['load']:.3f} s | {med['jaxbt_compile']:.3f} s | {med['xla_compile']:.3f} s "
            f"| {total:.3f} s |"]))
    _report.emit({"benchmark": "xml_load", "nodes": nodes, "repeats": repeats,
                  **{f"{k}_s": round(v, 4) for k, v in med.items()},
                  "load_and_compile_s": round(total, 4)})


if __name__ == "__main__":
    main()
