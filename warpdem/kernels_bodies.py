"""Rigid-body kernels: the walls' and spheres' poses at a step's start (one kernel), the integration of
the bodies, the creation of factory bodies, and each world's highest sphere top.

Body state is float64 (positions, quaternions (x, y, z, w), velocities, world-frame angular
velocities); the per-sphere forces come in float32 and are summed per body in float64.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import warp as wp

# No floating-point contraction (FMA fusion) in this module: the same formula is compiled in two kernels (a sphere's
# place_sphere and a wall's wall_origin_at, at a segment's first step in spheres_from_bodies and at its later steps
# in integrate_bodies), and CUDA's compiler fused them differently there (integrate_bodies hoists the rotation's
# 2 w^2 - 1 out of its loop and then fuses x c instead of q d: PTX of 2026-12-20), so a sphere's bits depended on
# where a segment began, and with it on the batch beside it. The CPU build fuses nothing, and its bits stay.
wp.set_module_options({"enable_backward": False, "fuse_fp": False})

from ._checks import integer
from .kernels_status import NON_FINITE, OK, RUNAWAY_SPEED, STALE_NEIGHBORS, raise_status
from .kernels_walls import WallMotion, WallShape, move_wall, wall_distance, wall_motion, wall_origin_at

if TYPE_CHECKING:
    from .model import Model
    from .state import State

#: threads summing one body's sphere forces (on CUDA; one on the CPU): the default of
#: ``Simulation(body_block=...)``
BODY_BLOCK = 64
#: the block sizes ``Simulation(body_block=...)`` accepts: whole warps, up to CUDA's 1024 threads a block
#: (above :data:`SUM_LANES`, multiples of it)
BODY_BLOCK_RANGE = (32, 1024)
#: lanes that sum a body's sphere forces on CUDA: lane j adds spheres j, j + 64, ... in turn, then a tree
#: adds the lanes. A wider block loads more spheres at once but sums them in this order, so every block of
#: 64 threads or more gives the same bits (a block of 32 has 32 lanes, its own order)
SUM_LANES = 64
#: registers a thread of the two heavy kernels (sphere_contacts, integrate_bodies) may use on CUDA with
#: ``Simulation(kernel_registers=64)``: twice the threads a multiprocessor, but sm_90 spills 144 and 88 B a thread
CUDA_REGISTERS = 64
#: registers a thread of the two heavy kernels' wide variants, the default of ``Simulation(kernel_registers=...)``:
#: sm_90 then spills nothing (128 and 115 registers, no stack). Measured on an H100 (docs/performance.md,
#: 2026-12-22) it is faster at every batch from 1 to 64 paper worlds (one world 9 %, sixteen 8 %); on an H200 one
#: world 9 % faster, sixteen 2 % slower
WIDE_REGISTERS = 128
#: the register caps ``Simulation(kernel_registers=...)`` accepts
KERNEL_REGISTERS = (CUDA_REGISTERS, WIDE_REGISTERS)
#: 32-bit registers a CUDA block may hold (compute capability 5.0 to 9.0): a block of B threads at a cap of R
#: registers launches only if B x R fits, so the wide kernels take blocks of at most 512 threads (1024 at 64)
BLOCK_REGISTERS = 65536
#: walls of a world the body-level wall test covers (bits of ``body_wall_mask``); later walls are
#: always checked sphere by sphere
MASKED_WALLS = 31
#: a body-level wall mask with every wall near (checked sphere by sphere)
ALL_WALLS = -1


def checked_body_block(value, name: str = "body_block", neutral: bool = False) -> int:
    """``value`` as a block size for :func:`integrate_bodies` (threads a body): whole warps in
    :data:`BODY_BLOCK_RANGE` and above :data:`SUM_LANES` a multiple of it, or ValueError naming ``name``. With
    ``neutral`` it must also be at least :data:`SUM_LANES`, so that it sums a body's forces in the default's
    lanes and leaves the bits as they are."""
    block = integer(name, value, *BODY_BLOCK_RANGE)
    if block % 32 or (block > SUM_LANES and block % SUM_LANES):
        raise ValueError(f"{name} must be a multiple of 32 (whole warps) in [{BODY_BLOCK_RANGE[0]}, "
                         f"{BODY_BLOCK_RANGE[1]}], and above {SUM_LANES} a multiple of {SUM_LANES} (the lanes "
                         f"that sum a body's forces), got {block}")
    if neutral and block < SUM_LANES:
        raise ValueError(f"{name} must be >= {SUM_LANES} here, got {block} (a block of fewer threads sums a "
                         f"body's forces in another order, so it changes the bits)")
    return block


def checked_kernel_registers(value, name: str = "kernel_registers") -> int:
    """``value`` as the register cap of the two heavy kernels on CUDA, one of :data:`KERNEL_REGISTERS`, or
    ValueError naming ``name``. The cap sets how the compiler keeps a thread's values (in registers or spilled
    to local memory) and how many threads a multiprocessor holds, never the arithmetic."""
    registers = integer(name, value)
    if registers not in KERNEL_REGISTERS:
        raise ValueError(f"{name} must be {WIDE_REGISTERS} (the default: no spills) or {CUDA_REGISTERS} (twice the "
                         f"threads a multiprocessor), got {registers}")
    return registers


def checked_block_registers(block: int, registers: int, name: str) -> int:
    """``block`` (threads a block of a heavy kernel, already checked) if ``block`` threads at ``registers``
    registers each fit a CUDA block's :data:`BLOCK_REGISTERS`, or ValueError naming ``name`` and the largest block
    that does. Checked on every device, so that a setting that runs on the CPU also launches on CUDA (a block of
    1024 at 128 registers fails there with "too many resources requested for launch" when its graph is made)."""
    if block * registers > BLOCK_REGISTERS:
        raise ValueError(f"{name} must be <= {BLOCK_REGISTERS // registers} at kernel_registers={registers} (a CUDA "
                         f"block holds {BLOCK_REGISTERS:,} registers; kernel_registers={CUDA_REGISTERS} allows "
                         f"{BLOCK_REGISTERS // CUDA_REGISTERS}), got {block}")
    return block


def sum_lanes(device, block: int) -> int:
    """The lanes that sum a body's forces with blocks of ``block`` threads on ``device`` (a Warp device): on
    CUDA, and on the CPU with Warp's CPU blocks on (``wp.config.enable_cpu_blocks``), the block up to
    :data:`SUM_LANES`; otherwise 1 (the CPU's one thread a body). Equal lanes, equal bits."""
    if device.is_cuda or wp.config.enable_cpu_blocks:
        return min(int(block), SUM_LANES)
    return 1


class vec7d(wp.types.vector(length=7, dtype=wp.float64)):
    """A body's force (3), torque (3) and rolling moment (1) sums, float64."""

__all__ = ["ALL_WALLS", "BODY_BLOCK", "BODY_BLOCK_RANGE", "MASKED_WALLS", "SUM_LANES", "activate_bodies", "checked_body_block", "checked_kernel_registers", "sum_lanes", "integrate_bodies", "integrate_bodies_wide", "launch_activate_bodies", "launch_integrate_bodies", "launch_retire_bodies", "retire_bodies",
           "launch_sphere_tops", "launch_spheres_from_bodies", "moved_bound", "moved_since_build", "place_sphere", "sphere_tops",
           "spheres_from_bodies"]


@wp.func
def place_sphere(x: wp.vec3d, q: wp.quatd, v: wp.vec3d, w: wp.vec3d, local: wp.vec3d):
    """A sphere's centre x_s = X + R(q) p_local (m) and velocity v_s = V + w x (x_s - X) (m/s, float32) on a
    body at pose (x, q) moving with (v, w): the one formula of both kernels that place spheres."""
    arm = wp.quat_rotate(q, local)
    return x + arm, wp.vec3f(v + wp.cross(w, arm))


@wp.func
def moved_since_build(xs: wp.vec3d, x_ref: wp.vec3d, q_ref: wp.quatd, local: wp.vec3d):
    """How far (m, float64: a creep below float32 resolution still counts) a sphere at ``xs`` is from where
    its body's pose at the list's build (x_ref, q_ref) put it."""
    return wp.length(xs - (x_ref + wp.quat_rotate(q_ref, local)))


@wp.func
def wall_moved(w: wp.int32, origin: wp.array(dtype=wp.vec3d), origin_ref: wp.array(dtype=wp.vec3d)):
    """How far (m) wall ``w``'s stored pose has moved from where the list's last build saw it."""
    return wp.length(origin[w] - origin_ref[w])


@wp.func
def past_skin(moved: wp.float64, soon: wp.float64, late: wp.float64, rebuild: wp.array(dtype=wp.int32)):
    """The rebuild test of one sphere or wall that has ``moved`` (m) since the list's build: beyond ``soon``
    it raises ``rebuild`` (the next segment rebuilds the list); returns whether it is beyond ``late`` too
    (the list may miss a contact: the step must stop)."""
    if moved > soon:
        rebuild[0] = 1
        return moved > late
    return False


@wp.kernel
def spheres_from_bodies(
    status: wp.array(dtype=wp.int32),
    body_x: wp.array(dtype=wp.vec3d),
    body_q: wp.array(dtype=wp.quatd),
    body_v: wp.array(dtype=wp.vec3d),
    body_w: wp.array(dtype=wp.vec3d),
    sphere_body: wp.array(dtype=wp.int32),
    sphere_local: wp.array(dtype=wp.vec3d),
    body_x_ref: wp.array(dtype=wp.vec3d),
    body_q_ref: wp.array(dtype=wp.quatd),
    body_moved: wp.array(dtype=wp.float64),
    soon: wp.float64,
    late: wp.float64,
    step: wp.array(dtype=wp.int32),
    segment_step: wp.int32,
    in_step: wp.int32,
    dt: wp.float64,
    motion: WallMotion,
    wall_origin_ref: wp.array(dtype=wp.vec3d),
    sphere_x: wp.array(dtype=wp.vec3d),
    sphere_v: wp.array(dtype=wp.vec3f),
    rebuild: wp.array(dtype=wp.int32),
    wall_origin: wp.array(dtype=wp.vec3d),
    wall_velocity: wp.array(dtype=wp.vec3f),
):
    """The step's first kernel: every wall's pose and velocity at the step (threads below the wall count,
    :func:`kernels_walls.move_wall`), then every sphere's x_s = X + R(q) p_local (m),
    v_s = V + w x (x_s - X) (m/s) (launched over the larger of the two counts). The step is
    ``step[0] + segment_step``: the clock advances once a segment (:func:`kernels_status.advance_clock`).
    A segment runs this kernel at its first step only (``in_step`` set: nothing is done once a step has
    failed); the later steps get their spheres from the step before (:func:`integrate_bodies`). The
    host runs it (``in_step`` 0, whatever the status) to bring the spheres and walls to the bodies and the
    clock, after a failure too.

    A sphere farther than ``soon`` (m) from where the neighbour list was built (where its body's pose at
    the build puts it, computed as above, so the same bits as its position then) raises ``rebuild`` (the
    next segment of steps rebuilds it); farther than ``late`` (m) the list may miss a contact, so the
    step stops with STALE_NEIGHBORS and the host rebuilds the list and redoes it. A sphere is measured
    only where its body's ``body_moved`` bound (m, :func:`moved_bound`) exceeds ``soon``: elsewhere no
    sphere of the body can have moved that far, so the test would find nothing, and a settled bed's
    step skips it for nearly every sphere. A wall that has moved farther than ``soon`` or ``late`` from
    its pose at the build does the same (the list's active spheres are those near the walls as they were,
    :func:`kernels_neighbors.list_active`)."""
    s = wp.tid()
    if in_step != 0 and status[0] != OK:  # after a failed step the walls stay at its pose, the clock at its step
        return
    now = step[0] + segment_step
    if s < wall_origin.shape[0]:
        move_wall(s, now, dt, motion, wall_origin, wall_velocity)
        if past_skin(wall_moved(s, wall_origin, wall_origin_ref), soon, late, rebuild):
            raise_status(status, STALE_NEIGHBORS, 0, now, s)
    if s >= sphere_body.shape[0]:
        return
    b = sphere_body[s]
    local = sphere_local[s]
    x, v = place_sphere(body_x[b], body_q[b], body_v[b], body_w[b], local)
    sphere_x[s] = x
    sphere_v[s] = v
    if body_moved[b] > soon:
        if past_skin(moved_since_build(x, body_x_ref[b], body_q_ref[b], local), soon, late, rebuild):
            raise_status(status, STALE_NEIGHBORS, 0, now, s)


@wp.func
def next_flag(flags: wp.array(dtype=wp.int32), s: wp.int32, end: wp.int32):
    """``flags[s]``, or 0 past ``end`` (a strided loop's next element, read ahead)."""
    if s < end:
        return flags[s]
    return wp.int32(0)


@wp.func
def next_local(sphere_local: wp.array(dtype=wp.vec3d), s: wp.int32, end: wp.int32):
    """``sphere_local[s]`` (m), or a zero past ``end`` (a strided loop's next element, read ahead)."""
    if s < end:
        return sphere_local[s]
    return wp.vec3d()


@wp.func
def sphere_sums(sphere_force: wp.array(dtype=wp.vec3f), sphere_torque: wp.array(dtype=wp.vec3f),
                sphere_rolling: wp.array(dtype=wp.float32), s: wp.int32):
    """Sphere ``s``'s force (N), torque (N m) and rolling moment (N m) as one float64 7-vector."""
    f = sphere_force[s]
    t = sphere_torque[s]
    return vec7d(wp.float64(f[0]), wp.float64(f[1]), wp.float64(f[2]), wp.float64(t[0]), wp.float64(t[1]),
                 wp.float64(t[2]), wp.float64(sphere_rolling[s]))


@wp.func
def strided_sums(sphere_force: wp.array(dtype=wp.vec3f), sphere_torque: wp.array(dtype=wp.vec3f),
                 sphere_rolling: wp.array(dtype=wp.float32), s: wp.int32, end: wp.int32):
    """:func:`sphere_sums` of sphere ``s``, or zeros past ``end`` (a strided loop's element that may lie past the
    body's spheres). Past the end it loads the body's last sphere and scales it by 0 (a select would let the
    compiler put the load behind a branch, where each stride's load waits for the one before); the product is
    +-0.0, and adding either to a sum changes no bit of it. A sphere's sums are finite while the run goes on
    (a body's non-finite sums stop the run in this launch, and the scaled sphere is the body's own)."""
    inside = wp.float64(0.0)
    if s < end:
        inside = wp.float64(1.0)
    return sphere_sums(sphere_force, sphere_torque, sphere_rolling, wp.min(s, end - 1)) * inside


@wp.func
def moved_bound(x: wp.vec3d, q: wp.quatd, x_ref: wp.vec3d, q_ref: wp.quatd, extent: wp.float64):
    """An upper bound (m) on how far any sphere centre of a body at pose (x, q) lies from where the pose
    (x_ref, q_ref) put it: |x - x_ref| + 2 sin(theta / 2) ``extent``, theta the angle of the rotation
    from q_ref to q (|R p - p| = 2 sin(theta / 2) |p_perp| <= 2 sin(theta / 2) |p|), plus a margin
    of about a hundred float64 roundings of the positions (m), above the rounding of both the bound
    and the distance it stands for (a rotation of one rounding moves a sphere by more than 1e-15
    ``extent``). ``extent`` (m) bounds |p| over the body's spheres."""
    r = q * wp.quat_inverse(q_ref)
    sin_half = wp.length(wp.vec3d(r[0], r[1], r[2]))
    eps = wp.float64(1.0e-14) * (wp.length(x) + wp.length(x_ref) + extent + wp.float64(1.0e-3))
    return wp.length(x - x_ref) + wp.float64(2.0) * sin_half * extent + eps


@wp.func
def resist_rolling(w_body: wp.vec3d, moment: wp.float64, inv_inertia: wp.vec3d, dt: wp.float64):
    """Apply a rolling moment of magnitude ``moment`` (N m) against the spin, never reversing it.

    The direction is that of the angular velocity the step would give without rolling resistance;
    the angular impulse is limited so the spin component along that direction ends at >= 0.
    """
    speed = wp.length(w_body)
    if moment <= wp.float64(0.0) or speed <= wp.float64(0.0):
        return w_body
    u = w_body / speed
    dw = wp.cw_mul(u, inv_inertia) * (moment * dt)
    along = wp.dot(dw, u)
    scale = wp.min(wp.float64(1.0), speed / along)
    return w_body - dw * scale


# At most 64 registers a thread on CUDA: see kernels_contact.sphere_contacts.
# no grid-stride loop (a block a body, every block launched): sm_90 stack 128 -> 88 B, STL 44 -> 24
@wp.kernel(cuda_max_registers=CUDA_REGISTERS, grid_stride=False)
def integrate_bodies(
    status: wp.array(dtype=wp.int32),
    step: wp.array(dtype=wp.int32),
    segment_step: wp.int32,
    dt: wp.float64,
    max_speed: wp.float64,
    body_sphere_start: wp.array(dtype=wp.int32),
    body_world: wp.array(dtype=wp.int32),
    body_local: wp.array(dtype=wp.int32),
    body_active: wp.array(dtype=wp.int32),
    body_mass: wp.array(dtype=wp.float64),
    body_inertia: wp.array(dtype=wp.vec3d),
    body_extent: wp.array(dtype=wp.float64),
    world_gravity: wp.array(dtype=wp.vec3d),
    sphere_force: wp.array(dtype=wp.vec3f),
    sphere_torque: wp.array(dtype=wp.vec3f),
    sphere_rolling: wp.array(dtype=wp.float32),
    sphere_on: wp.array(dtype=wp.int32),
    world_wall_start: wp.array(dtype=wp.int32),
    wall_shape: wp.array(dtype=WallShape),
    motion: WallMotion,
    wall_margin: wp.float64,
    body_x_ref: wp.array(dtype=wp.vec3d),
    body_q_ref: wp.array(dtype=wp.quatd),
    wall_origin_ref: wp.array(dtype=wp.vec3d),
    next_spheres: wp.int32,
    sphere_local: wp.array(dtype=wp.vec3d),
    soon: wp.float64,
    late: wp.float64,
    body_x: wp.array(dtype=wp.vec3d),
    body_q: wp.array(dtype=wp.quatd),
    body_v: wp.array(dtype=wp.vec3d),
    body_w: wp.array(dtype=wp.vec3d),
    body_wall_mask: wp.array(dtype=wp.int32),
    body_moved: wp.array(dtype=wp.float64),
    sphere_x: wp.array(dtype=wp.vec3d),
    sphere_v: wp.array(dtype=wp.vec3f),
    rebuild: wp.array(dtype=wp.int32),
    stale: wp.array(dtype=wp.int32),
    wall_origin: wp.array(dtype=wp.vec3d),
    wall_velocity: wp.array(dtype=wp.vec3f),
):
    """Semi-implicit Euler for translation; Euler's equations with the gyroscopic term in the
    principal frame, then the rolling resistance, then q <- normalize(q + dt/2 (w, 0) q). The step is
    ``step[0] + segment_step``.

    Then the body-level wall test for the next step: bit k of ``body_wall_mask`` is set unless the new
    centre of mass lies farther than the body's extent + ``wall_margin`` + this step's displacement
    |v| dt (m) from the world's wall k. A distance to a wall changes no faster than the point it is
    measured from, so a clear bit means that no sphere of the body touches wall k in the next step
    (the spheres sit at this pose then, the wall moves less than ``wall_margin``) and that none
    touched it in this one (so its wall spring is already zero); ``sphere_contacts`` skips the walls
    whose bit is clear, which changes no result. ``body_moved`` gets the bound of :func:`moved_bound`
    between the new pose and the pose at the last list build, for the next rebuild test.

    With ``next_spheres`` set, the kernel also does the next step's first work, which
    :func:`spheres_from_bodies` does at a segment's start: block 0 moves the walls to the next step,
    and each block's threads place the body's active spheres (``sphere_on``) at the new pose (the same
    arithmetic, so the same bits) with the rebuild test against ``soon`` and ``late`` (m), block 0 that of
    the walls. The other spheres are placed again at the next segment's start: until then nothing reads
    them (the contact kernel reads active spheres, whose listed partners are active too, and the host places
    every sphere before it reads any), and the rebuild test measures them where their body may have moved
    ``soon``. The body's force sums read every sphere, five strides at a time: the inactive ones hold zeros (adding
    +0.0 to a sum that starts at +0.0 changes no bit). A sphere or wall beyond ``late`` sets
    ``stale``, and the next step's contacts then stop with STALE_NEIGHBORS (raised here, the status
    would keep other blocks of this step from committing their bodies). The wall test reads the walls'
    poses at this step from their motion (:func:`kernels_walls.wall_origin_at`), since block 0 is moving
    the stored ones.

    Launched tiled, one block per body: the first :data:`SUM_LANES` threads sum strided parts of the
    body's spheres (lane j: spheres j, j + 64, ... in turn) and a tile reduction adds the parts (a fixed
    order, so runs repeat exactly). A block of more threads loads a round of ``block_dim`` spheres at once
    and hands them to the lanes through a tile, in the same order, so it gives the same bits as a block of
    64 sooner; a block of 32 sums in 32 lanes. On the CPU the block is one thread and the sum runs in
    sphere order. Thread 0 alone reads the status,
    integrates and writes the body (the status may be raised during the launch, and every thread of
    a block must reach the tile operations). Whether it committed the new pose reaches the block's
    threads through a second reduction, one integer a thread, whose barrier also orders thread 0's
    writes before the other threads read the new pose from the body's arrays (they read nothing of
    the body before it: thread 0 may be overwriting it).
    """
    b, lane = wp.tid()
    now = step[0] + segment_step
    if next_spheres != 0 and b == 0 and status[0] == OK:
        k = lane
        while k < wall_origin.shape[0]:
            move_wall(k, now + 1, dt, motion, wall_origin, wall_velocity)
            if past_skin(wall_moved(k, wall_origin, wall_origin_ref), soon, late, rebuild):
                stale[0] = 1
            k += wp.block_dim()
    if body_active[b] == 0:  # the same for the whole block, and fixed during the launch
        return
    part = vec7d()  # force (N), torque (N m), rolling moment (N m): one reduction for the three sums
    first_sphere = body_sphere_start[b]
    end = body_sphere_start[b + 1]
    if wp.block_dim() <= SUM_LANES:  # the same for the whole block
        # lane j adds spheres j, j + block_dim, ... in turn, five strides at a time (a paper stem's 308 spheres are
        # five strides of 64), whose loads are in flight together: one memory latency for five spheres, not one a
        # sphere. Every sphere is read: one that is off holds zeros until the next build
        # (kernels_neighbors.list_active writes them), as does a stride past the body's end (strided_sums), and
        # adding +0.0 changes no bit of a sum that starts at +0.0 (a round-to-nearest sum from +0.0 is never
        # -0.0), so this is the sum over the active spheres alone, to the bit
        stride = wp.block_dim()
        s = first_sphere + lane
        while s < end:
            a = strided_sums(sphere_force, sphere_torque, sphere_rolling, s, end)
            c = strided_sums(sphere_force, sphere_torque, sphere_rolling, s + stride, end)
            d = strided_sums(sphere_force, sphere_torque, sphere_rolling, s + 2 * stride, end)
            e = strided_sums(sphere_force, sphere_torque, sphere_rolling, s + 3 * stride, end)
            f = strided_sums(sphere_force, sphere_torque, sphere_rolling, s + 4 * stride, end)
            part += a
            part += c
            part += d
            part += e
            part += f
            s += 5 * stride
    else:
        # a wider block loads a round of block_dim spheres at once, and lane j < SUM_LANES adds the round's
        # spheres j, j + SUM_LANES, ... in turn: the order of a block of SUM_LANES, so the same bits
        base = first_sphere
        while base < end:  # the same for the whole block: every thread reaches the tile
            s = base + lane
            mine = vec7d()  # a zero where there is no sphere or it is off: adding it changes no bit
            if s < end:
                if sphere_on[s] != 0:
                    mine = sphere_sums(sphere_force, sphere_torque, sphere_rolling, s)
            round_sums = wp.tile(mine, preserve_type=True)
            if lane < SUM_LANES:
                k = lane
                while k < wp.block_dim():
                    part += wp.tile_extract(round_sums, k)
                    k += SUM_LANES
            base += wp.block_dim()
    # the lanes past SUM_LANES hold zeros, which leave the tree of the first SUM_LANES' sums exact
    total = wp.tile_sum(wp.tile(part, preserve_type=True))[0]
    force = wp.vec3d(total[0], total[1], total[2])
    torque = wp.vec3d(total[3], total[4], total[5])
    rolling = total[6]
    committed = wp.int32(0)  # thread 0's: 1 where it wrote the body's new pose
    if lane == 0 and status[0] == OK:
        m = body_mass[b]
        v = body_v[b] + (force / m + world_gravity[body_world[b]]) * dt
        x = body_x[b] + v * dt

        q = body_q[b]
        inertia = body_inertia[b]
        inv_inertia = wp.vec3d(wp.float64(1.0) / inertia[0], wp.float64(1.0) / inertia[1],
                               wp.float64(1.0) / inertia[2])
        wb = wp.quat_rotate_inv(q, body_w[b])
        tb = wp.quat_rotate_inv(q, torque)
        wb = wb + wp.cw_mul(tb - wp.cross(wb, wp.cw_mul(inertia, wb)), inv_inertia) * dt
        wb = resist_rolling(wb, rolling, inv_inertia, dt)
        w = wp.quat_rotate(q, wb)
        dq = wp.quatd(w[0], w[1], w[2], wp.float64(0.0)) * q
        q = wp.normalize(q + dq * (wp.float64(0.5) * dt))

        if not (wp.isfinite(x) and wp.isfinite(v) and wp.isfinite(w) and wp.isfinite(q)):
            raise_status(status, NON_FINITE, body_world[b], now, body_local[b])
        elif wp.length(v) > max_speed or wp.length(w) * body_extent[b] > max_speed:
            raise_status(status, RUNAWAY_SPEED, body_world[b], now, body_local[b])
        else:
            bound = moved_bound(x, q, body_x_ref[b], body_q_ref[b], body_extent[b])
            body_x[b] = x
            body_v[b] = v
            body_w[b] = w
            body_q[b] = q
            body_moved[b] = bound
            world = body_world[b]
            first = world_wall_start[world]
            mask = wp.int32(ALL_WALLS)
            reach = body_extent[b] + wall_margin + wp.length(v) * dt  # this step's motion: a wall left is still near
            for wall in range(first, wp.min(world_wall_start[world + 1], first + MASKED_WALLS)):
                origin = wall_origin_at(wall, now, dt, motion)
                _n, gap = wall_distance(wall_shape[wall], x, origin)
                if wp.float64(gap) > reach:
                    mask = mask & ~(wp.int32(1) << wp.int32(wall - first))
            body_wall_mask[b] = mask
            committed = wp.int32(1)
    if next_spheres == 0:  # the same for every block
        return
    # every thread learns whether thread 0 committed; the reduction's barrier also makes thread 0's writes
    # visible to the block, whose threads then read the pose it stored (the same bits)
    if wp.tile_sum(wp.tile(committed))[0] == 0:
        return
    x = body_x[b]
    q = body_q[b]
    v = body_v[b]
    w = body_w[b]
    bound = body_moved[b]
    x_ref = body_x_ref[b]  # read once: a load after the loop's stores could not be moved above them
    q_ref = body_q_ref[b]
    # each loop reads the next sphere's flag and local position before this sphere's stores (which the loads
    # could not pass: the compiler cannot tell the arrays apart), so they are in flight during its arithmetic
    s = first_sphere + lane
    on = next_flag(sphere_on, s, end)
    local = next_local(sphere_local, s, end)
    while s < end:
        following = s + wp.block_dim()
        on_following = next_flag(sphere_on, following, end)
        local_following = next_local(sphere_local, following, end)
        if on != 0 or bound > soon:  # else nothing reads it before the segment's end, and it has not moved far
            xs, vs = place_sphere(x, q, v, w, local)
            if on != 0:
                sphere_x[s] = xs
                sphere_v[s] = vs
            if bound > soon:
                if past_skin(moved_since_build(xs, x_ref, q_ref, local), soon, late, rebuild):
                    stale[0] = 1
        s = following
        on = on_following
        local = local_following


#: :func:`integrate_bodies` with at most :data:`WIDE_REGISTERS` registers a thread on CUDA
#: (``Simulation(kernel_registers=128)``, the default): the same source and module options, so the same arithmetic. A module of
#: its own; a graph capture loads every module, so each device builds it once, but the CPU never launches it.
integrate_bodies_wide = wp.kernel(integrate_bodies.func, name="integrate_bodies_wide", cuda_max_registers=WIDE_REGISTERS,
                                  grid_stride=False, module="unique",
                                  module_options={"enable_backward": False, "fuse_fp": False})


@wp.kernel
def sphere_tops(
    sphere_x: wp.array(dtype=wp.vec3d),
    sphere_radius: wp.array(dtype=wp.float64),
    sphere_body: wp.array(dtype=wp.int32),
    sphere_world: wp.array(dtype=wp.int32),
    body_active: wp.array(dtype=wp.int32),
    top: wp.array(dtype=wp.float64),
):
    """Each world's highest sphere top, max over its existing bodies' spheres of z + r (m; r as the scene
    gave it, float64, as the host's states carry it), into ``top`` (filled with -inf first). A maximum does
    not depend on the order of the atomics."""
    s = wp.tid()
    if body_active[sphere_body[s]] != 0:
        wp.atomic_max(top, sphere_world[s], sphere_x[s][2] + sphere_radius[s])


@wp.kernel
def activate_bodies(
    ids: wp.array(dtype=wp.int32),
    com: wp.array(dtype=wp.vec3d),
    q: wp.array(dtype=wp.quatd),
    v: wp.array(dtype=wp.vec3d),
    body_sphere_start: wp.array(dtype=wp.int32),
    body_world: wp.array(dtype=wp.int32),
    body_x: wp.array(dtype=wp.vec3d),
    body_q: wp.array(dtype=wp.quatd),
    body_v: wp.array(dtype=wp.vec3d),
    body_w: wp.array(dtype=wp.vec3d),
    body_active: wp.array(dtype=wp.int32),
    sphere_group: wp.array(dtype=wp.int32),
    body_wall_mask: wp.array(dtype=wp.int32),
    body_moved: wp.array(dtype=wp.float64),
):
    """Bring reserved bodies into the run: pose, velocity, and their spheres into their world's grid
    group; every wall near until their first step, and their spheres measured by the next rebuild test
    (``body_moved`` infinite: the bound is of the pose they had)."""
    k = wp.tid()
    b = ids[k]
    body_wall_mask[b] = ALL_WALLS
    body_moved[b] = wp.float64(wp.inf)
    body_x[b] = com[k]
    body_q[b] = q[k]
    body_v[b] = v[k]
    body_w[b] = wp.vec3d(0.0, 0.0, 0.0)
    body_active[b] = 1
    for s in range(body_sphere_start[b], body_sphere_start[b + 1]):
        sphere_group[s] = body_world[b]


@wp.kernel
def retire_bodies(
    first: wp.int32,
    parking_group: wp.int32,
    body_sphere_start: wp.array(dtype=wp.int32),
    body_active: wp.array(dtype=wp.int32),
    body_v: wp.array(dtype=wp.vec3d),
    body_w: wp.array(dtype=wp.vec3d),
    sphere_group: wp.array(dtype=wp.int32),
):
    """Take bodies ``first``, ``first`` + 1, ... out of the run, one a thread: inactive and at rest where they
    are (as a factory's bodies wait before they exist: no kinetic energy), their spheres in the parking group
    that no world's broadphase queries."""
    b = first + wp.tid()
    body_active[b] = 0
    body_v[b] = wp.vec3d(0.0, 0.0, 0.0)
    body_w[b] = wp.vec3d(0.0, 0.0, 0.0)
    for s in range(body_sphere_start[b], body_sphere_start[b + 1]):
        sphere_group[s] = parking_group


def launch_retire_bodies(model: Model, state: State, first: int, count: int) -> None:
    """Retire bodies ``first`` .. ``first + count - 1`` (:func:`retire_bodies`); the neighbour list leaves their
    spheres out from its next build, which this asks for (a world's results do not depend on when the list is
    built)."""
    if count <= 0:
        return
    wp.launch(retire_bodies, dim=count, device=model.device, inputs=[
        wp.int32(first), wp.int32(model.parking_group), model.body_sphere_start,
    ], outputs=[state.body_active, state.body_v, state.body_w, state.sphere_group])
    state.neighbors.rebuild.fill_(1)


def launch_spheres_from_bodies(model: Model, state: State, dt: float, soon: float, late: float,
                               segment_step: int = 0, in_step: bool = False, walls_only: bool = False) -> None:
    """Wall poses at the state's step plus ``segment_step`` (time step ``dt``, s), then sphere poses and
    velocities from the bodies; a sphere beyond ``soon`` (m) from the list's build asks for a rebuild,
    beyond ``late`` (m) it stops the step (see :func:`spheres_from_bodies`). ``in_step``: launched as a
    step's first kernel (nothing done once the status is raised), else by the host, whatever the status.
    ``walls_only``: one thread a wall (the first spheres, as many, are placed too: the same values)."""
    m, s = model, state
    nl = s.neighbors
    dim = m.num_walls if walls_only else max(m.num_spheres, m.num_walls)
    if dim == 0:
        return
    wp.launch(spheres_from_bodies, dim=dim, device=m.device,
              inputs=[s.status, s.body_x, s.body_q, s.body_v, s.body_w, m.sphere_body, m.sphere_local,
                      nl.body_x_ref, nl.body_q_ref, nl.body_moved, wp.float64(soon), wp.float64(late), s.step,
                      wp.int32(segment_step), wp.int32(1 if in_step else 0), wp.float64(dt), wall_motion(m, s),
                      s.wall_origin_ref],
              outputs=[s.sphere_x, s.sphere_v, nl.rebuild, s.wall_origin, s.wall_velocity])


def launch_integrate_bodies(model: Model, state: State, dt: float, max_speed: float, wall_margin: float,
                            block: int = BODY_BLOCK, segment_step: int = 0, next_spheres: bool = False,
                            soon: float = 0.0, late: float = 0.0, registers: int = WIDE_REGISTERS) -> None:
    """One integration step of every body from its spheres' forces (a block of ``block`` threads per body
    on CUDA, one thread on the CPU), and the body-level wall test of the next step (``wall_margin``, m;
    ``math.inf``: every wall near). With ``next_spheres``, also the walls and spheres of the next step,
    with its rebuild test against ``soon`` and ``late`` (m; see :func:`integrate_bodies`). ``registers``: the
    kernel's register cap on CUDA (:data:`KERNEL_REGISTERS`; the CPU runs :func:`integrate_bodies` whatever it
    says)."""
    m, s = model, state
    nl = s.neighbors
    kernel = integrate_bodies_wide if registers == WIDE_REGISTERS and m.device.is_cuda else integrate_bodies
    wp.launch_tiled(kernel, dim=[m.num_bodies], block_dim=block, device=m.device, inputs=[
        s.status, s.step, wp.int32(segment_step), wp.float64(dt), wp.float64(max_speed), m.body_sphere_start,
        m.body_world, m.body_local, s.body_active, m.body_mass, m.body_inertia, m.body_extent, m.world_gravity,
        s.sphere_force, s.sphere_torque, s.sphere_rolling, nl.sphere_on, m.world_wall_start, m.wall_shape,
        wall_motion(m, s),
        wp.float64(wall_margin), nl.body_x_ref, nl.body_q_ref, s.wall_origin_ref,
        wp.int32(1 if next_spheres else 0), m.sphere_local, wp.float64(soon), wp.float64(late),
    ], outputs=[s.body_x, s.body_q, s.body_v, s.body_w, s.body_wall_mask, nl.body_moved, s.sphere_x, s.sphere_v,
                nl.rebuild, s.stale, s.wall_origin, s.wall_velocity])


def launch_sphere_tops(model: Model, state: State, radius: wp.array, top: wp.array) -> None:
    """Each world's highest sphere top (m) into ``top`` (float64, one a world) from the current sphere poses
    and ``radius`` (float64, m, one a sphere)."""
    top.fill_(-np.inf)
    if model.num_spheres:
        wp.launch(sphere_tops, dim=model.num_spheres, device=model.device, inputs=[
            state.sphere_x, radius, model.sphere_body, model.sphere_world, state.body_active,
        ], outputs=[top])


def launch_activate_bodies(model: Model, state: State, ids, coms, quats, velocities) -> None:
    """Create reserved bodies ``ids`` at centres of mass ``coms`` (m) with internal orientations
    ``quats`` (x, y, z, w) and velocities (m/s)."""
    d = model.device
    wp.launch(activate_bodies, dim=len(ids), device=d, inputs=[
        wp.array(np.asarray(ids, dtype=np.int32), dtype=wp.int32, device=d),
        wp.array(np.asarray(coms), dtype=wp.vec3d, device=d),
        wp.array(np.asarray(quats), dtype=wp.quatd, device=d),
        wp.array(np.asarray(velocities), dtype=wp.vec3d, device=d),
        model.body_sphere_start, model.body_world,
    ], outputs=[state.body_x, state.body_q, state.body_v, state.body_w, state.body_active, state.sphere_group,
                state.body_wall_mask, state.neighbors.body_moved])
    state.neighbors.rebuild.fill_(1)  # the list and its active spheres include them before their first step
