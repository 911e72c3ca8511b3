"""Stepping on several CPU threads: one persistent kernel per thread over its own range of slots.

Warp runs a CPU launch on one thread, but releases the interpreter lock for the whole launch, so T
Python threads each launching a kernel get T cores (docs/performance.md, "Several CPU cores"). A
Python-level meeting between stages costs 50-130 us (the lock's hand-off), too much for a 1.5 ms step,
so each thread launches one kernel (dim 1) that runs a block of steps over its own contiguous range of
slots, and the threads meet between stages at a spin barrier in native code. The interpreter is entered
only when the list must be rebuilt (the hash grid is built on the host) and at the end of the block.

What each stage may touch, so that no two threads write one word:
- integrate, build, the wall pass: slot i writes only slot i's rows;
- the pair pass: thread t computes the pairs (i, j > i) of its own i; the reaction on a j in its own
  range goes to ``forces[j]``, on a j beyond it to thread t's own reaction buffer (``Span``), which the
  owner of j folds into ``forces[j]`` at its next kick (ranges are in ascending order, so only threads
  after t receive thread t's reactions);
- the status word: each thread writes its own copy, merged (max; min for the error step) on the host.
The sums over a particle's pairs are then added in another order than on one thread, so results agree
with one thread to round-off, not bitwise; for a given thread count they are bitwise reproducible.
"""

import functools
import os

import numpy as np
import warp as wp

from . import diagnostics as dg


@functools.cache
def make_span(vec3):
    """The ``Span`` of one thread, given to each stage's body: which slots it owns and where its
    reactions go. One thread over all slots (the plain kernels) has thread 0, first 0, end = N."""

    @wp.struct
    class Span:
        thread: int  # t, this thread's index
        first: int  # the first slot of its range: it does the once-a-step work (the step counter)
        end: int  # one past the last slot of its range: reactions on slots >= end go to the buffer
        slots: int  # N, the stride of the per-thread reaction buffers
        reaction_force: wp.array(dtype=vec3)  # (T*N,) N: [t*N, (t+1)*N) thread t's reactions on others' slots
        reaction_torque: wp.array(dtype=vec3)  # (T*N,) N m

    return Span


def single_span(vec3, slots: int, device):
    """The span of a plain launch over all ``slots`` (no reaction buffers: nothing is beyond it)."""
    span = make_span(vec3)()
    span.thread, span.first, span.end, span.slots = 0, 0, int(slots), int(slots)
    span.reaction_force = span.reaction_torque = wp.zeros(1, dtype=vec3, device=device)
    return span


def pack(struct_type, values):
    """An instance of a stage's inputs struct (``make_*_inputs``) from its field values, in field order."""
    names = list(struct_type.vars)
    if len(values) != len(names):
        raise TypeError(f"{struct_type.key}: {len(values)} values for {len(names)} fields ({', '.join(names)})")
    out = struct_type()
    for name, value in zip(names, values):
        setattr(out, name, value)
    return out
