"""jaxbt: behavior trees that compile to pure, jittable, batched JAX functions."""

from jaxbt.blackboard import Entry
from jaxbt.errors import TreeError
from jaxbt.nodes import (
    Action,
    ActionResult,
    Composite,
    Condition,
    Decorator,
    FailureIsRunning,
    FailureIsSuccess,
    Fallback,
    Feature,
    ForceFailure,
    ForceSuccess,
    Forget,
    Guard,
    Inverter,
    IsKnown,
    LearningAction,
    LearningControl,
    LearningNode,
    Node,
    Parallel,
    Remember,
    Repeat,
    Retry,
    RunningIsFailure,
    RunningIsSuccess,
    Selector,
    Sequence,
    StatusMap,
    SubTree,
    SuccessIsFailure,
    SuccessIsRunning,
    Timeout,
    act,
    iter_nodes,
)
from jaxbt.status import FAILURE, INVALID, RUNNING, SUCCESS, Status

__all__ = [
    "Action", "ActionResult", "Composite", "Condition", "Decorator", "Entry", "FAILURE",
    "FailureIsRunning", "FailureIsSuccess", "Fallback", "Feature", "ForceFailure", "ForceSuccess",
    "Forget", "Guard", "INVALID", "Inverter", "IsKnown", "LearningAction", "LearningControl",
    "LearningNode", "Node", "Parallel", "RUNNING", "Remember", "Repeat", "Retry",
    "RunningIsFailure", "RunningIsSuccess", "SUCCESS", "Selector", "Sequence", "Status",
    "StatusMap", "SubTree", "SuccessIsFailure", "SuccessIsRunning", "Timeout", "TreeError", "act",
    "iter_nodes",
]
