"""One world's way through the cylinder-lifting test: fill -> lift -> settle -> done.

:class:`WorldPhases` holds the decisions of one world and nothing else: given what the batch loop
observed at a check (:class:`Observation`), it ends the current phase when its condition holds and
says what the loop must do (:data:`START_LIFT`, :data:`STOP_LIFT`, :data:`MEASURE`). Each world
goes through its phases on its own clock; the loop only steps the simulation and dispatches.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .presets import Preset

__all__ = ["MEASURE", "PHASES", "START_LIFT", "STOP_LIFT", "Observation", "WorldPhases"]

PHASES = ("fill", "lift", "settle", "done")  #: in the order a world goes through them

START_LIFT = "start lift"  #: start the tube moving now
STOP_LIFT = "stop lift"  #: stop the tube now
MEASURE = "measure"  #: the pile has settled: measure it now


@dataclass(frozen=True)
class Observation:
    """What a world's decision needs at one check: ``time`` (s), kinetic ``energy`` (J), stems
    ``placed`` so far, whether the factories are done (``filled``), and during the lift the top of the
    pile ``pile_top`` and the tube's bottom ``tube_bottom`` (m)."""

    time: float
    energy: float
    placed: int
    filled: bool
    pile_top: float | None = None
    tube_bottom: float | None = None


class WorldPhases:
    """The phases of one world. A phase ends at rest (the mean kinetic energy per stem below that of a
    stem at ``preset.rest_speed``, after ``preset.min_phase_time``), for the lift when the tube's bottom
    clears the pile's top by ``clearance`` (m), or at the phase's time limit; the settle of a preset
    with ``settle_until`` ends at that time instead ("total time"). ``phases`` records each phase's
    start, end and reason."""

    def __init__(self, index: int, preset: Preset, rest_energy: float, clearance: float):
        self.index = index
        self.preset, self.rest_energy, self.clearance = preset, rest_energy, clearance
        self.phase = "fill"
        self.phase_start = 0.0
        self.phases: list[dict] = []
        self.end_time: float | None = None

    @property
    def done(self) -> bool:
        return self.phase == "done"

    @property
    def lifting(self) -> bool:
        """Whether the next decision needs the pile's top and the tube's bottom."""
        return self.phase == "lift"

    def advance(self, obs: Observation) -> str | None:
        """End the current phase if its condition holds at ``obs``; the action for the loop, or None."""
        pr, t = self.preset, obs.time
        elapsed = t - self.phase_start
        at_rest = obs.energy / max(1, obs.placed) < self.rest_energy and elapsed >= pr.min_phase_time
        if self.phase == "fill":
            if (obs.filled and at_rest) or elapsed >= pr.fill_time_limit:
                self._end(t, "at rest" if obs.filled and at_rest else "time limit", "lift")
                return START_LIFT
        elif self.phase == "lift":
            clear = obs.tube_bottom > obs.pile_top + self.clearance
            if clear or elapsed >= pr.lift_time_limit:
                self._end(t, "tube clear" if clear else "time limit", "settle")
                return STOP_LIFT
        elif self.phase == "settle":
            if pr.settle_until is not None:  # at that time, but never shorter than min_phase_time
                reason = "total time" if t >= pr.settle_until and elapsed >= pr.min_phase_time else None
            else:
                reason = "at rest" if at_rest else "time limit" if elapsed >= pr.settle_time_limit else None
            if reason is not None:
                self._end(t, reason, "done")
                self.end_time = t
                return MEASURE
        return None

    def _end(self, t: float, reason: str, nxt: str) -> None:
        self.phases.append({"name": self.phase, "start": self.phase_start, "end": t, "reason": reason})
        self.phase, self.phase_start = nxt, t

    def state_dict(self) -> dict:
        return {"phase": self.phase, "phase_start": self.phase_start, "phases": self.phases, "end_time": self.end_time}

    def load_state_dict(self, d: dict) -> None:
        """Restore :meth:`state_dict`'s record; ValueError naming what is wrong with a damaged one."""
        phase, start, phases, end = d["phase"], d["phase_start"], d["phases"], d["end_time"]
        if phase not in PHASES:
            raise ValueError(f"phase must be one of {', '.join(PHASES)}, got {phase!r}")
        if not (isinstance(start, (int, float)) and math.isfinite(start) and start >= 0):
            raise ValueError(f"phase_start must be a time >= 0, got {start!r}")
        if not isinstance(phases, list) or len(phases) != PHASES.index(phase) \
                or [p.get("name") for p in phases] != list(PHASES[:len(phases)]):
            raise ValueError(f"phases must list the phases before {phase!r} in order, got {phases!r}")
        if (end is None) != (phase != "done"):
            raise ValueError(f"end_time must be set exactly when the world is done, got {end!r}")
        self.phase, self.phase_start, self.phases, self.end_time = phase, float(start), phases, end
