"""The sphere neighbour list (a Verlet list with a skin) and the contact history that lives in it.

Every sphere keeps, in its row of the list, the spheres of other bodies of its world whose
surfaces were closer than ``skin`` (m) when the list was built, sorted by sphere index, and beside
each its tangential displacement (m). The list is rebuilt (grid build, then one query per sphere)
when some sphere has moved more than a quarter of ``skin`` since the last build, at the start of
the next segment of steps (the host launches steps in segments, each starting with a grid build,
so that a captured graph holds no data-dependent allocation; with ``Simulation(grid_on_demand=True)``
the grid build and the list build sit in a conditional node on ``rebuild`` instead, so a segment with
no rebuild due builds nothing). No pair that was outside the list
can come into contact before some sphere has moved half the skin; a step that finds a sphere
beyond 0.45 ``skin`` stops before its contacts and the host rebuilds the list and redoes it
(0.05 ``skin`` is left for rounding). Row i is sphere i's (a body's spheres are consecutive, so the
threads of a warp in the contact kernel read one stem's neighbouring words and share its body-level
wall test), stored column-major (slot, row); the build queries the grid in its cell order (threads of a
warp look up nearby cells) and writes each sphere's row. Two copies of the list alternate: a build reads
the current one (carrying each pair's displacement over) and writes the other; ``current[0]`` on
the device says which is live, so a captured step never depends on a host-side swap.

Because each row is sorted and a pair's displacement is zero whenever it is not touching, the
forces of a step depend only on which pairs touch, never on when the list was last built: a run
gives the same result bit for bit whatever its rebuild schedule (alone or batched, resumed or not).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import warp as wp

wp.set_module_options({"enable_backward": False})

from .kernels_status import CONTACT_OVERFLOW, OK, raise_status, tile_block
from .kernels_walls import WallShape, wall_distance

if TYPE_CHECKING:
    from .model import Model
    from .state import State

__all__ = ["ACTIVE_BLOCK", "build_neighbors", "finish_build", "grid_points", "launch_build_grid", "launch_rebuild", "list_active"]


@wp.func
def carried_spring(nbr: wp.array3d(dtype=wp.int32), spring: wp.array3d(dtype=wp.vec3f), p: wp.int32, row: wp.int32,
                   count: wp.int32, partner: wp.int32):
    """The displacement stored for ``partner`` in row ``row`` of copy ``p`` (zero if absent); rows are sorted."""
    for k in range(count):
        j = nbr[p, k, row]
        if j == partner:
            return spring[p, k, row]
        if j > partner:
            break
    return wp.vec3f(0.0, 0.0, 0.0)


@wp.kernel
def build_neighbors(
    grid: wp.uint64,
    status: wp.array(dtype=wp.int32),
    step: wp.array(dtype=wp.int32),
    current: wp.array(dtype=wp.int32),
    rebuild: wp.array(dtype=wp.int32),
    skin: float,
    max_radius: float,
    sphere_x: wp.array(dtype=wp.vec3d),
    sphere_x32: wp.array(dtype=wp.vec3f),
    sphere_radius: wp.array(dtype=wp.float32),
    sphere_body: wp.array(dtype=wp.int32),
    sphere_world: wp.array(dtype=wp.int32),
    body_local: wp.array(dtype=wp.int32),
    body_active: wp.array(dtype=wp.int32),
    body_x: wp.array(dtype=wp.vec3d),
    body_q: wp.array(dtype=wp.quatd),
    count: wp.array2d(dtype=wp.int32),
    nbr: wp.array3d(dtype=wp.int32),
    spring: wp.array3d(dtype=wp.vec3f),
    body_x_ref: wp.array(dtype=wp.vec3d),
    body_q_ref: wp.array(dtype=wp.quatd),
    body_moved: wp.array(dtype=wp.float64),
    needed: wp.array(dtype=wp.int32),
):
    """If ``rebuild[0]`` is raised: write the list of copy 1 - current[0] from the grid just built,
    carrying displacements over from copy current[0], and keep each body's pose (thread t keeps body
    t's: the spheres' positions follow from it, for the next rebuild test); a row with more neighbours
    than slots flags CONTACT_OVERFLOW. Launched over the larger of the sphere and body counts."""
    t = wp.tid()
    if status[0] != OK or rebuild[0] == 0:
        return
    if t < body_x.shape[0]:  # (a build that overflows leaves these written: the list is then replaced, State.grow)
        body_x_ref[t] = body_x[t]
        body_q_ref[t] = body_q[t]
        body_moved[t] = wp.float64(0.0)
    if t >= sphere_x.shape[0]:
        return
    i = wp.hash_grid_point_id(grid, t)
    old = current[0]
    new = 1 - old
    capacity = nbr.shape[1]
    b_i = sphere_body[i]
    if body_active[b_i] == 0:
        count[new, i] = 0
        return
    x_i = sphere_x[i]
    r_i = sphere_radius[i]
    n_old = count[old, i]
    n = int(0)
    query = wp.hash_grid_query(grid, sphere_x32[i], r_i + max_radius + skin, sphere_world[i])
    for j in query:
        if sphere_body[j] == b_i:
            continue
        if r_i + sphere_radius[j] + skin - wp.float32(wp.length(x_i - sphere_x[j])) <= 0.0:
            continue  # (with skin = 0 this is exactly the contact kernel's test for touching)
        if n < capacity:
            s = carried_spring(nbr, spring, old, i, n_old, j)
            k = n
            while k > 0:  # insertion keeps the row sorted by sphere index
                if nbr[new, k - 1, i] < j:
                    break
                nbr[new, k, i] = nbr[new, k - 1, i]
                spring[new, k, i] = spring[new, k - 1, i]
                k -= 1
            nbr[new, k, i] = j
            spring[new, k, i] = s
        n += 1
    count[new, i] = wp.min(n, capacity)
    if n > capacity:
        wp.atomic_max(needed, 0, n)
        raise_status(status, CONTACT_OVERFLOW, sphere_world[i], step[0], body_local[b_i])


#: threads of a block of :func:`list_active` on CUDA (one on the CPU): a block appends its active spheres
#: with one atomic, in sphere order
ACTIVE_BLOCK = 256


@wp.kernel
def list_active(
    status: wp.array(dtype=wp.int32),
    current: wp.array(dtype=wp.int32),
    rebuild: wp.array(dtype=wp.int32),
    skin: float,
    count: wp.array2d(dtype=wp.int32),
    sphere_x: wp.array(dtype=wp.vec3d),
    sphere_radius: wp.array(dtype=wp.float32),
    sphere_world: wp.array(dtype=wp.int32),
    sphere_body: wp.array(dtype=wp.int32),
    body_active: wp.array(dtype=wp.int32),
    world_wall_start: wp.array(dtype=wp.int32),
    wall_shape: wp.array(dtype=WallShape),
    wall_origin: wp.array(dtype=wp.vec3d),
    active: wp.array2d(dtype=wp.int32),
    active_count: wp.array(dtype=wp.int32),
    sphere_on: wp.array(dtype=wp.int32),
    wall_origin_ref: wp.array(dtype=wp.vec3d),
    wall_spring: wp.array2d(dtype=wp.vec3f),
    sphere_force: wp.array(dtype=wp.vec3f),
    sphere_torque: wp.array(dtype=wp.vec3f),
    sphere_rolling: wp.array(dtype=wp.float32),
):
    """After a successful build (``rebuild[0]`` raised, the status clear): the spheres of the new copy
    1 - current[0] that the contact kernel must compute until the next build, appended to its ``active``
    row (and 1 in ``sphere_on``, 0 for the others), and each wall's pose at the build into ``wall_origin_ref``. Thread t of the launch (block-major)
    looks at sphere t and wall t; a block's active spheres go in in sphere order at an offset that one
    atomic per block reserves (blocks of one thread on the CPU, where blocks run in turn: the whole row is
    then in sphere order).

    A sphere is active if its body exists (``body_active``: a retired world's piles lie on their floors, not
    parked far away) and its row lists a neighbour or it lies within ``skin`` (m) of a wall of its
    world: r + skin - gap > 0, the contact kernel's test r - gap > 0 for touching with the skin added
    (with skin 0 the same test). Until the next build no sphere moves 0.45 skin and no wall 0.45 skin
    from where the build saw them (a farther one stops the step, which the host redoes after a rebuild),
    so an inactive sphere touches nothing: the contact kernel would write it a zero force, torque and
    rolling moment and zero wall displacements, and this kernel writes them once instead. So the results
    are those of computing every sphere, to the bit (each sphere's sums are its own thread's, in its own
    order)."""
    block, lane = wp.tid()
    if status[0] != OK or rebuild[0] == 0:  # the same for the whole launch
        return
    t = block * wp.block_dim() + lane
    if t < wall_origin.shape[0]:
        wall_origin_ref[t] = wall_origin[t]
    new = 1 - current[0]
    on = wp.int32(0)
    if t < sphere_x.shape[0]:
        world = sphere_world[t]
        first = world_wall_start[world]
        end = world_wall_start[world + 1]
        if body_active[sphere_body[t]] == 0:
            on = 0
        elif count[new, t] > 0:
            on = 1
        else:
            x = sphere_x[t]
            reach = sphere_radius[t] + skin
            for wall in range(first, end):
                _n, gap = wall_distance(wall_shape[wall], x, wall_origin[wall])
                if reach - gap > 0.0:
                    on = 1
        sphere_on[t] = on
        if on == 0:
            sphere_force[t] = wp.vec3f(0.0, 0.0, 0.0)
            sphere_torque[t] = wp.vec3f(0.0, 0.0, 0.0)
            sphere_rolling[t] = 0.0
            for wall in range(first, end):
                wall_spring[t, wall - first] = wp.vec3f(0.0, 0.0, 0.0)
    flags = wp.tile(on)
    offset = wp.untile(wp.tile_scan_exclusive(flags))
    total = wp.tile_sum(flags)[0]
    reserved = wp.int32(0)
    if lane == 0 and total > 0:
        reserved = wp.atomic_add(active_count, new, total)
    start = wp.tile_sum(wp.tile(reserved))[0]  # thread 0's offset, to every thread of the block
    if on != 0:
        active[new, start + offset] = t


@wp.kernel
def finish_build(status: wp.array(dtype=wp.int32), current: wp.array(dtype=wp.int32),
                 rebuild: wp.array(dtype=wp.int32), builds: wp.array(dtype=wp.int32),
                 active_count: wp.array(dtype=wp.int32)):
    """Make the new copy live and clear the rebuild flag, unless the build failed (then the old copy
    stays live and the flag stays up, so the redone step builds again); empty the copy that is not live,
    for the next build's active spheres."""
    if status[0] == OK and rebuild[0] != 0:
        current[0] = 1 - current[0]
        rebuild[0] = 0
        builds[0] = builds[0] + 1
    active_count[1 - current[0]] = 0


@wp.kernel
def grid_points(sphere_x: wp.array(dtype=wp.vec3d), sphere_x32: wp.array(dtype=wp.vec3f)):
    """The grid's points: each sphere's current position in float32 (m). Written only before a grid build
    (the step itself reads the float64 positions), so a step writes 12 B a sphere fewer."""
    s = wp.tid()
    sphere_x32[s] = wp.vec3f(sphere_x[s])


def launch_build_grid(model: Model, state: State, grid: wp.HashGrid, cell_size: float) -> None:
    """The hash grid (cells of ``cell_size`` m, one group a world) on the spheres' current positions."""
    if model.num_spheres:
        wp.launch(grid_points, dim=model.num_spheres, device=model.device, inputs=[state.sphere_x],
                  outputs=[state.sphere_x32])
    grid.build(state.sphere_x32, cell_size, groups=state.sphere_group)


def launch_rebuild(model: Model, state: State, grid: wp.HashGrid, cell_size: float, skin: float) -> None:
    """The grid on the current spheres, then, if the device asks for it, the other copy of the
    neighbour list from it (pairs closer than ``skin``, m) with its active spheres."""
    m, s = model, state
    nl = s.neighbors
    launch_build_grid(m, s, grid, cell_size)
    wp.launch(build_neighbors, dim=max(m.num_spheres, m.num_bodies), device=m.device, inputs=[
        grid.id, s.status, s.step, nl.current, nl.rebuild, float(skin), float(m.max_radius),
        s.sphere_x, s.sphere_x32, m.sphere_radius, m.sphere_body, m.sphere_world, m.body_local, s.body_active,
        s.body_x, s.body_q,
    ], outputs=[nl.count, nl.nbr, nl.spring, nl.body_x_ref, nl.body_q_ref, nl.body_moved, s.needed])
    block = tile_block(m.device, ACTIVE_BLOCK)
    wp.launch_tiled(list_active, dim=[-(-max(m.num_spheres, m.num_walls) // block)], block_dim=block,
                    device=m.device, inputs=[
        s.status, nl.current, nl.rebuild, float(skin), nl.count, s.sphere_x, m.sphere_radius, m.sphere_world,
        m.sphere_body, s.body_active, m.world_wall_start, m.wall_shape, s.wall_origin,
    ], outputs=[nl.active, nl.active_count, nl.sphere_on, s.wall_origin_ref, nl.wall_spring, s.sphere_force,
                s.sphere_torque,
                s.sphere_rolling])
    wp.launch(finish_build, dim=1, device=m.device, inputs=[s.status, nl.current],
              outputs=[nl.rebuild, nl.builds, nl.active_count])
