"""The task tree's structure and the one walk over it.

A policy's children are leaf :class:`~pbds.tasks.Task` s and intermediate :class:`Node` s; a
node has an edge map from its parent's embedding coordinates and children of its own (Appx.
B: e.g. one kinematics pass feeding many obstacle tasks). Everything that visits the tree
(the policy's sums, the Lyapunov function, barrier distances, task values, the RMPflow
baseline) does so through :func:`fold`: a value is pushed through every node's ``edge`` and
handed with each leaf to ``leaf``, depth first.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, TypeVar

from pbds._pytree import pytree, static
from pbds.errors import DomainError
from pbds.maps.base import Map
from pbds.tasks.task import Task

__all__ = ["Node", "check_children", "fold", "leaves"]

V = TypeVar("V")
R = TypeVar("R")


@pytree
class Node:
    """An intermediate node of a task tree: an edge map from its parent and its children.

    Intermediate coordinates are the embedding coordinates of ``map.codomain`` (no metric
    lives there), e.g. the stacked collision-sphere centres of a robot from one kinematics
    pass feeding many obstacle tasks.
    """

    map: Map
    children: tuple[Any, ...]
    name: str = static(default="node")

    def __init__(self, map: Map, children: Sequence[Any], name: str = "node") -> None:
        if not isinstance(map, Map):
            raise DomainError(f"a node needs a pbds map, got {type(map).__name__}")
        if map.batch is not None:
            raise DomainError("an intermediate node's map must not be a family")
        if isinstance(children, (Task, Node)):
            children = [children]
        if children is None or isinstance(children, (str, bytes)):
            raise DomainError(f"{name}: children must be a list of Task or Node")
        children = tuple(children)
        check_children(children, map.codomain.embed_dim, name)
        object.__setattr__(self, "map", map)
        object.__setattr__(self, "children", children)
        object.__setattr__(self, "name", name)


def check_children(children: tuple[Any, ...], embed_dim: int, where: str) -> None:
    """Raise DomainError unless ``children`` is a non-empty tuple of Task / Node whose maps
    accept points of R^embed_dim."""
    if not children:
        raise DomainError(f"{where}: the task list is empty")
    for c in children:
        if not isinstance(c, (Task, Node)):
            raise DomainError(f"{where}: children must be Task or Node, got {type(c).__name__}")
        c.map.check_domain(embed_dim, where)


def fold(
    children: tuple[Any, ...],
    value: V,
    edge: Callable[[Node, V], V],
    leaf: Callable[[Task, V], R],
) -> list[R]:
    """``[leaf(task, value at task) for every leaf task]``, depth first, where the value at a
    node's children is ``edge(node, value at the node)`` (computed once per node)."""
    out: list[R] = []
    for c in children:
        if isinstance(c, Node):
            out.extend(fold(c.children, edge(c, value), edge, leaf))
        else:
            out.append(leaf(c, value))
    return out


def leaves(children: tuple[Any, ...]) -> list[Task]:
    """The leaf tasks, depth first."""
    return fold(children, None, lambda node, v: v, lambda task, v: task)


def values(children: tuple[Any, ...], x: Any) -> list[Any]:
    """Every leaf task's map value at the root point x (embedding coordinates), depth first."""
    return fold(children, x, lambda node, y: node.map(y), lambda task, y: task.map(y))
