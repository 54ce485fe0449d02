"""State: the device arrays that change during a run, and the numpy view of one world."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import warp as wp

from ._quat import quat_inverse, quat_multiply, quat_rotate
from .kernels_bodies import ALL_WALLS
from .model import Model

__all__ = ["MAX_CAPACITY", "MAX_STEPS", "RUN_ARRAYS", "NeighborList", "State", "WorldState", "body_kinetic_energies",
           "kinetic_energies", "world_states"]

#: the most neighbour-list slots per sphere
MAX_CAPACITY = 1024
#: the most steps of a run (the device's step counter is int32)
MAX_STEPS = 2**31 - 1

#: the State arrays that a run's continuation depends on, beside the contact history
RUN_ARRAYS = ("body_x", "body_q", "body_v", "body_w", "body_active", "sphere_group", "wall_start", "wall_stop", "step",
              "wall_work")


class NeighborList:
    """The two alternating copies of the sphere neighbour list and its contact history
    (``kernels_neighbors``), plus the wall displacements.

    Row i is sphere i's. ``count`` (i32, 2 x S): entries per row; ``nbr`` (i32, 2 x K x S): partner
    spheres, sorted; ``spring``
    (vec3f, 2 x K x S): tangential displacement of each entry, m; ``current`` (i32, 1): the live copy;
    ``rebuild`` (i32, 1): set when the list must be rebuilt before the next contacts; ``body_x_ref``
    (vec3d, B) and ``body_q_ref`` (quatd, B): each body's pose at the last build (m; x, y, z, w), from
    which a sphere's position then follows exactly as the step computes it, so the rebuild test reads
    56 B a body instead of 24 B a sphere; ``body_moved`` (f64, B): a bound on how far the body's spheres
    are from there (m; infinite where not known), below which the test skips them (kernels_bodies);
    ``builds`` (i32, 1): builds so far; ``wall_spring``
    (vec3f, S x walls): tangential displacement of each (sphere, wall of its world) contact, m;
    ``active`` (i32, 2 x S) and ``active_count`` (i32, 2): for each copy, the spheres the contact kernel
    computes (those with a listed neighbour or within the skin of a wall of their world at the build,
    in sphere order on the CPU; every other sphere's force, torque, rolling moment and wall displacements
    are zero until the next build, :func:`kernels_neighbors.list_active`); ``sphere_on`` (i32, S): 1 for
    the live copy's active spheres (the integration sums and places only these within a segment). Where
    no build has listed them (a new or restored list) every sphere is active.
    """

    def __init__(self, num_spheres: int, num_bodies: int, capacity: int, num_walls: int, device):
        self.count = wp.zeros((2, num_spheres), dtype=wp.int32, device=device)
        self.nbr = wp.full((2, capacity, num_spheres), -1, dtype=wp.int32, device=device)
        self.spring = wp.zeros((2, capacity, num_spheres), dtype=wp.vec3f, device=device)
        self.current = wp.zeros(1, dtype=wp.int32, device=device)
        self.rebuild = wp.ones(1, dtype=wp.int32, device=device)
        self.builds = wp.zeros(1, dtype=wp.int32, device=device)
        self.body_x_ref = wp.zeros(num_bodies, dtype=wp.vec3d, device=device)
        self.body_q_ref = wp.zeros(num_bodies, dtype=wp.quatd, device=device)
        self.body_moved = wp.full(num_bodies, np.inf, dtype=wp.float64, device=device)
        self.wall_spring = wp.zeros((num_spheres, num_walls), dtype=wp.vec3f, device=device)
        self.active = wp.zeros((2, num_spheres), dtype=wp.int32, device=device)
        self.active_count = wp.zeros(2, dtype=wp.int32, device=device)
        self.sphere_on = wp.ones(num_spheres, dtype=wp.int32, device=device)
        self.activate_all()

    def activate_all(self) -> None:
        """Every sphere active in copy 0 (the contact kernel computes them all), none listed in copy 1: what
        a list that no build has written must hold, since it cannot say which spheres are free. Called where
        copy 0 is the live one (a new list, :meth:`assign_pairs`)."""
        s = self.nbr.shape[2]
        active = np.zeros((2, s), dtype=np.int32)
        active[0] = np.arange(s, dtype=np.int32)
        self.active.assign(active)
        self.active_count.assign(np.array([s, 0], dtype=np.int32))
        self.sphere_on.fill_(1)

    @property
    def capacity(self) -> int:
        return self.nbr.shape[1]

    def pairs(self):
        """The live copy's entries as host arrays: sphere i, partner j (i32) and displacement (n x 3, m)."""
        p = int(self.current.numpy()[0])
        count = self.count.numpy()[p]
        nbr = self.nbr.numpy()[p]
        spring = self.spring.numpy()[p]
        slots, rows = np.nonzero(np.arange(nbr.shape[0])[:, None] < count[None, :])
        return rows.astype(np.int32), nbr[slots, rows].astype(np.int32), spring[slots, rows]

    def assign_pairs(self, i: np.ndarray, j: np.ndarray, spring: np.ndarray) -> None:
        """Make (i, j, displacement) entries the live copy, one row per sphere in index order, sorted by
        partner, and ask for a rebuild."""
        s, k = self.nbr.shape[2], self.capacity
        key = np.lexsort((j, i))
        i, j, spring = i[key], j[key], spring[key]
        count = np.bincount(i, minlength=s).astype(np.int32)
        if len(i) and count.max() > k:
            raise ValueError(f"{count.max()} entries in one row, more than the capacity {k}")
        slot = np.arange(len(i)) - np.repeat(np.cumsum(count) - count, count)
        nbr = np.full((2, k, s), -1, dtype=np.int32)
        springs = np.zeros((2, k, s, 3), dtype=np.float32)
        nbr[0, slot, i] = j
        springs[0, slot, i] = spring
        counts = np.zeros((2, s), dtype=np.int32)
        counts[0] = count
        self.nbr.assign(nbr)
        self.spring.assign(springs)
        self.count.assign(counts)
        self.current.zero_()
        self.rebuild.fill_(1)
        self.body_moved.fill_(np.inf)  # the poses may be others than the last build's
        self.activate_all()

    def resized(self, capacity: int) -> "NeighborList":
        """A copy with ``capacity`` slots per row holding the same live entries, a rebuild pending."""
        new = NeighborList(self.nbr.shape[2], self.body_x_ref.shape[0], capacity, self.wall_spring.shape[1],
                           self.nbr.device)
        new.assign_pairs(*self.pairs())
        wp.copy(new.wall_spring, self.wall_spring)
        wp.copy(new.builds, self.builds)
        return new


class State:
    """Changing device arrays of a batch: body poses and velocities (float64), per-sphere poses,
    velocities and forces, the neighbour list with the contact history, the step counter and the run status."""

    def __init__(self, model: Model, capacity: int):
        d = model.device
        ini = model.initial
        self.body_x = wp.array(ini["x"], dtype=wp.vec3d, device=d)
        self.body_q = wp.array(ini["q"], dtype=wp.quatd, device=d)
        self.body_v = wp.array(ini["v"], dtype=wp.vec3d, device=d)
        self.body_w = wp.array(ini["w"], dtype=wp.vec3d, device=d)
        self.body_active = wp.array(model.initial_active, dtype=wp.int32, device=d)
        # the body-level wall test of the next step (kernels_bodies.integrate_bodies): every wall near at first
        self.body_wall_mask = wp.full(model.num_bodies, ALL_WALLS, dtype=wp.int32, device=d)
        self.sphere_group = wp.array(model.initial_sphere_group, dtype=wp.int32, device=d)
        n = model.num_spheres
        self.sphere_x = wp.zeros(n, dtype=wp.vec3d, device=d)
        self.sphere_x32 = wp.zeros(n, dtype=wp.vec3f, device=d)  # the grid's points, written before each grid build
        self.sphere_v = wp.zeros(n, dtype=wp.vec3f, device=d)
        self.sphere_force = wp.zeros(n, dtype=wp.vec3f, device=d)
        self.sphere_torque = wp.zeros(n, dtype=wp.vec3f, device=d)
        self.sphere_rolling = wp.zeros(n, dtype=wp.float32, device=d)
        self.neighbors = NeighborList(n, model.num_bodies, capacity, model.max_walls_per_world, d)
        self.wall_origin = wp.array(model.wall_origin0.numpy(), dtype=wp.vec3d, device=d)
        self.wall_velocity = wp.zeros(model.num_walls, dtype=wp.vec3f, device=d)
        # each wall's pose at the last list build (m): a wall that has moved a quarter of the skin since asks for
        # a rebuild, as a sphere does (kernels_bodies.wall_moved), so that the list's active spheres stay valid
        self.wall_origin_ref = wp.array(model.wall_origin0.numpy(), dtype=wp.vec3d, device=d)
        self.wall_start = wp.array(model.wall_start.numpy(), dtype=wp.float64, device=d)
        self.wall_stop = wp.array(model.wall_stop.numpy(), dtype=wp.float64, device=d)
        self.step = wp.zeros(1, dtype=wp.int32, device=d)
        self.wall_work = wp.zeros(model.num_worlds, dtype=wp.float64, device=d)  # J, per world, since the start
        self.status = wp.zeros(4, dtype=wp.int32, device=d)
        # set by a step's placement of the next step's spheres (kernels_bodies.integrate_bodies) when one is
        # beyond 0.45 skin from the list's build: the next step's contacts then stop with STALE_NEIGHBORS
        self.stale = wp.zeros(1, dtype=wp.int32, device=d)
        self.needed = wp.zeros(1, dtype=wp.int32, device=d)

    def grow(self, capacity: int) -> None:
        """Give the neighbour list ``capacity`` slots per row, keeping its live entries."""
        self.neighbors = self.neighbors.resized(capacity)

    def state_dict(self) -> dict[str, np.ndarray]:
        """Host copies of everything that changes during a run and determines what follows: the body
        arrays (:data:`RUN_ARRAYS`), the contact history (each listed pair ``pair_i``, ``pair_j`` with its
        displacement ``pair_spring``, m; ``wall_spring``, m) and the list's ``capacity``. Positions and
        velocities of the spheres are not in it: they follow from the bodies."""
        nl = self.neighbors
        d = {name: getattr(self, name).numpy() for name in RUN_ARRAYS}
        d["pair_i"], d["pair_j"], d["pair_spring"] = nl.pairs()
        d["wall_spring"] = nl.wall_spring.numpy()
        d["capacity"] = np.array(nl.capacity)
        return d

    def load_state_dict(self, d: dict) -> None:
        """Restore what :meth:`state_dict` returned (of a state of the same model); a list rebuild is
        pending afterwards, which does not change the results."""
        for name in RUN_ARRAYS:
            getattr(self, name).assign(d[name])
        nl = self.neighbors
        capacity = int(d["capacity"])
        if capacity != nl.capacity:
            self.neighbors = nl = NeighborList(nl.nbr.shape[2], nl.body_x_ref.shape[0], capacity,
                                               nl.wall_spring.shape[1], nl.nbr.device)
        nl.assign_pairs(d["pair_i"], d["pair_j"], d["pair_spring"])
        nl.wall_spring.assign(d["wall_spring"])
        self.body_wall_mask.fill_(ALL_WALLS)  # derived: every wall near until the next step's test
        self.status.zero_()
        self.stale.zero_()
        self.needed.zero_()


@dataclass(frozen=True)
class WorldState:
    """One world's state as numpy arrays (SI, world frame).

    positions (n, 3): origin of each body's template frame, m; orientations (n, 4): (x, y, z, w);
    velocities (n, 3): of the centre of mass, m/s; angular_velocities (n, 3), rad/s;
    centers_of_mass (n, 3), m; sphere_positions (s, 3), m; sphere_radii (s,), m;
    sphere_body (s,): index of each sphere's body within the world; wall_origins (w, 3): each wall's
    reference point (a plane's point, a cylinder's bottom centre, a plate's top centre) now, m; masses (n,): kg; active (n,): whether each
    body exists (a factory's bodies are reserved from the start and exist once created; the others
    are parked far away). :meth:`existing` keeps only the bodies that exist.
    """

    positions: np.ndarray
    orientations: np.ndarray
    velocities: np.ndarray
    angular_velocities: np.ndarray
    centers_of_mass: np.ndarray
    sphere_positions: np.ndarray
    sphere_radii: np.ndarray
    sphere_body: np.ndarray
    wall_origins: np.ndarray
    masses: np.ndarray
    active: np.ndarray

    def existing(self) -> "WorldState":
        """The same state restricted to bodies that exist, bodies renumbered in order."""
        return self.restricted(self.active)

    def restricted(self, bodies: np.ndarray) -> "WorldState":
        """The same state restricted to the bodies where ``bodies`` (bool, one a body) is true, renumbered
        in order (their ``active`` flags kept)."""
        bodies = np.asarray(bodies)
        if bodies.dtype != bool or bodies.shape != self.active.shape:
            raise ValueError(f"bodies must be a bool array of one flag a body, shape {self.active.shape}, got "
                             f"{bodies.dtype} of shape {bodies.shape}")
        keep = np.nonzero(bodies)[0]
        spheres = bodies[self.sphere_body]
        renumber = np.cumsum(bodies) - 1
        return WorldState(
            positions=self.positions[keep], orientations=self.orientations[keep], velocities=self.velocities[keep],
            angular_velocities=self.angular_velocities[keep], centers_of_mass=self.centers_of_mass[keep],
            sphere_positions=self.sphere_positions[spheres], sphere_radii=self.sphere_radii[spheres],
            sphere_body=renumber[self.sphere_body[spheres]], wall_origins=self.wall_origins,
            masses=self.masses[keep], active=self.active[keep])


def world_states(model: Model, state: State, worlds) -> list[WorldState]:
    """Copy the batch to the host once and split out worlds ``worlds``, converting internal principal
    frames to template frames."""
    com_all, q_all = state.body_x.numpy(), state.body_q.numpy()
    v_all, w_all = state.body_v.numpy(), state.body_w.numpy()
    x_all, walls, active = state.sphere_x.numpy(), state.wall_origin.numpy(), state.body_active.numpy()
    out = []
    for world in worlds:
        b0, b1 = model.world_body_start[world], model.world_body_start[world + 1]
        s0, s1 = model.world_sphere_start[world], model.world_sphere_start[world + 1]
        w0, w1 = model.world_wall_start_host[world], model.world_wall_start_host[world + 1]
        com = com_all[b0:b1]
        q = quat_multiply(q_all[b0:b1], quat_inverse(model.body_q_principal[b0:b1]))
        q = q / np.linalg.norm(q, axis=1, keepdims=True)
        out.append(WorldState(
            positions=com - quat_rotate(q, model.body_com_local[b0:b1]),
            orientations=q,
            velocities=v_all[b0:b1].copy(),
            angular_velocities=w_all[b0:b1].copy(),
            centers_of_mass=com.copy(),
            sphere_positions=x_all[s0:s1].copy(),
            sphere_radii=model.sphere_radius_host[s0:s1].copy(),
            sphere_body=(model.sphere_body_host[s0:s1] - b0).astype(np.int64),
            wall_origins=walls[w0:w1].copy(),
            masses=model.body_mass_host[b0:b1].copy(),
            active=active[b0:b1].astype(bool),
        ))
    return out


def body_kinetic_energies(mass, inertia, q, v, w) -> np.ndarray:
    """Each body's kinetic energy (J): 1/2 m v^2 + 1/2 w_b . I w_b, with w_b = w in the principal frame
    of orientation q (x, y, z, w) and I its principal moments (kg m^2)."""
    w_body = quat_rotate(quat_inverse(q), w)
    return 0.5 * mass * np.sum(v * v, axis=1) + 0.5 * np.sum(inertia * w_body * w_body, axis=1)


def kinetic_energies(model: Model, state: State) -> np.ndarray:
    """Kinetic energy of each world (J), summed over its bodies."""
    e = body_kinetic_energies(model.body_mass_host, model.body_inertia_host, state.body_q.numpy(),
                              state.body_v.numpy(), state.body_w.numpy())
    return np.add.reduceat(e, model.world_body_start[:-1]) if len(e) else np.zeros(model.num_worlds)
