"""Rigid multi-sphere bodies, batched worlds, determinism, buffer growth and moving walls."""

import math

import numpy as np
import pytest

import warp as wp

import warpdem as wd
from warpdem._quat import quat_multiply
from warpdem.kernels_bodies import moved_bound
from warpdem.state import WorldState
from helpers import DEVICE, ball_scene, rod, rod_stack_scene


def _momenta(sim, world=0):
    s = sim.state(world)
    masses = np.array([sim.model.body_mass.numpy()[sim.model.world_body_start[world] + k]
                       for k in range(len(s.velocities))])
    return (masses[:, None] * s.velocities).sum(axis=0)


def test_body_body_collision_conserves_momentum():
    scene = ball_scene(restitution=0.5, friction=0.6, rolling=0.0, gravity=(0, 0, 0))
    a = rod(5)
    b = wd.hollow_stem(outer_diameter=8e-3, wall_thickness=2e-3, length=16e-3)
    qa = [0, 0, np.sin(0.3), np.cos(0.3)]
    scene.add_particles(a, "glass", positions=[[-0.0085, 0.001, 0.1]], orientations=[qa], velocities=[[0.4, 0, 0.05]],
                        angular_velocities=[[0, 0, 20]])
    scene.add_particles(b, "glass", positions=[[0.0085, 0, 0.1]], velocities=[[-0.3, 0.02, 0]],
                        angular_velocities=[[3, 0, 0]])
    sim = wd.Simulation(scene, device=DEVICE)
    p0 = _momenta(sim)
    touched = False
    for _ in range(30):
        sim.step(100)
        touched |= bool(np.any(sim.state_arrays.sphere_force.numpy() != 0.0))
    assert touched, "the bodies never collided"
    v = sim.state(0).velocities
    assert np.linalg.norm(v[0] - [0.4, 0, 0.05]) > 0.05  # the collision changed the motion
    np.testing.assert_allclose(_momenta(sim), p0, rtol=0, atol=1e-9 * np.abs(p0).max())


def _scenes():
    return [
        rod_stack_scene(3, seed=1, restitution=0.3, friction=0.5, rolling=0.05),
        rod_stack_scene(5, seed=2, restitution=0.6, friction=0.2, rolling=0.10),
        rod_stack_scene(4, seed=3, restitution=0.5, friction=0.8, rolling=0.00),
    ]


def test_batched_worlds_match_each_world_run_alone():
    dt = wd.Simulation(_scenes()[0], device=DEVICE).dt
    batch = wd.Simulation(_scenes(), device=DEVICE, dt=dt)
    batch.step(1500)
    moved = 0.0
    for w, scene in enumerate(_scenes()):
        alone = wd.Simulation(scene, device=DEVICE, dt=dt)
        alone.step(1500)
        a, b = alone.state(0), batch.state(w)
        moved = max(moved, float(np.abs(a.velocities).max()))
        # the same bits: a world's forces do not depend on the others, nor on when the list was rebuilt
        np.testing.assert_array_equal(b.centers_of_mass, a.centers_of_mass)
        np.testing.assert_array_equal(b.orientations, a.orientations)
        np.testing.assert_array_equal(b.velocities, a.velocities)
    assert moved > 1e-3


def test_a_sphere_outrunning_the_skin_is_caught_and_the_step_redone():
    """Fast balls, a skin of 0.02 R: within a segment a ball moves past 0.45 skin, the step stops
    before its contacts, the host rebuilds the list and redoes it; the collisions come out as with a
    skin that never runs out."""
    runs = []
    for skin in (0.02, 3.0):
        scene = ball_scene(restitution=0.7, friction=0.4, rolling=0.02, gravity=(0, 0, -9.81))
        ball = wd.MultiSphere([[0, 0, 0]], [2e-3])
        scene.add_particles(ball, "glass", positions=[[-0.006, 0, 0.01], [0.006, 0, 0.0101], [0, 0.0005, 0.003]],
                            velocities=[[1.5, 0, 0], [-1.5, 0, 0], [0, 0, 0.8]])
        sim = wd.Simulation(scene, device=DEVICE, dt=2e-6, skin=skin)
        sim.step(4000)
        runs.append(sim)
    assert runs[0].stale_rebuilds > 0 and runs[1].stale_rebuilds == 0
    a, b = runs[0].state(), runs[1].state()
    assert np.abs(a.velocities - [[1.5, 0, 0], [-1.5, 0, 0], [0, 0, 0.8]]).max() > 0.1  # they did collide
    np.testing.assert_array_equal(a.centers_of_mass, b.centers_of_mass)
    np.testing.assert_array_equal(a.angular_velocities, b.angular_velocities)


def test_a_creep_below_float32_resolution_still_rebuilds_a_zero_skin_list():
    """Far from the origin (x = 1 m, float32 step 6e-8 m) a ball creeps at 3e-5 m/s toward another
    3e-9 m away: with skin 0 the list must still see the contact form, as with a wide skin."""
    runs = []
    for skin in (0.0, 0.5):
        scene = ball_scene(restitution=0.7, friction=0.4, gravity=(0, 0, 0))
        ball = wd.MultiSphere([[0, 0, 0]], [2e-3])
        scene.add_particles(ball, "glass", positions=[[1.0, 0, 1.0], [1.004 + 3e-9, 0, 1.0]],
                            velocities=[[3e-5, 0, 0], [0, 0, 0]])
        sim = wd.Simulation(scene, device=DEVICE, dt=1e-6, skin=skin)
        sim.step(2000)
        runs.append(sim.state().velocities)
    assert runs[1][1, 0] > 1e-5  # the second ball was pushed
    np.testing.assert_array_equal(runs[0], runs[1])


def test_the_rebuild_test_follows_spheres_that_a_spinning_body_carries():
    """A rod spins about its resting centre: only its spheres move, its centre of mass does not. The
    list is rebuilt each time its end sphere has moved a quarter of the skin from where the last build
    saw it (the test compares each sphere with where its body's pose at the build puts it)."""
    scene = ball_scene(restitution=0.7, friction=0.4, gravity=(0, 0, 0))
    omega, r = 10.0, 2e-3
    scene.add_particles(rod(5, radius=r), "glass", positions=[[0, 0, 0.1]], angular_velocities=[[0, 0, omega]])
    sim = wd.Simulation(scene, device=DEVICE, skin=0.5, segment_steps=1)
    steps = int(round(0.5 / (omega * sim.dt)))  # half a radian
    sim.step(steps)
    arm = 2 * 1.6 * r  # the end sphere's distance from the axis, m
    expected, ref = 1, 0.0  # the first step builds the list
    for k in range(1, steps):
        angle = omega * sim.dt * k
        if 2 * arm * np.sin(0.5 * (angle - ref)) > 0.25 * sim.skin:
            expected, ref = expected + 1, angle
    assert expected >= 10
    assert abs(sim.neighbor_builds - expected) <= 1
    np.testing.assert_allclose(sim.state().centers_of_mass, [[0, 0, 0.1]], atol=1e-12)


@wp.kernel
def _bounds_and_moves(x: wp.array(dtype=wp.vec3d), q: wp.array(dtype=wp.quatd), x_ref: wp.array(dtype=wp.vec3d),
                      q_ref: wp.array(dtype=wp.quatd), p: wp.array(dtype=wp.vec3d), extent: wp.float64,
                      bound: wp.array(dtype=wp.float64), moved: wp.array2d(dtype=wp.float64)):
    k = wp.tid()
    bound[k] = moved_bound(x[k], q[k], x_ref[k], q_ref[k], extent)
    for s in range(p.shape[0]):  # each sphere as spheres_from_bodies measures it
        moved[k, s] = wp.length(x[k] + wp.quat_rotate(q[k], p[s]) - (x_ref[k] + wp.quat_rotate(q_ref[k], p[s])))


def test_the_moved_bound_is_never_below_a_sphere_s_measured_move():
    """The body-level bound that lets the rebuild test skip a body's spheres is at least the move the
    test would measure for each of them: for poses moved by nothing, by rounding, by small and by large
    translations and rotations (both signs of the quaternion), far from the origin and near it."""
    rng = np.random.default_rng(7)
    n, extent = 20000, 0.0128
    p = rng.normal(size=(24, 3))
    p *= np.r_[rng.uniform(0, extent, 12), rng.uniform(0.8 * extent, extent, 12)][:, None] / np.linalg.norm(p, axis=1, keepdims=True)
    x_ref = rng.normal(size=(n, 3)) * rng.choice([1e-3, 0.1, 10.0], (n, 1))
    q_ref = rng.normal(size=(n, 4))
    q_ref /= np.linalg.norm(q_ref, axis=1, keepdims=True)
    step = rng.choice([0.0, 1e-16, 1e-9, 1e-5, 1e-2, 1.0], (n, 1))
    x = x_ref + rng.normal(size=(n, 3)) * step * rng.choice([0.0, 1.0], (n, 1))
    axis = rng.normal(size=(n, 3))
    half = 0.5 * step[:, 0] * rng.choice([0.0, 1.0], n)
    r = np.concatenate([axis / np.linalg.norm(axis, axis=1, keepdims=True) * np.sin(half)[:, None], np.cos(half)[:, None]], 1)
    q = quat_multiply(r, q_ref) * rng.choice([-1.0, 1.0], (n, 1))
    # a step that moved nothing but the rounding: one component of q_ref a few ulps off, renormalised as
    # integrate_bodies does, the body at rest, half of them at the origin
    nudged = rng.random(n) < 0.5
    k = rng.integers(0, 4, n)
    q[nudged] = q_ref[nudged]
    rows = np.flatnonzero(nudged)
    for _ in range(3):
        q[rows, k[rows]] = np.nextafter(q[rows, k[rows]], 2.0 * rng.choice([-1.0, 1.0], len(rows)))
    q[nudged] /= np.linalg.norm(q[nudged], axis=1, keepdims=True)
    x[nudged] = x_ref[nudged]
    origin = nudged & (rng.random(n) < 0.5)
    x[origin] = x_ref[origin] = 0.0
    step[nudged] = -1.0  # neither still nor moved
    bound = wp.zeros(n, dtype=wp.float64, device=DEVICE)
    moved = wp.zeros((n, len(p)), dtype=wp.float64, device=DEVICE)
    arrays = [wp.array(a, dtype=d, device=DEVICE) for a, d in ((x, wp.vec3d), (q, wp.quatd), (x_ref, wp.vec3d),
                                                              (q_ref, wp.quatd), (p, wp.vec3d))]
    wp.launch(_bounds_and_moves, dim=n, inputs=[*arrays, extent], outputs=[bound, moved], device=DEVICE)
    bound, moved = bound.numpy(), moved.numpy()
    assert np.all(bound >= moved.max(axis=1))
    assert np.any(moved[nudged] > 0)  # the rounding did move some spheres
    assert np.all(bound > 0)  # a bound of zero would hide a zero-skin list's first move
    still = (step[:, 0] == 0)
    assert still.any() and np.all(moved[still] == 0)
    big = step[:, 0] >= 1e-5
    assert np.all(bound[big] <= 1.0001 * (np.linalg.norm(x - x_ref, axis=1)[big] + 2 * np.abs(np.sin(half[big])) * extent) + 1e-12)


def test_neighbor_list_skin_changes_the_speed_not_the_result():
    """Skin 0 rebuilds the list at every step that moves a sphere; a wide skin seldom does. Rows are
    sorted and idle pairs carry no displacement, so the runs agree to the last bit."""
    runs = []
    for skin in (0.0, 0.5, 3.0):
        sim = wd.Simulation(_scenes(), device=DEVICE, skin=skin)
        sim.step(1200)
        runs.append((sim.neighbor_builds, [sim.state(w) for w in range(3)]))
    assert runs[0][0] > runs[1][0] > runs[2][0] >= 1
    assert runs[0][0] > 1000
    for _, states in runs[1:]:
        for a, b in zip(runs[0][1], states):
            np.testing.assert_array_equal(a.centers_of_mass, b.centers_of_mass)
            np.testing.assert_array_equal(a.angular_velocities, b.angular_velocities)


def test_segment_length_changes_the_speed_not_the_result():
    """Segments of 1, 10, 37, 40 (the default) and 200 steps build the grid at different steps (and a long
    one may make a sphere outrun the skin within it, so that the step is redone), and with grid_on_demand
    only when the list is rebuilt (a conditional node of the captured graph): the runs agree to the last
    bit, and grid_on_demand rebuilds the list as often as the grid built every segment does."""
    runs, builds = [], {}
    cuda = wp.get_device(DEVICE).is_cuda  # there a conditional node holding the grid build fails to instantiate
    cases = [(1, False), (10, False), (37, False), (40, False), (200, False)] + ([] if cuda else [(1, True), (40, True)])
    for segment, on_demand in cases:
        sim = wd.Simulation(_scenes(), device=DEVICE, segment_steps=segment, grid_on_demand=on_demand)
        sim.step(1200)
        runs.append([sim.state(w) for w in range(3)])
        builds[segment, on_demand] = (sim.neighbor_builds, sim.stale_rebuilds)
    if cuda:
        with pytest.raises(ValueError, match=r"grid_on_demand must be False on CUDA with graphs"):
            wd.Simulation(_scenes(), device=DEVICE, grid_on_demand=True)
        assert wd.Simulation(_scenes(), device=DEVICE, grid_on_demand=True, use_graphs=False).grid_on_demand
    else:
        assert builds[1, True] == builds[1, False] and builds[40, True] == builds[40, False]
        assert builds[40, True][0] > 1
    for states in runs[1:]:
        for a, b in zip(runs[0], states):
            np.testing.assert_array_equal(a.centers_of_mass, b.centers_of_mass)
            np.testing.assert_array_equal(a.angular_velocities, b.angular_velocities)
    with pytest.raises(ValueError, match=r"segment_steps"):
        wd.Simulation(_scenes(), device=DEVICE, segment_steps=0)
    with pytest.raises(ValueError, match=r"grid_on_demand must be True or False"):
        wd.Simulation(_scenes(), device=DEVICE, grid_on_demand=1)


def test_body_block_sets_the_speed_not_the_sum_order_from_64_threads():
    """The block that integrates a body (``body_block``) sums its sphere forces in 64 lanes whatever its
    size (``kernels_bodies.SUM_LANES``): over 300 steps of rods and stems every size from 64 up gives the same
    bits, each size repeats itself, and a block of 32 (32 lanes) differs at most by the rounding of its own
    order. (Contact forces of this size rarely show a sum's order in float64, so the order itself is checked
    by test_a_body_s_force_sum_has_the_order_of_64_lanes_whatever_the_block; this one checks a run, the
    placement loop's wider strides included.) On the CPU (one thread a body, whatever the size) every size
    gives the same bits. Sizes that are not whole warps in [32, 1024], or above 64 not multiples of 64, are
    refused by name."""
    from warpdem.study import TUBE_HEIGHT, TUBE_INNER_RADIUS, hollow_stem, layered_rods, study_scene

    def scenes():  # the rods, and the study's stems (308 spheres: five strides of 64, two rounds of 256)
        stems = study_scene()
        stems.add_wall(wd.Plane(point=(0, 0, 0), normal=(0, 0, 1)), material="steel")
        stems.add_wall(wd.Cylinder(center=(0, 0, 0), radius=TUBE_INNER_RADIUS, height=TUBE_HEIGHT), material="steel")
        pos, q = layered_rods(4, TUBE_INNER_RADIUS, 25e-3, 5.2e-3, gap=2e-5, z0=2e-5, seed=3)
        rng = np.random.default_rng(4)  # thrown down and spinning, so they press on the floor and each other
        stems.add_particles(hollow_stem(), "stem", positions=pos, orientations=q,
                            velocities=np.tile([0.0, 0.0, -0.2], (len(pos), 1)),
                            angular_velocities=rng.uniform(-20, 20, (len(pos), 3)))
        return _scenes() + [stems]

    runs = {}
    dt = None
    for block in (64, 64, 128, 256, 32):
        sim = wd.Simulation(scenes(), device=DEVICE, body_block=block, dt=dt)
        dt = sim.dt
        sim.step(300)
        runs.setdefault(block, []).append([sim.state(w) for w in range(4)])
    assert np.all(runs[64][0][3].velocities[:, 2] > -0.2)  # the stems have struck the floor
    first, again = runs[64]
    for a, b in zip(first, again):
        np.testing.assert_array_equal(a.centers_of_mass, b.centers_of_mass)
    for block in (128, 256, 32):
        for a, b in zip(first, runs[block][0]):
            if block != 32 or wp.get_device(DEVICE).is_cpu:
                np.testing.assert_array_equal(a.centers_of_mass, b.centers_of_mass)
                np.testing.assert_array_equal(a.angular_velocities, b.angular_velocities)
            else:
                np.testing.assert_allclose(a.centers_of_mass, b.centers_of_mass, rtol=0, atol=1e-9)
    for bad in (0, 16, 48, 96, 160, 2048):
        with pytest.raises(ValueError, match=r"body_block must .*\[32, 1024\]"):
            wd.Simulation(_scenes(), device=DEVICE, body_block=bad)


def test_contact_block_sets_the_speed_not_the_bits():
    """The contact kernel's block (``contact_block``) only spreads its threads, one a sphere, over the GPU: 400
    steps of rod stacks in contact give the same bits at 256 (the default), 64, 32 and 512 threads a block, and at
    1024 with the 64-register cap (1024 threads of 128 registers exceed a CUDA block's 65,536 and do not launch).
    Sizes that are not whole warps in [32, 1024] are refused by name."""
    runs = {}
    dt = None
    for block in (256, 64, 32, 512, 1024):
        registers = 64 if block == 1024 else wd.Simulation.__init__.__kwdefaults__["kernel_registers"]
        sim = wd.Simulation(_scenes(), device=DEVICE, contact_block=block, kernel_registers=registers, dt=dt)
        assert sim.contact_block == block
        dt = sim.dt
        sim.step(400)
        runs[block] = [sim.state(w) for w in range(3)]
    assert len(sim.state_arrays.neighbors.pairs()[0]) > 0  # the rods list neighbours: the contact kernel has work
    for block in (64, 32, 512, 1024):
        for a, b in zip(runs[256], runs[block]):
            np.testing.assert_array_equal(a.centers_of_mass, b.centers_of_mass)
            np.testing.assert_array_equal(a.angular_velocities, b.angular_velocities)
    for bad in (0, 16, 48, 2048, 1.5):
        with pytest.raises(ValueError, match=r"contact_block must (lie in|be a multiple of 32 \(whole warps\) in) "
                                             r"\[32, 1024\]|contact_block must be an integer"):
            wd.Simulation(_scenes(), device=DEVICE, contact_block=bad)


def test_a_block_must_fit_a_cuda_block_s_registers():
    """A heavy kernel's block of B threads at the cap of R registers launches on CUDA only if B x R <= 65,536
    (it failed there at 1024 x 128 when the graph was made, on an H200 on 2026-12-22): such a setting is refused
    by name on every device, with the largest block that fits, and the 64-register cap takes blocks of 1024."""
    for name in ("body_block", "contact_block"):
        with pytest.raises(ValueError, match=rf"{name} must be <= 512 at kernel_registers=128 \(a CUDA block holds "
                                             r"65,536 registers; kernel_registers=64 allows 1024\), got 1024"):
            wd.Simulation(_scenes(), device=DEVICE, **{name: 1024})
        sim = wd.Simulation(_scenes(), device=DEVICE, kernel_registers=64, **{name: 1024})
        assert getattr(sim, name) == 1024 and sim.kernel_registers == 64
        assert getattr(wd.Simulation(_scenes(), device=DEVICE, **{name: 512}), name) == 512


def test_kernel_registers_set_the_speed_not_the_bits():
    """The heavy kernels' register cap (``kernel_registers``: 128, the default, where sm_90 spills nothing, or 64)
    compiles the same source with another register budget: 400 steps of rod stacks in contact give the same bits at both, alone
    and with blocks of 64 threads for the contacts. On the CPU the cap means nothing (the same kernels run).
    Other values, and values that are not integers, are refused by name."""
    runs = {}
    dt = None
    for registers, block in ((64, 256), (128, 256), (128, 64)):
        sim = wd.Simulation(_scenes(), device=DEVICE, kernel_registers=registers, contact_block=block, dt=dt)
        assert sim.kernel_registers == registers
        dt = sim.dt
        sim.step(400)
        runs[registers, block] = [sim.state(w) for w in range(3)]
    assert len(sim.state_arrays.neighbors.pairs()[0]) > 0  # the rods list neighbours: the contact kernel has work
    for key in ((128, 256), (128, 64)):
        for a, b in zip(runs[64, 256], runs[key]):
            np.testing.assert_array_equal(a.centers_of_mass, b.centers_of_mass)
            np.testing.assert_array_equal(a.orientations, b.orientations)
            np.testing.assert_array_equal(a.angular_velocities, b.angular_velocities)
    for bad in (0, 32, 96, 255, 128.5, True, "128"):
        with pytest.raises(ValueError, match=r"kernel_registers must (be 128 \(the default: no spills\) or 64 |"
                                             r"be an integer)"):
            wd.Simulation(_scenes(), device=DEVICE, kernel_registers=bad)
    assert wd.Simulation(_scenes(), device=DEVICE, kernel_registers=128.0).kernel_registers == 128
    assert wd.Simulation(_scenes(), device=DEVICE).kernel_registers == 128  # the default: the wide kernels


def test_a_body_s_force_sum_has_the_order_of_64_lanes_whatever_the_block():
    """One integration step of two 308-sphere stems whose spheres carry float32 forces spread over 2^-40..2^0,
    so that the order of the float64 sum shows in its last bits. The new velocities equal, to the bit, those of
    force sums computed here in the kernel's order: on CUDA 64 lanes (spheres j, j + 64, ... in lane j; the
    tile reduction's shuffle tree in each warp, then the warps in order) for blocks of 64, 128 and 256, and 32
    lanes for a block of 32; on the CPU one thread adding the spheres in order, whatever the block. The data
    tell the orders apart (the sums differ between them), so a wrong order, a lost or a doubled sphere fails."""
    from helpers import expected_velocities, force_sum_velocities

    run = force_sum_velocities(DEVICE, (32, 64, 128, 256))
    if wp.get_device(DEVICE).is_cuda:
        e64, e32 = expected_velocities(run, 64, "warps"), expected_velocities(run, 32, "warps")
        assert np.any(e64 != e32)
        for block in (64, 128, 256):
            np.testing.assert_array_equal(run["v"][block], e64, err_msg=f"block {block}")
        np.testing.assert_array_equal(run["v"][32], e32, err_msg="block 32")
    else:
        e1 = expected_velocities(run, 1, "serial")
        assert np.any(e1 != expected_velocities(run, 64, "serial"))
        for block in (32, 64, 128, 256):
            np.testing.assert_array_equal(run["v"][block], e1, err_msg=f"block {block}")


#: the start of a script run with Warp's CPU blocks on (a subprocess: the option holds from Warp's start);
#: its argument is the tests' folder, and its last line of output the JSON the test reads
_CPU_BLOCKS = r"""
import json, sys
import numpy as np
import warp as wp
wp.config.quiet = True
wp.config.enable_cpu_blocks = True  # blocks of many threads on the CPU too (cooperative fibres)
sys.path.insert(0, sys.argv[1])
"""


def _run_with_cpu_blocks(tmp_path, source: str):
    """Run ``source`` (a script that starts with :data:`_CPU_BLOCKS`) in a subprocess; its JSON answer."""
    import json
    import subprocess
    import sys
    from pathlib import Path

    here = Path(__file__).parent
    script = tmp_path / "cpu_blocks.py"
    script.write_text(source)
    done = subprocess.run([sys.executable, str(script), str(here)], capture_output=True, text=True, timeout=600,
                          cwd=here.parent)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


_FIBRE_SUMS = _CPU_BLOCKS + r"""
from helpers import expected_velocities, force_sum_velocities

run = force_sum_velocities("cpu", (32, 64, 128, 256))
out = {str(block): {"equal": bool(np.array_equal(run["v"][block], expected_velocities(run, min(block, 64), "serial"))),
                    "equal_64": bool(np.array_equal(run["v"][block], expected_velocities(run, 64, "serial")))}
       for block in (32, 64, 128, 256)}
out["orders_differ"] = bool(np.any(expected_velocities(run, 32, "serial") != expected_velocities(run, 64, "serial")))
# a checkpoint of 64 lanes continues on a block of 256 (64 lanes), not on one of 32
import tempfile
import warpdem as wd
from helpers import rod_stack_scene
path = wd.Simulation(rod_stack_scene(3, seed=2), device="cpu", body_block=64).save_checkpoint(
    tempfile.mkdtemp() + "/c.npz")
out["lanes_saved"] = wd.checkpoint.read_checkpoint(path)[0]["sum_lanes"]
wd.Simulation(rod_stack_scene(3, seed=2), device="cpu", body_block=256).load_checkpoint(path)
try:
    wd.Simulation(rod_stack_scene(3, seed=2), device="cpu", body_block=32).load_checkpoint(path)
    out["refused_32"] = ""
except wd.errors.CheckpointError as e:
    out["refused_32"] = str(e)
print(json.dumps(out))
"""


@pytest.mark.skipif(DEVICE != "cpu", reason="blocks of many threads on the CPU: on CUDA the test above runs them")
def test_on_the_cpu_s_blocks_of_many_threads_too_the_sum_keeps_64_lanes(tmp_path):
    """With Warp's CPU blocks on (cooperative fibres, which add a tile's lanes one after another), blocks of 128
    and 256 threads take the wide branch (a round of spheres handed to the 64 lanes through a shared tile) and
    give the bits of a block of 64; a block of 32 sums in 32 lanes, another order, and a checkpoint of 64 lanes
    is refused there (by default the CPU sums in one thread, and every block continues it)."""
    out = _run_with_cpu_blocks(tmp_path, _FIBRE_SUMS)
    assert out["orders_differ"]
    assert all(out[str(block)]["equal"] for block in (32, 64, 128, 256)), out
    assert [out[str(block)]["equal_64"] for block in (32, 64, 128, 256)] == [False, True, True, True], out
    assert out["lanes_saved"] == 64 and "summed in 64 lanes), this simulation has 32 (32 lanes" in out["refused_32"]


_MANY_LANES = _CPU_BLOCKS + r"""
import warpdem as wd
from helpers import ball_scene

def scene(skin_test):
    s = ball_scene(restitution=0.5, friction=0.5, rolling=0.05, gravity=(0, 0, -9.81))
    g = (np.arange(10) - 4.5) * 1.6e-3  # a raft of 100 spheres of 1 mm: three or four a thread of 32
    raft = wd.MultiSphere(np.stack(np.meshgrid(g, g, [0.0]), axis=-1).reshape(-1, 3), np.full(100, 1e-3))
    v = 1.5 if skin_test else 0.05
    s.add_particles(raft, "glass", positions=[[0, 0, 0.995e-3], [0.003, 0, 3.0e-3], [-0.004, 0.002, 5.1e-3]],
                    velocities=[[0, 0, 0], [-v, 0, -0.1], [v, 0, -0.2]], angular_velocities=[[0, 0, 3], [2, 0, 0], [0, 4, 1]])
    return s

out = {}
for name, skin_test, skin, block, segment in (("one", False, 0.5, 32, 1), ("fused", False, 0.5, 32, 40),
                                              ("block64", False, 0.5, 64, 40), ("one_fast", True, 0.05, 32, 1),
                                              ("fused_fast", True, 0.05, 32, 40)):
    sim = wd.Simulation(scene(skin_test), device="cpu", skin=skin, body_block=block, segment_steps=segment, dt=2e-6)
    sim.step(1500)
    st = sim.state()
    out[name] = {"com": st.centers_of_mass.tolist(), "w": st.angular_velocities.tolist(),
                 "spheres": st.sphere_positions.tolist(), "builds": sim.neighbor_builds, "stale": sim.stale_rebuilds,
                 "forces": float(np.abs(sim.state_arrays.sphere_force.numpy()).sum())}
print(json.dumps(out))
"""


@pytest.mark.skipif(DEVICE != "cpu", reason="blocks of many threads on the CPU: on CUDA every test runs them")
def test_blocks_of_many_threads_place_the_next_steps_spheres_as_a_segments_first_step_does(tmp_path):
    """With Warp's CPU blocks on (cooperative threads, as on CUDA), blocks of 32 threads sum a 100-sphere
    body's forces and place its spheres for the next step (segments of 40): the run is the same bits as
    segments of 1 step, where every step places its spheres itself; fast rafts and a thin skin make a
    sphere outrun the skin within a segment, and the fused placement stops the next step to be redone
    with the same bits. Blocks of 64 sum in another order: the same to rounding."""
    runs = {k: {f: np.asarray(v) if isinstance(v, list) else v for f, v in r.items()}
            for k, r in _run_with_cpu_blocks(tmp_path, _MANY_LANES).items()}
    assert runs["one"]["forces"] > 0 and runs["one"]["builds"] > 1
    for a, b in (("one", "fused"), ("one_fast", "fused_fast")):
        for field in ("com", "w", "spheres"):
            np.testing.assert_array_equal(runs[a][field], runs[b][field], err_msg=f"{a} / {b}: {field}")
    assert runs["fused_fast"]["stale"] > 0 and runs["one_fast"]["stale"] == 0
    np.testing.assert_allclose(runs["block64"]["com"], runs["fused"]["com"], rtol=0, atol=1e-9)


def test_same_input_gives_the_same_result():
    runs = []
    for _ in range(2):
        sim = wd.Simulation(_scenes(), device=DEVICE)
        sim.step(800)
        runs.append([sim.state(w) for w in range(3)])
    for a, b in zip(*runs):
        np.testing.assert_array_equal(a.centers_of_mass, b.centers_of_mass)
        np.testing.assert_array_equal(a.angular_velocities, b.angular_velocities)


def test_contact_buffer_grows_without_changing_the_result():
    """A compressed cubic lattice: interior spheres have 6 contacts, the buffer starts with 1 slot."""
    scene = ball_scene(restitution=0.5, friction=0.3, rolling=0.05, gravity=(0, 0, -9.81))
    r = 2e-3
    g = np.arange(3) * 1.98 * r
    pts = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3) + [0, 0, r]
    scene.add_particles(wd.MultiSphere([[0, 0, 0]], [r]), "glass", positions=pts)
    small = wd.Simulation(scene, device=DEVICE, contact_capacity=1)
    big = wd.Simulation(scene, device=DEVICE, contact_capacity=32)
    small.step(300)
    big.step(300)
    assert small.contact_capacity >= 6
    assert small.step_count == 300
    np.testing.assert_array_equal(small.state().centers_of_mass, big.state().centers_of_mass)


def test_the_host_rotation_is_np_cross_s_arithmetic_and_a_rotation():
    """_quat.quat_rotate's own cross product gives np.cross's bits (the factories place stems by it) for
    broadcast shapes, and the rotation keeps lengths and matches the rotation matrix of the quaternion."""
    from warpdem._quat import _cross, quat_rotate
    rng = np.random.default_rng(3)
    for sa, sb in (((7, 3), (7, 3)), ((3,), (11, 3)), ((5, 1, 3), (1, 4, 3))):
        a, b = rng.normal(size=sa) * 10.0 ** rng.integers(-6, 3), rng.normal(size=sb)
        np.testing.assert_array_equal(_cross(a, b), np.cross(a, b))
    q = rng.normal(size=(50, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    v = rng.normal(size=(50, 3))
    x, y, z, w = q.T
    matrix = np.stack([np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
                       np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
                       np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1)], 1)
    np.testing.assert_allclose(quat_rotate(q, v), np.einsum("kij,kj->ki", matrix, v), atol=1e-12)


def test_state_round_trips_template_frame_poses():
    scene = ball_scene(gravity=(0, 0, 0))
    body = wd.MultiSphere([[0.0, 0, 0], [4e-3, 0, 0], [0, 6e-3, 1e-3]], [2e-3, 1.5e-3, 1e-3])
    q = np.array([0.1, -0.3, 0.2, 0.9])
    q /= np.linalg.norm(q)
    scene.add_particles(body, "glass", positions=[[0.01, 0.02, 0.03]], orientations=[q])
    sim = wd.Simulation(scene, device=DEVICE)
    s = sim.state(0)
    assert isinstance(s, WorldState)
    np.testing.assert_allclose(s.positions[0], [0.01, 0.02, 0.03], atol=1e-12)
    assert abs(abs(s.orientations[0] @ q) - 1.0) < 1e-12
    from warpdem._quat import quat_rotate
    expected = [0.01, 0.02, 0.03] + quat_rotate(np.repeat(q[None], 3, 0), body.centers)
    np.testing.assert_allclose(s.sphere_positions, expected, atol=1e-12)
    np.testing.assert_array_equal(s.sphere_body, [0, 0, 0])
    np.testing.assert_allclose(s.sphere_radii, body.radii)


def test_cylinder_inside_and_outside_faces_and_rim():
    """Balls hit the inner face, the outer face and the top rim; each rebounds along the face normal with e."""
    e, v0, r = 0.5, 0.3, 2e-3
    scene = ball_scene(restitution=e, gravity=(0, 0, 0))
    tube = wd.Cylinder(center=(0, 0, 0), radius=0.02, height=0.03, thickness=2e-3)
    scene.add_wall(tube, material="steel")
    ball = wd.MultiSphere([[0, 0, 0]], [r])
    pos = [[0.02 - r - 1e-5, 0, 0.015], [-(0.022 + r + 1e-5), 0, 0.015], [0, 0.021, 0.03 + r + 1e-5]]
    vel = [[v0, 0, 0], [v0, 0, 0], [0, 0, -v0]]
    scene.add_particles(ball, "glass", positions=pos, velocities=vel)
    sim = wd.Simulation(scene, device=DEVICE, dt=2e-6)
    sim.step(1500)
    v = sim.state(0).velocities
    np.testing.assert_allclose(v[0], [-e * v0, 0, 0], atol=0.02 * e * v0)
    np.testing.assert_allclose(v[1], [-e * v0, 0, 0], atol=0.02 * e * v0)
    np.testing.assert_allclose(v[2], [0, 0, e * v0], atol=0.02 * e * v0)


def test_plate_top_rim_and_bottom():
    """A round plate (a finite floor) 0.1 m up: balls hit its top face, its rim and its bottom face, and
    each rebounds along the face normal with e; a ball beside the rim falls past it. The host distance
    holds the plate's geometry: above the top, beyond the rim, past the rim's edge, inside."""
    e, v0, r = 0.5, 0.3, 2e-3
    plate = wd.Plate(center=(0, 0, 0.1), radius=0.05, thickness=0.01)
    d = plate.distance(np.array([[0.01, 0, 0.13], [0.08, 0, 0.095], [0.08, 0, 0.14], [0.0, 0.02, 0.097],
                                 [0.049, 0, 0.095]]), plate.origin)
    np.testing.assert_allclose(d, [0.03, 0.03, 0.05, -0.003, -0.001], atol=1e-15)
    scene = ball_scene(restitution=e, gravity=(0, 0, 0))
    scene.add_wall(plate, material="steel")
    pos = [[0.01, 0, 0.1 + r + 1e-5], [0.05 + r + 1e-5, 0, 0.095], [0.01, 0.01, 0.09 - r - 1e-5]]
    vel = [[0, 0, -v0], [-v0, 0, 0], [0, 0, v0]]
    scene.add_particles(wd.MultiSphere([[0, 0, 0]], [r]), "glass", positions=pos, velocities=vel)
    sim = wd.Simulation(scene, device=DEVICE, dt=2e-6)
    sim.step(1500)
    v = sim.state(0).velocities
    np.testing.assert_allclose(v[0], [0, 0, e * v0], atol=0.02 * e * v0)
    np.testing.assert_allclose(v[1], [e * v0, 0, 0], atol=0.02 * e * v0)
    np.testing.assert_allclose(v[2], [0, 0, -e * v0], atol=0.02 * e * v0)
    beside = ball_scene(gravity=(0, 0, -9.81))
    beside.add_wall(plate, material="steel")
    beside.add_particles(wd.MultiSphere([[0, 0, 0]], [r]), "glass", positions=[[0.05 + r + 1e-4, 0, 0.1 + r]])
    sim = wd.Simulation(beside, device=DEVICE, dt=1e-5)
    sim.step(2000)  # 20 ms of free fall past the rim
    np.testing.assert_allclose(sim.state(0).centers_of_mass[0, 2], 0.1 + r - 0.5 * 9.81 * 0.02 ** 2, atol=1e-6)
    with pytest.raises(ValueError, match="radius"):
        wd.Plate(radius=0.0)


def test_cylinder_moves_with_prescribed_velocity_between_start_and_stop():
    scene = ball_scene(gravity=(0, 0, -9.81))
    scene.add_wall(wd.Cylinder(center=(0, 0, 0), radius=0.02, height=0.03), material="steel",
                   velocity=(0, 0, 0.05), start_time=0.002, stop_time=0.006)
    scene.add_particles(wd.MultiSphere([[0, 0, 0]], [2e-3]), "glass", positions=[[0, 0, 0.05]])
    sim = wd.Simulation(scene, device=DEVICE, dt=1e-5)
    for t in (0.001, 0.004, 0.008):
        sim.step(int(round(t / sim.dt)) - sim.step_count)
        lift = 0.05 * min(max(sim.time - 0.002, 0.0), 0.004)
        np.testing.assert_allclose(sim.state(0).wall_origins[1], [0, 0, lift], atol=1e-12)


def test_one_walls_origin_in_every_world_comes_from_one_copy():
    scenes = []
    for speed in (0.05, 0.1):
        scene = ball_scene(gravity=(0, 0, -9.81))
        scene.add_wall(wd.Cylinder(center=(0, 0, 0), radius=0.02, height=0.03), material="steel",
                       velocity=(0, 0, speed), start_time=0.0)
        scene.add_particles(wd.MultiSphere([[0, 0, 0]], [2e-3]), "glass", positions=[[0, 0, 0.05]])
        scenes.append(scene)
    sim = wd.Simulation(scenes, device=DEVICE, dt=1e-5)
    sim.step(400)
    tubes = sim.wall_origin_per_world(1)
    assert tubes.shape == (2, 3)
    for w in range(2):
        np.testing.assert_array_equal(tubes[w], sim.state(w).wall_origins[1])
    assert tubes[1, 2] > tubes[0, 2] > 0
    with pytest.raises(ValueError, match=r"wall must lie in \[0, 1\]"):
        sim.wall_origin_per_world(2)


def test_a_segment_s_later_steps_place_spheres_and_walls_with_the_bits_of_its_first():
    """Within a segment integrate_bodies places the next step's spheres and walls, at a segment's first step
    spheres_from_bodies does: the two must give the same bits, or a run depends on where its segments begin (and
    so on the batch beside it). On CUDA the compiler once fused the same formula differently in the two
    kernels (kernels_bodies compiles without contraction since); bodies spinning about every axis and a
    moving wall make every term of the rotation count."""
    from warpdem.kernels_bodies import launch_integrate_bodies, launch_spheres_from_bodies

    rng = np.random.default_rng(11)
    scene = rod_stack_scene(6, seed=4)
    # a lifting tube, as in the cylinder-lift test, at an odd velocity
    tube = scene.add_wall(wd.Cylinder(center=(0, 0, 0), radius=0.02, height=0.05, thickness=2e-3), material="steel",
                          velocity=(0.013, -0.021, 0.05))
    sim = wd.Simulation(scene, device=DEVICE)
    s, m = sim.state_arrays, sim.model
    n = m.num_bodies
    q = rng.normal(size=(n, 4))
    s.body_q.assign(q / np.linalg.norm(q, axis=1, keepdims=True))
    s.body_w.assign(rng.uniform(-40.0, 40.0, (n, 3)))
    assert int(s.neighbors.active_count.numpy()[0]) == m.num_spheres  # no build yet: every sphere is placed
    for segment_step in range(3):
        launch_spheres_from_bodies(m, s, sim.dt, math.inf, math.inf, segment_step, in_step=True)
        launch_integrate_bodies(m, s, sim.dt, sim.max_speed, sim.wall_margin, sim.body_block, segment_step,
                                next_spheres=True, soon=math.inf, late=math.inf)
        placed = s.sphere_x.numpy().copy(), s.sphere_v.numpy().copy(), s.wall_origin.numpy().copy()
        launch_spheres_from_bodies(m, s, sim.dt, math.inf, math.inf, segment_step + 1, in_step=True)
        again = s.sphere_x.numpy(), s.sphere_v.numpy(), s.wall_origin.numpy()
        for name, a, b in zip(("sphere_x", "sphere_v", "wall_origin"), placed, again):
            assert np.array_equal(a.view(np.uint8), b.view(np.uint8)), (name, segment_step)
    assert int(s.status.numpy()[0]) == 0
    origin = s.wall_origin.numpy()[tube]
    assert np.all(origin != 0.0)  # the tube has moved on every axis: its placement was tested at new poses


def test_kernels_bodies_is_compiled_for_cuda_without_contraction(tmp_path):
    """The guard of the test above where no GPU is: the sm_90 PTX of kernels_bodies (NVRTC, which Warp carries,
    compiles it on a machine without a GPU) holds no fused multiply-add, while kernels_contact's, compiled with
    contraction, does (so the check can see one)."""
    import warpdem.kernels_bodies as kb
    import warpdem.kernels_contact as kc

    try:
        ptx = {name: wp.compile_aot_module(mod, arch=90, module_dir=tmp_path / name, use_ptx=True)[0].read_text()
               for name, mod in (("bodies", kb), ("contact", kc))}
    except Exception as e:  # no NVRTC in this Warp build: nothing to compile with
        pytest.skip(f"no CUDA compiler here: {type(e).__name__}: {e}")
    assert ".entry integrate_bodies" in ptx["bodies"] and ".entry spheres_from_bodies" in ptx["bodies"]
    assert "fma.rn" not in ptx["bodies"]
    assert "fma.rn.f32" in ptx["contact"] or "fma.rn.f64" in ptx["contact"]
