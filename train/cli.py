"""The `jaxbt` command line.

    jaxbt demo                     # train "DQN 5 obs" and print its table beside Manual and Random
    jaxbt demo --tree-only         # no training: Figure 13 over 4096 random observations
    jaxbt train "DQN 5 obs"        # one configuration of Experiment 1
    jaxbt experiment exp1 --quick  # every configuration; writes a results folder
    jaxbt eval results/exp1/checkpoints/dqn_5_obs.jbt
    jaxbt eval --manual            # or --random, --random-multi
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import shlex
import sys
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

DEMO_CONFIGS = ("DQN 5 obs", "Manual", "Random")


def _budget(args: argparse.Namespace, default: str, named: Any = None) -> Any:
    """The budget the options name, with --steps/--worlds/... applied; `named(name)` gives an
    experiment's own version of a named budget (default: the shared presets)."""
    from train.thesis.budgets import budget_of, replace_budget

    name = "quick" if getattr(args, "quick", False) else (args.budget or default)
    changes = {}
    if args.steps is not None:
        changes["total_steps"] = args.steps
    if args.worlds is not None:
        changes["num_worlds"] = args.worlds
        changes["pool_size"] = max(args.worlds, 16)
    if args.episodes is not None:
        changes["eval_episodes"] = args.episodes
    if getattr(args, "eval_mode", None) is not None:
        changes["eval_mode"] = args.eval_mode
    if getattr(args, "validate", None) is not None:
        changes["validation_episodes"] = args.validate
    if getattr(args, "retries", None) is not None:
        changes["retries"] = args.retries
    return replace_budget((named or budget_of)(name), **changes)


def _overrides(args: argparse.Namespace) -> dict | None:
    return {} if getattr(args, "sim_defaults", False) else None


def _command_line(argv: Sequence[str] | None) -> str:
    return "jaxbt " + " ".join(shlex.quote(a) for a in (sys.argv[1:] if argv is None else argv))


def _output_folder(path: str | Path) -> Path:
    """The results folder, created now (before any training) so that a bad path fails first."""
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise CommandError(f"--out {out}: exists and is not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise CommandError(f"--out {out}: cannot be created ({err.strerror})") from None
    if not os.access(out, os.W_OK):
        raise CommandError(f"--out {out}: is not writable")
    return _process_folder(out)


def _process_folder(out: Path) -> Path:
    """Process 0 of a multi-process run writes the results folder; any other process works in
    a scratch copy of it (what --resume reads), removed when the command ends."""
    import atexit
    import shutil
    import tempfile

    from train.io.distributed import is_main_process

    if is_main_process():
        return out
    scratch = Path(tempfile.mkdtemp(prefix="jaxbt-process-"))
    atexit.register(shutil.rmtree, scratch, True)
    shutil.copytree(out, scratch, dirs_exist_ok=True, ignore=shutil.ignore_patterns("logs"))
    return scratch


def _policy_file(path: str) -> Path:
    """A policy checkpoint given on the command line, opened and verified before any training."""
    from train.io.checkpoint import read_checkpoint_info

    info = read_checkpoint_info(path)
    if info["kind"] != "params":
        raise CommandError(f"{path}: holds a {info['kind']}, not a policy's parameters")
    return Path(path)


class CommandError(ValueError):
    """A command line that cannot work (a bad path, conflicting options)."""


def _print_table(rows: list[dict[str, Any]]) -> None:
    from train.thesis.report import table_markdown

    print(table_markdown(rows))


# ---------------------------------------------------------------- commands


def cmd_demo(args: argparse.Namespace, argv: Sequence[str] | None) -> int:
    if args.tree_only:
        return demo_tree_only(args)
    from train.thesis import exp1 as ex

    budget = _budget(args, "demo")
    out = _output_folder(args.out)
    print(f"Training '{DEMO_CONFIGS[0]}' through Figure 15 for {budget.total_steps:,} world ticks "
          f"({budget.num_worlds} worlds at once; the thesis trained 25,000 ticks of one world), "
          f"then {budget.eval_episodes} evaluation missions each for it, Manual and Random.",
          flush=True)
    start = time.perf_counter()
    rows = ex.run_experiment("exp1", out, budget, DEMO_CONFIGS, args.seed, _overrides(args),
                             progress=not args.no_progress, command=_command_line(argv),
                             resume=args.resume)
    print(f"\nDone in {time.perf_counter() - start:.0f} s; results in {out}/\n")
    _print_table(rows)
    learned, manual = rows[0]["reward"]["mean"], rows[1]["reward"]["mean"]
    verdict = "beats" if learned > manual else "does not beat"
    print(f"{rows[0]['configuration']} {verdict} Manual on mean reward ({learned:.1f} vs "
          f"{manual:.1f}).")
    return 0


def demo_tree_only(args: argparse.Namespace) -> int:
    """The pre-training demo: compile the Figure 13 tree, tick it over random observations
    and print its picture and trace."""
    import time

    import jax
    import numpy as np

    import jaxbt
    from jaxbt import display
    from sims import commands
    from train.thesis.exp1 import figure13
    from train.thesis.leaves import figure13_obs, random_figure13_obs

    tree = figure13()
    bt = jaxbt.compile(tree, obs=figure13_obs(), command=commands.noop(), name="figure13")
    B, T = args.worlds or 4096, args.ticks
    tick = jax.vmap(bt.tick, in_axes=(None, 0, 0, 0))

    def step(state, key):
        k_obs, k_tick = jax.random.split(key)
        obs = random_figure13_obs(k_obs, B)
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


def cmd_train(args: argparse.Namespace, argv: Sequence[str] | None) -> int:
    from train.thesis import exp1 as ex

    config = ex.configuration(args.configuration)
    if not config.learned:
        raise CommandError(f"{config.name!r} is not trained; use `jaxbt eval --manual/--random`")
    budget = _budget(args, "quick")
    out = _output_folder(args.out if args.out else Path("results") / config.slug)
    rows = ex.run_experiment("exp1", out, budget, [config.name], args.seed, _overrides(args),
                             progress=not args.no_progress, command=_command_line(argv),
                             resume=args.resume)
    _print_table(rows)
    print(f"policy: {out / 'checkpoints' / (config.slug + '.jbt')}")
    return 0


def cmd_experiment(args: argparse.Namespace, argv: Sequence[str] | None) -> int:
    from train.thesis import exp1 as ex

    if args.name == "all":
        return cmd_experiment_all(args, argv)
    if args.seeds is None and args.name != "appendix_a":
        args.seeds = 1
    if args.name in ("exp2", "exp3"):
        return cmd_experiment23(args, argv)
    if args.name == "exp4":
        return cmd_experiment4(args, argv)
    if args.name == "appendix_a":
        return cmd_appendix_a(args, argv)
    budget = _budget(args, "full")
    out = _output_folder(args.out if args.out else Path("results") / args.name)
    configs = args.only.split(",") if args.only else None
    rows = ex.run_experiment(args.name, out, budget, configs, args.seed, _overrides(args),
                             progress=not args.no_progress, command=_command_line(argv),
                             resume=args.resume, seeds=args.seeds)
    print()
    _print_table(rows)
    print(f"results: {out}/ (table.md, table.json, episodes.json, learning_curves.png, "
          "box_*.png, checkpoints/)")
    return 0


ALL_EXPERIMENTS: tuple[str, ...] = ("exp1", "exp2", "exp3", "exp4", "appendix_a")
"""What `jaxbt experiment all` runs, in order (an experiment joins once it takes --seeds)."""


def cmd_experiment_all(args: argparse.Namespace, argv: Sequence[str] | None) -> int:
    """Every experiment of `ALL_EXPERIMENTS` into `<--out>/<name>` (default results/<name>),
    then their tables and conclusions into `--results-md` with the command."""
    from train.thesis.report import results_markdown

    if args.only or args.checkpoint:
        raise CommandError("experiment all takes no --only or --checkpoint")
    parent = Path(args.out) if args.out else Path("results")
    folders = {}
    for name in ALL_EXPERIMENTS:
        one = argparse.Namespace(**{**vars(args), "name": name, "out": str(parent / name)})
        print(f"== {name}", flush=True)
        cmd_experiment(one, argv)
        folders[name] = parent / name
    target = Path(args.results_md)
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_text(results_markdown(_command_line(argv), folders))
    print(f"tables and conclusions: {target}")
    return 0


def cmd_experiment4(args: argparse.Namespace, argv: Sequence[str] | None) -> int:
    """Experiment 4 (`train.thesis.exp4`): Manual and Learned on the walls and the full house."""
    from train.thesis import exp4

    if args.only or args.checkpoint:
        raise CommandError("exp4 takes no --only or --checkpoint")
    budget = _budget(args, "full", exp4.house_budget)
    name = "quick" if args.quick else (args.budget or "full")
    out = _output_folder(args.out if args.out else Path("results") / "exp4")
    done = out / "table.json"
    if args.resume and done.exists():  # exp4 resumes whole: a finished folder is kept
        table = json.loads(done.read_text())
        meta = table.get("meta", {})
        if (len(table.get("rows", [])) == len(exp4.HOUSES) * len(exp4.CONFIGURATIONS)
                and meta.get("seed") == args.seed and meta.get("seeds", 1) == args.seeds
                and meta.get("budget") == budget.__dict__):
            print(f"exp4: {done} is finished; kept (--resume)")
            print(exp4.table_markdown(table["rows"]))
            return 0
    rows = exp4.run_experiment(out, budget, args.seed, args.episodes or exp4.MISSIONS,
                               progress=not args.no_progress, command=_command_line(argv),
                               max_steps=exp4.EVAL_STEPS.get(name), seeds=args.seeds)
    print()
    print(exp4.table_markdown(rows))
    print(f"results: {out}/ (table.md, table.json, curves.json, learning_curves.png)")
    return 0


def cmd_experiment23(args: argparse.Namespace, argv: Sequence[str] | None) -> int:
    """Experiments 2 and 3 (`train.thesis.exp2`, `train.thesis.exp3`)."""
    from train.thesis import exp2, exp3

    budget = _budget(args, "full")
    checkpoint = None if args.checkpoint is None else _policy_file(args.checkpoint)
    out = _output_folder(args.out if args.out else Path("results") / args.name)
    configs = args.only.split(",") if args.only else None
    common = dict(budget=budget, configs=configs, seed=args.seed,
                  progress=not args.no_progress, command=_command_line(argv), seeds=args.seeds)
    if args.name == "exp2":
        rows = exp2.run_exp2(out, checkpoint=checkpoint, resume=args.resume, **common)
        claims = exp2.claims_markdown(rows)
    else:
        rows = exp3.run_exp3(out, resume=args.resume, **common)
        claims = exp3.claims_markdown(rows)
    print()
    _print_table(rows)
    print(claims)
    print(f"results: {out}/ (table.md, table.json, episodes.json, learning_curves.png, "
          "box_*.png, checkpoints/" + (", per_type.md/json, box_by_type_*.png)"
                                       if args.name == "exp3" else ")"))
    return 0


def cmd_eval(args: argparse.Namespace, argv: Sequence[str] | None) -> int:
    import jax

    from train.thesis import exp1 as ex
    from train.thesis.arenas import exp1_worlds

    del argv
    fixed = [n for n, on in (("Manual", args.manual), ("Random", args.random),
                             ("Random multi", args.random_multi)) if on]
    if bool(fixed) == bool(args.checkpoint) or len(fixed) > 1:
        raise CommandError("give one of a checkpoint path, --manual, --random, --random-multi")
    key = jax.random.key(args.seed)
    if fixed:
        config = ex.configuration(fixed[0])
        result = ex.evaluate_fixed(config, exp1_worlds(_overrides(args)), args.episodes or 50,
                                   key)
        row = ex.ConfigurationResult(config, result).row()
    else:
        config, trainer, params = ex.load_policy(args.checkpoint,
                                                 worlds=exp1_worlds(_overrides(args)))
        result = ex.evaluate_policy(trainer, {ex.FIGHT_NODE: params}, args.episodes or 50,
                                    key, args.eval_mode)
        row = ex.ConfigurationResult(config, result).row()
    _print_table([row])
    if args.json:
        print(json.dumps(row))
    return 0


def cmd_appendix_a(args: argparse.Namespace, argv: Sequence[str] | None) -> int:
    """Appendix A (`train.thesis.appendix_a`): *GatherOrBuild over learned sub-trees, three
    training regimes side by side on the same seeds."""
    from train.thesis import appendix_a, exp4

    if args.only or args.checkpoint:
        raise CommandError("appendix_a takes no --only or --checkpoint")
    budget = _budget(args, "quick")
    name = "quick" if args.quick else (args.budget or "quick")
    out = _output_folder(args.out if args.out else Path("results") / "appendix_a")
    seeds = appendix_a.SEEDS if args.seeds is None else args.seeds
    appendix_a.run_experiment(out, budget, seeds, args.seed,
                              missions=args.episodes or appendix_a.MISSIONS,
                              progress=not args.no_progress, command=_command_line(argv),
                              max_steps=exp4.EVAL_STEPS.get(name))
    print()
    print((out / "table.md").read_text())
    print(f"results: {out}/ (table.md, table.json, curves.json, learning_curves.png)")
    return 0


# ---------------------------------------------------------------- parser


def _budget_options(p: argparse.ArgumentParser, default: str) -> None:
    p.add_argument("--budget", choices=("tiny", "quick", "demo", "full"), default=None,
                   help=f"training budget preset (default {default})")
    p.add_argument("--steps", type=_positive, default=None, help="world ticks per configuration")
    p.add_argument("--worlds", type=_positive, default=None, help="worlds trained in parallel")
    p.add_argument("--episodes", type=_positive, default=None, help="evaluation missions (50)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--eval-mode", choices=("predict", "as_trained", "greedy"), default=None,
                   help="how learned nodes act in evaluation (default predict: softmax "
                   "of Q / policy sampling, see Budget.eval_mode)")
    p.add_argument("--validate", type=int, default=None, metavar="N",
                   help="play N validation missions at points of the run's second half and "
                   "keep each seed's best parameters (0: keep the last; see "
                   "Budget.validation_episodes; exp4 plays as many as its table, --episodes)")
    p.add_argument("--retries", type=int, default=None, metavar="N",
                   help="train a fighting row's seed again from a fresh key, up to N times, "
                   "while its best validation score is below exp1.STALLED_SCORE (see "
                   "Budget.retries; Experiments 1 and 2 only)")
    p.add_argument("--sim-defaults", action="store_true",
                   help="the simulator's own skeleton_arena, without EXP1_OVERRIDES")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.add_argument("--resume", action="store_true",
                   help="continue a cut run in the same --out from its first unfinished row")


def _scale_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--devices", type=_positive, default=None,
                   help="split the worlds over N devices (on a CPU: N XLA CPU devices)")
    p.add_argument("--processes", type=_positive, default=None,
                   help="one of P processes training together (jax.distributed)")
    p.add_argument("--process-id", type=int, default=None, help="this process, 0 to P-1")
    p.add_argument("--coordinator", default=None, help="HOST:PORT of process 0")


@contextlib.contextmanager
def _scaled(args: argparse.Namespace) -> Iterator[None]:
    """The processes and device mesh that --processes/--devices ask for, around a command."""
    names = ("processes", "process_id", "coordinator")
    given = [getattr(args, n, None) is not None for n in names]
    if any(given) and not all(given):
        raise CommandError("--processes, --process-id and --coordinator go together")
    devices = getattr(args, "devices", None)
    if not any(given) and devices is None:
        yield
        return
    import jax

    from train.io import distributed

    if all(given):
        distributed.initialize(args.processes, args.process_id, args.coordinator)
    elif jax.default_backend() == "cpu" and devices > len(jax.devices()):
        distributed.use_cpu_devices(devices)
    with distributed.training_mesh(distributed.world_mesh(devices)):
        yield


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="jaxbt", description=(
        "Behavior trees with learning nodes, trained in a JAX simulator (Experiment 1)."))
    parser.add_argument("--debug", action="store_true",
                        help="show the full traceback of an error instead of one line")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("demo", help="train DQN 5 obs; print its table beside Manual and Random")
    p.add_argument("--tree-only", action="store_true",
                   help="no training: tick Figure 13 over random observations (--worlds, default "
                        "4096, --ticks)")
    p.add_argument("--ticks", type=_positive, default=16, help="ticks per world (--tree-only)")
    p.add_argument("--out", default="results/demo")
    _budget_options(p, "demo")
    p.set_defaults(run=cmd_demo)

    p = sub.add_parser("train", help="train one configuration of Experiment 1")
    p.add_argument("configuration", help='a Table 3 name, e.g. "DQN 5 obs" or dqn_5_obs')
    p.add_argument("--out", default=None, help="results folder (results/<configuration>)")
    p.add_argument("--quick", action="store_true", help="the quick budget")
    _budget_options(p, "quick")
    _scale_options(p)
    p.set_defaults(run=cmd_train)

    p = sub.add_parser("experiment", help="run every configuration of an experiment")
    p.add_argument("name", choices=("exp1", "exp2", "exp3", "exp4", "appendix_a", "all"),
                   help="an experiment, or all of them (writes --results-md)")
    p.add_argument("--checkpoint", default=None,
                   help="exp2: the Experiment 1 'DQN 8 move stop' policy to reuse (trained "
                        "first when not given)")
    p.add_argument("--out", default=None, help="results folder (results/<name>)")
    p.add_argument("--quick", action="store_true", help="the quick budget")
    p.add_argument("--only", default=None, help="comma-separated configuration names")
    p.add_argument("--seeds", type=_positive, default=None,
                   help="seeds per learned row, trained together (--seed, --seed + 1, ...; "
                        "default 1, appendix_a 3); tables give the mean over seeds with a "
                        "95%% interval")
    p.add_argument("--results-md", default="docs/results.md",
                   help="experiment all: where the tables and conclusions go")
    _budget_options(p, "full")
    _scale_options(p)
    p.set_defaults(run=cmd_experiment)

    p = sub.add_parser("eval", help="evaluate a saved policy or a fixed tree over 50 missions")
    p.add_argument("checkpoint", nargs="?", default=None, help="a policy .jbt from train")
    p.add_argument("--manual", action="store_true", help="Figure 13")
    p.add_argument("--random", action="store_true", help="Figure 15 with a uniform policy")
    p.add_argument("--random-multi", action="store_true", help="as --random, MultiDiscrete")
    p.add_argument("--episodes", type=_positive, default=None, help="missions (50)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--sim-defaults", action="store_true")
    p.add_argument("--json", action="store_true", help="also print the row as JSON")
    p.add_argument("--eval-mode", choices=("predict", "as_trained", "greedy"),
                   default="predict",
                   help="how the learned node acts (default predict, see Budget.eval_mode)")
    p.set_defaults(run=cmd_eval)
    return parser


def _positive(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


EXPECTED_ERRORS: tuple[type[BaseException], ...] = (ValueError, TypeError, OSError,
                                                    FloatingPointError, KeyError)
"""Errors a user's input can cause (bad settings, checkpoint and scenario errors, files, a
non-finite run): one line and exit code 2; anything else is a bug and keeps its traceback."""


def _compilation_cache() -> None:
    """Compiled programs persist between runs (train.io.cache); a folder that cannot be made
    costs only the cache, so it is a warning."""
    from train.io.cache import enable_compilation_cache

    try:
        enable_compilation_cache()
    except OSError as err:
        print(f"warning: {err.strerror}; compiling without a persistent cache", file=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the `jaxbt` script."""
    args = build_parser().parse_args(argv)
    _compilation_cache()
    try:
        with _scaled(args):
            return int(args.run(args, argv) or 0)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except EXPECTED_ERRORS as err:
        if args.debug:
            raise
        message = str(err) if not isinstance(err, KeyError) else f"missing key {err}"
        if isinstance(err, OSError) and err.filename is not None:
            message = f"{err.filename}: {err.strerror}"
        print(f"error: {message.splitlines()[0] if message else type(err).__name__} "
              "(--debug for the traceback)", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
