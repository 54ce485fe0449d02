"""Runs the factories of a batch: decides when bodies are due and finds them free poses.

Factory bodies are reserved in the model, parked far away and inactive (out of the broadphase
and the integration) until they are created. Creation happens between chunks of steps: poses
drawn from the factory's generator are tested against the existing spheres on the device (a grid
built on the current spheres once per creation round), against the walls and the bodies created
in the same round on the host; the first free pose is activated on the device.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import warp as wp

from ._quat import quat_multiply, quat_rotate
from .factory import Factory, FactoryReport, random_quaternions
from .kernels_bodies import launch_activate_bodies
from .kernels_contact import launch_placement_overlaps
from .kernels_neighbors import launch_build_grid

__all__ = ["Spawner"]


@dataclass
class _Run:
    world: int
    factory: Factory
    bodies: np.ndarray  # global body indices reserved for this factory
    local_sphere_offsets: np.ndarray  # template sphere centres in the body frame (m)
    radii: np.ndarray
    rng: np.random.Generator
    report: FactoryReport
    next_try: float = 0.0  # s: this run is looked at no earlier, so other worlds' events never change it


class Spawner:
    """The factories of all worlds of one model."""

    def __init__(self, model):
        self.model = model
        self.runs = [
            _Run(w, f, np.arange(b0, b1), f.shape.centers, f.shape.radii, np.random.default_rng(f.seed), FactoryReport(f.count))
            for (w, f, b0, b1) in model.factory_ranges
        ]
        for r in self.runs:
            r.next_try = r.factory.due_time(0)
        self.active = model.initial_active.astype(bool).copy()

    @property
    def pending(self) -> bool:
        return any(not r.report.done for r in self.runs)

    def next_event(self) -> float | None:
        """Simulated time of the next creation try, or None when all are placed."""
        times = [r.next_try for r in self.runs if not r.report.done]
        return min(times) if times else None

    def state_dict(self) -> dict:
        """Everything of the factories that changes during a run: which bodies exist (``active``) and
        each run's report and random-generator state (``runs``, JSON-able)."""
        runs = [{"placed": r.report.placed, "times": list(r.report.times), "failed_attempts": r.report.failed_attempts,
                 "behind_since": r.report.behind_since, "next_try": None if np.isinf(r.next_try) else r.next_try,
                 "rng": r.rng.bit_generator.state} for r in self.runs]
        return {"active": self.active.copy(), "runs": runs}

    def load_state_dict(self, d: dict) -> None:
        """Restore what :meth:`state_dict` returned (of a spawner of the same model)."""
        self.active[:] = d["active"]
        for r, saved in zip(self.runs, d["runs"]):
            r.report.placed, r.report.times = saved["placed"], list(saved["times"])
            r.report.failed_attempts, r.report.behind_since = saved["failed_attempts"], saved["behind_since"]
            r.next_try = saved["next_try"] if saved["next_try"] is not None else np.inf
            r.rng.bit_generator.state = saved["rng"]

    def create(self, time: float, state, grid: wp.HashGrid, cell_size: float, retry: float):
        """Create the bodies due at ``time`` that fit, for the runs whose next try has come; a run that
        could not place a due body tries again ``retry`` s later. Poses are tested against the existing
        spheres by ``grid`` (built here on the current spheres, cells of ``cell_size`` m, once per round:
        the spheres do not move within it). Returns the created bodies' indices, centres of mass (m) and
        velocities (m/s)."""
        eps = 1e-12 + 1e-9 * abs(time)
        due = [r for r in self.runs
               if not r.report.done and r.next_try <= time + eps and r.report.placed < r.factory.due(time + eps)]
        if not due:
            return [], [], []
        m = self.model
        built = []

        def grid_check(world, spheres, radii):
            if not built:
                launch_build_grid(m, state, grid, cell_size)
                built.append(True)
            return launch_placement_overlaps(m, state, grid, world, spheres, radii)

        walls = state.wall_origin.numpy()
        extent = m.body_extent_host
        ids, coms, quats, vels = [], [], [], []
        for r in due:
            w0, w1 = m.world_wall_start_host[r.world], m.world_wall_start_host[r.world + 1]
            r.next_try = None
            placed_now = _Neighbourhood()  # bodies created in this round, which the grid does not hold yet
            while r.report.placed < r.factory.due(time + eps):
                b = r.bodies[r.report.placed]
                pose = self._find_pose(r, placed_now, m.body_com_local[b], extent[b], m.wall_specs[w0:w1],
                                       walls[w0:w1], lambda xs, rs: grid_check(r.world, xs, rs))
                if pose is None:
                    if r.report.behind_since is None:
                        r.report.behind_since = time
                    r.next_try = time + retry
                    break
                origin, q, spheres = pose
                c = origin + quat_rotate(q, m.body_com_local[b])
                ids.append(b)
                coms.append(c)
                quats.append(quat_multiply(q, m.body_q_principal[b]))
                vels.append(r.factory.velocity)
                placed_now.add(c, extent[b], spheres, r.radii)
                self.active[b] = True
                r.report.placed += 1
                r.report.times.append(time)
            if r.next_try is None:
                r.next_try = r.factory.due_time(r.report.placed) if not r.report.done else np.inf
        if ids:
            launch_activate_bodies(m, state, ids, coms, quats, vels)
        return ids, coms, vels

    @staticmethod
    def _find_pose(r: _Run, near: "_Neighbourhood", com_local, extent: float, wall_specs, wall_origins,
                   grid_check, batch: int = 32):
        """A random pose of the run's template that overlaps nothing, or None after max_attempts.

        Poses are drawn ``batch`` at a time; ``grid_check(spheres (a, n, 3), radii (n,))`` (the device's
        broadphase) rejects those touching existing spheres; ``near`` holds bodies it cannot see.
        """
        n = len(r.radii)
        tried = 0
        while tried < r.factory.max_attempts:
            a = min(batch, r.factory.max_attempts - tried)
            origins = np.array([r.factory.region.sample(r.rng) for _ in range(a)])
            qs = random_quaternions(r.rng, a)
            spheres = origins[:, None, :] + quat_rotate(np.repeat(qs[:, None, :], n, 1),
                                                        np.broadcast_to(r.local_sphere_offsets, (a, n, 3)))
            blocked = grid_check(spheres, r.radii)
            for k in range(a):
                tried += 1
                if blocked[k] or not _clear_of_walls(spheres[k], r.radii, wall_specs, wall_origins) or \
                        near.overlaps(origins[k] + quat_rotate(qs[k], com_local), extent, spheres[k], r.radii):
                    r.report.failed_attempts += 1
                    continue
                return origins[k], qs[k], spheres[k]
        return None


class _Neighbourhood:
    """Bodies of one world the grid cannot see yet: a bounding-sphere test first, then sphere against sphere."""

    def __init__(self):
        self.centres, self.extents, self.spheres, self.radii = [], [], [], []

    def add(self, centre, extent, spheres, radii) -> None:
        self.centres.append(np.asarray(centre))
        self.extents.append(float(extent))
        self.spheres.append(spheres)
        self.radii.append(radii)

    def overlaps(self, centre, extent, spheres, radii) -> bool:
        if not self.centres:
            return False
        d = np.linalg.norm(np.asarray(self.centres) - centre, axis=1)
        for k in np.nonzero(d < np.asarray(self.extents) + extent)[0]:
            gap = np.linalg.norm(spheres[:, None, :] - self.spheres[k][None], axis=2)
            if np.any(gap < radii[:, None] + self.radii[k][None]):
                return True
        return False


def _clear_of_walls(spheres, radii, specs, origins) -> bool:
    return all(not np.any(spec.geometry.distance(spheres, origin) < radii) for spec, origin in zip(specs, origins))
