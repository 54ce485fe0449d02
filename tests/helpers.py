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
