"""Running a policy in a real-time control loop on the CPU: one core for the whole process.

XLA's CPU runtime executes a compiled program's kernels on a pool of threads, one per CPU
the process may run on when JAX starts. A policy call is a few hundred kernels of about a
microsecond each; whenever the next kernel is handed to a thread on the other core, waking
that thread costs more than the kernel itself. Pinning the process to one CPU *before JAX
starts* gives a pool of one thread on the same core as the caller, and the kernels run back
to back. Measured on the 2-core machine of ``docs/BENCHMARKS.md`` (``pbds bench perf``): one
mug-scene ``scene.acceleration`` call 135-230 us pinned; unpinned the same when the host was
quiet and up to 730 us when it was busy; in the MuJoCo 1 kHz loop pinning cut the overruns of
the period from 213 to 78. A control process is usually pinned anyway (``taskset``,
``isolcpus``); batch evaluation and training want every core and should not be pinned
(``scene.batched_acceleration`` spreads its batch over the CPUs the process may use).

    import pbds.realtime
    pbds.realtime.pin_cpu()        # first thing, before any JAX computation
    ... scene.acceleration(q, qd, t, state) in the loop ...

``taskset -c N python control.py`` has the same effect from outside.
"""

from __future__ import annotations

import os

from pbds.errors import ConfigurationError, DomainError

__all__ = ["jax_started", "pin_cpu", "usable_cpus"]


def usable_cpus() -> int:
    """The number of CPUs this process may run on (its affinity; all CPUs where the OS has no
    affinity call)."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def jax_started() -> bool:
    """True once JAX's CPU runtime has started its thread pool (its threads, named
    ``tf_XLAEigen``, are listed in ``/proc/self/task``; where there is no ``/proc``, assume
    it has)."""
    tasks = "/proc/self/task"
    if not os.path.isdir(tasks):
        return True
    for t in os.listdir(tasks):
        try:
            with open(os.path.join(tasks, t, "comm")) as f:
                if "XLA" in f.read():
                    return True
        except OSError:  # the thread ended meanwhile
            continue
    return False


def pin_cpu(cpu: int | None = None) -> int:
    """Pin this process's calling thread, and every thread it starts later (JAX's CPU
    runtime included), to one CPU: ``cpu`` or the lowest one it may run on now. Returns the
    CPU. Raises ``ConfigurationError`` once JAX has started (its thread pool would keep its
    size and its CPUs: the gain is gone) or where the OS has no affinity call, and
    ``DomainError`` for a CPU the process may not use."""
    if not hasattr(os, "sched_setaffinity"):
        raise ConfigurationError("this OS has no CPU affinity call (os.sched_setaffinity)")
    if jax_started():
        raise ConfigurationError(
            "pin_cpu() must run before the first JAX computation (JAX's CPU runtime has "
            "started; pin the process from outside instead: taskset -c N python ...)"
        )
    allowed = sorted(os.sched_getaffinity(0))
    c = allowed[0] if cpu is None else int(cpu)
    if c not in allowed:
        raise DomainError(f"CPU {c} is not one this process may use: {allowed}")
    os.sched_setaffinity(0, {c})
    return c
