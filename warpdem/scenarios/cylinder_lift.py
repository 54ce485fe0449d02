"""The cylinder-lifting angle-of-repose test of the reference study, from coefficients to a pile angle.

Protocol (per world): a factory fills the steel tube on the steel floor with stems, which settle;
the tube is lifted at the preset's speed until its bottom clears the top of the pile by a stem
diameter; the pile settles; its angle is measured with :func:`warpdem.measure.repose_angle`. Each
phase ends when the mean kinetic energy per stem falls below that of a stem at the preset's rest
speed, or at its time limit, which the result reports. A batch runs several parameter sets as
worlds of one simulation; each world goes through its phases on its own clock.
"""

from __future__ import annotations

import dataclasses
import json
import math
import platform
import time
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from .._checks import boolean, integer, output_path, time_or_never, warp_device
from ..checkpoint import load_checkpoint, read_checkpoint
from ..errors import CheckpointError
from ..factory import Disc, Factory
from ..identity import describe, first_difference, json_safe
from ..measure import DEFAULT_METHOD, METHODS, repose_angles
from ..progress import Progress
from ..scene import Scene
from ..shapes import hollow_stem
from ..simulation import Simulation
from ..state import WorldState
from ..study import STUDY_SPACE, stiffest_rayleigh_step, study_scene
from ..walls import Cylinder, Plane, Plate
from .phases import MEASURE, START_LIFT, STOP_LIFT, Observation, WorldPhases
from .presets import CATCH_DEPTH, PLATE_THICKNESS, PRESETS, Preset

__all__ = ["PileResult", "RunPaused", "cylinder_lift", "cylinder_lift_batch", "resolve_parameters", "stem_template"]

TUBE = 1  # the tube's index among a scene's walls (the floor is 0)
#: s: the settle time over which a result's angle drift is measured
DRIFT_WINDOW = 0.1


def resolve_parameters(params: dict | None) -> dict[str, float]:
    """The full coefficient set: ``params`` checked against the study's names and ranges, the rest
    at the middle of their ranges (:meth:`~warpdem.study.ParameterSpace.resolve` of the study's space)."""
    return STUDY_SPACE.resolve(params)


def _preset(preset) -> Preset:
    if isinstance(preset, Preset):
        return preset
    if preset not in PRESETS:
        raise ValueError(f"preset must be one of {', '.join(PRESETS)}, got {preset!r}")
    return PRESETS[preset]


def build_scene(preset: Preset, params: dict[str, float], seed: int, stem=None) -> Scene:
    """The cylinder-lifting scene of one world: materials, floor, tube at rest, the stem factory
    (``stem``: the preset's template, :func:`stem_template`, built once for a batch; None: built here)."""
    scene = study_scene(params, stiffness_scale=preset.stiffness_scale, rolling_arm=preset.rolling_arm)
    if preset.floor_radius is None:
        scene.add_wall(Plane(point=(0, 0, 0), normal=(0, 0, 1)), material="steel")
    else:  # a round plate, its top at z = 0
        scene.add_wall(Plate(center=(0, 0, 0), radius=preset.floor_radius, thickness=PLATE_THICKNESS), material="steel")
    scene.add_wall(Cylinder(center=(0, 0, 0), radius=preset.tube_radius, height=preset.tube_height,
                            thickness=preset.tube_thickness), material="steel",
                   velocity=(0.0, 0.0, preset.lift_speed), start_time=math.inf)
    if preset.floor_radius is not None:  # the catch floor: stems that leave the plate come to rest there
        scene.add_wall(Plane(point=(0, 0, -CATCH_DEPTH), normal=(0, 0, 1)), material="steel")
    stem = stem_template(preset) if stem is None else stem
    scene.add_factory(Factory(stem, material="stem", region=Disc(center=(0, 0, preset.fill_height),
                                                                 radius=preset.fill_radius, height=preset.fill_slab),
                              rate=preset.fill_rate, count=preset.stems, velocity=(0, 0, -preset.fill_velocity),
                              seed=seed))
    return scene


def stem_template(preset: Preset):
    """The preset's stem as a :class:`~warpdem.MultiSphere` (its hollow-stem template)."""
    return hollow_stem(preset.stem_outer_diameter, preset.stem_wall_thickness, preset.stem_length,
                       rings=preset.stem_rings, spheres_per_ring=preset.stem_spheres_per_ring,
                       stagger=preset.stem_stagger)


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


def _versions() -> dict:
    import warp as wp

    from .. import __version__
    return {"warpdem": __version__, "warp": wp.config.version, "numpy": np.__version__,
            "python": platform.python_version()}


def _pile(state: WorldState, pr: Preset) -> tuple[WorldState, int]:
    """The pile the measurement sees in ``state`` (one world's): its existing bodies, less those whose
    centre of mass lies below the floor's top (z < 0: stems that left a finite floor,
    ``Preset.floor_radius``), and how many those are."""
    pile = state.existing()
    if pr.floor_radius is None:
        return pile, 0
    on_floor = pile.centers_of_mass[:, 2] >= 0.0
    return pile.restricted(on_floor), int(np.count_nonzero(~on_floor))


def _measure(positions, radii, pr: Preset, methods=METHODS) -> dict:
    """Every measurement method's :class:`~warpdem.measure.ReposeAngle` of a pile, by method."""
    return repose_angles(positions, radii, methods=methods, floor_z=0.0, sectors=pr.measure_sectors,
                         bin_width=pr.measure_bin_width, min_points=pr.measure_min_points)


class _Drift:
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
        """Keep a snapshot of ``pile`` (the bodies the measurement would see, :func:`_pile`)."""
        shots = self.snapshots.setdefault(w.index, [])
        shots.append((t, None, pile.sphere_positions, pile.sphere_radii))
        while len(shots) > 2 and t - shots[1][0] >= DRIFT_WINDOW:  # keep the latest one at least a window back
            shots.pop(0)

    @staticmethod
    def _angle(shot: tuple, pr: Preset) -> float:
        t, angle, x, r = shot
        return angle if angle is not None else _measure(x, r, pr, methods=(pr.measure_method,))[pr.measure_method].angle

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
        def finite(v):
            return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
        ok = isinstance(d, dict) and all(
            str(k).isdigit() and int(k) < worlds and isinstance(shots, list)
            and all(isinstance(s, list) and len(s) == 2 and finite(s[0]) and (s[1] is None or finite(s[1]))
                    for s in shots)
            for k, shots in d.items())
        if not ok:
            raise CheckpointError(f"checkpoint {path}: its drift snapshots are damaged")
        self.snapshots = {int(k): [(float(t), math.nan if a is None else float(a), None, None) for t, a in shots]
                          for k, shots in d.items()}


class RunPaused(Exception):
    """A run stopped at its wall-time limit after saving its checkpoint; run it again to continue."""

    def __init__(self, checkpoint, simulated_time: float):
        self.checkpoint, self.simulated_time = checkpoint, simulated_time
        super().__init__(f"wall-time limit reached at t = {simulated_time:.4f} s simulated; state saved to "
                         f"{checkpoint}: run again with the same arguments to continue")


class _Checkpoints:
    """A batch's checkpoint file: resumes from it, saves every ``interval`` s of wall time, and at
    ``wall_limit`` s saves and raises :class:`RunPaused`. Worlds that finished keep their final spheres
    in the file, so a resumed run measures them as they were."""

    def __init__(self, sim: Simulation, worlds: list[WorldPhases], run: dict, path, interval: float,
                 wall_limit: float | None, wall0: float, drift: _Drift, pr: Preset):
        self.sim, self.worlds, self.run, self.path = sim, worlds, run, path
        self.drift, self.pr = drift, pr
        self.interval, self.wall_limit, self.wall0 = interval, wall_limit, wall0
        self.finished: dict[int, WorldState] = {}  # world -> its final pile (existing bodies)
        self.settled: dict[int, tuple] = {}  # world -> (energy per stem, drift, drift time) at its measurement
        self.fill_offsets: dict[int, float] = {}  # world -> its bed's centre of mass off the axis at the fill's end, m
        self.fallen: dict[int, int] = {}  # world -> stems that left a finite floor, at its measurement
        self.wall_before = 0.0  # s of wall time the runs resumed from had spent (up to their last save)
        self.last_save = time.perf_counter()

    def resume(self) -> None:
        if self.path is None or not Path(self.path).exists():
            return
        read = read_checkpoint(self.path)
        meta = read[0]
        diff = first_difference(meta.get("extra", {}).get("run"), self.run)
        if diff:
            raise CheckpointError(f"checkpoint {self.path} is of another cylinder-lifting run: {diff}")
        extra, arrays = load_checkpoint(self.sim, self.path, read)
        saved_worlds = extra.get("worlds")
        offsets = extra.get("fill_offsets", {})
        if not isinstance(offsets, dict) or not all(isinstance(v, (int, float)) and math.isfinite(v) and v >= 0
                                                    for v in offsets.values()):
            raise CheckpointError(f"checkpoint {self.path}: its fill offsets are damaged")
        self.fill_offsets = {int(k): float(v) for k, v in offsets.items() if str(k).isdigit()}
        fallen = extra.get("fallen", {})
        if not isinstance(fallen, dict) or not all(isinstance(v, int) and v >= 0 for v in fallen.values()):
            raise CheckpointError(f"checkpoint {self.path}: its fallen-stem counts are damaged")
        self.fallen = {int(k): int(v) for k, v in fallen.items() if str(k).isdigit()}
        before = extra.get("wall_time", 0.0)  # absent from checkpoints written before it was kept
        if not isinstance(before, (int, float)) or not (math.isfinite(before) and before >= 0):
            raise CheckpointError(f"checkpoint {self.path}: its wall time is damaged")
        self.wall_before = float(before)
        self.drift.load_state_dict(extra.get("drift", {}), len(self.worlds), self.path)  # absent before it was kept
        if not isinstance(saved_worlds, list) or len(saved_worlds) != len(self.worlds):
            raise CheckpointError(f"checkpoint {self.path}: its world records do not match the {len(self.worlds)} worlds")
        for w, saved in zip(self.worlds, saved_worlds):
            try:
                w.load_state_dict(saved)
            except (AttributeError, KeyError, TypeError, ValueError) as e:
                raise CheckpointError(f"checkpoint {self.path}: world {w.index}'s phase record is damaged ({e})") from None
            if w.done:
                self.finished[w.index] = self._final_pile(w.index, arrays)
                saved_settled = extra.get("settled", {}).get(str(w.index), [None] * 3)
                self.settled[w.index] = tuple(math.nan if v is None else float(v) for v in saved_settled)

    def _final_pile(self, i: int, arrays: dict) -> WorldState:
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
            raise CheckpointError(f"checkpoint {self.path}: world {i} is done but its final pile is missing or damaged")
        return WorldState(**d)

    def tick(self) -> None:
        """Save if the interval has passed; save and pause at the wall-time limit."""
        now = time.perf_counter()
        if self.path is not None and now - self.last_save >= self.interval:
            self.save()
            self.last_save = now
        if self.wall_limit is not None and now - self.wall0 >= self.wall_limit:
            if self.path is None:
                raise ValueError("wall_limit needs a checkpoint path to save the run to")
            self.save()
            raise RunPaused(self.path, self.sim.time)

    def wall_time(self) -> float:
        """s of wall time behind the run so far: this process's and that of the runs it resumed."""
        return self.wall_before + time.perf_counter() - self.wall0

    def save(self) -> None:
        if self.path is None:
            return
        extra = {"run": self.run, "worlds": [w.state_dict() for w in self.worlds], "wall_time": self.wall_time(),
                 "fill_offsets": {str(i): v for i, v in self.fill_offsets.items()},
                 "fallen": {str(i): int(v) for i, v in self.fallen.items()},
                 "settled": {str(i): [json_safe(v) for v in vs] for i, vs in self.settled.items()},
                 "drift": self.drift.state_dict(self.pr)}
        arrays = {f"{i}_{f.name}": getattr(ws, f.name) for i, ws in self.finished.items()
                  for f in dataclasses.fields(WorldState)}
        self.sim.save_checkpoint(self.path, extra, arrays)


class _Recorder:
    """The rerun recording of one world of the batch (frames, metrics, the final measurement)."""

    def __init__(self, log, world: int, pr: Preset, params: dict, seed: int, device: str):
        from ..rerun_log import PileLogger
        self.world = world
        meta = dict(params, preset=pr.name, seed=seed, device=device)
        self.logger = PileLogger(log, stem_template(pr), pr.tube_radius, pr.tube_height, pr.tube_thickness, meta,
                                 pr.frame_rate)

    def check(self, sim: Simulation, t: float, energy: np.ndarray, state=None) -> None:
        """After a check: a frame when one is due (``state``: the world's state if already copied), metrics."""
        if self.logger.wants_frame(t):
            state = state if state is not None else sim.state(self.world)
            self.logger.frame(t, state, state.wall_origins[TUBE])
        self.logger.metrics(t, float(energy[self.world]), float(sim.wall_origins(self.world)[TUBE][2]))

    def final(self, t: float, measurement) -> None:
        self.logger.final(t, measurement)

    def close(self) -> None:
        self.logger.close()


def _lift_view(sim: Simulation) -> tuple[np.ndarray, np.ndarray]:
    """Each world's pile top (its highest sphere top, m, reduced on the device; 0 for a world without
    spheres) and its tube's bottom z (m), from one copy of each."""
    tops = sim.sphere_tops()
    walls = sim.batch_wall_origins()
    starts = sim.model.world_wall_start_host[:-1]
    return np.where(np.isfinite(tops), tops, 0.0), walls[starts + TUBE, 2]


def _observe(sim: Simulation, w: WorldPhases, t: float, energy: np.ndarray, lift) -> Observation:
    """What the phases see of world ``w`` after a check: ``lift`` (:func:`_lift_view`) while it lifts, else None."""
    reports = sim.factory_reports(w.index)
    placed = int(sum(r.placed for r in reports))
    filled = all(r.done for r in reports)
    if lift is None:
        return Observation(t, float(energy[w.index]), placed, filled)
    tops, tube_bottoms = lift
    return Observation(t, float(energy[w.index]), placed, filled, pile_top=float(tops[w.index]),
                       tube_bottom=float(tube_bottoms[w.index]))


def _check_arguments(params_list, preset, seeds, device, log, progress, log_world, checkpoint_interval, wall_limit,
                     checkpoint) -> None:
    """ValueError naming the argument of :func:`cylinder_lift_batch` that is wrong, before anything is built."""
    if isinstance(params_list, (str, bytes, dict)) or not isinstance(params_list, (list, tuple)):
        raise ValueError(f"params_list must be a list of parameter dicts (or None), got {params_list!r}")
    for i, p in enumerate(params_list):
        if p is not None and not isinstance(p, Mapping):
            raise ValueError(f"params_list[{i}] must be a dict of coefficients by name (or None), got {p!r}")
        for name in p or {}:
            if not isinstance(name, str):
                raise ValueError(f"params_list[{i}]: a coefficient name must be a string, got {name!r}")
    if not (isinstance(preset, Preset) or (isinstance(preset, str) and preset in PRESETS)):
        raise ValueError(f"preset must be one of {', '.join(PRESETS)} (or a Preset), got {preset!r}")
    if isinstance(seeds, np.ndarray) and seeds.ndim != 1:
        raise ValueError(f"seeds must be an integer or a list of integers, one per parameter set, got {seeds!r}")
    if isinstance(seeds, (list, tuple, np.ndarray)):
        for i, s in enumerate(seeds):
            integer(f"seeds[{i}]", s, 0)
    else:
        integer("seeds", seeds, 0)
    warp_device("device", device)
    if log is not None:
        output_path("log", log, allow_spawn=True)
    boolean("progress", progress)
    integer("log_world", log_world, 0, max(0, len(params_list) - 1))
    time_or_never("checkpoint_interval", checkpoint_interval, low_open=True)
    if wall_limit is not None:
        time_or_never("wall_limit", wall_limit, low_open=True)
        if checkpoint is None:
            raise ValueError("wall_limit needs a checkpoint path to save the run to (checkpoint=...)")


def cylinder_lift_batch(params_list: list[dict | None], preset="paper", seeds=0, device=None, log=None,
                        progress=True, log_world: int = 0, checkpoint=None, checkpoint_interval: float = 60.0,
                        wall_limit: float | None = None) -> list[PileResult]:
    """Run one cylinder-lifting test per parameter set, all as worlds of one simulation.

    ``seeds`` is an int (world i gets seed + i) or a list, one per world. ``log`` (an .rrd path or
    "spawn") records world ``log_world`` (a resumed run records from where it resumed).
    ``checkpoint``: a path; if it exists the run resumes from it, and the state is saved there every
    ``checkpoint_interval`` s of wall time. With ``wall_limit`` (s) the run saves and raises
    :class:`RunPaused` when that much wall time has passed, so a long run can finish across calls.
    Seeds are integers >= 0; ``checkpoint_interval`` and ``wall_limit`` are > 0 s (``math.inf``: never).
    """
    _check_arguments(params_list, preset, seeds, device, log, progress, log_world, checkpoint_interval, wall_limit,
                     checkpoint)
    pr = _preset(preset)
    full = [resolve_parameters(p) for p in params_list]
    if not full:
        raise ValueError("params_list must hold at least one parameter set")
    if isinstance(seeds, (list, tuple, np.ndarray)):
        seed_list = [int(s) for s in seeds]
        if len(seed_list) != len(full):
            raise ValueError(f"seeds must have one entry per parameter set ({len(full)}), got {len(seed_list)}")
    else:
        seed_list = [int(seeds) + i for i in range(len(full))]
    wall0 = time.perf_counter()
    # one step for the preset, whatever the coefficients: a world's run does not depend on its batch
    stem = stem_template(pr)  # once: its mass properties are the costly part of a scene
    dt = pr.rayleigh_fraction * stiffest_rayleigh_step(float(stem.radii.min()), pr.stiffness_scale)
    sim = Simulation([build_scene(pr, p, s, stem) for p, s in zip(full, seed_list)], device=device, dt=dt)
    device_name = str(sim.device.alias)
    stem_mass = float(sim.state(0).masses[0])
    rest_energy = 0.5 * stem_mass * pr.rest_speed ** 2
    worlds = [WorldPhases(i, pr, rest_energy, clearance=pr.stem_outer_diameter) for i in range(len(full))]
    measurements: dict[int, dict] = {}
    final_states: dict[int, object] = {}
    drift = _Drift()
    limit = pr.fill_time_limit + pr.lift_time_limit + pr.settle_time_limit
    if pr.settle_until is not None:
        limit = max(pr.fill_time_limit + pr.lift_time_limit, pr.settle_until)
    bar = Progress(limit, enabled=progress)
    recorder = None if log is None else _Recorder(log, log_world, pr, full[log_world], seed_list[log_world],
                                                     device_name)
    check_steps = max(1, int(round(pr.check_period / sim.dt)))
    run = describe({"preset": pr.to_dict(), "params": full, "seeds": seed_list})
    checkpoints = _Checkpoints(sim, worlds, run, checkpoint, checkpoint_interval, wall_limit, wall0, drift, pr)
    checkpoints.resume()
    try:
        while not all(w.done for w in worlds):
            checkpoints.tick()
            sim.step(check_steps)
            t = sim.time
            energy = sim.kinetic_energy()
            recording = recorder is not None and not worlds[recorder.world].done
            # whole states come to the host only for the drift's snapshots (and the recorder's frames); the
            # lift needs one number a world (its pile top), reduced on the device
            wanted = [w.index for w in worlds if drift.wants(w, t)]
            states = dict(zip(wanted, sim.states(wanted))) if wanted else {}
            lift = _lift_view(sim) if any(w.lifting for w in worlds) else None
            for i in wanted:
                drift.keep(worlds[i], t, _pile(states[i], pr)[0])
            for w in worlds:
                if w.done:
                    continue
                action = w.advance(_observe(sim, w, t, energy, lift if w.lifting else None))
                if action == START_LIFT:
                    sim.set_wall_motion(w.index, TUBE, start_time=t)
                    bed = sim.state(w.index).existing()  # how far the filled bed's centre of mass is off the axis
                    com = np.average(bed.centers_of_mass[:, :2], axis=0, weights=bed.masses) if len(bed.masses) else 0
                    checkpoints.fill_offsets[w.index] = float(np.linalg.norm(com))
                elif action == STOP_LIFT:
                    sim.set_wall_motion(w.index, TUBE, stop_time=t)
                elif action == MEASURE:
                    final_states[w.index], checkpoints.fallen[w.index] = _pile(sim.state(w.index), pr)
                    fs = final_states[w.index]
                    checkpoints.finished[w.index] = fs
                    measurements[w.index] = _measure(fs.sphere_positions, fs.sphere_radii, pr)
                    placed = sum(r.placed for r in sim.factory_reports(w.index))
                    checkpoints.settled[w.index] = (float(energy[w.index]) / max(1, placed),
                                        *drift.drift(w, t, measurements[w.index][pr.measure_method].angle, pr))
                    if recorder is not None and w.index == recorder.world:
                        recorder.final(t, measurements[w.index][pr.measure_method])
            if recording:
                recorder.check(sim, t, energy, states.get(recorder.world))
            lead = min(worlds, key=lambda w: (w.done, w.phase_start))
            bar.update(min(t, limit), f"{lead.phase} (world {lead.index})" if len(worlds) > 1 else lead.phase)
    finally:
        bar.close()
        if recorder is not None:
            recorder.close()
    checkpoints.save()
    for i, fs in checkpoints.finished.items():  # worlds that finished before a resume: their saved pile
        if i not in measurements:
            final_states[i] = fs
            measurements[i] = _measure(fs.sphere_positions, fs.sphere_radii, pr)
    wall = checkpoints.wall_time()
    versions = _versions()
    return [_result(sim, w, measurements[w.index], checkpoints.settled.get(w.index, (math.nan,) * 3),
                    checkpoints.fill_offsets.get(w.index, math.nan), final_states[w.index], p, s, pr, device_name, wall,
                    versions, checkpoints.fallen.get(w.index, 0)) for w, p, s in zip(worlds, full, seed_list)]


def _result(sim, w: WorldPhases, methods: dict, settled: tuple, fill_offset: float, final_state, params, seed,
            pr: Preset, device: str, wall: float, versions: dict, fallen: int = 0) -> PileResult:
    m = methods[pr.measure_method]
    energy, drift, drift_time = settled
    return PileResult(
        method=pr.measure_method, energy_per_stem=energy, drift=drift, drift_time=drift_time,
        fill_offset=fill_offset, apex_offset=float(np.linalg.norm(m.center)),
        methods={k: {"angle": v.angle, "interval": list(v.interval), "points": v.points, "spread": v.spread,
                     "sector_angles": [float(a) for a in v.sector_angles]} for k, v in methods.items()},
        angle=m.angle, sector_angles=[float(a) for a in m.sector_angles], spread=m.spread,
        pile_height=m.height, pile_radius=m.radius, params=params, preset=pr.name, seed=seed,
        device=device, simulated_time=w.end_time, wall_time=wall, phases=w.phases,
        factory="; ".join(r.summary() for r in sim.factory_reports(w.index)), scaled=pr.demonstration,
        versions=versions, excluded_sectors={str(k): v for k, v in m.excluded.items()},
        preset_settings=pr.to_dict(), final_state=final_state, measurement=m, fallen_stems=int(fallen),
    )


def cylinder_lift(params: dict | None = None, preset="paper", seed: int = 0, device=None, log=None,
                  progress=True, checkpoint=None, checkpoint_interval: float = 60.0,
                  wall_limit: float | None = None) -> PileResult:
    """One cylinder-lifting test: ``params`` (any of the study's eight coefficients by name; the others
    at the middle of their ranges) to a :class:`PileResult`. ``checkpoint``, ``checkpoint_interval``
    and ``wall_limit`` as in :func:`cylinder_lift_batch`."""
    if params is not None and not isinstance(params, Mapping):
        raise ValueError(f"params must be a dict of coefficients by name (or None), got {params!r}")
    integer("seed", seed, 0)
    return cylinder_lift_batch([params], preset=preset, seeds=[seed], device=device, log=log, progress=progress,
                               checkpoint=checkpoint, checkpoint_interval=checkpoint_interval,
                               wall_limit=wall_limit)[0]
