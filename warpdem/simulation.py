"""Simulation: runs a batch of worlds with one set of kernel launches per step.

A step is: contact forces over the neighbour list -> the bodies' integration, which also places the
next step's walls and spheres at the new poses (one kernel). Steps run in segments (a captured graph
each): a segment starts by placing the walls and spheres from the bodies, a grouped hash-grid build
and, if some sphere has moved more than a quarter of the skin since the last one, a neighbour-list
rebuild (one grid query per sphere), decided on the device; it ends by advancing the clock by its
steps. Nothing is
allocated inside the step loop and nothing returns to the host inside a chunk of segments; the
host looks at the device status once per chunk: it grows the neighbour list and redoes the step
if a row was full, rebuilds the list and redoes the step if a sphere outran the skin, and raises
:class:`~warpdem.SimulationError` naming the world and step otherwise.
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from ._checks import boolean, integer, real_in, sequence, time_or_never, warp_device
from .energy import EnergyBudget
from .errors import ContactCapacityError, SimulationError
from .kernels_bodies import ALL_WALLS, BODY_BLOCK, WIDE_REGISTERS, checked_block_registers, checked_body_block, checked_kernel_registers, launch_integrate_bodies, launch_retire_bodies, launch_sphere_tops, launch_spheres_from_bodies
from .kernels_contact import CONTACT_BLOCK, checked_contact_block, launch_sphere_contacts
from .kernels_neighbors import launch_rebuild
from .kernels_status import (CONTACT_OVERFLOW, DEEP_OVERLAP, NON_FINITE, OK, RUNAWAY_SPEED, STALE_NEIGHBORS,
                             launch_advance_clock)
from .kernels_walls import device_time
from .model import Model
from .overlaps import initial_contacts
from .scene import Scene
from .spawner import Spawner
from .state import MAX_CAPACITY, MAX_STEPS, State, WorldState, kinetic_energies, world_states

__all__ = ["MAX_RAYLEIGH_FRACTION", "Simulation", "default_device"]

_CAUSES = {
    NON_FINITE: "the state became non-finite (NaN or inf): the time step is likely too large for the stiffness",
    RUNAWAY_SPEED: "a body exceeded max_speed: the run is exploding (time step too large or bodies created overlapping)",
    DEEP_OVERLAP: "an overlap exceeded overlap_limit of a sphere radius: contacts too soft or bodies created overlapping",
}
#: the default time step, as a fraction of the batch's smallest Rayleigh step (EDEM's usual 20 %)
RAYLEIGH_FRACTION = 0.2
#: the largest time step, as a fraction of a world's Rayleigh step, accepted without allow_large_dt
MAX_RAYLEIGH_FRACTION = 0.4
#: default neighbour-list skin, in smallest sphere radii. 0.25, not 0.5: a settled stem bed lists 0.40
#: neighbours a sphere at 0.5, of which 2.8 % touch, and on an H200 0.25 ran one paper world 11 % and 16
#: worlds 7 % faster although the list is rebuilt twice as often (docs/performance.md, 2026-12-19)
SKIN = 0.25
#: the neighbour list is rebuilt at the next segment once a sphere has moved this fraction of the skin from
#: where the list was built (a pair it does not list cannot touch before one of them has moved half the skin)
REBUILD_AT = 0.25
#: within a segment, a sphere that has moved this fraction of the skin stops the step, as the list may soon
#: miss a contact (0.05 skin is left for rounding): the host rebuilds it and redoes the step
STALE_AT = 0.45
#: default steps a segment (one grid build, at most one list rebuild, one captured graph). 40, not 10:
#: a settled bed rebuilds its list about every 140 steps, yet every segment builds the grid; one paper
#: world on an H100 took 65 us a step at 40 against 74 at 10, 5.3-5.5 ms against 5.8-5.9 on the CPU
#: (docs/performance.md, 2026-12-15); the results are the same bits
SEGMENT_STEPS = 40
#: the longest segment a Simulation takes
MAX_SEGMENT_STEPS = 1000
_MAX_CELLS = {"cpu": 1 << 21, "cuda": 1 << 23}
_MAX_FACTOR = 1000.0  # largest skin and cell_size_factor, in smallest sphere radii


def default_device() -> str:
    """"cuda" when a CUDA device is present, else "cpu"."""
    return "cuda" if wp.is_cuda_available() else "cpu"


class Simulation:
    """A DEM run of one scene or a batch of scenes (worlds) on one device.

    Args:
        scenes: a :class:`Scene` or a list of them; each is an independent world.
        device: Warp device ("cpu", "cuda", "cuda:0"); default CUDA when present, else CPU.
        dt: time step in s; default ``rayleigh_fraction`` times the smallest Rayleigh step over the
            particle materials of all worlds. A ``dt`` above :data:`MAX_RAYLEIGH_FRACTION` (40 %) of any
            world's Rayleigh step is refused unless ``allow_large_dt=True`` (beyond it a Hertz impact
            gains energy: a ball dropped at 1 m/s with e = 0.5 rebounds at 1.5 m/s at 100 %).
        rayleigh_fraction: fraction of the Rayleigh step, in (0, 0.4] (EDEM's "20 %" is 0.2).
        allow_large_dt: accept a ``dt`` above 40 % of a world's Rayleigh step (knowingly).
        max_initial_overlap: the deepest overlap, as a fraction of the smaller radius, that particles
            placed by the scene (not by factories) may start with, in [0, 0.5]; deeper raises ValueError
            naming the world and the bodies (such overlaps throw bodies apart at tens of m/s).
        energy_tolerance: a world whose kinetic and potential energy exceeds the energy put into it
            (:mod:`warpdem.energy`) by more than this fraction of it is stopped with
            :class:`~warpdem.SimulationError` (checked every ``check_interval`` steps); None turns the
            check off.
        contact_capacity: initial neighbour-list slots per sphere (grows when full).
        skin: neighbour-list skin as a multiple of the smallest sphere radius, in [0, 1000]: pairs closer
            than this are listed, and the list is rebuilt once a sphere has moved a quarter of it.
            The results do not depend on it (only the speed does). Default :data:`SKIN` (0.25).
        cell_size_factor: broadphase cell size as a multiple of the smallest sphere radius, in [1, 1000].
        max_speed: speed (m/s, of a body's centre or its farthest point) above which a run is
            declared exploding.
        overlap_limit: overlap, as a fraction of the smaller radius, above which a run is stopped.
        check_interval: steps between the host's looks at the device status.
        segment_steps: steps of a segment, in [1, 1000]: each segment starts with a grid build (and a list
            rebuild when one is due), so longer segments build the grid less often, but a sphere that
            outruns the skin within one makes the host redo that step (the segment is then halved for a
            while). The results do not depend on it (only the speed does).
        use_graphs: replay captured graphs of steps (CUDA graphs, or Warp's CPU graphs), which
            removes the Python cost of launching each kernel; results are the same as without.
        grid_on_demand: in a captured segment, build the grid only when a list rebuild is due (a
            conditional node on the list's rebuild flag, ``wp.capture_if``; CUDA 12.4+ on a GPU) instead of
            at every segment's start. The grid is read only by the rebuild, so the results are the same
            bits. None (the default): on for the CPU, where it is measured (docs/performance.md), off on
            CUDA, where such a graph fails to instantiate (Warp 1.20.1; True is refused there with graphs).
        body_block: threads of the block that integrates one body on CUDA, a multiple of 32 in [32, 1024]
            and above 64 a multiple of 64, at most 512 at kernel_registers=128 (a CUDA block's 65,536 registers;
            the CPU uses one thread a body, whatever this says, but checks the limit all the same). More threads
            hold more of a body's loads in flight, which matters when few bodies fill the GPU (one world).
            The sum of a body's forces runs in 64 lanes whatever the block (:data:`kernels_bodies.SUM_LANES`),
            so every size from 64 up gives the same bits; 32 sums in 32 lanes, its own order. Default 64
            (:data:`kernels_bodies.BODY_BLOCK`).
        contact_block: threads of a block of the contact kernel on CUDA, a multiple of 32 in [32, 1024], at
            most 512 at kernel_registers=128 (as body_block). Each
            thread sums its own sphere's contacts, so it sets the speed, never the bits: the active spheres are
            the kernel's first threads, and a smaller block spreads few of them (one world's) over more of the
            GPU's multiprocessors. Default 256 (:data:`kernels_contact.CONTACT_BLOCK`).
        kernel_registers: registers a thread of the two heavy kernels (contacts, body integration) may use on
            CUDA: 128 (the default, :data:`kernels_bodies.WIDE_REGISTERS`: nothing spilled to local memory; on an
            H100 the faster at every batch of 1-64 paper worlds) or 64 (:data:`kernels_bodies.CUDA_REGISTERS`:
            twice the threads a multiprocessor). The same source is compiled either way, so it sets the speed, never
            the bits. The CPU ignores it.
    """

    def __init__(self, scenes, device=None, *, dt=None, rayleigh_fraction=RAYLEIGH_FRACTION, contact_capacity=6,
                 skin=SKIN, cell_size_factor=2.5, max_speed=100.0, overlap_limit=0.5, check_interval=200, use_graphs=True,
                 allow_large_dt=False, max_initial_overlap=0.1, energy_tolerance=0.05, segment_steps=SEGMENT_STEPS,
                 grid_on_demand=None, body_block=BODY_BLOCK, contact_block=CONTACT_BLOCK,
                 kernel_registers=WIDE_REGISTERS):
        if isinstance(scenes, Scene):
            scenes = [scenes]
        scenes = sequence("scenes", scenes, "a warpdem.Scene or a list of them")
        wp.init()
        self.device = warp_device("device", device if device is not None else default_device())
        self.grid_on_demand = (not self.device.is_cuda) if grid_on_demand is None else \
            boolean("grid_on_demand", grid_on_demand)
        if self.grid_on_demand and self.device.is_cuda and use_graphs is True:
            raise ValueError("grid_on_demand must be False on CUDA with graphs (use_graphs=True): a conditional graph "
                             "node holding the hash-grid build fails to instantiate there (wp_cuda_graph_create_exec: "
                             "invalid argument, Warp 1.20.1; docs/performance.md)")
        self.rayleigh_fraction = real_in("rayleigh_fraction", rayleigh_fraction, 0.0, MAX_RAYLEIGH_FRACTION,
                                         low_open=True, high_open=False)
        max_initial_overlap = real_in("max_initial_overlap", max_initial_overlap, 0.0, 0.5, low_open=False,
                                      high_open=False)
        if energy_tolerance is not None:
            energy_tolerance = real_in("energy_tolerance", energy_tolerance, 0.0, math.inf, low_open=True,
                                       high_open=True)
        skin_factor = real_in("skin", skin, 0.0, _MAX_FACTOR, low_open=False, high_open=False)
        self.cell_size_factor = real_in("cell_size_factor", cell_size_factor, 1.0, _MAX_FACTOR, low_open=False,
                                        high_open=False)
        self.max_speed = real_in("max_speed", max_speed, 0.0, math.inf, low_open=True, high_open=True)
        self.overlap_limit = real_in("overlap_limit", overlap_limit, 0.0, 1.0, low_open=True, high_open=False)
        self.check_interval = integer("check_interval", check_interval, 1, MAX_STEPS)
        self.segment_steps = integer("segment_steps", segment_steps, 1, MAX_SEGMENT_STEPS)
        self.body_block = checked_body_block(body_block)
        self.contact_block = checked_contact_block(contact_block)
        self.kernel_registers = checked_kernel_registers(kernel_registers)
        for name in ("body_block", "contact_block"):
            checked_block_registers(getattr(self, name), self.kernel_registers, name)
        capacity = integer("contact_capacity", contact_capacity, 1, MAX_CAPACITY)
        boolean("use_graphs", use_graphs)
        boolean("allow_large_dt", allow_large_dt)
        self.model = Model(scenes, self.device)
        self.rayleigh_time_step = self.model.min_rayleigh_step
        if dt is None:
            self.dt = self.rayleigh_fraction * self.rayleigh_time_step
        else:
            self.dt = real_in("dt", dt, 0.0, math.inf, low_open=True, high_open=True)
            fractions = self.dt / self.model.world_rayleigh_steps
            w = int(np.argmax(fractions))
            if fractions[w] > MAX_RAYLEIGH_FRACTION and not allow_large_dt:
                raise ValueError(
                    f"dt = {self.dt:.4g} s is {fractions[w]:.0%} of world {w}'s Rayleigh step "
                    f"({self.model.world_rayleigh_steps[w]:.4g} s); it must be at most {MAX_RAYLEIGH_FRACTION:.0%} "
                    f"(larger steps gain energy at impacts); pass allow_large_dt=True to run it anyway")
        contacts = initial_contacts(self.model)
        for w, c in enumerate(contacts):
            if c.depth > max_initial_overlap:
                raise ValueError(f"world {w}: {c.where} start overlapping by {c.depth:.3g} of the smaller sphere "
                                 f"radius, more than max_initial_overlap = {max_initial_overlap:g}: place them "
                                 f"apart (the stored elastic energy would throw them out)")
        self.energy = EnergyBudget(self.model, [c.elastic_energy for c in contacts], energy_tolerance)
        self.state_arrays = State(self.model, capacity)
        self.spawner = Spawner(self.model)
        self.skin = skin_factor * self.model.min_radius
        # the body-level wall test's margin: the walls' motion in a step (twice) and room for rounding
        wall_speed = float(np.max(np.linalg.norm(self.model.wall_velocity0.numpy(), axis=1))) \
            if self.model.num_walls else 0.0
        self.wall_margin = 0.1 * self.model.min_radius + 2.0 * wall_speed * self.dt
        self._steps = 0
        self.cell_size = self.cell_size_factor * self.model.min_radius
        self.grid = wp.HashGrid(*self._grid_dims(), device=self.device)
        self.grid.reserve(self.model.num_spheres, with_groups=True)
        self.use_graphs = bool(use_graphs)
        self._graphs: dict[int, object] = {}
        self._segment = self.segment_steps  # halved when a sphere outruns the skin within a segment
        self._clean_chunks = 0
        #: steps redone because a sphere outran the skin within a segment (a diagnostic)
        self.stale_rebuilds = 0
        self._tops = wp.zeros(self.num_worlds, dtype=wp.float64, device=self.device)  # sphere_tops' result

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

    @property
    def active_spheres(self) -> int:
        """Spheres the contact kernel computes until the next list build (those with a listed neighbour or
        near a wall at the last build; all of them before the first): a diagnostic of the list's reach."""
        nl = self.state_arrays.neighbors
        return int(nl.active_count.numpy()[int(nl.current.numpy()[0])])

    def step(self, n: int = 1) -> None:
        """Advance every world by ``n`` steps of ``dt`` (an integer >= 0: 2.5 is refused, not truncated;
        at most 2^31 - 1 steps in all)."""
        n = integer("n", n, 0, MAX_STEPS - self._steps)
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

    def retire_world(self, world: int) -> None:
        """Take world ``world``'s bodies out of the run, so that a batch whose other worlds run on no longer
        pays for it: from the next step no kernel integrates its bodies or computes their contacts, and the
        neighbour list leaves their spheres out from its next build (asked for here). The other worlds' results
        do not change: a world's results never depend on its batch or on when the list is built. The bodies
        stay where they were, at rest, but no longer exist: :meth:`state` of the world holds none of them (copy
        it first), its kinetic energy is 0 and the energy check counts none. A retired world stays retired (a
        checkpoint keeps it so). ValueError for a world index outside [0, num_worlds - 1], or while one of the
        world's factories has bodies left to place (retire it when they are placed)."""
        world = self._world(world)
        left = sum(r.report.count - r.report.placed for r in self.spawner.runs if r.world == world)
        if left:
            raise ValueError(f"world {world}: its factories have {left} bodies left to place; retire it once they "
                             f"are placed")
        m = self.model
        first, end = int(m.world_body_start[world]), int(m.world_body_start[world + 1])
        with wp.ScopedDevice(self.device):
            launch_retire_bodies(m, self.state_arrays, first, end - first)
        self.spawner.retire(world, first, end)

    def state(self, world: int = 0) -> WorldState:
        """Numpy copy of world ``world``'s bodies and spheres."""
        return self.states([self._world(world)])[0]

    def _world(self, world, name: str = "world") -> int:
        """``world`` as a world index (an integer in [0, num_worlds - 1]) or ValueError naming ``name``."""
        return integer(name, world, 0, self.num_worlds - 1)

    def states(self, worlds=None) -> list[WorldState]:
        """Numpy copies of worlds ``worlds`` (default all), from one copy of the batch to the host."""
        if worlds is None:
            worlds = range(self.num_worlds)
        else:
            items = sequence("worlds", worlds, "None or a sequence of world indices")
            worlds = [self._world(w, "worlds") for w in items]
        self._update_spheres()
        return world_states(self.model, self.state_arrays, worlds)

    def wall_origins(self, world: int = 0) -> np.ndarray:
        """Each wall of ``world``'s reference point now (m), (walls, 3), without copying the bodies."""
        world = self._world(world)
        m = self.model
        return self.batch_wall_origins()[m.world_wall_start_host[world]:m.world_wall_start_host[world + 1]]

    def wall_origin_per_world(self, wall: int) -> np.ndarray:
        """Wall ``wall``'s reference point now (m) in every world, (worlds, 3), from one copy (each world must
        have that wall)."""
        starts, ends = self.model.world_wall_start_host[:-1], self.model.world_wall_start_host[1:]
        if int(np.min(ends - starts)) == 0:
            raise ValueError(f"wall: world {int(np.argmin(ends - starts))} has no walls")
        wall = integer("wall", wall, 0, int(np.min(ends - starts)) - 1)
        return self.batch_wall_origins()[starts + wall]

    def batch_wall_origins(self) -> np.ndarray:
        """Every wall's reference point now (m), (all walls, 3), world by world in one copy
        (``model.world_wall_start_host`` says where each world's start). The walls are first brought to
        now (a segment's last step leaves them at its own pose, as it places no next step)."""
        with wp.ScopedDevice(self.device):  # the walls only: one thread a wall, not a launch over every sphere
            launch_spheres_from_bodies(self.model, self.state_arrays, self.dt, REBUILD_AT * self.skin, math.inf,
                                       walls_only=True)
        return self.state_arrays.wall_origin.numpy().copy()

    def state_dict(self) -> dict:
        """Everything a continuation of this run depends on, as host data: ``state`` (the changing device
        arrays and the contact history, :meth:`State.state_dict`), ``spawner`` (the factories' progress),
        ``steps`` and ``dt`` (s). :meth:`load_state_dict` on a simulation of the same scenes continues
        from it bit for bit on the same device."""
        return {"state": self.state_arrays.state_dict(), "spawner": self.spawner.state_dict(),
                "energy": self.energy.state_dict(), "steps": self._steps,
                "dt": self.dt}

    def load_state_dict(self, d: dict) -> None:
        """Restore what :meth:`state_dict` returned; ValueError if it was made with another time step."""
        if d["dt"] != self.dt:
            raise ValueError(f"the saved run has dt {d['dt']!r} s, this simulation has {self.dt!r} s")
        self.state_arrays.load_state_dict(d["state"])
        self._graphs.clear()  # the list arrays may be new
        self._steps = int(d["steps"])
        self.spawner.load_state_dict(d["spawner"])
        self.energy.load_state_dict(d["energy"])
        wp.synchronize_device(self.device)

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
        world = self._world(world)
        return [r.report for r in self.spawner.runs if r.world == world]

    def set_wall_motion(self, world: int, wall: int, start_time: float | None = None,
                        stop_time: float | None = None) -> None:
        """Change when wall ``wall`` (its index in the world's scene) of ``world`` moves, s.

        The wall keeps its velocity; its displacement stays continuous only if the change does not
        rewrite a moving interval that has already passed (the scenario starts a lift now and stops
        it later). ``world`` and ``wall`` are integers; a time is >= 0 or ``math.inf`` (never).
        """
        m, s = self.model, self.state_arrays
        world = self._world(world)
        first, end = m.world_wall_start_host[world], m.world_wall_start_host[world + 1]
        if end == first:
            raise ValueError(f"wall: world {world} has no walls")
        wall = integer("wall", wall, 0, int(end - first - 1))
        times = {name: None if value is None else time_or_never(name, value)
                 for name, value in (("start_time", start_time), ("stop_time", stop_time))}
        k = int(first + wall)
        starts, stops = s.wall_start.numpy(), s.wall_stop.numpy()  # one copy each
        start = device_time(times["start_time"]) if times["start_time"] is not None else float(starts[k])
        stop = device_time(times["stop_time"]) if times["stop_time"] is not None else float(stops[k])
        if stop < start:
            raise ValueError(f"stop_time must be >= start_time for wall {wall} of world {world}: they would be "
                             f"{stop:g} and {start:g} s")
        for arr, host, v in ((s.wall_start, starts, start), (s.wall_stop, stops, stop)):
            host[k] = v
            arr.assign(host)
        s.body_wall_mask.fill_(ALL_WALLS)  # a rewritten past makes the wall jump: test every wall afresh

    def sphere_tops(self) -> np.ndarray:
        """Each world's highest sphere top now, max of z + r over its existing bodies' spheres (m; -inf for a
        world without any), reduced on the device: one number a world comes back, not the spheres."""
        self._update_spheres()
        with wp.ScopedDevice(self.device):
            # the radii as the scene gave them (float64, as the host's states carry them), on the device only
            # for this call: 8 B a sphere copied, none held
            radius = wp.array(self.model.sphere_radius_host, dtype=wp.float64, device=self.device)
            launch_sphere_tops(self.model, self.state_arrays, radius, self._tops)
        return self._tops.numpy().copy()  # on the CPU numpy() is a view of the buffer the next call refills

    def kinetic_energy(self) -> np.ndarray:
        """Kinetic energy (translation and rotation) of each world, J."""
        return kinetic_energies(self.model, self.state_arrays)

    # -- internals -------------------------------------------------------------------------------------
    def _grid_dims(self):
        """Hash-grid dimensions covering the initial spheres, the factories' regions and the walls' bounds
        with real cells, at most ``_MAX_CELLS`` cells (beyond that, distant cells share buckets, which
        stays correct; fewer on the CPU, where every build clears all cells serially)."""
        m = self.model
        x = m.initial_sphere_positions[m.initial_active[m.sphere_body_host] == 1]
        boxes = [f.region.bounds() for _, f, _, _ in m.factory_ranges]
        lo = np.min([b[0] for b in boxes] + ([x.min(axis=0)] if len(x) else []), axis=0)
        hi = np.max([b[1] for b in boxes] + ([x.max(axis=0)] if len(x) else []), axis=0)
        if boxes:
            lo, hi = lo - m.max_extent, hi + m.max_extent
        for spec in m.wall_specs:
            box = spec.geometry.bounds(spec.geometry.origin)
            if box is not None:
                lo, hi = np.minimum(lo, box[0]), np.maximum(hi, box[1])
        dims = np.ceil((hi - lo + 2.0 * m.max_radius) / self.cell_size).astype(np.int64) + 1
        cap = _MAX_CELLS["cuda" if self.device.is_cuda else "cpu"]
        cells = float(math.prod(int(d) for d in dims))  # a float64: an int64 product overflows for extreme ratios
        if cells > cap:
            dims = np.maximum(1, np.floor(dims * (cap / cells) ** (1.0 / 3.0))).astype(np.int64)
        return tuple(int(d) for d in dims)

    def _update_spheres(self) -> None:
        """Walls and sphere poses at the current step (as a step would compute them first)."""
        with wp.ScopedDevice(self.device):
            launch_spheres_from_bodies(self.model, self.state_arrays, self.dt, REBUILD_AT * self.skin, math.inf)

    def _run_factories(self):
        """Create the factory bodies due now, placed against the current spheres and walls."""
        self._update_spheres()
        ids, coms, velocities = self.spawner.create(self.time, self.state_arrays, self.grid, self.cell_size,
                                                    retry=self.check_interval * self.dt)
        self.energy.created(ids, coms, velocities)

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
            self._launch_segment(length, captured=True)
        return capture.graph

    def _launch_segment(self, length: int, captured: bool = False):
        """``length`` steps. The first builds the grid and, if a sphere has moved :data:`REBUILD_AT` of the
        skin, the neighbour list (with ``grid_on_demand`` in a captured segment, the grid too only then); in
        the others a sphere beyond :data:`STALE_AT` of the skin stops the step (the host then rebuilds the
        list and redoes it)."""
        m, s = self.model, self.state_arrays
        # step k of the segment is the clock's step + k (the clock advances at the end); the first places the
        # spheres and walls, each later one gets them from the integration of the step before
        launch_spheres_from_bodies(m, s, self.dt, REBUILD_AT * self.skin, math.inf, 0, in_step=True)
        if captured and self.grid_on_demand:
            wp.capture_if(s.neighbors.rebuild, on_true=launch_rebuild, model=m, state=s, grid=self.grid,
                          cell_size=self.cell_size, skin=self.skin)
        else:
            launch_rebuild(m, s, self.grid, self.cell_size, self.skin)
        for k in range(length):
            launch_sphere_contacts(m, s, self.dt, self.overlap_limit, k, self.contact_block, self.kernel_registers)
            launch_integrate_bodies(m, s, self.dt, self.max_speed, self.wall_margin, self.body_block, k,
                                    next_spheres=k + 1 < length, soon=REBUILD_AT * self.skin,
                                    late=STALE_AT * self.skin, registers=self.kernel_registers)
        launch_advance_clock(s, length)

    def _settle(self, launched: int) -> None:
        """Read the device status after ``launched`` steps: account for them, or recover / raise."""
        s = self.state_arrays
        self._steps = int(s.step.numpy()[0])
        status = s.status.numpy()
        if status[0] == OK:
            if self.energy.tolerance is not None:
                self.energy.check(s, self._steps)
            self._clean_chunks += 1
            if self._clean_chunks >= 20 and self._segment < self.segment_steps:
                self._segment = min(self.segment_steps, 2 * self._segment)
                self._clean_chunks = 0
            return
        code, world, step, body = (int(v) for v in status)
        self._clean_chunks = 0
        if code == STALE_NEIGHBORS:  # a sphere outran the skin within a segment: rebuild now, redo the step
            self._segment = max(1, self._segment // 2)
            self.stale_rebuilds += 1
            s.status.zero_()
            s.stale.zero_()
            self._update_spheres()  # the stopped step left the spheres after the stopping one where they were
            with wp.ScopedDevice(self.device):
                launch_rebuild(self.model, s, self.grid, self.cell_size, self.skin)
            return
        if code == CONTACT_OVERFLOW:  # a neighbour-list row was full: the live copy is intact, the step is redone
            needed = int(s.needed.numpy()[0])
            # a little room above the fullest row: every slot costs 32 B a sphere (two copies of the list)
            if needed > MAX_CAPACITY:
                raise ContactCapacityError(
                    f"world {world}, step {step}: a sphere has {needed} neighbours, more than the largest "
                    f"neighbour list ({MAX_CAPACITY} per sphere); bodies are likely packed into each other")
            s.grow(min(MAX_CAPACITY, max(self.contact_capacity + self.contact_capacity // 2, needed + 2)))
            self._graphs.clear()  # the list arrays are new
            s.status.zero_()
            s.needed.zero_()
            return
        # the walls (block 0 of the failed step's integration may have moved them on) and spheres at the
        # committed bodies and the clock, as a failed step leaves them
        self._update_spheres()
        raise SimulationError(world, step, body, _CAUSES.get(code, f"unknown failure code {code}"))
