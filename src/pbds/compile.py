"""Compiling policy calls: XLA options chosen by measurement, as read-only values per call.

:func:`jit` is ``jax.jit`` with XLA options (default :data:`CPU_COMPILE_OPTIONS`) applied at
the top level; inside another trace (a user's ``jit`` or ``vmap``) the same function runs
without them, since XLA accepts options only on a top-level computation. Nothing here is
process-wide state: each compiled call carries the options it was made with.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

__all__ = [
    "ARM_COMPILE_OPTIONS",
    "BATCHED_COMPILE_OPTIONS",
    "CPU_COMPILE_OPTIONS",
    "LOOP_EMITTERS",
    "NO_YNN_FUSION",
    "SEQUENTIAL_SCHEDULE",
    "Options",
    "compile_options",
    "jit",
    "pack",
    "unpack",
]

Options = Mapping[str, Any]

SEQUENTIAL_SCHEDULE: Options = MappingProxyType(
    {"xla_cpu_scheduler_type": "CPU_SCHEDULER_TYPE_MEMORY_OPTIMIZED"}
)
"""XLA's memory-optimised CPU schedule. XLA's default CPU schedule orders a program for
concurrency and its thunk executor then runs independent kernels on several threads; a policy
call is a few hundred kernels of a microsecond each, for which the hand-offs between threads
cost more than they overlap on this 2-core machine. Measured (same run, interleaved): the
Panda small scene of ``pbds bench perf`` 130 -> 48 us, the mug-scene call 222 -> 164 us (first
scene version) and 251 -> 226 us (current), the S^2 and planar calls unchanged (16, 13 us).
With it, XLA 0.10.2's CPU runtime deadlocked (every thread waiting, reproducibly) on a vmapped
call of 4096 Panda states x 100 tasks; never seen on single-state calls. Hence it applies to
single-state calls only (:func:`jit`); batched calls and rollout scans use XLA's defaults."""

NO_YNN_FUSION: Options = MappingProxyType({"xla_cpu_experimental_ynn_fusion_type": ""})
"""XLA 0.10's CPU backend hands some small fusions (reductions over a length-3 axis, tiny
dots) to its YNN library; for policy calls these run slower than XLA's own loops. Measured
on the 1024-state mug batch (same run, A/B): 137 -> 110 ms CPU time, 86 -> 70 ms wall; single
calls: see ``CPU_COMPILE_OPTIONS``."""

LOOP_EMITTERS: Options = MappingProxyType({"xla_cpu_use_fusion_emitters": False})
"""XLA's CPU loop emitters instead of its newer fusion emitters: fewer, larger kernels for the
mug scene's fusions, more time for other policies. Measured (same run, interleaved, one CPU),
on top of ``SEQUENTIAL_SCHEDULE`` and ``NO_YNN_FUSION``: the mug-scene call 148 -> 126 us back
to back and 271 -> 242 us with the process asleep 0.5 ms between calls (1024-state batch 4%
faster); the Panda scaling policy (a ``FunctionMap`` kinematics node) 33 -> 45 us at 1 task,
332 -> 176 us at 1000 tasks (no gain there over ``NO_YNN_FUSION`` alone). Hence it is in
``ARM_COMPILE_OPTIONS`` and ``BATCHED_COMPILE_OPTIONS``, not in the engine's default."""

CPU_COMPILE_OPTIONS: Options = MappingProxyType({**SEQUENTIAL_SCHEDULE, **NO_YNN_FUSION})
"""XLA options of the single-state calls compiled by :func:`jit` on the CPU (read-only; pass
``jit(fn, options={})`` for XLA's defaults). ``NO_YNN_FUSION`` measured on the Panda scaling
policy (same run, one CPU): 323 -> 99 us at 1000 tasks, 45 -> 42 us at 100, unchanged at 1;
on the mug-scene call 186 -> 148 us."""

ARM_COMPILE_OPTIONS: Options = MappingProxyType({**CPU_COMPILE_OPTIONS, **LOOP_EMITTERS})
"""XLA options of the mug scene's single-state call (``scene.acceleration``): measured best
there (see ``LOOP_EMITTERS``)."""

BATCHED_COMPILE_OPTIONS: Options = MappingProxyType({**LOOP_EMITTERS, **NO_YNN_FUSION})
"""XLA options of the batched calls compiled with ``jit(fn, options=BATCHED_COMPILE_OPTIONS)``
(the mug scene's ``batched_acceleration``; no ``SEQUENTIAL_SCHEDULE``, see there)."""


def compile_options(options: Options | None = None) -> dict[str, Any]:
    """``options`` (default ``CPU_COMPILE_OPTIONS``) when there are any, the default backend
    is the CPU and this XLA accepts them, else ``{}``."""
    opts = dict(CPU_COMPILE_OPTIONS if options is None else options)
    if not opts:
        return {}
    return opts if _accepted(tuple(sorted(opts.items()))) else {}


@functools.cache
def _accepted(items: tuple[tuple[str, Any], ...]) -> bool:
    """Whether this backend is the CPU and its XLA compiles with the options (memoised)."""
    try:
        if jax.default_backend() != "cpu":
            return False
        jax.jit(lambda x: x + 1.0, compiler_options=dict(items)).lower(1.0).compile()
    except Exception:  # an XLA without these options: keep its defaults
        return False
    return True


class _Jit:
    """``jax.jit(fn)`` compiled with :func:`compile_options` at the top level (XLA options may
    only be given to a top-level computation); inside another trace (a user's ``jit`` or
    ``vmap`` of it) the same function without them. The options are looked up at the first
    top-level call, so importing pbds does not start a backend."""

    def __init__(self, fn: Any, kwargs: dict[str, Any], options: Options) -> None:
        # Name and docstring only: merging fn.__dict__ would copy the attributes of a wrapped
        # _Jit (e.g. under jax.vmap) over this one's.
        functools.update_wrapper(self, fn, updated=())
        self._fn, self._kwargs, self._options = fn, kwargs, MappingProxyType(dict(options))
        self._plain = jax.jit(fn, **kwargs)
        self._fast: Any = None

    def _top(self) -> Any:
        if self._fast is None:
            opts = compile_options(self._options)
            self._fast = (
                jax.jit(self._fn, compiler_options=opts, **self._kwargs) if opts else self._plain
            )
        return self._fast

    def _either(self, method: str, *args: Any, **kwargs: Any) -> Any:
        fast = self._top()
        if fast is self._plain:
            return getattr(fast, method)(*args, **kwargs)
        try:
            return getattr(fast, method)(*args, **kwargs)
        except ValueError as e:  # called inside another trace (jit, vmap, ...): no options
            if "compiler_options" not in str(e):
                raise
            return getattr(self._plain, method)(*args, **kwargs)

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        return self._either("__call__", *args, **kwargs)

    def top(self) -> Any:
        """The compiled function for top-level calls only (with the options; no fallback
        for calls inside another trace): one Python step less per call."""
        return self._top()

    def lower(self, *args: Any, **kwargs: Any) -> Any:
        return self._either("lower", *args, **kwargs)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._plain, name)


def jit(fn: Any = None, *, options: Options | None = None, **kwargs: Any) -> Any:
    """``jax.jit`` with :func:`compile_options` of ``options`` (default
    ``CPU_COMPILE_OPTIONS``, read at the first call) at the top level (see ``_Jit``); usable
    as a decorator, with or without ``jax.jit``'s keyword arguments."""
    if fn is None:
        return functools.partial(jit, options=options, **kwargs)
    return _Jit(fn, kwargs, CPU_COMPILE_OPTIONS if options is None else options)


Layout = tuple[tuple[int, int, tuple[int, ...]], ...]
"""Where :func:`pack` put each array: (buffer, offset, shape) per array, in order."""


PACKED_SIZE = 64
"""Arrays of at most this many entries are packed together by :func:`pack`; larger ones keep
their own buffer (a slice of a buffer that a gather or a conditional reads is copied by
XLA at every call: 3 copies of the box family's arrays, measured on the validated public
Panda call)."""


def pack(arrays: list[Any]) -> tuple[tuple[jax.Array, ...], Layout]:
    """(buffers, layout): the arrays concatenated into one flat buffer per dtype (arrays of
    weak type, and those of more than ``PACKED_SIZE`` entries, keep a buffer each), and
    where each went (static: part of a program's key). A compiled call then takes a few
    buffers instead of one argument per array: each argument of a call costs its dispatch
    (measured on the validated public Panda call, docs/BENCHMARKS.md). Done once per set of
    arrays; :func:`unpack` inside the program gives them back (slices of the buffers)."""
    arrays = [jnp.asarray(a) for a in arrays]
    groups: dict[Any, list[int]] = {}
    for i, a in enumerate(arrays):
        alone = a.weak_type or a.size > PACKED_SIZE
        groups.setdefault((a.dtype, i if alone else -1), []).append(i)
    buffers: list[jax.Array] = []
    where: dict[int, tuple[int, int, tuple[int, ...]]] = {}
    for members in groups.values():
        if len(members) == 1:  # a buffer of its own: offset -1
            where[members[0]] = (len(buffers), -1, tuple(arrays[members[0]].shape))
            buffers.append(arrays[members[0]])
            continue
        offset = 0
        for i in members:
            where[i] = (len(buffers), offset, tuple(arrays[i].shape))
            offset += arrays[i].size
        buffers.append(jnp.concatenate([arrays[i].reshape(-1) for i in members]))
    return tuple(buffers), tuple(where[i] for i in range(len(arrays)))


def unpack(buffers: tuple[jax.Array, ...], layout: Layout) -> list[jax.Array]:
    """The arrays of :func:`pack` from its buffers (jit-able: static slices)."""
    out = []
    for b, offset, shape in layout:
        if offset < 0:  # a buffer of its own
            out.append(buffers[b])
        else:
            size = int(np.prod(shape, dtype=np.int64))
            out.append(buffers[b][offset : offset + size].reshape(shape))
    return out
