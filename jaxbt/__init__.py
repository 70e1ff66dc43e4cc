"""jaxbt: behavior trees that compile to pure, jittable, batched JAX functions."""

__version__ = "0.1.0"  # the package version (pyproject.toml reads it from here)

from jaxbt import xml  # BT.CPP XML: jaxbt.xml.load / dump
from jaxbt.blackboard import Entry
from jaxbt.compile import CompiledTree, compile
from jaxbt.errors import TreeError
from jaxbt.interop import from_py_trees
from jaxbt.kinds import IfThenElse, ParallelMemory, RunOnce, SequenceWithMemory, TimeLimit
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
from jaxbt.reference import ReferenceTree, reference
from jaxbt.status import FAILURE, INVALID, RUNNING, SUCCESS, Status

__all__ = [
    "Action", "ActionResult", "CompiledTree", "Composite", "Condition", "Decorator", "Entry",
    "FAILURE", "FailureIsRunning", "FailureIsSuccess", "Fallback", "Feature", "ForceFailure",
    "ForceSuccess", "Forget", "Guard", "INVALID", "IfThenElse", "ParallelMemory", "RunOnce",
    "SequenceWithMemory", "TimeLimit", "Inverter", "IsKnown", "LearningAction",
    "LearningControl", "LearningNode", "LearningTrace", "Node", "NodeInfo", "Parallel", "RUNNING",
    "ReferenceTree", "Remember", "Repeat", "Retry", "RunningIsFailure", "RunningIsSuccess",
    "SUCCESS", "Selector", "Sequence", "Status", "StatusMap", "SubTree", "SuccessIsFailure",
    "SuccessIsRunning", "TickOut", "Timeout", "Trace", "TreeError", "TreeState", "act",
    "action_space", "compile", "flatten_observation", "from_py_trees", "iter_nodes",
    "__version__", "observation_space", "reference", "uniform_policy", "xml",
]
