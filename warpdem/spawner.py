"""Runs the factories of a batch: decides when bodies are due and finds them free poses.

Factory bodies are reserved in the model, parked far away and inactive (out of the broadphase
and the integration) until they are created. Creation happens between chunks of steps: poses
drawn from the factory's generator are tested against the existing spheres on the device (the
last step's grid), against the walls and the bodies created in the same round on the host; the
first free pose is activated on the device.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import warp as wp

from ._quat import quat_multiply, quat_rotate
from .factory import Factory, FactoryReport, random_quaternions
from .kernels_bodies import activate_bodies
from .walls import Cylinder, Plane, cylinder_distance, plane_distance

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

    def create(self, time: float, state, device, retry: float, grid_check) -> int:
        """Create the bodies due at ``time`` that fit, for the runs whose next try has come; a run that
        could not place a due body tries again ``retry`` s later. ``grid_check(world, spheres (a, n, 3),
        radii (n,))`` flags the attempted poses that touch existing spheres (the device's broadphase).
        Returns how many were created."""
        eps = 1e-12 + 1e-9 * abs(time)
        due = [r for r in self.runs
               if not r.report.done and r.next_try <= time + eps and r.report.placed < r.factory.due(time + eps)]
        if not due:
            return 0
        m = self.model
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
            wp.launch(activate_bodies, dim=len(ids), device=device, inputs=[
                wp.array(np.array(ids, dtype=np.int32), dtype=wp.int32, device=device),
                wp.array(np.array(coms), dtype=wp.vec3d, device=device),
                wp.array(np.array(quats), dtype=wp.quatd, device=device),
                wp.array(np.array(vels), dtype=wp.vec3d, device=device),
                m.body_sphere_start, m.body_world,
            ], outputs=[state.body_x, state.body_q, state.body_v, state.body_w, state.body_active, state.sphere_group])
        return len(ids)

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
    for spec, origin in zip(specs, origins):
        g = spec.geometry
        if isinstance(g, Plane):
            d = plane_distance(spheres, origin, g.normal)
        elif isinstance(g, Cylinder):
            d = cylinder_distance(spheres, origin, g.axis, g.radius, g.height, g.thickness)
        else:  # pragma: no cover - Scene.add_wall admits only these
            raise TypeError(type(g))
        if np.any(d < radii):
            return False
    return True
