"""Spreading a CPU parallel loop of few work items over every thread (Taichi functions).

Taichi cuts a CPU range-for with a runtime bound into tasks of :data:`._backend.CPU_TASK`
iterations, so a loop over a few dozen work items would run on one thread. The CPU kernels of the
vibration and correlation families loop over ``items * spread(items) >= CPU_SPREAD`` iterations
instead, of which every ``spread``-th does an item and the rest nothing.
"""

import taichi as ti

from ._backend import CPU_SPREAD


@ti.func
def spread(items):
    """Iterations per work item: ``items * spread >= CPU_SPREAD`` (at least 1)."""
    return ti.max(1, CPU_SPREAD // items)


@ti.func
def spread_task(task, spread, items):
    """``(worker, first item)`` of iteration ``task`` of a spread loop over ``workers * spread``
    iterations: every ``spread``-th iteration is a worker's, whose items are ``first, first +
    workers, ...``; the others get ``items`` (nothing to do)."""
    wkr = task // spread
    first = wkr
    if task % spread != 0:
        first = items
    return wkr, first
