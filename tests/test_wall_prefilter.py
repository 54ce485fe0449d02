"""The body-level wall test (kernels_bodies.integrate_bodies -> body_wall_mask, read by
sphere_contacts): a wall is skipped for a body only where the host's own distance says no sphere of
it can touch, and skipping changes no result (the same bits as checking every wall every step)."""

import math

import numpy as np

import warpdem as wd
from helpers import DEVICE
from warpdem.kernels_bodies import ALL_WALLS
from warpdem.study import settling_bed_scene


def _bed(**kw):
    return wd.Simulation([settling_bed_scene(6, seed=1, gap=2e-5), settling_bed_scene(4, seed=2, gap=2e-5)],
                         device=DEVICE, **kw)


def test_the_mask_clears_exactly_the_walls_out_of_reach():
    sim = _bed()
    assert np.all(sim.state_arrays.body_wall_mask.numpy() == ALL_WALLS)  # before the first step: all near
    sim.step(50)
    mask = sim.state_arrays.body_wall_mask.numpy()
    model = sim.model
    cleared = 0
    for w, st in enumerate(sim.states([0, 1])):
        b0 = model.world_body_start[w]
        specs = model.wall_specs[model.world_wall_start_host[w]:model.world_wall_start_host[w + 1]]
        for k, (spec, origin) in enumerate(zip(specs, sim.wall_origins(w))):
            gap = spec.geometry.distance(st.centers_of_mass, origin)
            reach = model.body_extent_host[b0:b0 + len(gap)] + sim.wall_margin \
                + np.linalg.norm(st.velocities, axis=1) * sim.dt
            bit = (mask[b0:b0 + len(gap)] >> k) & 1
            far = gap > reach
            np.testing.assert_array_equal(bit == 0, far)  # the device test is the host's
            cleared += int(far.sum())
            # every sphere of a far body is clear of the wall by more than the margin
            x, r, body = st.sphere_positions, st.sphere_radii, st.sphere_body
            d = spec.geometry.distance(x, origin) - r
            assert np.all(d[far[body]] > sim.wall_margin)
    assert cleared > 0  # the bed's stems are far from the tube (and the upper ones from the floor)


def test_skipping_far_walls_changes_no_result():
    """Stems falling onto the floor, bouncing and settling against floor and tube: the same bits with
    the body-level test as with every wall checked every step (margin infinite: no bit is cleared)."""
    runs = []
    for margin in (None, math.inf):
        sim = _bed()
        if margin is not None:
            sim.wall_margin = margin
        sim.step(3000)
        runs.append(sim)
    a, b = (s.state_arrays for s in runs)
    assert np.all(b.body_wall_mask.numpy() == ALL_WALLS) and not np.all(a.body_wall_mask.numpy() == ALL_WALLS)
    if DEVICE == "cpu":
        for name in ("body_x", "body_q", "body_v", "body_w"):
            np.testing.assert_array_equal(getattr(a, name).numpy(), getattr(b, name).numpy(), err_msg=name)
        np.testing.assert_array_equal(a.neighbors.wall_spring.numpy(), b.neighbors.wall_spring.numpy())
    else:
        np.testing.assert_allclose(a.body_x.numpy(), b.body_x.numpy(), atol=1e-9)
