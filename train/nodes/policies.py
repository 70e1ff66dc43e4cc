"""Policies as parts to move between trees: copy a learning node's sub-tree with its own policy,
export and import one node's policy, retrain one node while every other node stays frozen.

    tree = Fallback([Sequence([is_creeper, copy_subtree(control, {"Control": "Control creeper"})]),
                     copy_subtree(control, {"Control": "Control other"})])
    export_policy("creeper.jbt", trainer, "Control creeper", params["Control creeper"])
    params = import_policy("creeper.jbt", other_trainer, "Control")   # any tree, same spaces
    result = retrain_node(setup, "Control creeper", params, key)       # the rest frozen
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Mapping
from typing import Any

import jax

from jaxbt.learning import action_space, observation_space
from jaxbt.nodes import Decorator, LearningAction, LearningNode, Node, SubTree
from train.io.checkpoint import describe_space, read_checkpoint_info
from train.nodes.trainer import (
    TreeLearningSetup,
    TreeTrainer,
    TreeTrainResult,
    load_node_params,
    save_node_params,
    train_tree,
)


class PolicyError(ValueError):
    """A policy that does not fit the node it is given to, or a node name that is not there."""


# ---------------------------------------------------------------- copying sub-trees


def _copy(node: Node, names: Mapping[str, str], seen: set[str]) -> Node:
    if isinstance(node, LearningAction):
        groups = tuple(tuple(_copy(a, names, seen) for a in g) for g in node.groups)
        changes: dict[str, Any] = {"actions": groups if node.multi else groups[0]}
    elif isinstance(node, (Decorator, SubTree)):
        changes = {"child": _copy(node.child, names, seen)}
    elif node.children:
        changes = {"children": tuple(_copy(c, names, seen) for c in node.children)}
    else:
        changes = {}
    if isinstance(node, LearningNode) and node.name in names:
        seen.add(node.name)
        changes["name"] = names[node.name]
    return dataclasses.replace(node, **changes)


def copy_subtree(node: Node, names: Mapping[str, str]) -> Node:
    """A fresh copy of the sub-tree under `node` in which each learning node named in `names`
    is renamed (`{"Control": "Control creeper"}`): in one tree the copies are distinct nodes
    with their own parameters (`params[new name]`) and policies. Leaves keep their functions."""
    seen: set[str] = set()
    out = _copy(node, dict(names), seen)
    missing = sorted(set(names) - seen)
    if missing:
        present = sorted(n.name for n in learning_nodes(node))
        raise PolicyError(f"copy_subtree: no learning node named {missing} under "
                          f"{type(node).__name__}({node.name!r}) (learning nodes: {present})")
    return out


def learning_nodes(root: Node) -> list[LearningNode]:
    """The learning nodes under `root`, depth first."""
    out, stack = [], [root]
    while stack:
        node = stack.pop()
        if isinstance(node, LearningNode):
            out.append(node)
        stack.extend(reversed(node.children))
    return out


# ---------------------------------------------------------------- export and import


def node_spaces(trainer: TreeTrainer, name: str) -> dict[str, dict]:
    """{"observation_space", "action_space"} of learning node `name`, as `describe_space`."""
    if name not in trainer.learners:
        raise PolicyError(f"the tree has no trained learning node {name!r} "
                          f"(learners: {sorted(trainer.learners)})")
    node = trainer.learners[name].node
    return {"observation_space": describe_space(observation_space(node)),
            "action_space": describe_space(action_space(node))}


def _short(space: Mapping[str, Any]) -> str:
    if space.get("space") == "Box":
        return f"Box(shape={tuple(space['shape'])})"
    if space.get("space") == "Discrete":
        return f"Discrete({space['n']})"
    if space.get("space") == "MultiDiscrete":
        return f"MultiDiscrete({space['nvec']})"
    return str(space)


def export_policy(path: str | os.PathLike, trainer: TreeTrainer, name: str, params: Any,
                  **meta: Any) -> os.PathLike:
    """Save node `name`'s network parameters with its spaces and network (plus `meta`)."""
    node_spaces(trainer, name)
    path = save_node_params(path, trainer, name, params)
    if meta:
        from train.io.checkpoint import save_params

        info = read_checkpoint_info(path)["meta"]
        path = save_params(path, params, {**info, **meta})
    return path


def check_policy_fits(path: str | os.PathLike, trainer: TreeTrainer, name: str) -> dict:
    """The file's metadata, after checking its spaces are node `name`'s; raises `PolicyError`
    naming the node and both spaces otherwise."""
    meta = read_checkpoint_info(path)["meta"]
    want = node_spaces(trainer, name)
    source = meta.get("node", "?")
    for key in ("observation_space", "action_space"):
        if key not in meta:
            raise PolicyError(f"{path}: no {key} recorded; cannot check it fits node {name!r}")
        if meta[key] != want[key]:
            raise PolicyError(
                f"policy {path} (saved from node {source!r}) does not fit node {name!r}: "
                f"{key.replace('_', ' ')} {_short(meta[key])} in the file, node {name!r} has "
                f"{_short(want[key])}")
    return meta


def import_policy(path: str | os.PathLike, trainer: TreeTrainer, name: str) -> Any:
    """Load a policy saved by `export_policy` (from any node of any tree) for node `name` of
    `trainer`'s tree; refuses other spaces (`PolicyError`) or another network shape."""
    check_policy_fits(path, trainer, name)
    return load_node_params(path, trainer, name)


# ---------------------------------------------------------------- freezing and retraining


def frozen_learners(setup: TreeLearningSetup, params: Mapping[str, Any],
                    train: str | tuple[str, ...]) -> dict[str, Any]:
    """The setup's learners with every node but `train` frozen at `params[node]` (acting
    greedily, never updated); `train` starts from `params[train]` where given."""
    train = (train,) if isinstance(train, str) else tuple(train)
    for t in train:
        if t not in setup.learners:
            raise PolicyError(f"cannot train {t!r}: the setup has no learner of that name "
                              f"(learners: {sorted(setup.learners)})")
    out = {}
    for name, learner in setup.learners.items():
        if name in train:
            start = params.get(name)
            out[name] = learner if start is None else dataclasses.replace(learner,
                                                                          init_params=start)
            continue
        if name not in params:
            raise PolicyError(f"cannot freeze {name!r}: no parameters given for it")
        out[name] = dataclasses.replace(learner, frozen=True, init_params=params[name])
    return out


def retrain_node(setup: TreeLearningSetup, train: str | tuple[str, ...],
                 params: Mapping[str, Any], key: jax.Array, **train_kwargs: Any
                 ) -> TreeTrainResult:
    """Train only node(s) `train` of `setup` while every other learning node acts with its
    `params` unchanged (`train.nodes.trainer.train_tree`'s keyword arguments pass through)."""
    learners = frozen_learners(setup, params, train)
    return train_tree(dataclasses.replace(setup, learners=learners), key, **train_kwargs)


__all__ = [
    "PolicyError", "check_policy_fits", "copy_subtree", "export_policy", "frozen_learners",
    "import_policy", "learning_nodes", "node_spaces", "retrain_node",
]
