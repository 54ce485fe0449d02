"""The device-side run status: the first failure of a step freezes every later kernel of the run.

``status`` is int32[4]: (code, world, step, index). Kernels return at once while code != OK, so a
failed step leaves the bodies as they were after the last good step and the host can grow a buffer
and redo it, or report the failure with its world and step. The step counter ``step`` advances once a
segment of steps (:func:`advance_clock`); a kernel of the segment's k-th step reads its step as
``step[0] + k``. Also here, for every tiled launch: :func:`tile_block`, a block's threads on a device.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import warp as wp

if TYPE_CHECKING:
    from .state import State

wp.set_module_options({"enable_backward": False})

__all__ = ["CONTACT_OVERFLOW", "DEEP_OVERLAP", "NON_FINITE", "OK", "RUNAWAY_SPEED", "STALE_NEIGHBORS", "advance_clock",
           "launch_advance_clock", "raise_status", "tile_block"]

OK = wp.constant(0)
CONTACT_OVERFLOW = wp.constant(1)
NON_FINITE = wp.constant(2)
RUNAWAY_SPEED = wp.constant(3)
DEEP_OVERLAP = wp.constant(4)
STALE_NEIGHBORS = wp.constant(5)  # not a failure: the host rebuilds the neighbour list and redoes the step


@wp.func
def raise_status(status: wp.array(dtype=wp.int32), code: wp.int32, world: wp.int32, step: wp.int32, index: wp.int32):
    """Record the first failure only: later ones in the same step leave it unchanged."""
    if wp.atomic_cas(status, 0, OK, code) == OK:  # status[0] was OK: this is the first failure
        status[1] = world
        status[2] = step
        status[3] = index


@wp.kernel
def advance_clock(status: wp.array(dtype=wp.int32), step: wp.array(dtype=wp.int32), steps: wp.int32):
    """Count a segment of ``steps`` steps, launched as ``step[0] + 0 .. steps - 1``: all of them if none
    failed, else the steps before the failed one (the failure recorded its step; a segment launched
    behind a failed one counts none)."""
    if status[0] == OK:
        step[0] = step[0] + steps
    else:
        step[0] = status[2]


def launch_advance_clock(state: State, steps: int = 1) -> None:
    """Count the segment of ``steps`` steps just launched, up to its failed step if one failed."""
    wp.launch(advance_clock, dim=1, device=state.step.device, inputs=[state.status, state.step, int(steps)])


def tile_block(device, cuda_block: int) -> int:
    """Threads of a tiled launch's block on ``device``: ``cuda_block`` on CUDA, one on the CPU (where Warp runs
    a block as one thread: ``wp.block_dim()`` is 1 there, so a launch over N items needs N blocks)."""
    return cuda_block if wp.get_device(device).is_cuda else 1
