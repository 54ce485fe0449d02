"""The cylinder-lifting angle-of-repose test of the reference study, from coefficients to a pile angle.

Protocol (per world): a factory fills the steel tube on the steel floor with stems, which settle;
the tube is lifted at the preset's speed until its bottom clears the top of the pile by a stem
diameter; the pile settles; its angle is measured with :func:`warpdem.measure.repose_angle`. Each
phase ends when the mean kinetic energy per stem falls below that of a stem at the preset's rest
speed, or at its time limit, which the result reports. A batch runs several parameter sets as
worlds of one simulation; each world goes through its phases on its own clock.
"""

from __future__ import annotations

import json
import math
import platform
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from .._checks import real
from ..factory import Disc, Factory
from ..measure import repose_angle
from ..progress import Progress
from ..scene import Scene
from ..shapes import hollow_stem
from ..simulation import Simulation
from ..study import PARAMETER_RANGES, middle_parameters, study_scene
from ..walls import Cylinder, Plane
from .presets import PRESETS, Preset

__all__ = ["PileResult", "RunPaused", "cylinder_lift", "cylinder_lift_batch", "resolve_parameters"]

TUBE = 1  # the tube's index among a scene's walls (the floor is 0)


def resolve_parameters(params: dict | None) -> dict[str, float]:
    """The full coefficient set: ``params`` checked against the study's names and ranges, the rest
    at the middle of their ranges."""
    full = middle_parameters()
    for name, value in (params or {}).items():
        if name not in PARAMETER_RANGES:
            raise ValueError(f"unknown parameter {name!r}; known: {', '.join(PARAMETER_RANGES)}")
        lo, hi = PARAMETER_RANGES[name]
        v = real(name, value)
        if not lo <= v <= hi:
            raise ValueError(f"{name} must lie in [{lo:g}, {hi:g}] (the study's range), got {v:g}")
        full[name] = v
    return full


def _preset(preset) -> Preset:
    if isinstance(preset, Preset):
        return preset
    if preset not in PRESETS:
        raise ValueError(f"preset must be one of {', '.join(PRESETS)}, got {preset!r}")
    return PRESETS[preset]


def build_scene(preset: Preset, params: dict[str, float], seed: int) -> Scene:
    """The cylinder-lifting scene of one world: materials, floor, tube at rest, the stem factory."""
    scene = study_scene(params, stiffness_scale=preset.stiffness_scale)
    scene.add_wall(Plane(point=(0, 0, 0), normal=(0, 0, 1)), material="steel")
    scene.add_wall(Cylinder(center=(0, 0, 0), radius=preset.tube_radius, height=preset.tube_height,
                            thickness=preset.tube_thickness), material="steel",
                   velocity=(0.0, 0.0, preset.lift_speed), start_time=math.inf)
    stem = _stem(preset)
    scene.add_factory(Factory(stem, material="stem", region=Disc(center=(0, 0, preset.fill_height),
                                                                 radius=preset.fill_radius, height=preset.fill_slab),
                              rate=preset.fill_rate, count=preset.stems, velocity=(0, 0, -preset.fill_velocity),
                              seed=seed))
    return scene


def _stem(preset: Preset):
    return hollow_stem(preset.stem_outer_diameter, preset.stem_wall_thickness, preset.stem_length,
                       rings=preset.stem_rings)


@dataclass
class PileResult:
    """One cylinder-lifting run. Angles in degrees, lengths in m, times in s."""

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
    wall_time: float
    phases: list
    factory: str
    scaled: str | None
    versions: dict
    excluded_sectors: dict = field(default_factory=dict)
    preset_settings: dict = field(default_factory=dict)
    final_state: object = field(default=None, repr=False, compare=False)  # WorldState of the final pile
    measurement: object = field(default=None, repr=False, compare=False)  # the full ReposeAngle

    @property
    def limits_reached(self) -> list[str]:
        """Phases that ended at their time limit rather than at rest."""
        return [ph["name"] for ph in self.phases if ph["reason"] == "time limit"]

    def to_json(self, **kwargs) -> str:
        d = {k: v for k, v in asdict(self).items() if k not in ("final_state", "measurement")}
        d["sector_angles"] = [None if not math.isfinite(a) else a for a in self.sector_angles]
        return json.dumps(d, **kwargs)


def _versions() -> dict:
    import warp as wp

    from .. import __version__
    return {"warpdem": __version__, "warp": wp.config.version, "numpy": np.__version__,
            "python": platform.python_version()}


class _World:
    """One world's progress through the phases."""

    def __init__(self, index: int):
        self.index = index
        self.phase = "fill"
        self.phase_start = 0.0
        self.phases: list[dict] = []
        self.measurement = None
        self.final_state = None
        self.final_positions = None  # (sphere positions, radii) of a world finished before a resume
        self.end_time = None

    def measure(self, pr: Preset) -> None:
        s = self.final_state
        self.measurement = repose_angle(s.sphere_positions, s.sphere_radii, floor_z=0.0, sectors=pr.measure_sectors,
                                        bin_width=pr.measure_bin_width, min_points=pr.measure_min_points)

    def saved(self) -> dict:
        return {"phase": self.phase, "phase_start": self.phase_start, "phases": self.phases, "end_time": self.end_time}

    def restore(self, saved: dict, arrays: dict) -> None:
        self.phase, self.phase_start = saved["phase"], saved["phase_start"]
        self.phases, self.end_time = saved["phases"], saved["end_time"]
        if f"{self.index}_x" in arrays:
            self.final_positions = (arrays[f"{self.index}_x"], arrays[f"{self.index}_r"])

    def end_phase(self, t: float, reason: str, nxt: str) -> None:
        self.phases.append({"name": self.phase, "start": self.phase_start, "end": t, "reason": reason})
        self.phase, self.phase_start = nxt, t


class RunPaused(Exception):
    """A run stopped at its wall-time limit after saving its checkpoint; run it again to continue."""

    def __init__(self, checkpoint, simulated_time: float):
        self.checkpoint, self.simulated_time = checkpoint, simulated_time
        super().__init__(f"wall-time limit reached at t = {simulated_time:.4f} s simulated; state saved to "
                         f"{checkpoint}: run again with the same arguments to continue")


def cylinder_lift_batch(params_list: list[dict | None], preset="paper", seeds=0, device=None, log=None,
                        progress=True, log_world: int = 0, checkpoint=None, checkpoint_interval: float = 60.0,
                        wall_limit: float | None = None) -> list[PileResult]:
    """Run one cylinder-lifting test per parameter set, all as worlds of one simulation.

    ``seeds`` is an int (world i gets seed + i) or a list, one per world. ``log`` (an .rrd path or
    "spawn") records world ``log_world`` (a resumed run records from where it resumed).
    ``checkpoint``: a path; if it exists the run resumes from it, and the state is saved there every
    ``checkpoint_interval`` s of wall time. With ``wall_limit`` (s) the run saves and raises
    :class:`RunPaused` when that much wall time has passed, so a long run can finish across calls.
    """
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
    sim = Simulation([build_scene(pr, p, s) for p, s in zip(full, seed_list)], device=device,
                     rayleigh_fraction=pr.rayleigh_fraction)
    stem_mass = sim.model.body_mass.numpy()[sim.model.world_body_start[0]]
    rest_energy = 0.5 * stem_mass * pr.rest_speed ** 2
    clearance = pr.stem_outer_diameter
    worlds = [_World(i) for i in range(len(full))]
    limit = pr.fill_time_limit + pr.lift_time_limit + pr.settle_time_limit
    bar = Progress(limit, enabled=progress)
    logger = None
    if log is not None:
        from ..rerun_log import PileLogger
        meta = dict(full[log_world], preset=pr.name, seed=seed_list[log_world], device=str(sim.device.alias))
        logger = PileLogger(log, _stem(pr), pr.tube_radius, pr.tube_height, pr.tube_thickness, meta, pr.frame_rate)
    check_steps = max(1, int(round(pr.check_period / sim.dt)))
    if checkpoint is not None and Path(checkpoint).exists():
        extra, arrays = sim.load_checkpoint(checkpoint)
        for w, saved in zip(worlds, extra["worlds"]):
            w.restore(saved, arrays)
    last_save = time.perf_counter()

    def save():
        extra = {"worlds": [w.saved() for w in worlds]}
        arrays = {f"{w.index}_{k}": v for w in worlds if w.final_state is not None
                  for k, v in (("x", w.final_state.sphere_positions), ("r", w.final_state.sphere_radii))}
        sim.save_checkpoint(checkpoint, extra, arrays)

    try:
        while any(w.phase != "done" for w in worlds):
            now = time.perf_counter()
            if checkpoint is not None and now - last_save >= checkpoint_interval:
                save()
                last_save = now
            if wall_limit is not None and now - wall0 >= wall_limit:
                if checkpoint is None:
                    raise ValueError("wall_limit needs a checkpoint path to save the run to")
                save()
                raise RunPaused(checkpoint, sim.time)
            sim.step(check_steps)
            t = sim.time
            energy = sim.kinetic_energy()
            for w in worlds:
                if w.phase == "done":
                    continue
                state = None
                n = max(1, int(sum(r.placed for r in sim.factory_reports(w.index))))
                at_rest = energy[w.index] / n < rest_energy and t - w.phase_start >= pr.min_phase_time
                if w.phase == "fill":
                    filled = all(r.done for r in sim.factory_reports(w.index))
                    if (filled and at_rest) or t - w.phase_start >= pr.fill_time_limit:
                        w.end_phase(t, "at rest" if filled and at_rest else "time limit", "lift")
                        sim.set_wall_motion(w.index, TUBE, start_time=t)
                elif w.phase == "lift":
                    state = sim.state(w.index)
                    ex = state.existing()
                    top = float(np.max(ex.sphere_positions[:, 2] + ex.sphere_radii)) if len(ex.sphere_radii) else 0.0
                    if state.wall_origins[TUBE][2] > top + clearance or t - w.phase_start >= pr.lift_time_limit:
                        clear = state.wall_origins[TUBE][2] > top + clearance
                        w.end_phase(t, "tube clear" if clear else "time limit", "settle")
                        sim.set_wall_motion(w.index, TUBE, stop_time=t)
                elif w.phase == "settle":
                    if at_rest or t - w.phase_start >= pr.settle_time_limit:
                        w.end_phase(t, "at rest" if at_rest else "time limit", "done")
                        w.final_state = sim.state(w.index).existing()
                        w.measure(pr)
                        w.end_time = t
                        if logger is not None and w.index == log_world:
                            logger.final(t, w.measurement)
                if logger is not None and w.index == log_world:
                    if state is None and logger.wants_frame(t):
                        state = sim.state(w.index)
                    if state is not None and logger.wants_frame(t):
                        logger.frame(t, state, state.wall_origins[TUBE])
                    tube_z = float(sim.state_arrays.wall_origin.numpy()[sim.model.world_wall_start_host[w.index] + TUBE][2])
                    logger.metrics(t, float(energy[w.index]), tube_z)
            lead = min(worlds, key=lambda w: (w.phase == "done", w.phase_start))
            bar.update(min(t, limit), f"{lead.phase} (world {lead.index})" if len(worlds) > 1 else lead.phase)
    finally:
        bar.close()
        if logger is not None:
            logger.close()
    if checkpoint is not None:
        save()
    for w in worlds:
        if w.measurement is None and w.final_positions is not None:  # finished before the resume
            x, r = w.final_positions
            w.final_state = sim.state(w.index).existing()
            w.measurement = repose_angle(x, r, floor_z=0.0, sectors=pr.measure_sectors,
                                         bin_width=pr.measure_bin_width, min_points=pr.measure_min_points)
    wall = time.perf_counter() - wall0
    versions = _versions()
    results = []
    for w, p, s in zip(worlds, full, seed_list):
        m = w.measurement
        results.append(PileResult(
            angle=m.angle, sector_angles=[float(a) for a in m.sector_angles], spread=m.spread,
            pile_height=m.height, pile_radius=m.radius, params=p, preset=pr.name, seed=s,
            device=str(sim.device.alias), simulated_time=w.end_time, wall_time=wall, phases=w.phases,
            factory="; ".join(r.summary() for r in sim.factory_reports(w.index)), scaled=pr.demonstration,
            versions=versions, excluded_sectors={str(k): v for k, v in m.excluded.items()},
            preset_settings=pr.to_dict(), final_state=w.final_state, measurement=m,
        ))
    return results


def cylinder_lift(params: dict | None = None, preset="paper", seed: int = 0, device=None, log=None,
                  progress=True, checkpoint=None, checkpoint_interval: float = 60.0,
                  wall_limit: float | None = None) -> PileResult:
    """One cylinder-lifting test: ``params`` (any of the study's eight coefficients by name; the others
    at the middle of their ranges) to a :class:`PileResult`. ``checkpoint``, ``checkpoint_interval``
    and ``wall_limit`` as in :func:`cylinder_lift_batch`."""
    return cylinder_lift_batch([params], preset=preset, seeds=[seed], device=device, log=log, progress=progress,
                               checkpoint=checkpoint, checkpoint_interval=checkpoint_interval,
                               wall_limit=wall_limit)[0]
