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
from .kernels_contact import PlacementBuffers, launch_placement_overlaps
from .kernels_neighbors import launch_build_grid

__all__ = ["MAX_LOOKAHEAD", "Spawner"]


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
    lookahead: int = 1  # batches of poses drawn and tested at once (a speed setting only: see _find_pose)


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
        #: worlds taken out of the run (:meth:`retire`): their bodies no longer exist, however many were placed
        self.retired: set[int] = set()
        self._buffers = PlacementBuffers(model.device)
        # on the CPU the device test of a pose costs more than the call, so poses are drawn one batch at a time
        self.max_lookahead = MAX_LOOKAHEAD if wp.get_device(model.device).is_cuda else 1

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
        return {"active": self.active.copy(), "runs": runs, "retired": sorted(self.retired)}

    def load_state_dict(self, d: dict) -> None:
        """Restore what :meth:`state_dict` returned (of a spawner of the same model; one saved before worlds
        could retire has no ``retired``)."""
        self.active[:] = d["active"]
        self.retired = set(d.get("retired", []))
        for r, saved in zip(self.runs, d["runs"]):
            r.report.placed, r.report.times = saved["placed"], list(saved["times"])
            r.report.failed_attempts, r.report.behind_since = saved["failed_attempts"], saved["behind_since"]
            r.next_try = saved["next_try"] if saved["next_try"] is not None else np.inf
            r.rng.bit_generator.state = saved["rng"]

    def retire(self, world: int, first: int, end: int) -> None:
        """World ``world`` (its bodies ``first`` .. ``end`` - 1) is out of the run: none of its bodies exists."""
        self.active[first:end] = False
        self.retired.add(int(world))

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
            return launch_placement_overlaps(m, state, grid, world, spheres, radii, self._buffers)

        walls = state.wall_origin.numpy()
        extent = m.body_extent_host
        ids, coms, quats, vels = [], [], [], []
        # each world's bodies created in this round, by any of its factories: the grid does not hold them yet
        placed_in_round: dict[int, _Neighbourhood] = {}
        for r in due:
            w0, w1 = m.world_wall_start_host[r.world], m.world_wall_start_host[r.world + 1]
            r.next_try = None
            placed_now = placed_in_round.setdefault(r.world, _Neighbourhood())
            while r.report.placed < r.factory.due(time + eps):
                b = r.bodies[r.report.placed]
                pose = self._find_pose(r, placed_now, m.body_com_local[b], extent[b], m.wall_specs[w0:w1],
                                       walls[w0:w1], lambda xs, rs: grid_check(r.world, xs, rs),
                                       max_lookahead=self.max_lookahead)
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
                   grid_check, batch: int = 32, max_lookahead: int = 1):
        """A random pose of the run's template that overlaps nothing, or None after max_attempts.

        Poses are drawn ``batch`` at a time; ``grid_check(spheres (a, n, 3), radii (n,))`` (the device's
        broadphase) rejects those touching existing spheres; ``near`` holds bodies it cannot see.

        The result is that of drawing one batch, testing it and drawing the next only if none passed. For
        speed, ``r.lookahead`` batches are drawn in that order and tested in one device call (the device's
        test of a pose does not depend on the poses before it), and the generator is set back to where
        the batch of the chosen pose left it: the same poses, the same choice and the same random state
        afterwards, with fewer device calls. The lookahead follows the batches the last search needed
        (a power of two, 1 to ``max_lookahead``: :data:`MAX_LOOKAHEAD` on CUDA, where a call costs more
        than testing the poses drawn ahead, and 1 on the CPU, where it is the other way round).
        """
        limit = r.factory.max_attempts
        tried = 0
        needed = 0
        while tried < limit:
            sizes, states, origins, qs = [], [], [], []
            drawn = tried
            while len(sizes) < r.lookahead and drawn < limit:
                a = min(batch, limit - drawn)
                origins.append(r.factory.region.sample_many(r.rng, a))
                qs.append(random_quaternions(r.rng, a))
                states.append(r.rng.bit_generator.state)
                sizes.append(a)
                drawn += a
            origin_all, q_all = np.concatenate(origins), np.concatenate(qs)
            spheres = origin_all[:, None, :] + quat_rotate(q_all[:, None, :], r.local_sphere_offsets[None])
            blocked = grid_check(spheres, r.radii)
            k = 0
            for state, a in zip(states, sizes):
                needed += 1
                for _ in range(a):
                    tried += 1
                    if blocked[k] or not _clear_of_walls(spheres[k], r.radii, wall_specs, wall_origins) or \
                            near.overlaps(origin_all[k] + quat_rotate(q_all[k], com_local), extent, spheres[k], r.radii):
                        r.report.failed_attempts += 1
                        k += 1
                        continue
                    r.rng.bit_generator.state = state  # as though the later batches had not been drawn
                    r.lookahead = _lookahead(needed, max_lookahead)
                    return origin_all[k], q_all[k], spheres[k]
        r.lookahead = _lookahead(needed, max_lookahead)
        return None


#: the most batches of poses :meth:`Spawner._find_pose` draws and tests at once
MAX_LOOKAHEAD = 16


def _lookahead(needed: int, most: int) -> int:
    """The power of two (1 to ``most``) at or above the batches a search needed."""
    return min(most, 1 << max(0, needed - 1).bit_length())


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
