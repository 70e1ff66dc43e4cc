"""Experiment 2 (Section 5, Table 4): learning control-flow nodes on `obstacle_arena`.

    rows = run_exp2("results/exp2", budget="quick")

Trees (trees.md, Section 5):
- `manual_tree2()`: Figure 21, Experiment 1's manual tree (aiming first) with every move a
  `{Move with jump: d}` (`leaves.move_with_jump`, Figure 23) and `target enemy` replaced by
  `?[ (enemy targeted?), turn towards enemy ]`;
- `control_node(turn)`, `control_tree(turn)`: Figure 22 (`turn=False`) and Figure 24
  (`turn=True`): `->[ (enemy close?), *Control[ {Move with jump: d} x 8, stop move, target,
  start attack, stop attack ] ]`, the children in the order of Experiment 1's "8 move stop"
  actions, and the same "5 obs" observation, so that policy fits this node unchanged;
  `observe_type=True` adds the enemy type to the node's observation (Experiment 3's
  Observation tree).

Motions follow "8 move stop": every child that is not a move sets both motion settings to 0,
so a move lasts the ticks it is chosen in. `(enemy targeted?)` succeeding in the turning branch
writes no command (as in Figure 24: the branch is a condition then), so a motion may carry on.

The rows: Figure 22's node trained (DQN) and with continuous turning (Figure 24, DQN+turn);
Experiment 1's "DQN 8 move stop" policy loaded unchanged into both (DQN+reuse, DQN+reuse+turn;
trained here with Experiment 1's machinery when no checkpoint is given); Manual (Figure 21);
Random. The results folder is Experiment 1's (`train.thesis.report`). With `seeds=N` the trained
rows and the reused source train N seeds together (`train.nodes.seeds`), and seed i of a reuse
row runs seed i's source policy (a `checkpoint` given is one policy: its rows have one seed).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict
from functools import partial
from pathlib import Path
from typing import Any

from jaxbt import Fallback, LearningControl, Node
from jaxbt import Sequence as SequenceNode
from sims import commands
from train.nodes.policies import import_policy
from train.nodes.seeds import seed_path, split_keys, stack_seeds
from train.nodes.trainer import make_tree_trainer
from train.thesis import exp1, report, rows
from train.thesis.arenas import EXP1_OVERRIDES, exp1_worlds, exp2_worlds
from train.thesis.budgets import Budget, budget_of
from train.thesis.leaves import (
    compass_actions,
    fight_actions,
    fight_conditions,
    move_with_jump,
    turn_towards_enemy,
)
from train.thesis.spaces import enemy_type_feature, observation

CONTROL_NODE = "Control"
"""The name of Figure 22/24's learning control-flow node."""

THESIS_TABLE4 = {"DQN": 1912.35, "DQN+turn": 2010.85, "DQN+reuse": 1834.32,
                 "DQN+reuse+turn": 1851.24, "Manual": 1630.4}
"""Table 4's mean rewards."""

REUSE_SOURCE = "DQN 8 move stop"
"""The Experiment 1 configuration whose policy Experiment 2 reuses."""


# ---------------------------------------------------------------- trees


def manual_tree2() -> Node:
    """Figure 21: aim by turning, approach into range, back off, stop, strafe left, attack; each
    move jumps where blocked (motions as in Experiment 1's manual tree)."""
    c = fight_conditions()
    a = fight_actions()
    return SequenceNode([
        c["enemy close?"],
        turn_towards_enemy(stop_motion=False),
        Fallback([c["enemy in range?"], move_with_jump("N", a["move forward"])]),
        Fallback([c["safe distance?"], move_with_jump("S", a["move backward"])]),
        a["stop move"],
        move_with_jump("W", a["move left"]),
        a["start attack"],
    ], name="manual jump fight")


def control_children(turn: bool) -> list[Node]:
    """The 12 children of `*Control`, in "8 move stop" order."""
    rest = compass_actions(stop_after=True)[8:]
    if turn:
        rest[1] = turn_towards_enemy(stop_motion=True)
    return [move_with_jump(d) for d in commands.COMPASS] + rest


def control_node(turn: bool = False, name: str = CONTROL_NODE,
                 observe_type: bool = False) -> LearningControl:
    """Figure 22's (or with `turn` Figure 24's) learning control-flow node, observing "5 obs"
    (plus the enemy type as Discrete(3) with `observe_type`)."""
    features = observation("5 obs")
    if observe_type:
        features = features + (enemy_type_feature(),)
    return LearningControl(name, control_children(turn), features)


def control_tree(turn: bool = False, observe_type: bool = False) -> Node:
    """Figure 22 / Figure 24: `->[ (enemy close?), *Control[...] ]`."""
    return SequenceNode([fight_conditions()["enemy close?"],
                         control_node(turn, observe_type=observe_type)], name="control fight")


# ---------------------------------------------------------------- configurations

_TREES = {
    "control": partial(control_tree, turn=False),
    "control turn": partial(control_tree, turn=True),
    "manual": manual_tree2,
}


def _row(name: str, kind: str, tree: str) -> rows.TreeConfiguration:
    return rows.TreeConfiguration(name, kind, tree, make=_TREES[tree],
                                  nodes=() if kind == "manual" else (CONTROL_NODE,))


EXP2: tuple[rows.TreeConfiguration, ...] = (
    _row("DQN", "dqn", "control"),
    _row("DQN+turn", "dqn", "control turn"),
    _row("DQN+reuse", "reuse", "control"),
    _row("DQN+reuse+turn", "reuse", "control turn"),
    _row("Manual", "manual", "manual"),
    _row("Random", "random", "control"),
)
"""Table 4's rows in the thesis's order, plus Random (the floor reuse must stay well above)."""


def configurations(names: Sequence[str] | None = None) -> tuple[rows.TreeConfiguration, ...]:
    """The named rows of `EXP2` (case-insensitive, '_' = ' '), or all of them."""
    return rows.select(EXP2, "exp2", names)


# ---------------------------------------------------------------- running


def reuse_checkpoint(out: Path, budget: Budget, key, progress: bool) -> Path:
    """Train Experiment 1's "DQN 8 move stop" with its own runner (its arena) into
    `out/exp1_source/` (unless there already) and return the policy file (seed 0's; `key`
    may be stacked seed keys, seed i's file is `train.nodes.seeds.seed_path(path, i)`)."""
    source = exp1.configuration(REUSE_SOURCE)
    path = reuse_path(out)
    seeds = exp1.as_seed_keys(key).shape[0]
    if all(seed_path(path, i).exists() for i in range(seeds)):  # an earlier run trained them
        return path
    exp1.train_configuration(source, budget, key, exp1_worlds(), out / "exp1_source", progress)
    return path


def reuse_path(out: Path) -> Path:
    """Where `reuse_checkpoint` puts the policy it trains."""
    return out / "exp1_source" / "checkpoints" / f"{exp1.configuration(REUSE_SOURCE).slug}.jbt"


def run_exp2(out_dir: str | Path, budget: str | Budget = "full",
             configs: Sequence[str] | None = None, seed: int = 0,
             checkpoint: str | Path | None = None, progress: bool = True,
             command: str | None = None, training: rows.NodeTraining = rows.NodeTraining(),
             resume: bool = False, seeds: int = 1) -> list[dict[str, Any]]:
    """Run Experiment 2 and write its results folder after every row; returns the table rows.
    The reused policy (trained by Experiment 1's runner unless `checkpoint` is given) keeps
    Experiment 1's settings; the nodes trained here use `training`. `resume` continues a cut
    run in the same folder from its first unfinished row. `seeds`: seeds per trained row
    (`seed`, `seed + 1`, ... trained together)."""
    budget = budget_of(budget)
    chosen = configurations(configs)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    worlds = exp2_worlds()
    keys = split_keys(exp1.experiment_keys(seed, seeds), 2)
    k_source, k_rows = keys[:, 0], keys[:, 1]
    reusing, given = any(c.kind == "reuse" for c in chosen), checkpoint is not None
    source = checkpoint if checkpoint is not None or not reusing else reuse_path(out)
    meta = exp2_meta(budget, seed, source, command, training, seeds)
    finished = report.resumed(out, meta, [c.name for c in chosen], resume)
    if checkpoint is None and any(c.kind == "reuse" for c in chosen[len(finished):]):
        checkpoint = reuse_checkpoint(out, budget, k_source, progress)
    log, results = rows.printer(progress), list(finished)
    row_keys = split_keys(k_rows, len(chosen))
    for i, config in enumerate(chosen):
        k = row_keys[:, i]
        if i < len(finished):
            continue
        if config.kind == "dqn":
            r, _ = rows.train_row(config, worlds, budget, k, out, progress, typed=False,
                                  training=training)
        elif config.kind == "reuse":
            trainer = make_tree_trainer(rows.setup(config.build(), worlds, (CONTROL_NODE,),
                                                   budget))
            files = ([Path(checkpoint)] if given else
                     [seed_path(checkpoint, s) for s in range(seeds)])
            per_seed = [{CONTROL_NODE: import_policy(f, trainer, CONTROL_NODE)} for f in files]
            stacked = stack_seeds(per_seed)
            ev, _ = rows.evaluate_all(trainer, stacked, worlds, budget.eval_episodes, k[0],
                                      False, budget.eval_mode)
            r = rows.TreeResult(config, ev, params=per_seed[0], seeds=len(files),
                                all_params=stacked,
                                note=f"policy of Experiment 1's {REUSE_SOURCE!r}, not retrained")
        else:
            r = rows.fixed_row(config, worlds, budget.eval_episodes, k[0], typed=False)
        log(r)
        results.append(r)
        report.write_results(out, results, meta)  # after every row: a cut run keeps its rows
    return [r.row() for r in results]


def exp2_meta(budget: Budget, seed: int, checkpoint: Any, command: str | None,
              training: rows.NodeTraining = rows.NodeTraining(), seeds: int = 1) -> dict:
    """table.json's header for Experiment 2."""
    return {"experiment": "exp2", "scenario": "obstacle_arena",
            "overrides": dict(EXP1_OVERRIDES), "budget": budget.__dict__,
            "node_training": asdict(training), "seed": seed, "seeds": seeds,
            "reused_checkpoint": None if checkpoint is None else str(checkpoint),
            "command": command}


def claims_markdown(table: Sequence[Mapping[str, Any]]) -> str:
    """What issue 6 asks to show, checked on the rows (and the thesis's numbers beside ours)."""
    mean = {r["configuration"]: r["reward"]["mean"] for r in table}
    lines = [report.ordering_markdown(table, THESIS_TABLE4)]
    for n in ("DQN+reuse", "DQN+reuse+turn"):
        new = n.replace("+reuse", "")
        if n in mean and "Random" in mean and new in mean:
            lines.append(f"- {n}: {mean[n]:.1f} against Random {mean['Random']:.1f} and the "
                         f"newly trained {new} {mean[new]:.1f}.")
    if "Manual" in mean:
        for n in ("DQN", "DQN+turn"):
            if n in mean:
                verdict = "reaches" if mean[n] >= mean["Manual"] else "does not reach"
                lines.append(f"- {n} {verdict} Manual's mean reward ({mean[n]:.1f} vs "
                             f"{mean['Manual']:.1f}).")
    return "\n".join(lines) + "\n"


__all__ = [
    "CONTROL_NODE", "EXP2", "REUSE_SOURCE", "THESIS_TABLE4", "claims_markdown",
    "configurations", "control_children", "control_node", "control_tree", "exp2_meta",
    "manual_tree2", "reuse_checkpoint", "run_exp2",
]
