"""jaxbt: behavior trees that compile to pure, jittable, batched JAX functions."""

from jaxbt.blackboard import Entry
from jaxbt.compile import CompiledTree, compile
from jaxbt.errors import TreeError
from jaxbt.layout import LearningTrace, NodeInfo, TickOut, Trace, TreeState
from jaxbt.learning import action_space, flatten_observation, observation_space, uniform_policy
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
    "Action", "ActionResult", "CompiledTree", "LearningTrace", "NodeInfo", "TickOut", "Trace",
    "TreeState", "action_space", "compile", "flatten_observation", "observation_space",
    "uniform_policy", "Composite", "Condition", "Decorator", "Entry", "FAILURE",
    "FailureIsRunning", "FailureIsSuccess", "Fallback", "Feature", "ForceFailure", "ForceSuccess",
    "Forget", "Guard", "INVALID", "Inverter", "IsKnown", "LearningAction", "LearningControl",
    "LearningNode", "Node", "Parallel", "RUNNING", "Remember", "Repeat", "Retry",
    "RunningIsFailure", "RunningIsSuccess", "SUCCESS", "Selector", "Sequence", "Status",
    "StatusMap", "SubTree", "SuccessIsFailure", "SuccessIsRunning", "Timeout", "TreeError", "act",
    "iter_nodes",
]
