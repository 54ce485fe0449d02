"""Scenes -> Model: the device arrays that stay fixed during a run, for a batch of worlds.

Layout is world-major and flat: worlds -> bodies -> spheres, every body, sphere and wall carrying
its world index; coefficients are per-world (world, material, material) tables, so worlds with
different coefficients and different particles share one set of kernel launches.
"""

from __future__ import annotations

from dataclasses import dataclass

import hashlib

import numpy as np
import warp as wp

from ._exact import det3, rows_times, symmetric_eigen3
from ._quat import quat_from_matrix, quat_multiply, quat_rotate
from .materials import ROLLING_ARMS, damping_ratio, effective_shear_modulus, effective_youngs_modulus
from .scene import ParticleGroup, Scene
from .identity import scene_identity
from .kernels_walls import device_time, wall_table

__all__ = ["Model"]


@dataclass
class _Bodies:
    """Host arrays of all bodies and spheres, before they go to the device."""

    com: list
    q: list
    v: list
    w: list
    mass: list
    inertia: list
    extent: list
    world: list
    local: list
    com_local: list
    q_principal: list
    sphere_local: list
    sphere_radius: list
    sphere_material: list
    sphere_counts: list
    active: list


_PARK = 1.0e3  # m: where bodies a factory has not created yet wait, far from everything


def _parked(f, first: int) -> ParticleGroup:
    """A factory's reserved bodies as an inactive particle group, each parked at its own far spot."""
    reach = float(np.max(np.linalg.norm(f.shape.centers, axis=1) + f.shape.radii))
    x = _PARK + (first + np.arange(f.count)) * (2.0 * reach + 1e-3)
    pos = np.stack([x, np.full(f.count, _PARK), np.full(f.count, _PARK)], axis=1)
    q = np.zeros((f.count, 4))
    q[:, 3] = 1.0
    zero = np.zeros((f.count, 3))
    return ParticleGroup(f.shape, f.material, pos, q, zero, zero)


def _digest(*arrays) -> str:
    """SHA-256 of float64 arrays' bits, their shapes included."""
    d = hashlib.sha256()
    for a in arrays:
        a = np.ascontiguousarray(a, dtype=np.float64)
        d.update(f"{a.shape};".encode())
        d.update(a.tobytes())
    return d.hexdigest()


def _principal_frame(inertia: np.ndarray):
    """Principal moments (ascending) and the proper rotation whose columns are the principal axes, by
    :func:`~warpdem._exact.symmetric_eigen3`: the same bits on every CPU. (LAPACK's ``eigh`` chose other axes
    in an axially symmetric stem's degenerate plane on other hosts, so the same run had other body frames.)"""
    a = np.asarray(inertia, dtype=np.float64)
    moments, axes = symmetric_eigen3(0.5 * (a + a.T))  # exactly symmetric (a given inertia is so within 1e-9)
    if det3(axes) < 0.0:
        axes[:, 2] = -axes[:, 2]
    return moments, axes


class Model:
    """Device arrays of a batch of worlds (fixed during a run), plus host metadata.

    Array fields (device): sphere_local (vec3d, m, principal body frame), sphere_radius (f32, m),
    sphere_body / sphere_world / sphere_material (i32), body_sphere_start (i32, B+1), body_world,
    body_local (i32), body_mass (f64, kg), body_inertia (vec3d, principal moments, kg m^2),
    body_extent (f64, m, farthest sphere surface from the centre of mass), world_gravity (vec3d, m/s^2),
    pair_e_star / pair_g_star (f32, Pa), pair_beta, pair_mu_s, pair_mu_r (f32), pair_rolling_arm (i32,
    the index of the pair's ``Interaction.rolling_arm`` in ``ROLLING_ARMS``) flattened (world, material, material), and the walls: ``wall_shape`` (one ``kernels_walls.WallShape`` row each), ``wall_origin0``,
    ``wall_velocity0``, ``wall_start`` / ``wall_stop`` (s), ``wall_material``, ``world_wall_start`` (i32, W+1).
    """

    def __init__(self, scenes: list[Scene], device):
        if not scenes:
            raise ValueError("scenes must hold at least one warpdem.Scene")
        for k, s in enumerate(scenes):
            if not isinstance(s, Scene):
                raise ValueError(f"scenes[{k}] must be a warpdem.Scene, got {type(s).__name__}")
            s.check()
        self.device = device
        #: what determines each world's run (:func:`~warpdem.identity.scene_identity`), JSON-able
        self.identity = [scene_identity(s) for s in scenes]
        self.num_worlds = len(scenes)
        self.world_materials = [sorted(s.materials) for s in scenes]
        self.num_materials = max(len(m) for m in self.world_materials)
        self._build_bodies(scenes)
        self._build_tables(scenes)
        self._build_walls(scenes)
        #: each world's smallest Rayleigh step over its particle materials, s
        self.world_rayleigh_steps = np.array([s.rayleigh_step() for s in scenes])
        self.min_rayleigh_step = float(self.world_rayleigh_steps.min())

    # -- bodies and spheres ------------------------------------------------------------------------
    def _build_bodies(self, scenes):
        h = _Bodies(*[[] for _ in range(16)])
        world_body_start, world_sphere_start = [0], [0]
        self.factory_ranges = []  # (world, factory, first body, end body), global indices
        frames = []  # each particle group's count, mass, moments, centre of mass, frame and spheres in it
        for wi, scene in enumerate(scenes):
            mat_index = {name: k for k, name in enumerate(self.world_materials[wi])}
            local = 0
            groups = [(g, True) for g in scene.particles]
            for f in scene.factories:
                start = world_body_start[-1] + sum(g.count for g, _ in groups)
                self.factory_ranges.append((wi, f, start, start + f.count))
                groups.append((_parked(f, start), False))
            for g, active in groups:
                density = scene.materials[g.material].density
                mass, com, inertia = g.shape.mass_properties(density)
                moments, axes = _principal_frame(inertia)
                q_p = quat_from_matrix(axes)
                p_local = rows_times(g.shape.centers - com, axes)
                frames += [np.array([g.count, mass]), moments, com, q_p, p_local]  # one group's, for body_digest
                extent = float(np.max(np.linalg.norm(p_local, axis=1) + g.shape.radii))
                q_int = quat_multiply(g.orientations, q_p[None, :])
                h.com.append(g.positions + quat_rotate(g.orientations, np.broadcast_to(com, g.positions.shape)))
                h.q.append(q_int)
                h.v.append(g.velocities)
                h.w.append(g.angular_velocities)
                n = g.count
                h.mass.append(np.full(n, mass))
                h.inertia.append(np.repeat(moments[None, :], n, axis=0))
                h.extent.append(np.full(n, extent))
                h.world.append(np.full(n, wi))
                h.local.append(np.arange(local, local + n))
                h.com_local.append(np.repeat(com[None, :], n, axis=0))
                h.q_principal.append(np.repeat(q_p[None, :], n, axis=0))
                h.sphere_local.append(np.tile(p_local, (n, 1)))
                h.sphere_radius.append(np.tile(g.shape.radii, n))
                h.sphere_material.append(np.full(n * g.shape.sphere_count, mat_index[g.material]))
                h.sphere_counts.append(np.full(n, g.shape.sphere_count))
                h.active.append(np.full(n, int(active)))
                local += n
            world_body_start.append(world_body_start[-1] + local)
            world_sphere_start.append(world_sphere_start[-1] + scene.sphere_count)
        cat = np.concatenate
        self.world_body_start = np.array(world_body_start)
        self.world_sphere_start = np.array(world_sphere_start)
        counts = cat(h.sphere_counts)
        body_sphere_start = np.concatenate([[0], np.cumsum(counts)]).astype(np.int32)
        sphere_body = np.repeat(np.arange(len(counts)), counts).astype(np.int32)
        body_world = cat(h.world).astype(np.int32)
        self.num_bodies = len(counts)
        self.num_spheres = int(body_sphere_start[-1])
        self.body_com_local = cat(h.com_local)
        self.body_q_principal = cat(h.q_principal)
        #: SHA-256 of what the host derived for the bodies (masses, principal moments and frames, centres of mass
        #: and spheres in the body frames): a checkpoint's poses fit only bodies of the same digest
        self.body_digest = _digest(*frames)
        self.sphere_radius_host = cat(h.sphere_radius)
        self.sphere_body_host = sphere_body
        self.initial = {"x": cat(h.com), "q": cat(h.q), "v": cat(h.v), "w": cat(h.w)}
        self.initial_sphere_positions = np.repeat(self.initial["x"], counts, axis=0) + quat_rotate(
            np.repeat(self.initial["q"], counts, axis=0), cat(h.sphere_local))
        self.initial_active = cat(h.active).astype(np.int32)
        # spheres of bodies not yet created sit in a group of their own, which no world queries
        self.parking_group = len(scenes)
        self.initial_sphere_group = np.where(self.initial_active[sphere_body] == 1, body_world[sphere_body],
                                             self.parking_group).astype(np.int32)
        self.min_radius = float(self.sphere_radius_host.min())
        self.max_radius = float(self.sphere_radius_host.max())
        self.max_extent = float(cat(h.extent).max())
        d = self.device
        self.sphere_local = wp.array(cat(h.sphere_local), dtype=wp.vec3d, device=d)
        self.sphere_radius = wp.array(self.sphere_radius_host, dtype=wp.float32, device=d)
        self.sphere_body = wp.array(sphere_body, dtype=wp.int32, device=d)
        self.sphere_world = wp.array(body_world[sphere_body], dtype=wp.int32, device=d)
        self.sphere_material = wp.array(cat(h.sphere_material), dtype=wp.int32, device=d)
        self.body_sphere_start = wp.array(body_sphere_start, dtype=wp.int32, device=d)
        self.body_world = wp.array(body_world, dtype=wp.int32, device=d)
        self.body_local = wp.array(cat(h.local), dtype=wp.int32, device=d)
        self.body_mass_host = cat(h.mass)
        self.body_mass = wp.array(self.body_mass_host, dtype=wp.float64, device=d)
        self.body_inertia_host = cat(h.inertia)
        self.body_inertia = wp.array(self.body_inertia_host, dtype=wp.vec3d, device=d)
        self.body_extent_host = cat(h.extent)
        self.body_sphere_start_host = body_sphere_start
        self.body_extent = wp.array(self.body_extent_host, dtype=wp.float64, device=d)
        self.world_gravity = wp.array(np.array([s.gravity for s in scenes]), dtype=wp.vec3d, device=d)

    # -- coefficient tables --------------------------------------------------------------------------
    def _build_tables(self, scenes):
        W, M = self.num_worlds, self.num_materials
        tables = {k: np.full((W, M, M), np.nan) for k in ("e_star", "g_star", "beta", "mu_s", "mu_r")}
        arm = np.zeros((W, M, M), dtype=np.int32)  # ROLLING_ARMS code of each pair
        for wi, scene in enumerate(scenes):
            names = self.world_materials[wi]
            for a, na in enumerate(names):
                for b, nb in enumerate(names):
                    ma, mb = scene.materials[na], scene.materials[nb]
                    tables["e_star"][wi, a, b] = effective_youngs_modulus(ma, mb)
                    tables["g_star"][wi, a, b] = effective_shear_modulus(ma, mb)
                    key = tuple(sorted((na, nb)))
                    if key in scene.interactions:
                        it = scene.interactions[key]
                        tables["beta"][wi, a, b] = damping_ratio(it.restitution)
                        tables["mu_s"][wi, a, b] = it.static_friction
                        tables["mu_r"][wi, a, b] = it.rolling_friction
                        arm[wi, a, b] = ROLLING_ARMS.index(it.rolling_arm)
        for k, v in tables.items():
            setattr(self, f"pair_{k}", wp.array(v.ravel(), dtype=wp.float32, device=self.device))
        self.pair_e_star_host = tables["e_star"]  # (W, M, M), Pa
        self.pair_rolling_arm = wp.array(arm.ravel(), dtype=wp.int32, device=self.device)

    # -- walls -----------------------------------------------------------------------------------------
    def _build_walls(self, scenes):
        self.wall_specs = [spec for scene in scenes for spec in scene.walls]
        start = np.cumsum([0] + [len(scene.walls) for scene in scenes])
        material = [self.world_materials[wi].index(spec.material) for wi, scene in enumerate(scenes)
                    for spec in scene.walls]
        self.num_walls = len(self.wall_specs)
        self.max_walls_per_world = max(1, int(np.max(np.diff(start))))
        self.world_wall_start_host = start
        d = self.device

        def arr(values, dtype, shape_tail=()):
            a = np.array(values, dtype=np.int32 if dtype == wp.int32 else np.float64).reshape((-1,) + shape_tail)
            return wp.array(a, dtype=dtype, device=d)

        specs = self.wall_specs
        self.world_wall_start = arr(start, wp.int32)
        self.wall_shape = wall_table([spec.geometry for spec in specs], d)
        self.wall_origin0 = arr([spec.geometry.origin for spec in specs], wp.vec3d, (3,))
        self.wall_velocity0 = arr([spec.velocity for spec in specs], wp.vec3d, (3,))
        self.wall_start = arr([device_time(spec.start_time) for spec in specs], wp.float64)
        self.wall_stop = arr([device_time(spec.stop_time) for spec in specs], wp.float64)
        self.wall_material = arr(material, wp.int32)

