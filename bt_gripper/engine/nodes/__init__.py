"""The node kinds of the tree language: py_trees behaviours (py_trees' own where they fit),
ticked by ``py_trees.trees.BehaviourTree`` on the tree clock."""

from .base import FAILURE, INVALID, RUNNING, SUCCESS, Leaf, NodeMixin, Ref
from .composites import Guard, Parallel, Selector, Sequence
from .decorators import (
    Delay,
    ForceFailure,
    ForceSuccess,
    Inverter,
    OneShot,
    Repeat,
    Retry,
    Timeout,
)
from .leaves import Check, SetValue, Wait

__all__ = [
    "FAILURE",
    "INVALID",
    "RUNNING",
    "SUCCESS",
    "Check",
    "Delay",
    "ForceFailure",
    "ForceSuccess",
    "Guard",
    "Inverter",
    "Leaf",
    "NodeMixin",
    "OneShot",
    "Parallel",
    "Ref",
    "Repeat",
    "Retry",
    "Selector",
    "Sequence",
    "SetValue",
    "Timeout",
    "Wait",
]
