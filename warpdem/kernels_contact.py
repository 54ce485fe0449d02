"""Contact forces: one thread per active sphere of the neighbour list (``kernels_neighbors.list_active``:
the spheres with a listed neighbour or near a wall at the list's build, in sphere order on the CPU, in
runs of a body's spheres on CUDA, so a warp's threads mostly share one body: its pose, its wall mask and
its partners' neighbourhood), gathering the forces of its sphere and wall contacts. The other spheres
touch nothing until the next build; their zeros were written by the build.

A sphere's candidate partners and their tangential displacements are its row of the neighbour
list (``kernels_neighbors``), updated in place: no thread writes another's data and no atomics
touch forces. A pair is evaluated in its canonical orientation (a = min(i, j), b = max(i, j)) by
both of its spheres, so the two copies of force and displacement agree bit for bit and momentum is
conserved. A pair that does not touch has its displacement set to zero (the contact has ended).
Wall contacts keep one displacement per (sphere, wall of its world); the work moving walls do on
the spheres is summed per world (``wall_work``, float64 atomics: a diagnostic for the energy check,
which no force reads). Most spheres of a settling bed touch nothing in a step, so the body's data a
contact needs (centre of mass, spin, mass) is read only when one is found.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import warp as wp

wp.set_module_options({"enable_backward": False})

from .contact_law import hertz_mindlin, rolling_moment
from ._checks import integer
from .kernels_status import DEEP_OVERLAP, OK, STALE_NEIGHBORS, raise_status
from .kernels_bodies import CUDA_REGISTERS, MASKED_WALLS, WIDE_REGISTERS
from .kernels_walls import WallShape, wall_distance

if TYPE_CHECKING:
    from .model import Model
    from .state import State

__all__ = ["CONTACT_BLOCK", "CONTACT_BLOCK_RANGE", "PlacementBuffers", "checked_contact_block", "launch_placement_overlaps",
           "launch_sphere_contacts", "placement_overlaps", "sphere_contacts", "sphere_contacts_wide"]

#: threads of a block of :func:`sphere_contacts` on CUDA (Warp's default launch block)
CONTACT_BLOCK = 256
#: the block sizes :func:`sphere_contacts` accepts (threads, whole warps)
CONTACT_BLOCK_RANGE = (32, 1024)


def checked_contact_block(value, name: str = "contact_block") -> int:
    """``value`` as the block size of :func:`sphere_contacts` on CUDA: whole warps in
    :data:`CONTACT_BLOCK_RANGE`, or ValueError naming ``name``. Each thread sums its own sphere's contacts, so
    the size sets how the active spheres spread over the GPU's multiprocessors, never the bits."""
    block = integer(name, value, *CONTACT_BLOCK_RANGE)
    if block % 32:
        raise ValueError(f"{name} must be a multiple of 32 (whole warps) in [{CONTACT_BLOCK_RANGE[0]}, "
                         f"{CONTACT_BLOCK_RANGE[1]}], got {block}")
    return block


@wp.func
def rolling_arm(convention: wp.int32, arm: wp.vec3f, radius: float, overlap: float):
    """The rolling torque's lever arm R_i (m): convention 0 ("body") the distance from the contact point
    to the body's centre of mass (|arm|), 1 ("sphere") to the centre of the contacting sphere, r - dn / 2."""
    if convention == 1:
        return radius - 0.5 * overlap
    return wp.length(arm)


@wp.func
def pair_index(world: wp.int32, a: wp.int32, b: wp.int32, num_materials: wp.int32):
    return (world * num_materials + a) * num_materials + b


# At most 64 registers a thread on CUDA (the compiler took 98 here, 88 in integrate_bodies): the occupancy
# doubles (25 % -> 50 %) and the latency-bound kernels hide more of their loads. Measured on an H200
# (docs/performance.md, 2026-12-15): 16 paper worlds 0.548 -> 0.442 ms a step; one world 65 -> 69 us.
# No grid-stride loop (one thread a sphere, every block launched): its 64-bit index no longer takes registers
# from the contact arithmetic (sm_90: fewer spills, docs/performance.md, 2026-12-22).
@wp.kernel(cuda_max_registers=CUDA_REGISTERS, grid_stride=False)
def sphere_contacts(
    status: wp.array(dtype=wp.int32),
    step: wp.array(dtype=wp.int32),
    segment_step: wp.int32,
    stale: wp.array(dtype=wp.int32),
    dt: float,
    overlap_limit: float,
    num_materials: wp.int32,
    # spheres
    sphere_x: wp.array(dtype=wp.vec3d),
    sphere_v: wp.array(dtype=wp.vec3f),
    sphere_radius: wp.array(dtype=wp.float32),
    sphere_body: wp.array(dtype=wp.int32),
    sphere_world: wp.array(dtype=wp.int32),
    sphere_material: wp.array(dtype=wp.int32),
    # bodies
    body_x: wp.array(dtype=wp.vec3d),
    body_w: wp.array(dtype=wp.vec3d),
    body_mass: wp.array(dtype=wp.float64),
    body_local: wp.array(dtype=wp.int32),
    body_active: wp.array(dtype=wp.int32),
    body_wall_mask: wp.array(dtype=wp.int32),
    # per-world material-pair tables, (world, material, material) flattened
    pair_e_star: wp.array(dtype=wp.float32),
    pair_g_star: wp.array(dtype=wp.float32),
    pair_beta: wp.array(dtype=wp.float32),
    pair_mu_s: wp.array(dtype=wp.float32),
    pair_mu_r: wp.array(dtype=wp.float32),
    pair_rolling_arm: wp.array(dtype=wp.int32),
    # walls
    world_wall_start: wp.array(dtype=wp.int32),
    wall_shape: wp.array(dtype=WallShape),
    wall_origin: wp.array(dtype=wp.vec3d),
    wall_velocity: wp.array(dtype=wp.vec3f),
    wall_material: wp.array(dtype=wp.int32),
    # neighbour list (live copy current[0]) with the sphere displacements, and the wall displacements
    current: wp.array(dtype=wp.int32),
    count: wp.array2d(dtype=wp.int32),
    nbr: wp.array3d(dtype=wp.int32),
    spring: wp.array3d(dtype=wp.vec3f),
    wall_spring: wp.array2d(dtype=wp.vec3f),
    active: wp.array2d(dtype=wp.int32),
    active_count: wp.array(dtype=wp.int32),
    # outputs
    sphere_force: wp.array(dtype=wp.vec3f),
    sphere_torque: wp.array(dtype=wp.vec3f),
    sphere_rolling: wp.array(dtype=wp.float32),
    wall_work: wp.array(dtype=wp.float64),
):
    t = wp.tid()
    running = status[0]
    outran = stale[0]
    p = current[0]
    if outran != 0:  # the step before placed a sphere beyond 0.45 skin: this step stops, to be redone
        if t == 0 and running == OK:
            raise_status(status, STALE_NEIGHBORS, 0, step[0] + segment_step, 0)
        return
    # thread t computes the live copy's t-th active sphere (list_active: the others touch nothing and hold
    # zeros until the next build)
    if running != OK or t >= active_count[p]:
        return
    i = active[p, t]
    # every load that depends only on i first, so that they are in flight together (a chain of loads
    # behind early returns waits on each in turn)
    b_i = sphere_body[i]
    world = sphere_world[i]
    x_i = sphere_x[i]
    r_i = sphere_radius[i]
    listed = count[p, i]
    if body_active[b_i] == 0:
        return
    wall_first = world_wall_start[world]
    wall_end = world_wall_start[world + 1]
    near = body_wall_mask[b_i]

    force = wp.vec3f(0.0, 0.0, 0.0)
    torque = wp.vec3f(0.0, 0.0, 0.0)
    rolling = float(0.0)

    # each slot reads the next slot's partner index before its own loads and arithmetic, so that a row's loads
    # wait on one latency a slot instead of two (the index, then the partner's data)
    j_next = int(0)
    if listed > 0:
        j_next = nbr[p, 0, i]
    for slot in range(listed):
        j = j_next
        if slot + 1 < listed:
            j_next = nbr[p, slot + 1, i]
        x_j = sphere_x[j]
        r_j = sphere_radius[j]
        reach = r_i + r_j  # before the distance, so that the radius is loaded with the centre, not after the root
        d = x_i - x_j
        dist = wp.length(d)
        overlap = reach - wp.float32(dist)
        if overlap <= 0.0:
            spring[p, slot, i] = wp.vec3f(0.0, 0.0, 0.0)
            continue
        # canonical orientation a = min(i, j), b = max(i, j); what this thread holds of i and j (centre, radius,
        # body) is taken, not loaded again, so the touching pair's loads wait on one index (j's body) at most
        b_j = sphere_body[j]
        a = i
        b = j
        x_a = x_i
        x_b = x_j
        r_a = r_i
        r_b = r_j
        body_a = b_i
        body_b = b_j
        sign = float(1.0)
        if j < i:
            a = j
            b = i
            x_a = x_j
            x_b = x_i
            r_a = r_j
            r_b = r_i
            body_a = b_j
            body_b = b_i
            sign = -1.0
        n = wp.vec3f(d / dist) * sign
        x_c = x_a - wp.vec3d(n * (r_a - 0.5 * overlap))
        v_a = sphere_v[a] + wp.cross(wp.vec3f(body_w[body_a]), wp.vec3f(x_c - x_a))
        v_b = sphere_v[b] + wp.cross(wp.vec3f(body_w[body_b]), wp.vec3f(x_c - x_b))
        m_star = wp.float32(wp.float64(1.0) / (wp.float64(1.0) / body_mass[body_a] + wp.float64(1.0) / body_mass[body_b]))
        r_star = r_a * r_b / (r_a + r_b)
        k = pair_index(world, sphere_material[a], sphere_material[b], num_materials)
        f_ab, s_new, fn = hertz_mindlin(n, overlap, v_a - v_b, spring[p, slot, i], dt, pair_e_star[k], pair_g_star[k],
                                        r_star, m_star, pair_beta[k], pair_mu_s[k])
        spring[p, slot, i] = s_new
        if overlap > overlap_limit * wp.min(r_i, r_j):
            raise_status(status, DEEP_OVERLAP, world, step[0] + segment_step, body_local[b_i])
        f_i = f_ab * sign
        arm = wp.vec3f(x_c - body_x[b_i])
        force += f_i
        torque += wp.cross(arm, f_i)
        rolling += rolling_moment(pair_mu_r[k], fn, rolling_arm(pair_rolling_arm[k], arm, r_i, overlap))

    for wall in range(wall_first, wall_end):
        slot = wall - wall_first
        if slot < MASKED_WALLS:  # nested, so that no shift reaches 32 bits
            if (near & (wp.int32(1) << wp.int32(slot))) == 0:
                continue  # the body is far from this wall: no overlap, and its spring is already zero
        n, gap = wall_distance(wall_shape[wall], x_i, wall_origin[wall])
        overlap = r_i - gap
        if overlap <= 0.0:
            wall_spring[i, slot] = wp.vec3f(0.0, 0.0, 0.0)
            continue
        x_c = x_i - wp.vec3d(n * (r_i - 0.5 * overlap))
        v_c = sphere_v[i] + wp.cross(wp.vec3f(body_w[b_i]), wp.vec3f(x_c - x_i)) - wall_velocity[wall]
        k = pair_index(world, sphere_material[i], wall_material[wall], num_materials)
        f, s_new, fn = hertz_mindlin(n, overlap, v_c, wall_spring[i, slot], dt, pair_e_star[k], pair_g_star[k],
                                     r_i, wp.float32(body_mass[b_i]), pair_beta[k], pair_mu_s[k])
        wall_spring[i, slot] = s_new
        v_wall = wall_velocity[wall]
        if v_wall[0] != 0.0 or v_wall[1] != 0.0 or v_wall[2] != 0.0:  # a moving wall's work on the sphere, J
            wp.atomic_add(wall_work, world, wp.float64(wp.dot(f, v_wall)) * wp.float64(dt))
        if overlap > overlap_limit * r_i:
            raise_status(status, DEEP_OVERLAP, world, step[0] + segment_step, body_local[b_i])
        arm = wp.vec3f(x_c - body_x[b_i])
        force += f
        torque += wp.cross(arm, f)
        rolling += rolling_moment(pair_mu_r[k], fn, rolling_arm(pair_rolling_arm[k], arm, r_i, overlap))

    sphere_force[i] = force
    sphere_torque[i] = torque
    sphere_rolling[i] = rolling


#: :func:`sphere_contacts` with at most :data:`~warpdem.kernels_bodies.WIDE_REGISTERS` registers a thread on CUDA
#: (``Simulation(kernel_registers=128)``, the default; sm_90 then spills nothing): the same source and module options, so the
#: same arithmetic. A module of its own; a graph capture loads every module, so each device builds it once, but
#: the CPU never launches it.
sphere_contacts_wide = wp.kernel(sphere_contacts.func, name="sphere_contacts_wide", cuda_max_registers=WIDE_REGISTERS,
                                 grid_stride=False, module="unique", module_options={"enable_backward": False})


@wp.kernel
def placement_overlaps(
    grid: wp.uint64,
    sphere_x: wp.array(dtype=wp.vec3d),
    sphere_radius: wp.array(dtype=wp.float32),
    max_radius: float,
    margin: float,
    world: wp.int32,
    candidate_x: wp.array(dtype=wp.vec3d),
    candidate_radius: wp.array(dtype=wp.float32),
    candidate_attempt: wp.array(dtype=wp.int32),
    hit: wp.array(dtype=wp.int32),
):
    """Flag each attempted pose (a set of candidate spheres) that overlaps an existing sphere of
    ``world``, with ``margin`` (m) to spare for the motion since the grid was built."""
    k = wp.tid()
    x = candidate_x[k]
    r = candidate_radius[k]
    query = wp.hash_grid_query(grid, wp.vec3f(x), r + max_radius + margin, world)
    for j in query:
        if wp.length(x - sphere_x[j]) < wp.float64(r + sphere_radius[j] + margin):
            hit[candidate_attempt[k]] = 1


def launch_sphere_contacts(model: Model, state: State, dt: float, overlap_limit: float, segment_step: int = 0,
                           block: int = CONTACT_BLOCK, registers: int = WIDE_REGISTERS) -> None:
    """Every sphere's contact force, torque and rolling moment of the step (the state's step plus
    ``segment_step``): one thread per sphere, of which the first ``active_count`` compute the list's
    active spheres (the others hold zeros since the build), in blocks of ``block`` threads on CUDA. The
    active spheres are the first threads, so a smaller block spreads a few of them (one world's) over more
    multiprocessors. ``registers``: the kernel's register cap on CUDA (``kernels_bodies.KERNEL_REGISTERS``; the
    CPU runs :func:`sphere_contacts` whatever it says)."""
    m, s = model, state
    nl = s.neighbors
    kernel = sphere_contacts_wide if registers == WIDE_REGISTERS and m.device.is_cuda else sphere_contacts
    wp.launch(kernel, dim=m.num_spheres, block_dim=block, device=m.device, inputs=[
        s.status, s.step, int(segment_step), s.stale, float(dt), float(overlap_limit), int(m.num_materials),
        s.sphere_x, s.sphere_v, m.sphere_radius, m.sphere_body, m.sphere_world, m.sphere_material,
        s.body_x, s.body_w, m.body_mass, m.body_local, s.body_active, s.body_wall_mask,
        m.pair_e_star, m.pair_g_star, m.pair_beta, m.pair_mu_s, m.pair_mu_r, m.pair_rolling_arm,
        m.world_wall_start, m.wall_shape, s.wall_origin, s.wall_velocity, m.wall_material,
        nl.current, nl.count, nl.nbr, nl.spring, nl.wall_spring, nl.active, nl.active_count,
    ], outputs=[s.sphere_force, s.sphere_torque, s.sphere_rolling, s.wall_work])


class PlacementBuffers:
    """Device arrays of the placement test kept between calls (one set per number of candidate spheres): the
    candidates' centres are copied in each call; their radii and pose indices only when they change."""

    def __init__(self, device):
        self.device = device
        self._sets = {}

    def get(self, spheres: np.ndarray, radii: np.ndarray):
        """The arrays for candidate spheres (a, n, 3) of radii (n,): centres, radii, pose index, hits (zeroed)."""
        a, n = spheres.shape[:2]
        d = self.device
        entry = self._sets.get((a, n))
        if entry is None:
            entry = self._sets[(a, n)] = {
                "x": wp.empty(a * n, dtype=wp.vec3d, device=d),
                "radius": wp.empty(a * n, dtype=wp.float32, device=d),
                "attempt": wp.array(np.repeat(np.arange(a, dtype=np.int32), n), dtype=wp.int32, device=d),
                "hit": wp.empty(a, dtype=wp.int32, device=d),
                "radii": None,
            }
        if entry["radii"] is None or not np.array_equal(entry["radii"], radii):
            entry["radius"].assign(np.tile(radii, a).astype(np.float32))
            entry["radii"] = np.array(radii, copy=True)
        entry["x"].assign(np.ascontiguousarray(spheres, dtype=np.float64).reshape(-1, 3))
        entry["hit"].zero_()
        return entry["x"], entry["radius"], entry["attempt"], entry["hit"]


def launch_placement_overlaps(model: Model, state: State, grid: wp.HashGrid, world: int, spheres: np.ndarray,
                              radii: np.ndarray, buffers: PlacementBuffers | None = None) -> np.ndarray:
    """Which of the attempted poses (candidate spheres (a, n, 3), m; radii (n,), m) overlap an existing
    sphere of ``world``, by ``grid`` built on the current spheres, with a margin of 5 % of the smallest
    radius. ``buffers`` keeps the device arrays between calls (without it they are made for this call).
    Returns a (a,) bool array."""
    d = model.device
    x, radius, attempt, hit = (buffers or PlacementBuffers(d)).get(spheres, radii)
    wp.launch(placement_overlaps, dim=len(attempt), device=d, inputs=[
        grid.id, state.sphere_x, model.sphere_radius, float(model.max_radius), float(0.05 * model.min_radius),
        int(world), x, radius, attempt], outputs=[hit])
    return hit.numpy().astype(bool)
