"""Errors for bad trees, raised when a tree is built or compiled, each naming the node's path."""

from __future__ import annotations


class TreeError(ValueError):
    """A tree is malformed; `path` names the offending node (e.g. 'root/0:Fallback/1:move')."""

    def __init__(self, path: str, message: str) -> None:
        self.path = path
        self.message = message
        super().__init__(f"{path}: {message}")


class NotANodeError(TreeError, TypeError):
    """A child is not a Node."""


class EmptyCompositeError(TreeError):
    """A composite (Sequence, Fallback, Parallel, learning control) has no children."""


class DecoratorArityError(TreeError, TypeError):
    """A decorator was given something other than exactly one child."""


class ThresholdError(TreeError):
    """A Parallel's success threshold M is outside 1..N."""


class NodeParameterError(TreeError):
    """A node parameter is invalid (a count below 1, a name that is not a string, ...)."""


class LeafFunctionError(TreeError):
    """A condition, action or feature function failed when traced on the example observation."""


class ConditionOutputError(TreeError, TypeError):
    """A condition returned something other than a boolean scalar."""


class ActionOutputError(TreeError, TypeError):
    """An action returned something other than an ActionResult with a scalar integer status."""


class CommandFieldError(TreeError):
    """An action wrote a command field that does not exist, or with the wrong shape or dtype."""


class UnknownEntryError(TreeError):
    """A node read or wrote a blackboard entry that was not declared."""


class BlackboardValueError(TreeError):
    """A node wrote a blackboard value of the wrong shape or dtype, or entries were misdeclared."""


class DuplicateNameError(TreeError):
    """Two learning nodes share a name (their parameters are looked up by name)."""


class LearningNodeError(TreeError):
    """A learning node is misconfigured (masks, observation features, policy output)."""


class CyclicTreeError(TreeError):
    """A node contains itself: the tree is not a tree (jaxbt.guards.check_structure)."""


class TreeDepthError(TreeError):
    """The tree is deeper than jaxbt.guards.MAX_DEPTH levels."""
