"""The cylinder-lifting angle-of-repose test of the reference study, from coefficients to a pile angle.

Protocol (per world): a factory fills the steel tube on the steel floor with stems, which settle;
the tube is lifted at the preset's speed until its bottom clears the top of the pile by a stem
diameter; the pile settles; its angle is measured with :func:`warpdem.measure.repose_angle`. Each
phase ends when the mean kinetic energy per stem falls below that of a stem at the preset's rest
speed, or at its time limit, which the result reports. A batch runs several parameter sets as
worlds of one simulation; each world goes through its phases on its own clock.
"""

from __future__ import annotations

import math
import platform
import time
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from .._checks import boolean, integer, output_path, time_or_never, warp_device
from ..checkpoint import load_checkpoint, read_checkpoint
from ..errors import CheckpointError
from ..factory import Disc, Factory
from ..identity import describe, first_difference, source_digest
from ..kernels_bodies import checked_body_block
from ..progress import Progress
from ..scene import Scene
from ..shapes import hollow_stem
from ..simulation import Simulation
from ..study import STUDY_SPACE, study_scene
from ..walls import Cylinder, Plane, Plate
from .outcomes import DRIFT_WINDOW, PileResult, WorldOutcomes, pile_of
from .phases import MEASURE, START_LIFT, STOP_LIFT, Observation, WorldPhases
from .presets import CATCH_DEPTH, PLATE_THICKNESS, Preset, resolve_preset

__all__ = ["DRIFT_WINDOW", "NEUTRAL_OPTIONS", "PileResult", "RunPaused", "cylinder_lift", "cylinder_lift_batch", "resolve_parameters", "stem_template"]

TUBE = 1  # the tube's index among a scene's walls (the floor is 0)


def resolve_parameters(params: dict | None) -> dict[str, float]:
    """The full coefficient set: ``params`` checked against the study's names and ranges, the rest
    at the middle of their ranges (:meth:`~warpdem.study.ParameterSpace.resolve` of the study's space)."""
    return STUDY_SPACE.resolve(params)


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


def _versions() -> dict:
    import warp as wp

    from .. import __version__
    return {"warpdem": __version__, "sources": source_digest(), "warp": wp.config.version, "numpy": np.__version__,
            "python": platform.python_version()}


class RunPaused(Exception):
    """A run stopped at its wall-time limit after saving its checkpoint; run it again to continue."""

    def __init__(self, checkpoint, simulated_time: float):
        self.checkpoint, self.simulated_time = checkpoint, simulated_time
        super().__init__(f"wall-time limit reached at t = {simulated_time:.4f} s simulated; state saved to "
                         f"{checkpoint}: run again with the same arguments to continue")


class _Checkpoints:
    """A batch's checkpoint file: resumes from it, saves every ``interval`` s of wall time, and at
    ``wall_limit`` s saves and raises :class:`RunPaused`. It holds the simulation, the worlds' phases and
    their outcomes (:class:`~.outcomes.WorldOutcomes`: the finished worlds keep their final piles in the
    file, so a resumed run measures them as they were)."""

    def __init__(self, sim: Simulation, worlds: list[WorldPhases], outcomes: WorldOutcomes, run: dict, path,
                 interval: float, wall_limit: float | None, wall0: float):
        self.sim, self.worlds, self.outcomes, self.run, self.path = sim, worlds, outcomes, run, path
        self.interval, self.wall_limit, self.wall0 = interval, wall_limit, wall0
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
        before = extra.get("wall_time", 0.0)  # absent from checkpoints written before it was kept
        if not isinstance(before, (int, float)) or not (math.isfinite(before) and before >= 0):
            raise CheckpointError(f"checkpoint {self.path}: its wall time is damaged")
        self.wall_before = float(before)
        saved_worlds = extra.get("worlds")
        if not isinstance(saved_worlds, list) or len(saved_worlds) != len(self.worlds):
            raise CheckpointError(f"checkpoint {self.path}: its world records do not match the {len(self.worlds)} worlds")
        for w, saved in zip(self.worlds, saved_worlds):
            try:
                w.load_state_dict(saved)
            except (AttributeError, KeyError, TypeError, ValueError) as e:
                raise CheckpointError(f"checkpoint {self.path}: world {w.index}'s phase record is damaged ({e})") from None
        self.outcomes.load_state_dict(extra, arrays, self.worlds, self.path)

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
        records, arrays = self.outcomes.state_dict()
        extra = {"run": self.run, "worlds": [w.state_dict() for w in self.worlds], "wall_time": self.wall_time(),
                 **records}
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
    return np.where(np.isfinite(tops), tops, 0.0), sim.wall_origin_per_world(TUBE)[:, 2]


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


#: the :class:`~warpdem.Simulation` options a cylinder-lifting run accepts (``simulation_options``): by
#: design they change its speed, never its results, so a world's pile must not depend on them. ``body_block``
#: is among them from 64 threads up (:data:`~warpdem.kernels_bodies.SUM_LANES`: the sum of a body's forces
#: runs in 64 lanes whatever the block); a block of 32 is refused here, as it sums in another order. Not
#: among them: ``check_interval`` (a factory that fell behind tries again after it)
NEUTRAL_OPTIONS = ("segment_steps", "skin", "use_graphs", "contact_capacity", "cell_size_factor", "body_block",
                   "contact_block", "kernel_registers")


def _check_arguments(params_list, preset, seeds, device, log, progress, log_world, checkpoint_interval, wall_limit,
                     checkpoint, observer=None, simulation_options=None) -> None:
    """ValueError naming the argument of :func:`cylinder_lift_batch` that is wrong, before anything is built."""
    if isinstance(params_list, (str, bytes, dict)) or not isinstance(params_list, (list, tuple)):
        raise ValueError(f"params_list must be a list of parameter dicts (or None), got {params_list!r}")
    for i, p in enumerate(params_list):
        if p is not None and not isinstance(p, Mapping):
            raise ValueError(f"params_list[{i}] must be a dict of coefficients by name (or None), got {p!r}")
        for name in p or {}:
            if not isinstance(name, str):
                raise ValueError(f"params_list[{i}]: a coefficient name must be a string, got {name!r}")
    resolve_preset(preset)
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
    if observer is not None and not callable(observer):
        raise ValueError(f"observer must be None or a callable observer(sim, phases), got {observer!r}")
    if simulation_options is not None:
        if not isinstance(simulation_options, Mapping):
            raise ValueError(f"simulation_options must be a dict of Simulation options, got {simulation_options!r}")
        for name in simulation_options:
            if name not in NEUTRAL_OPTIONS:
                raise ValueError(f"simulation_options: {name!r} is not one of the options that leave the results "
                                 f"as they are ({', '.join(NEUTRAL_OPTIONS)})")
        if "body_block" in simulation_options:
            checked_body_block(simulation_options["body_block"], "simulation_options: body_block", neutral=True)


def cylinder_lift_batch(params_list: list[dict | None], preset="paper", seeds=0, device=None, log=None,
                        progress=True, log_world: int = 0, checkpoint=None, checkpoint_interval: float = 60.0,
                        wall_limit: float | None = None, observer=None,
                        simulation_options: Mapping | None = None) -> list[PileResult]:
    """Run one cylinder-lifting test per parameter set, all as worlds of one simulation.

    ``seeds`` is an int (world i gets seed + i) or a list, one per world. ``log`` (an .rrd path or
    "spawn") records world ``log_world`` (a resumed run records from where it resumed).
    ``checkpoint``: a path; if it exists the run resumes from it, and the state is saved there every
    ``checkpoint_interval`` s of wall time. With ``wall_limit`` (s) the run saves and raises
    :class:`RunPaused` when that much wall time has passed, so a long run can finish across calls.
    Seeds are integers >= 0; ``checkpoint_interval`` and ``wall_limit`` are > 0 s (``math.inf``: never).
    ``observer(sim, phases)``, if given, is called after every check (every ``preset.check_period`` of
    simulated time) with the simulation and each world's phase; it must not change the simulation.
    ``simulation_options``: :class:`~warpdem.Simulation` options among :data:`NEUTRAL_OPTIONS` (the
    segment length, the skin, ...), which by design change the speed and not the piles (what
    ``scripts/batch_identity.py`` checks); they are part of the run a checkpoint belongs to.
    """
    _check_arguments(params_list, preset, seeds, device, log, progress, log_world, checkpoint_interval, wall_limit,
                     checkpoint, observer, simulation_options)
    options = dict(simulation_options or {})
    pr = resolve_preset(preset)
    full = [resolve_parameters(p) for p in params_list]
    if not full:
        raise ValueError("params_list must hold at least one parameter set")
    seed_list = _seed_list(seeds, len(full))
    wall0 = time.perf_counter()
    # one step for the preset, whatever the coefficients: a world's run does not depend on its batch
    stem = stem_template(pr)  # once: its mass properties are the costly part of a scene
    sim = Simulation([build_scene(pr, p, s, stem) for p, s in zip(full, seed_list)], device=device,
                     dt=pr.time_step(stem), **options)
    device_name = str(sim.device.alias)
    rest_energy = 0.5 * float(sim.state(0).masses[0]) * pr.rest_speed ** 2  # a stem at the rest speed, J
    worlds = [WorldPhases(i, pr, rest_energy, clearance=pr.stem_outer_diameter) for i in range(len(full))]
    outcomes = WorldOutcomes(pr)
    limit = pr.time_limit
    bar = Progress(limit, enabled=progress)
    recorder = None if log is None else _Recorder(log, log_world, pr, full[log_world], seed_list[log_world],
                                                  device_name)
    check_steps = max(1, int(round(pr.check_period / sim.dt)))
    described = {"preset": pr.to_dict(), "params": full, "seeds": seed_list}
    if options:  # only where given, so the checkpoints of runs without them stay valid
        described["simulation_options"] = options
    run = describe(described)
    checkpoints = _Checkpoints(sim, worlds, outcomes, run, checkpoint, checkpoint_interval, wall_limit, wall0)
    checkpoints.resume()
    try:
        while not all(w.done for w in worlds):
            checkpoints.tick()
            sim.step(check_steps)
            _on_check(sim, worlds, outcomes, recorder)
            if observer is not None:
                observer(sim, [w.phase for w in worlds])
            lead = min(worlds, key=lambda w: (w.done, w.phase_start))
            bar.update(min(sim.time, limit), f"{lead.phase} (world {lead.index})" if len(worlds) > 1 else lead.phase)
    finally:
        bar.close()
        if recorder is not None:
            recorder.close()
    checkpoints.save()
    wall, versions = checkpoints.wall_time(), _versions()
    return [outcomes.result(w, p, s, "; ".join(r.summary() for r in sim.factory_reports(w.index)), device_name,
                            wall, versions) for w, p, s in zip(worlds, full, seed_list)]


def _seed_list(seeds, worlds: int) -> list[int]:
    """One seed a world: ``seeds`` as a list (one entry a world), or an int (world i gets seeds + i)."""
    if isinstance(seeds, (list, tuple, np.ndarray)):
        seed_list = [int(s) for s in seeds]
        if len(seed_list) != worlds:
            raise ValueError(f"seeds must have one entry per parameter set ({worlds}), got {len(seed_list)}")
        return seed_list
    return [int(seeds) + i for i in range(worlds)]


def _on_check(sim: Simulation, worlds: list[WorldPhases], outcomes: WorldOutcomes, recorder) -> None:
    """One check of the batch: every running world's phases see what they need (:func:`_observe`) and
    decide; the loop does what they say (moves the tube, measures the pile and retires the measured world:
    :meth:`~warpdem.Simulation.retire_world`) and keeps the settling piles' snapshots for the drift. Whole states come to the host, in one copy, only for those snapshots, the
    worlds that start their lift or are measured, and the recorder's frames; the lift needs one number
    a world (its pile top), reduced on the device."""
    t, energy = sim.time, sim.kinetic_energy()
    recording = recorder is not None and not worlds[recorder.world].done
    drift = outcomes.drift
    snapshots = [w.index for w in worlds if drift.wants(w, t)]
    lift = _lift_view(sim) if any(w.lifting for w in worlds) else None
    actions = {w.index: w.advance(_observe(sim, w, t, energy, lift if w.lifting else None))
               for w in worlds if not w.done}
    wanted = sorted(set(snapshots) | {i for i, a in actions.items() if a in (START_LIFT, MEASURE)})
    states = dict(zip(wanted, sim.states(wanted))) if wanted else {}
    for i in snapshots:
        drift.keep(worlds[i], t, pile_of(states[i], outcomes.pr)[0])
    for i, action in actions.items():
        if action == START_LIFT:
            sim.set_wall_motion(i, TUBE, start_time=t)
            outcomes.lift_started(i, states[i])
        elif action == STOP_LIFT:
            sim.set_wall_motion(i, TUBE, stop_time=t)
        elif action == MEASURE:
            placed = sum(r.placed for r in sim.factory_reports(i))
            m = outcomes.measured(worlds[i], t, states[i], float(energy[i]), placed)
            if recorder is not None and i == recorder.world:
                recorder.final(t, m)
            sim.retire_world(i)  # its pile is kept: the batch steps on at the cost of the worlds still running
    if recording:
        recorder.check(sim, t, energy, states.get(recorder.world))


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
