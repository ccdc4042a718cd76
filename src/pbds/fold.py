"""The task tree's structure and the one walk over it.

A policy's children are leaf :class:`~pbds.tasks.Task` s and intermediate :class:`Node` s; a
node has an edge map from its parent's embedding coordinates and children of its own (Appx.
B: e.g. one kinematics pass feeding many obstacle tasks). Everything that visits the tree
(the policy's sums, the weighted energy, the pull-up form of eq. 16-19, barrier distances,
task values, the rollouts' diagnostics, the RMPflow baseline) does so through :func:`fold`:
a value is pushed through every node's ``edge`` and handed with each leaf to ``leaf``, depth
first; an ``up`` rule, where given, combines a node's results on the way back (a
pull-up).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, TypeVar

from pbds._pytree import pytree, static
from pbds.errors import DomainError
from pbds.maps.base import Map, push_jet
from pbds.tasks.task import Task

__all__ = [
    "Node",
    "barrier_values",
    "check_children",
    "fold",
    "jet_edge",
    "leaves",
    "map_edge",
    "values",
]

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
    up: Callable[[Node, V, list[R]], R] | None = None,
) -> list[R]:
    """``[leaf(task, value at task) for every leaf task]``, depth first, where the value at a
    node's children is ``edge(node, value at the node)`` (computed once per node).

    With ``up``, a node contributes one result instead of its subtree's:
    ``up(node, edge(node, value), [results of its children])`` (the pull-up of eq. 16-19);
    the list then has one entry per child of ``children``."""
    out: list[R] = []
    for c in children:
        if isinstance(c, Node):
            below = edge(c, value)
            results = fold(c.children, below, edge, leaf, up)
            if up is None:
                out.extend(results)
            else:
                out.append(up(c, below, results))
        else:
            out.append(leaf(c, value))
    return out


def leaves(children: tuple[Any, ...]) -> list[Task]:
    """The leaf tasks, depth first."""
    return fold(children, None, lambda node, v: v, lambda task, v: task)


def map_edge(node: Node, y: Any) -> Any:
    """The edge rule of a walk over points: the node's map value at its parent's point y."""
    return node.map(y)


def jet_edge(node: Node, jet: Any) -> Any:
    """The edge rule of a walk over array jets (y, ydot, Jdot qd, J with J an array): the jet
    pushed through the node's map by nested forward mode (``push_jet``; the engine's own walk
    uses ``node.map.jet`` instead, with structured Jacobians)."""
    return push_jet(node.map, jet)


def values(children: tuple[Any, ...], x: Any) -> list[Any]:
    """Every leaf task's map value at the root point x (embedding coordinates), depth first."""
    return fold(children, x, map_edge, lambda task, y: task.map(y))


def barrier_values(children: tuple[Any, ...], x: Any) -> list[Any]:
    """The map values of the barrier-metric (constraint) tasks at the root point x, depth
    first (the other leaves' maps are not evaluated)."""
    found = fold(
        children, x, map_edge, lambda task, y: task.map(y) if task.metric.is_barrier else None
    )
    return [y for y in found if y is not None]
