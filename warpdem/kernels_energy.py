"""Each world's mechanical energy on the device, for the energy check (:mod:`warpdem.energy`): one block a
world sums its bodies in a fixed order (strided parts, then a tile reduction; one thread a block on the
CPU, in body order), so the sums repeat exactly and one small array comes back to the host a check."""

from __future__ import annotations

import warp as wp

wp.set_module_options({"enable_backward": False})

from .kernels_status import tile_block

__all__ = ["ENERGY_BLOCK", "launch_world_energies", "world_energies"]

#: threads summing one world's bodies on CUDA (one on the CPU)
ENERGY_BLOCK = 256


@wp.kernel
def world_energies(
    world_body_start: wp.array(dtype=wp.int32),
    body_active: wp.array(dtype=wp.int32),
    body_mass: wp.array(dtype=wp.float64),
    body_inertia: wp.array(dtype=wp.vec3d),
    world_gravity: wp.array(dtype=wp.vec3d),
    body_x: wp.array(dtype=wp.vec3d),
    body_q: wp.array(dtype=wp.quatd),
    body_v: wp.array(dtype=wp.vec3d),
    body_w: wp.array(dtype=wp.vec3d),
    x_ref: wp.array(dtype=wp.vec3d),
    lift: wp.array(dtype=wp.float64),
    wall_work: wp.array(dtype=wp.float64),
    out: wp.array2d(dtype=wp.float64),
):
    """Row ``world`` of ``out``: the sum over the world's existing bodies of 1/2 m v^2 + 1/2 w_b . I w_b
    (w_b: the spin in the principal frame) - m g . (x - x_ref) (J); the sum of their ``lift`` (J); and
    the world's ``wall_work`` (J), so that one copy brings everything the check reads."""
    world, lane = wp.tid()
    part = wp.vec2d()  # kinetic + potential energy (J), lift allowance (J)
    b = world_body_start[world] + lane
    end = world_body_start[world + 1]
    g = world_gravity[world]
    while b < end:
        if body_active[b] != 0:
            m = body_mass[b]
            v = body_v[b]
            w_b = wp.quat_rotate_inv(body_q[b], body_w[b])
            kinetic = wp.float64(0.5) * m * wp.dot(v, v) + wp.float64(0.5) * wp.dot(wp.cw_mul(body_inertia[b], w_b), w_b)
            potential = -m * wp.dot(g, body_x[b] - x_ref[b])
            part += wp.vec2d(kinetic + potential, lift[b])
        b += wp.block_dim()
    total = wp.tile_sum(wp.tile(part, preserve_type=True))[0]
    if lane == 0:
        out[world, 0] = total[0]
        out[world, 1] = total[1]
        out[world, 2] = wall_work[world]


def launch_world_energies(model, state, world_body_start: wp.array, x_ref: wp.array, lift: wp.array,
                          out: wp.array) -> None:
    """Fill ``out`` (float64, worlds x 3) with each world's mechanical energy, lift allowance and wall work
    (J) from the state's bodies, the reference positions ``x_ref`` (m) and the per-body ``lift`` (J)."""
    block = tile_block(model.device, ENERGY_BLOCK)
    wp.launch_tiled(world_energies, dim=[model.num_worlds], block_dim=block, device=model.device, inputs=[
        world_body_start, state.body_active, model.body_mass, model.body_inertia,
        model.world_gravity, state.body_x, state.body_q, state.body_v, state.body_w, x_ref, lift, state.wall_work,
    ], outputs=[out])
