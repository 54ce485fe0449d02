"""Errors raised by a running simulation, and the exit codes the command lines give for them."""

from __future__ import annotations

__all__ = ["EXIT_PAUSED", "EXIT_SETTINGS", "CheckpointError", "ContactCapacityError", "SimulationError",
           "WarpDemError"]

#: A command line's exit code when a campaign store holds runs of other settings than those asked for.
EXIT_SETTINGS = 2
#: A command line's exit code when the run paused at its wall-time limit (run it again to continue).
EXIT_PAUSED = 3


class WarpDemError(RuntimeError):
    """Base class of the errors warpdem raises while simulating."""


class SimulationError(WarpDemError):
    """A world went unstable: non-finite state, runaway speed or an overlap too deep to be physical.

    Attributes:
        world: index of the world in the batch.
        step: the step (counted from the start of the run) at which it was detected.
        body: the body (index inside the world) that tripped the check, or -1.
        cause: a short description with the likely reason.
    """

    def __init__(self, world: int, step: int, body: int, cause: str):
        self.world, self.step, self.body, self.cause = int(world), int(step), int(body), cause
        super().__init__(f"world {self.world}, step {self.step}, body {self.body}: {cause}")


class ContactCapacityError(WarpDemError):
    """The per-sphere contact buffer could not grow to the size a step needs."""


class CheckpointError(WarpDemError, ValueError):
    """A checkpoint that cannot be resumed here: another run's, of another format, or damaged."""
