"""Small scenes shared by the tests (CPU device, SI units)."""

from __future__ import annotations

import math
import os

import numpy as np

import warpdem as wd

#: the device the tests run on: the CPU unless WARPDEM_TEST_DEVICE names another (e.g. "cuda")
DEVICE = os.environ.get("WARPDEM_TEST_DEVICE", "cpu")

GLASS = wd.Material(poisson=0.25, shear_modulus=2.0e7, density=2500.0)
STEEL = wd.Material(poisson=0.30, shear_modulus=7.9e10, density=7800.0)


def ball_scene(restitution=1.0, friction=0.3, rolling=0.0, gravity=(0.0, 0.0, 0.0), radius=5e-3):
    """A glass ball material over a steel floor at z = 0."""
    scene = wd.Scene(gravity=gravity)
    scene.add_material("glass", GLASS)
    scene.add_material("steel", STEEL)
    it = wd.Interaction(restitution=restitution, static_friction=friction, rolling_friction=rolling)
    scene.set_interaction("glass", "glass", it)
    scene.set_interaction("glass", "steel", it)
    scene.add_wall(wd.Plane(point=(0, 0, 0), normal=(0, 0, 1)), material="steel")
    return scene


def hertz_theory(m_star, r_star, e_star, v0):
    """Contact time (s) and peak overlap (m) of an elastic Hertz impact at speed v0."""
    delta_max = (15.0 * m_star * v0**2 / (16.0 * e_star * math.sqrt(r_star))) ** 0.4
    # t_c = 2 * int_0^dmax dd / sqrt(v0^2 - (dd/dmax)^2.5 v0^2) = 2.94328 dmax / v0
    return 2.9432 * delta_max / v0, delta_max


def sphere_mass(radius, density):
    return density * 4.0 / 3.0 * math.pi * radius**3


def tilted_gravity(angle_deg, g=9.81):
    """Gravity for a floor tilted by angle about y: the downhill direction is +x."""
    a = math.radians(angle_deg)
    return (g * math.sin(a), 0.0, -g * math.cos(a))


def static_overlap(force, e_star, radius):
    """Hertz overlap (m) carrying ``force`` (N) for a sphere of ``radius`` on a flat wall."""
    return (force / (4.0 / 3.0 * e_star * math.sqrt(radius))) ** (2.0 / 3.0)


def trajectory(sim, steps, every=1, world=0):
    """Centre-of-mass positions and velocities of body 0 every ``every`` steps."""
    xs, vs = [], []
    for _ in range(steps // every):
        sim.step(every)
        s = sim.state(world)
        xs.append(s.centers_of_mass[0].copy())
        vs.append(s.velocities[0].copy())
    return np.array(xs), np.array(vs)


def rod(n=4, radius=2e-3, pitch=1.6):
    """A straight multi-sphere rod along the body x axis, ``pitch`` radii between centres."""
    x = (np.arange(n) - (n - 1) / 2) * pitch * radius
    return wd.MultiSphere(np.stack([x, np.zeros(n), np.zeros(n)], axis=1), np.full(n, radius))


def rod_stack_scene(count, seed, restitution=0.4, friction=0.5, rolling=0.05, radius=2e-3):
    """Rods stacked in a column just above the floor, random azimuths and lateral velocities."""
    rng = np.random.default_rng(seed)
    scene = ball_scene(restitution=restitution, friction=friction, rolling=rolling, gravity=(0, 0, -9.81), radius=radius)
    scene.add_wall(wd.Cylinder(center=(0, 0, 0), radius=0.012, height=0.05, thickness=2e-3), material="steel")
    z = radius + 1e-4 + np.arange(count) * (2 * radius + 1e-4)
    ang = rng.uniform(0, 2 * np.pi, count)
    q = np.stack([np.zeros(count), np.zeros(count), np.sin(ang / 2), np.cos(ang / 2)], axis=1)
    pos = np.stack([rng.uniform(-1e-3, 1e-3, count), rng.uniform(-1e-3, 1e-3, count), z], axis=1)
    vel = np.concatenate([rng.uniform(-0.05, 0.05, (count, 2)), np.zeros((count, 1))], axis=1)
    scene.add_particles(rod(radius=radius), "glass", positions=pos, orientations=q, velocities=vel,
                        angular_velocities=rng.uniform(-5, 5, (count, 3)))
    return scene


def slow_stand_in_factory(delay: float):
    """A campaign env factory of stand-in envs whose every batch takes ``delay`` s more (for tests of
    timing: progress lines, wall limits)."""
    import time

    from calibration import standin

    class Slow(standin.StandInVectorEnv):
        def _run(self, params, seeds):
            time.sleep(delay)
            return super()._run(params, seeds)

    class Factory(standin.StandInFactory):
        def make(self, names, n, fixed):
            return Slow(n, params=list(names), fixed=fixed, noise_sd=self.noise_sd)

    return Factory()


def ordered_body_sums(values, lanes: int, rule: str) -> np.ndarray:
    """The float64 sum of one body's per-sphere ``values`` (spheres, k) in the order integrate_bodies adds them:
    lane j of ``lanes`` adds spheres j, j + lanes, ... in turn from +0; then ``rule`` adds the lanes:
    ``"warps"`` as CUDA's tile reduction (a shuffle-down tree within each warp of 32, then the warps' sums in
    order), ``"serial"`` one lane after another (the CPU's cooperative fibres; with one lane, the spheres in
    order, as the CPU's one thread)."""
    values = np.asarray(values, dtype=np.float64)
    parts = np.zeros((lanes, values.shape[1]))
    for s in range(len(values)):
        parts[s % lanes] = parts[s % lanes] + values[s]
    if rule == "serial":
        total = parts[0].copy()
        for j in range(1, lanes):
            total = total + parts[j]
        return total
    assert rule == "warps" and lanes % 32 == 0
    sums = []
    for w in range(lanes // 32):
        vals = parts[32 * w:32 * (w + 1)].copy()
        for offset in (16, 8, 4, 2, 1):  # __shfl_down_sync: a lane past the warp's end reads its own value
            shifted = np.concatenate([vals[offset:], vals[32 - offset:]])
            vals = vals + shifted
        sums.append(vals[0])
    total = sums[0].copy()
    for s in sums[1:]:
        total = total + s
    return total


def force_sum_velocities(device: str, blocks, seed: int = 5) -> dict:
    """Two of the study's stems (308 spheres each) in free fall, every sphere given a float32 force whose
    exponents spread over 2^-40..2^0 (so that the order of a float64 sum shows in its last bits), one
    integration step per block size in ``blocks`` from the same state: each block's new body velocities
    (m/s), with the forces, masses, step (s), gravity and old velocities to compute them from."""
    from warpdem.kernels_bodies import launch_integrate_bodies
    from warpdem.study import hollow_stem, study_scene

    scene = study_scene()
    scene.add_particles(hollow_stem(), "stem", positions=[[0.0, 0.0, 0.1], [0.05, 0.0, 0.1]],
                        velocities=[[0.01, -0.02, 0.03], [-0.03, 0.0, 0.01]])
    sim = wd.Simulation(scene, device=device)
    m, s = sim.model, sim.state_arrays
    rng = np.random.default_rng(seed)
    shape = (m.num_spheres, 3)
    forces = (rng.choice([-1.0, 1.0], shape) * np.exp2(rng.integers(-40, 1, shape)) * rng.uniform(1, 2, shape)
              * 1e-3).astype(np.float32)
    s.sphere_force.assign(forces)
    s.sphere_torque.zero_()
    s.sphere_rolling.zero_()
    s.neighbors.sphere_on.fill_(1)
    saved = [(a, a.numpy().copy()) for a in (s.body_x, s.body_q, s.body_v, s.body_w, s.status)]
    out = {"forces": forces, "mass": m.body_mass.numpy().copy(), "dt": sim.dt,
           "gravity": m.world_gravity.numpy()[0].copy(), "v0": s.body_v.numpy().copy(),
           "starts": m.body_sphere_start.numpy().copy(), "v": {}}
    for block in blocks:
        for array, host in saved:
            array.assign(host)
        launch_integrate_bodies(m, s, sim.dt, sim.max_speed, sim.wall_margin, block, 0)
        assert int(s.status.numpy()[0]) == 0, f"block {block}: the step failed"
        out["v"][block] = s.body_v.numpy().copy()
    return out


def expected_velocities(run: dict, lanes: int, rule: str) -> np.ndarray:
    """The body velocities of :func:`force_sum_velocities` with the force sums of :func:`ordered_body_sums`:
    v0 + (F / m + g) dt, in float64 with the kernel's operations (no contraction)."""
    starts = run["starts"]
    v = []
    for b in range(len(starts) - 1):
        force = ordered_body_sums(run["forces"][starts[b]:starts[b + 1]], lanes, rule)
        v.append(run["v0"][b] + (force / run["mass"][b] + run["gravity"]) * run["dt"])
    return np.asarray(v)
