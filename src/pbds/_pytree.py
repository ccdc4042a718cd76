"""Immutable pytree dataclasses: array fields are leaves, ``static`` fields are aux data.

``@pytree`` turns a class into a frozen dataclass registered with ``jax.tree_util``, so
manifolds, maps, tasks and trees pass through ``jit``/``vmap``/``grad`` unchanged.
"""

from __future__ import annotations

import dataclasses
import inspect
from collections.abc import Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["FrozenIndex", "pytree", "replace", "stack", "static"]


def static(default: Any = dataclasses.MISSING, **kwargs: Any) -> Any:
    """A dataclass field that is part of the tree structure (hashable, not traced)."""
    metadata = {"static": True}
    if default is dataclasses.MISSING:
        return dataclasses.field(metadata=metadata, **kwargs)
    return dataclasses.field(default=default, metadata=metadata, **kwargs)


def pytree(cls: type) -> type:
    """Register ``cls`` as a frozen dataclass pytree (fields marked ``static`` are aux data).

    A subclass without fields of its own inherits its base's ``__init__``."""
    # Classes with only static fields (manifolds, ...) compare and hash by value, so equal
    # objects used as static data hit the same jit cache; others compare by identity.
    own = inspect.get_annotations(cls)
    inherited = dataclasses.fields(cls) if dataclasses.is_dataclass(cls) else ()
    all_static = all(f.metadata.get("static", False) for f in inherited) and all(
        isinstance(cls.__dict__.get(n), dataclasses.Field)
        and cls.__dict__[n].metadata.get("static", False)
        for n in own
    )
    # A subclass that adds no fields (nor a __post_init__) keeps the constructor it inherits
    # (e.g. a validating ``__init__`` of its base), rather than a generated one over the same
    # fields.
    init = bool(own) or not inherited or "__post_init__" in cls.__dict__
    cls = dataclasses.dataclass(frozen=True, init=init, eq=all_static, repr=True)(cls)
    fields = dataclasses.fields(cls)
    data = tuple(f.name for f in fields if not f.metadata.get("static", False))
    meta = tuple(f.name for f in fields if f.metadata.get("static", False))

    def flatten(obj: Any) -> tuple[tuple[Any, ...], tuple[Any, ...]]:
        return tuple(getattr(obj, n) for n in data), tuple(getattr(obj, n) for n in meta)

    def flatten_with_keys(obj: Any) -> tuple[tuple[Any, ...], tuple[Any, ...]]:
        children = tuple((jax.tree_util.GetAttrKey(n), getattr(obj, n)) for n in data)
        return children, tuple(getattr(obj, n) for n in meta)

    def unflatten(aux: tuple[Any, ...], children: tuple[Any, ...]) -> Any:
        obj = object.__new__(cls)
        for n, v in zip(data, children, strict=True):
            object.__setattr__(obj, n, v)
        for n, v in zip(meta, aux, strict=True):
            object.__setattr__(obj, n, v)
        return obj

    jax.tree_util.register_pytree_with_keys(cls, flatten_with_keys, unflatten, flatten)
    return cls


def replace(obj: Any, **changes: Any) -> Any:
    """A copy of a pytree dataclass with some fields replaced, skipping ``__init__``.

    Unlike ``dataclasses.replace`` this runs no construction-time validation, so it works
    with traced values (e.g. a time-varying obstacle position inside ``jit``/``scan``).
    """
    new = object.__new__(type(obj))
    for f in dataclasses.fields(obj):
        object.__setattr__(new, f.name, changes.pop(f.name, getattr(obj, f.name)))
    if changes:
        raise TypeError(f"{type(obj).__name__} has no fields {sorted(changes)}")
    return new


def stack(trees: Sequence[Any]) -> Any:
    """Pytrees of one structure stacked leaf-wise into one: every array leaf gains a leading
    axis B = len(trees) (e.g. B policies for ``pbds.rollout_policies``)."""
    return jax.tree.map(lambda *a: jnp.stack(a), *trees)


class FrozenIndex:
    """A hashable wrapper of an int index array (static pytree data, folded at trace time)."""

    __slots__ = ("_hash", "array")

    def __init__(self, array: np.ndarray) -> None:
        self.array = np.asarray(array, dtype=np.int64)
        self.array.setflags(write=False)
        self._hash = hash(self.array.tobytes())

    def __len__(self) -> int:
        return int(self.array.size)

    def __hash__(self) -> int:
        return self._hash

    def __eq__(self, other: object) -> bool:
        return isinstance(other, FrozenIndex) and np.array_equal(self.array, other.array)

    def __repr__(self) -> str:
        return f"index({self.array.size})"
