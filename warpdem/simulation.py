"""Simulation: runs a batch of worlds with one set of kernel launches per step.

A step is: walls.update -> spheres.from_bodies -> contact forces over the neighbour list ->
bodies.integrate -> clock. Steps run in segments (a captured graph each): a segment starts with a
grouped hash-grid build and, if some sphere has moved more than a quarter of the skin since the
last one, a neighbour-list rebuild (one grid query per sphere), decided on the device. Nothing is
allocated inside the step loop and nothing returns to the host inside a chunk of segments; the
host looks at the device status once per chunk: it grows the neighbour list and redoes the step
if a row was full, rebuilds the list and redoes the step if a sphere outran the skin, and raises
:class:`~warpdem.SimulationError` naming the world and step otherwise.
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from ._checks import real_in
from .errors import ContactCapacityError, SimulationError
from .kernels_bodies import integrate_bodies, spheres_from_bodies
from .kernels_contact import placement_overlaps, sphere_contacts
from .kernels_neighbors import build_neighbors, finish_build
from .kernels_status import STALE_NEIGHBORS, advance_clock
from .kernels_walls import update_walls
from .model import Model
from .scene import Scene
from .spawner import Spawner
from .state import State, WorldState, kinetic_energies, world_state

__all__ = ["Simulation", "default_device"]

_CAUSES = {
    2: "the state became non-finite (NaN or inf): the time step is likely too large for the stiffness",
    3: "a body exceeded max_speed: the run is exploding (time step too large or bodies created overlapping)",
    4: "an overlap exceeded overlap_limit of a sphere radius: contacts too soft or bodies created overlapping",
}
_MAX_CAPACITY = 1024
_SEGMENT_STEPS = 10  # steps per segment (one grid build, at most one list rebuild, one captured graph)
_BODY_BLOCK = 64  # threads summing one body's sphere forces (on CUDA; one on the CPU)
_MAX_CELLS = {"cpu": 1 << 21, "cuda": 1 << 23}


def default_device() -> str:
    """"cuda" when a CUDA device is present, else "cpu"."""
    return "cuda" if wp.is_cuda_available() else "cpu"


class Simulation:
    """A DEM run of one scene or a batch of scenes (worlds) on one device.

    Args:
        scenes: a :class:`Scene` or a list of them; each is an independent world.
        device: Warp device ("cpu", "cuda", "cuda:0"); default CUDA when present, else CPU.
        dt: time step in s; default ``rayleigh_fraction`` times the smallest Rayleigh step over the
            particle materials of all worlds.
        rayleigh_fraction: fraction of the Rayleigh step, in (0, 1] (EDEM's "20 %" is 0.2).
        contact_capacity: initial neighbour-list slots per sphere (grows when full).
        skin: neighbour-list skin as a multiple of the smallest sphere radius (>= 0): pairs closer
            than this are listed, and the list is rebuilt once a sphere has moved a quarter of it.
            The results do not depend on it (only the speed does).
        cell_size_factor: broadphase cell size as a multiple of the smallest sphere radius (>= 1).
        max_speed: speed (m/s, of a body's centre or its farthest point) above which a run is
            declared exploding.
        overlap_limit: overlap, as a fraction of the smaller radius, above which a run is stopped.
        check_interval: steps between the host's looks at the device status.
        use_graphs: replay captured graphs of steps (CUDA graphs, or Warp's CPU graphs), which
            removes the Python cost of launching each kernel; results are the same as without.
    """

    def __init__(self, scenes, device=None, *, dt=None, rayleigh_fraction=0.2, contact_capacity=12,
                 skin=0.5, cell_size_factor=2.5, max_speed=100.0, overlap_limit=0.5, check_interval=200, use_graphs=True):
        if isinstance(scenes, Scene):
            scenes = [scenes]
        scenes = list(scenes)
        wp.init()
        self.device = wp.get_device(device if device is not None else default_device())
        self.rayleigh_fraction = real_in("rayleigh_fraction", rayleigh_fraction, 0.0, 1.0, low_open=True, high_open=False)
        skin_factor = real_in("skin", skin, 0.0, math.inf, low_open=False, high_open=True)
        self.cell_size_factor = real_in("cell_size_factor", cell_size_factor, 1.0, math.inf, low_open=False, high_open=True)
        self.max_speed = real_in("max_speed", max_speed, 0.0, math.inf, low_open=True, high_open=True)
        self.overlap_limit = real_in("overlap_limit", overlap_limit, 0.0, 1.0, low_open=True, high_open=False)
        self.check_interval = int(real_in("check_interval", check_interval, 1, math.inf, low_open=False, high_open=True))
        capacity = int(real_in("contact_capacity", contact_capacity, 1, _MAX_CAPACITY, low_open=False, high_open=False))
        self.model = Model(scenes, self.device)
        self.rayleigh_time_step = self.model.min_rayleigh_step
        if dt is None:
            self.dt = self.rayleigh_fraction * self.rayleigh_time_step
        else:
            self.dt = real_in("dt", dt, 0.0, math.inf, low_open=True, high_open=True)
        self.state_arrays = State(self.model, capacity)
        self.spawner = Spawner(self.model)
        self.skin = skin_factor * self.model.min_radius
        self._steps = 0
        self.cell_size = self.cell_size_factor * self.model.min_radius
        self.grid = wp.HashGrid(*self._grid_dims(), device=self.device)
        self.grid.reserve(self.model.num_spheres, with_groups=True)
        self.use_graphs = bool(use_graphs)
        self._graphs: dict[int, object] = {}
        self._placement_grid = False
        self._segment = _SEGMENT_STEPS  # halved when a sphere outruns the skin within a segment
        self._clean_chunks = 0
        #: steps redone because a sphere outran the skin within a segment (a diagnostic)
        self.stale_rebuilds = 0

    # -- public ------------------------------------------------------------------------------------------
    @property
    def num_worlds(self) -> int:
        return self.model.num_worlds

    @property
    def step_count(self) -> int:
        """Steps completed since the start."""
        return self._steps

    @property
    def time(self) -> float:
        """Simulated time, s."""
        return self._steps * self.dt

    @property
    def contact_capacity(self) -> int:
        """Neighbour-list slots per sphere."""
        return self.state_arrays.neighbors.capacity

    @property
    def neighbor_builds(self) -> int:
        """Neighbour-list builds so far (a diagnostic of the skin: fewer builds, longer rows)."""
        return int(self.state_arrays.neighbors.builds.numpy()[0])

    def step(self, n: int = 1) -> None:
        """Advance every world by ``n`` steps of ``dt``."""
        n = int(real_in("n", n, 0, math.inf, low_open=False, high_open=True))
        target = self._steps + n
        while self._steps < target:
            chunk = min(self.check_interval, target - self._steps)
            with wp.ScopedDevice(self.device):
                if self.spawner.pending:
                    self._run_factories()
                    event = self.spawner.next_event()
                    if event is not None:
                        chunk = max(1, min(chunk, int(math.ceil((event - self.time) / self.dt - 1e-9))))
                self._run_steps(chunk)
            self._settle(chunk)

    def state(self, world: int = 0) -> WorldState:
        """Numpy copy of world ``world``'s bodies and spheres."""
        if not (0 <= int(world) < self.num_worlds):
            raise ValueError(f"world must lie in [0, {self.num_worlds - 1}], got {world}")
        with wp.ScopedDevice(self.device):
            self._launch_walls()
            self._launch_spheres()
        return world_state(self.model, self.state_arrays, int(world))

    def save_checkpoint(self, path, extra: dict | None = None, extra_arrays: dict | None = None):
        """Save the full state to ``path`` (.npz); :meth:`load_checkpoint` continues from it exactly."""
        from .checkpoint import save_checkpoint
        return save_checkpoint(self, path, extra, extra_arrays)

    def load_checkpoint(self, path):
        """Restore the state saved by :meth:`save_checkpoint` (this simulation must be built from the same
        scenes); returns the ``extra`` dict and arrays saved with it."""
        from .checkpoint import load_checkpoint
        return load_checkpoint(self, path)

    def factory_reports(self, world: int = 0) -> list:
        """A :class:`~warpdem.factory.FactoryReport` per factory of ``world``: placed count and times."""
        return [r.report for r in self.spawner.runs if r.world == world]

    def set_wall_motion(self, world: int, wall: int, start_time: float | None = None,
                        stop_time: float | None = None) -> None:
        """Change when wall ``wall`` (its index in the world's scene) of ``world`` moves, s.

        The wall keeps its velocity; its displacement stays continuous only if the change does not
        rewrite a moving interval that has already passed (the scenario starts a lift now and stops
        it later).
        """
        m, s = self.model, self.state_arrays
        if not (0 <= int(world) < self.num_worlds):
            raise ValueError(f"world must lie in [0, {self.num_worlds - 1}], got {world}")
        first, end = m.world_wall_start_host[world], m.world_wall_start_host[world + 1]
        if not (0 <= int(wall) < end - first):
            raise ValueError(f"wall must lie in [0, {end - first - 1}] for world {world}, got {wall}")
        k = int(first + wall)
        for arr, value, name in ((s.wall_start, start_time, "start_time"), (s.wall_stop, stop_time, "stop_time")):
            if value is not None:
                v = real_in(name, value, 0.0, math.inf, low_open=False, high_open=False)
                host = arr.numpy()
                host[k] = min(v, 1e300)
                arr.assign(host)

    def kinetic_energy(self) -> np.ndarray:
        """Kinetic energy (translation and rotation) of each world, J."""
        return kinetic_energies(self.model, self.state_arrays)

    # -- internals -------------------------------------------------------------------------------------
    def _grid_dims(self):
        """Hash-grid dimensions covering the initial spheres and the walls' extent with real cells,
        at most ``_MAX_CELLS`` cells (beyond that, distant cells share buckets, which stays correct;
        fewer on the CPU, where every build clears all cells serially)."""
        m = self.model
        x = m.initial_sphere_positions[m.initial_active[m.sphere_body_host] == 1]
        boxes = [f.region.bounds() for _, f, _, _ in m.factory_ranges]
        lo = np.min([b[0] for b in boxes] + ([x.min(axis=0)] if len(x) else []), axis=0)
        hi = np.max([b[1] for b in boxes] + ([x.max(axis=0)] if len(x) else []), axis=0)
        if boxes:
            lo, hi = lo - m.max_extent, hi + m.max_extent
        for spec in m.wall_specs:
            g = spec.geometry
            if hasattr(g, "radius"):
                reach = g.radius + g.thickness
                c = np.asarray(g.center)
                lo = np.minimum(lo, c - reach)
                hi = np.maximum(hi, c + reach + np.asarray(g.axis) * g.height)
        dims = np.ceil((hi - lo + 2.0 * m.max_radius) / self.cell_size).astype(np.int64) + 1
        cap = _MAX_CELLS["cuda" if self.device.is_cuda else "cpu"]
        if np.prod(dims) > cap:
            dims = np.maximum(1, np.floor(dims * (cap / np.prod(dims)) ** (1.0 / 3.0))).astype(np.int64)
        return tuple(int(d) for d in dims)

    def _run_factories(self):
        """Create the factory bodies due now, placed against the current spheres and walls."""
        self._launch_walls()
        self._launch_spheres()
        self._placement_grid = False  # built by the round's first pose test; the spheres do not move in a round
        self.spawner.create(self.time, self.state_arrays, self.device, retry=self.check_interval * self.dt,
                            grid_check=self._placement_hits)

    def _placement_hits(self, world: int, spheres: np.ndarray, radii: np.ndarray) -> np.ndarray:
        """Which of the attempted poses (spheres (a, n, 3)) overlap an existing sphere of ``world`` (by the grid
        on the current spheres, built once per creation round, with a margin of 5 % of the smallest radius)."""
        a, n = spheres.shape[:2]
        s = self.state_arrays
        if not self._placement_grid:
            self.grid.build(s.sphere_x32, self.cell_size, groups=s.sphere_group)
            self._placement_grid = True
        d = self.device
        hit = wp.zeros(a, dtype=wp.int32, device=d)
        wp.launch(placement_overlaps, dim=a * n, device=d, inputs=[
            self.grid.id, self.state_arrays.sphere_x, self.model.sphere_radius, float(self.model.max_radius),
            float(0.05 * self.model.min_radius), int(world),
            wp.array(spheres.reshape(-1, 3), dtype=wp.vec3d, device=d),
            wp.array(np.tile(radii, a).astype(np.float32), dtype=wp.float32, device=d),
            wp.array(np.repeat(np.arange(a, dtype=np.int32), n), dtype=wp.int32, device=d)], outputs=[hit])
        return hit.numpy().astype(bool)

    def _launch_walls(self):
        m, s = self.model, self.state_arrays
        if m.num_walls:
            wp.launch(update_walls, dim=m.num_walls,
                      inputs=[s.step, wp.float64(self.dt), m.wall_origin0, m.wall_velocity0, s.wall_start, s.wall_stop],
                      outputs=[s.wall_origin, s.wall_velocity])

    def _launch_spheres(self, rebuilding: bool = True):
        """Sphere poses from the bodies; unless the list is rebuilt right after (``rebuilding``), a sphere
        beyond 0.45 skin stops the step."""
        m, s = self.model, self.state_arrays
        nl = s.neighbors
        late = math.inf if rebuilding else 0.45 * self.skin
        wp.launch(spheres_from_bodies, dim=m.num_spheres, device=self.device,
                  inputs=[s.status, s.body_x, s.body_q, s.body_v, s.body_w, m.sphere_body, m.sphere_local,
                          nl.x_ref, wp.float64(0.25 * self.skin), wp.float64(late), s.step],
                  outputs=[s.sphere_x, s.sphere_x32, s.sphere_v, nl.rebuild])

    def _launch_rebuild(self):
        """Grid on the current spheres, then, if the device asks for it, the other copy of the
        neighbour list from it."""
        m, s = self.model, self.state_arrays
        nl = s.neighbors
        self.grid.build(s.sphere_x32, self.cell_size, groups=s.sphere_group)
        wp.launch(build_neighbors, dim=m.num_spheres, inputs=[
            self.grid.id, s.status, s.step, nl.current, nl.rebuild, float(self.skin), float(m.max_radius),
            s.sphere_x, s.sphere_x32, m.sphere_radius, m.sphere_body, m.sphere_world, m.body_local, s.body_active,
        ], outputs=[nl.order, nl.row_of, nl.count, nl.nbr, nl.spring, nl.x_ref, s.needed])
        wp.launch(finish_build, dim=1, inputs=[s.status, nl.current], outputs=[nl.rebuild, nl.builds])

    def _run_steps(self, n: int) -> None:
        """Launch ``n`` steps in segments of ``self._segment`` steps (a shorter one last), each a
        replayed graph where graphs are on."""
        while n > 0:
            length = min(self._segment, n)
            if self.use_graphs:
                graph = self._graphs.get(length)
                if graph is None:
                    graph = self._graphs[length] = self._capture(length)
                wp.capture_launch(graph)
            else:
                self._launch_segment(length)
            n -= length

    def _capture(self, length: int):
        """Record a segment of ``length`` steps as a graph. Everything a step reads lives in device arrays
        updated in place (the live copy of the neighbour list included), so replays see the current values."""
        with wp.ScopedCapture(device=self.device, force_module_load=True) as capture:
            self._launch_segment(length)
        return capture.graph

    def _launch_segment(self, length: int):
        for k in range(length):
            self._launch_step(first=k == 0)

    def _launch_step(self, first: bool):
        """One step; the first of a segment builds the grid and, if asked for, the neighbour list."""
        m, s = self.model, self.state_arrays
        nl = s.neighbors
        self._launch_walls()
        self._launch_spheres(rebuilding=first)
        if first:
            self._launch_rebuild()
        wp.launch(sphere_contacts, dim=m.num_spheres, inputs=[
            s.status, s.step, float(self.dt), float(self.overlap_limit), int(m.num_materials),
            s.sphere_x, s.sphere_v, m.sphere_radius, m.sphere_body, m.sphere_world, m.sphere_material,
            s.body_x, s.body_w, m.body_mass, m.body_local, s.body_active,
            m.pair_e_star, m.pair_g_star, m.pair_beta, m.pair_mu_s, m.pair_mu_r,
            m.world_wall_start, m.wall_kind, s.wall_origin, m.wall_axis, m.wall_radius, m.wall_height,
            m.wall_thickness, s.wall_velocity, m.wall_material,
            nl.current, nl.order, nl.count, nl.nbr, nl.spring, nl.wall_spring,
        ], outputs=[s.sphere_force, s.sphere_torque, s.sphere_rolling])
        wp.launch_tiled(integrate_bodies, dim=[m.num_bodies], block_dim=_BODY_BLOCK, inputs=[
            s.status, s.step, wp.float64(self.dt), wp.float64(self.max_speed), m.body_sphere_start, m.body_world,
            m.body_local, s.body_active, m.body_mass, m.body_inertia, m.body_extent, m.world_gravity,
            s.sphere_force, s.sphere_torque, s.sphere_rolling,
        ], outputs=[s.body_x, s.body_q, s.body_v, s.body_w])
        wp.launch(advance_clock, dim=1, inputs=[s.status, s.step])

    def _settle(self, launched: int) -> None:
        """Read the device status after ``launched`` steps: account for them, or recover / raise."""
        s = self.state_arrays
        self._steps = int(s.step.numpy()[0])
        status = s.status.numpy()
        if status[0] == 0:
            self._clean_chunks += 1
            if self._clean_chunks >= 20 and self._segment < _SEGMENT_STEPS:
                self._segment = min(_SEGMENT_STEPS, 2 * self._segment)
                self._clean_chunks = 0
            return
        code, world, step, body = (int(v) for v in status)
        self._clean_chunks = 0
        if code == STALE_NEIGHBORS:  # a sphere outran the skin within a segment: rebuild now, redo the step
            self._segment = max(1, self._segment // 2)
            self.stale_rebuilds += 1
            s.status.zero_()
            with wp.ScopedDevice(self.device):
                self._launch_rebuild()
            return
        if code == 1:  # a neighbour-list row was full: the live copy is intact, the step is redone
            needed = int(s.needed.numpy()[0])
            capacity = max(2 * self.contact_capacity, needed + 4)
            if capacity > _MAX_CAPACITY:
                raise ContactCapacityError(
                    f"world {world}, step {step}: a sphere has {needed} neighbours, more than the largest "
                    f"neighbour list ({_MAX_CAPACITY} per sphere); bodies are likely packed into each other")
            s.grow(capacity)
            self._graphs.clear()  # the list arrays are new
            s.status.zero_()
            s.needed.zero_()
            return
        raise SimulationError(world, step, body, _CAUSES.get(code, f"unknown failure code {code}"))
