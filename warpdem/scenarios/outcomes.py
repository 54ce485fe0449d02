"""What each world of a cylinder-lifting batch has produced so far, and its :class:`PileResult`.

:class:`WorldOutcomes` keeps, per world, what the batch loop found when a world's phases told it to
act (:mod:`.phases`): the filled bed's offset from the tube's axis when its lift starts, and at its
measurement the final pile, every method's angle, the stems that fell off a finite floor, the kinetic
energy per stem and the angle's drift (:class:`Drift`). It saves and restores all of it with the
batch's checkpoint and assembles the results. Lengths in m, angles in degrees, times in s.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import asdict, dataclass, field

import numpy as np

from .._exact import norm
from ..errors import CheckpointError
from ..identity import json_safe
from ..measure import DEFAULT_METHOD, METHODS, repose_angles
from ..state import WorldState
from .phases import WorldPhases
from .presets import Preset

__all__ = ["DRIFT_WINDOW", "Drift", "PileResult", "WorldOutcomes", "measure_pile", "pile_of"]

#: s: the settle time over which a result's angle drift is measured
DRIFT_WINDOW = 0.1


@dataclass
class PileResult:
    """One cylinder-lifting run. Angles in degrees, lengths in m, times in s, energies in J.

    ``angle``, ``sector_angles``, ``spread`` and ``measurement`` are those of ``method`` (the preset's
    measurement, ``Preset.measure_method``); ``methods`` holds every method's angle, 95 % interval,
    points and sector angles. ``energy_per_stem`` is the mean kinetic energy per stem when the pile was
    measured; ``drift`` is how much the angle changed over the last ``drift_time`` s of the settle
    (at least :data:`DRIFT_WINDOW`, where the settle lasted that long): a pile still creeping shows it.
    ``fill_offset`` is how far the filled bed's centre of mass lay off the tube's axis when the lift
    began, and ``apex_offset`` how far the measured pile axis lies off it (m): a lopsided fill shows.
    ``fallen_stems`` counts the stems that left a finite floor (``Preset.floor_radius``): they are not
    part of the measured pile nor of ``final_state``.
    """

    angle: float
    sector_angles: list
    spread: float
    pile_height: float
    pile_radius: float
    params: dict
    preset: str
    seed: int
    device: str
    simulated_time: float
    wall_time: float  # s: the batch's, including the legs it resumed from (up to their last save)
    phases: list
    factory: str
    scaled: str | None
    versions: dict
    excluded_sectors: dict = field(default_factory=dict)
    preset_settings: dict = field(default_factory=dict)
    method: str = DEFAULT_METHOD
    methods: dict = field(default_factory=dict)
    energy_per_stem: float = math.nan
    drift: float = math.nan
    drift_time: float = math.nan
    fill_offset: float = math.nan
    apex_offset: float = math.nan
    fallen_stems: int = 0
    final_state: object = field(default=None, repr=False, compare=False)  # WorldState of the final pile
    measurement: object = field(default=None, repr=False, compare=False)  # the full ReposeAngle

    @property
    def limits_reached(self) -> list[str]:
        """Phases that ended at their time limit rather than at rest."""
        return [ph["name"] for ph in self.phases if ph["reason"] == "time limit"]

    def to_json(self, **kwargs) -> str:
        d = {k: v for k, v in asdict(self).items() if k not in ("final_state", "measurement")}
        return json.dumps(json_safe(d), **kwargs)


def pile_of(state: WorldState, pr: Preset) -> tuple[WorldState, int]:
    """The pile the measurement sees in ``state`` (one world's): its existing bodies, less those whose
    centre of mass lies below the floor's top (z < 0: stems that left a finite floor,
    ``Preset.floor_radius``), and how many those are."""
    pile = state.existing()
    if pr.floor_radius is None:
        return pile, 0
    on_floor = pile.centers_of_mass[:, 2] >= 0.0
    return pile.restricted(on_floor), int(np.count_nonzero(~on_floor))


def measure_pile(positions, radii, pr: Preset, methods=METHODS) -> dict:
    """Every measurement method's :class:`~warpdem.measure.ReposeAngle` of a pile, by method."""
    return repose_angles(positions, radii, methods=methods, floor_z=0.0, sectors=pr.measure_sectors,
                         bin_width=pr.measure_bin_width, min_points=pr.measure_min_points)


def _finite(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


class Drift:
    """Snapshots of the worlds' piles during the settle, every half :data:`DRIFT_WINDOW`, so that the angle
    :data:`DRIFT_WINDOW` before the measurement can be measured too. A snapshot is (time, angle, sphere
    positions, radii): its pile is measured when the drift needs it, or when a checkpoint saves it (then
    only the time and the angle are kept, and travel in the checkpoint, so a resumed run reports the
    drift of one that never stopped)."""

    def __init__(self):
        self.snapshots: dict[int, list] = {}

    def wants(self, w: WorldPhases, t: float) -> bool:
        shots = self.snapshots.get(w.index)
        return w.phase == "settle" and (not shots or t - shots[-1][0] >= 0.5 * DRIFT_WINDOW)

    def keep(self, w: WorldPhases, t: float, pile: WorldState) -> None:
        """Keep a snapshot of ``pile`` (the bodies the measurement would see, :func:`pile_of`)."""
        shots = self.snapshots.setdefault(w.index, [])
        shots.append((t, None, pile.sphere_positions, pile.sphere_radii))
        while len(shots) > 2 and t - shots[1][0] >= DRIFT_WINDOW:  # keep the latest one at least a window back
            shots.pop(0)

    @staticmethod
    def _angle(shot: tuple, pr: Preset) -> float:
        t, angle, x, r = shot
        return angle if angle is not None else measure_pile(x, r, pr, methods=(pr.measure_method,))[pr.measure_method].angle

    def drift(self, w: WorldPhases, t: float, angle: float, pr: Preset) -> tuple[float, float]:
        """(angle now - angle a window back, that time span) by the preset's method, or NaN without a snapshot."""
        shots = [s for s in self.snapshots.pop(w.index, []) if s[0] < t]
        if not shots:
            return math.nan, math.nan
        back = [s for s in shots if t - s[0] >= DRIFT_WINDOW]
        shot = back[-1] if back else shots[0]
        return angle - self._angle(shot, pr), t - shot[0]

    def state_dict(self, pr: Preset) -> dict:
        """Every world's snapshots as [time (s), angle (deg, None for NaN)], each pile measured once here."""
        out = {}
        for i, shots in self.snapshots.items():
            shots[:] = [(s[0], self._angle(s, pr), None, None) for s in shots]
            out[str(i)] = [[s[0], json_safe(s[1])] for s in shots]
        return out

    def load_state_dict(self, d, worlds: int, path) -> None:
        """Restore :meth:`state_dict`'s snapshots (of a checkpoint at ``path`` of ``worlds`` worlds), checked."""
        ok = isinstance(d, dict) and all(
            str(k).isdigit() and int(k) < worlds and isinstance(shots, list)
            and all(isinstance(s, list) and len(s) == 2 and _finite(s[0]) and (s[1] is None or _finite(s[1]))
                    for s in shots)
            for k, shots in d.items())
        if not ok:
            raise CheckpointError(f"checkpoint {path}: its drift snapshots are damaged")
        self.snapshots = {int(k): [(float(t), math.nan if a is None else float(a), None, None) for t, a in shots]
                          for k, shots in d.items()}


class WorldOutcomes:
    """Each world's outcomes so far (see the module's docstring), for a batch run at preset ``pr``."""

    def __init__(self, pr: Preset):
        self.pr = pr
        self.drift = Drift()
        self.fill_offsets: dict[int, float] = {}  # world -> its bed's centre of mass off the axis at the fill's end, m
        self.finished: dict[int, WorldState] = {}  # world -> its final pile (existing bodies on the floor)
        self.fallen: dict[int, int] = {}  # world -> stems that left a finite floor, at its measurement
        self.settled: dict[int, tuple] = {}  # world -> (energy per stem, drift, drift time) at its measurement
        self.measurements: dict[int, dict] = {}  # world -> every method's ReposeAngle of its final pile

    def lift_started(self, world: int, state: WorldState) -> None:
        """World ``world``'s lift starts with its bed in ``state``: keep how far its centre of mass lies off the axis."""
        bed = state.existing()
        com = np.average(bed.centers_of_mass[:, :2], axis=0, weights=bed.masses) if len(bed.masses) else 0
        self.fill_offsets[world] = norm(com)

    def measured(self, w: WorldPhases, t: float, state: WorldState, energy: float, placed: int):
        """World ``w`` has settled at time ``t`` (s) in ``state`` with kinetic energy ``energy`` (J) over
        ``placed`` stems: keep its pile, measure it, and return the preset's method's measurement."""
        pile, self.fallen[w.index] = pile_of(state, self.pr)
        self.finished[w.index] = pile
        methods = self.measurements[w.index] = measure_pile(pile.sphere_positions, pile.sphere_radii, self.pr)
        m = methods[self.pr.measure_method]
        self.settled[w.index] = (energy / max(1, placed), *self.drift.drift(w, t, m.angle, self.pr))
        return m

    # -- checkpoints ---------------------------------------------------------------------------------
    def state_dict(self) -> tuple[dict, dict]:
        """(the checkpoint's records, its arrays: the finished worlds' piles as ``{world}_{field}``)."""
        records = {"fill_offsets": {str(i): v for i, v in self.fill_offsets.items()},
                   "fallen": {str(i): int(v) for i, v in self.fallen.items()},
                   "settled": {str(i): [json_safe(v) for v in vs] for i, vs in self.settled.items()},
                   "drift": self.drift.state_dict(self.pr)}
        arrays = {f"{i}_{f.name}": getattr(ws, f.name) for i, ws in self.finished.items()
                  for f in dataclasses.fields(WorldState)}
        return records, arrays

    def load_state_dict(self, records: dict, arrays: dict, worlds: list[WorldPhases], path) -> None:
        """Restore :meth:`state_dict`'s outcomes from a checkpoint at ``path`` whose ``worlds`` have their
        phases restored already (each done world's final pile and settle are read), every field checked."""
        offsets = records.get("fill_offsets", {})
        if not isinstance(offsets, dict) or not all(_finite(v) and v >= 0 for v in offsets.values()):
            raise CheckpointError(f"checkpoint {path}: its fill offsets are damaged")
        self.fill_offsets = {int(k): float(v) for k, v in offsets.items() if str(k).isdigit()}
        fallen = records.get("fallen", {})
        if not isinstance(fallen, dict) or not all(isinstance(v, int) and v >= 0 for v in fallen.values()):
            raise CheckpointError(f"checkpoint {path}: its fallen-stem counts are damaged")
        self.fallen = {int(k): int(v) for k, v in fallen.items() if str(k).isdigit()}
        self.drift.load_state_dict(records.get("drift", {}), len(worlds), path)  # absent before it was kept
        for w in worlds:
            if w.done:
                self.finished[w.index] = self._final_pile(w.index, arrays, path)
                saved = records.get("settled", {}).get(str(w.index), [None] * 3)
                self.settled[w.index] = tuple(math.nan if v is None else float(v) for v in saved)

    @staticmethod
    def _final_pile(i: int, arrays: dict, path) -> WorldState:
        """World ``i``'s saved final pile, every field checked."""
        d = {f.name: arrays.get(f"{i}_{f.name}") for f in dataclasses.fields(WorldState)}
        x, r = d["sphere_positions"], d["sphere_radii"]
        n = None if d["positions"] is None else len(d["positions"])
        ok = (all(v is not None for v in d.values()) and x.ndim == 2 and x.shape[1:] == (3,)
              and r.shape == x.shape[:1] and d["sphere_body"].shape == r.shape and n is not None
              and all(d[k].shape[:1] == (n,) for k in ("orientations", "velocities", "angular_velocities",
                                                         "centers_of_mass", "masses", "active"))
              and all(np.all(np.isfinite(d[k])) for k in ("positions", "orientations", "sphere_positions"))
              and np.all(r > 0) and (len(r) == 0 or (d["sphere_body"].min() >= 0 and d["sphere_body"].max() < n)))
        if not ok:
            raise CheckpointError(f"checkpoint {path}: world {i} is done but its final pile is missing or damaged")
        return WorldState(**d)

    # -- results -------------------------------------------------------------------------------------
    def result(self, w: WorldPhases, params: dict, seed: int, factory: str, device: str, wall: float,
               versions: dict) -> PileResult:
        """World ``w``'s :class:`PileResult` (``factory``: its factories' summary; ``wall``: the batch's s)."""
        pile = self.finished[w.index]
        if w.index not in self.measurements:  # finished before a resume: its saved pile, measured again
            self.measurements[w.index] = measure_pile(pile.sphere_positions, pile.sphere_radii, self.pr)
        methods, pr = self.measurements[w.index], self.pr
        m = methods[pr.measure_method]
        energy, drift, drift_time = self.settled.get(w.index, (math.nan,) * 3)
        return PileResult(
            method=pr.measure_method, energy_per_stem=energy, drift=drift, drift_time=drift_time,
            fill_offset=self.fill_offsets.get(w.index, math.nan), apex_offset=norm(m.center),
            methods={k: {"angle": v.angle, "interval": list(v.interval), "points": v.points, "spread": v.spread,
                         "sector_angles": [float(a) for a in v.sector_angles]} for k, v in methods.items()},
            angle=m.angle, sector_angles=[float(a) for a in m.sector_angles], spread=m.spread,
            pile_height=m.height, pile_radius=m.radius, params=params, preset=pr.name, seed=seed,
            device=device, simulated_time=w.end_time, wall_time=wall, phases=w.phases, factory=factory,
            scaled=pr.demonstration, versions=versions, excluded_sectors={str(k): v for k, v in m.excluded.items()},
            preset_settings=pr.to_dict(), final_state=pile, measurement=m, fallen_stems=int(self.fallen.get(w.index, 0)),
        )
