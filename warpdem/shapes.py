"""Rigid multi-sphere templates and their mass properties.

A :class:`MultiSphere` is a rigid body made of spheres given in its own body frame (m).
Its mass, centre of mass and inertia are those of the *union* of the spheres at the
material density, which is what EDEM computes for a multi-sphere template, integrated
numerically on a regular lattice (see :func:`union_mass_properties`), unless they are set
explicitly with :meth:`MultiSphere.with_mass_properties`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ._checks import COORDINATE_LIMIT, LENGTH_RANGE, boolean, finite_array, integer, real_array, real_in, vector
from ._exact import cos_sin
from .materials import DENSITY_RANGE

__all__ = ["MAX_TEMPLATE_SPHERES", "MassProperties", "MultiSphere", "hollow_stem", "tube_mass_properties",
           "union_mass_properties"]

#: most spheres in one template (the study's stem has 308)
MAX_TEMPLATE_SPHERES = 100_000
#: most lattice points :func:`union_mass_properties` visits for one sphere (beyond this, a template whose
#: largest sphere is more than about 11 times its smallest needs its mass properties given explicitly)
_MAX_LATTICE_POINTS = 50_000_000


def _length(name: str, value, low: float = LENGTH_RANGE[0]) -> float:
    return real_in(name, value, low, LENGTH_RANGE[1], low_open=False, high_open=False, unit="m")


def _density(value) -> float:
    return real_in("density", value, *DENSITY_RANGE, low_open=False, high_open=False, unit="kg/m^3")


def _spheres(centers, radii) -> tuple[np.ndarray, np.ndarray]:
    """Checked (n, 3) centres and (n,) radii of a template (1 <= n <= MAX_TEMPLATE_SPHERES)."""
    centers = finite_array("centers", centers, (3,), limit=COORDINATE_LIMIT)
    if not 1 <= len(centers) <= MAX_TEMPLATE_SPHERES:
        raise ValueError(f"centers must hold between 1 and {MAX_TEMPLATE_SPHERES} spheres, got {len(centers)}")
    radii = np.atleast_1d(real_array("radii", radii))
    if radii.ndim != 1 or len(radii) != len(centers):
        raise ValueError(f"radii must have shape ({len(centers)},) to match centers, got {radii.shape}")
    if not np.all(np.isfinite(radii)):
        raise ValueError("radii must be finite (no NaN or inf)")
    if np.any(radii <= 0.0):
        raise ValueError(f"radii must be > 0, got minimum {radii.min():g}")
    lo, hi = LENGTH_RANGE
    if radii.min() < lo or radii.max() > hi:
        raise ValueError(f"radii must lie in [{lo:g}, {hi:g}] m, got {radii.min():g} to {radii.max():g}")
    return centers, radii


@dataclass(frozen=True)
class MassProperties:
    """Mass (kg), centre of mass (m, body frame) and inertia tensor about it (kg m^2, body frame)."""

    mass: float
    center_of_mass: np.ndarray
    inertia: np.ndarray

    def __iter__(self):
        return iter((self.mass, self.center_of_mass, self.inertia))


def _checked_mass_properties(mass, center_of_mass, inertia) -> MassProperties:
    m = real_in("mass", mass, 0.0, math.inf, low_open=True, high_open=True, unit="kg")
    com = vector("center_of_mass", center_of_mass, limit=COORDINATE_LIMIT)
    inertia = np.array(real_array("inertia", inertia), dtype=np.float64)
    if inertia.shape != (3, 3) or not np.all(np.isfinite(inertia)):
        raise ValueError(f"inertia must be a finite 3x3 matrix, got shape {inertia.shape}")
    if not np.allclose(inertia, inertia.T, rtol=1e-9, atol=1e-30):
        raise ValueError("inertia must be symmetric")
    eig = np.linalg.eigvalsh(inertia)
    if eig.min() <= 0.0:
        raise ValueError(f"inertia must be positive definite, got principal moments {eig}")
    return MassProperties(m, com, inertia)


@dataclass(frozen=True)
class MultiSphere:
    """A rigid clump of spheres.

    Args:
        centers: (n, 3) sphere centres in the body frame, m, 1 <= n <= :data:`MAX_TEMPLATE_SPHERES`,
            each component within +-1e6 m.
        radii: (n,) sphere radii, m, in [1e-9, 1e6] (``_checks.LENGTH_RANGE``).
    """

    centers: np.ndarray
    radii: np.ndarray
    _explicit: MassProperties | None = field(default=None, repr=False, compare=False)
    _cache: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self):
        centers, radii = _spheres(self.centers, self.radii)
        centers = np.array(centers)
        radii = np.array(radii)
        if self._explicit is not None and not isinstance(self._explicit, MassProperties):
            raise ValueError("_explicit must be a MassProperties (use with_mass_properties)")
        centers.setflags(write=False)
        radii.setflags(write=False)
        object.__setattr__(self, "centers", centers)
        object.__setattr__(self, "radii", radii)

    @property
    def sphere_count(self) -> int:
        return len(self.radii)

    def with_mass_properties(self, mass: float, center_of_mass, inertia) -> "MultiSphere":
        """A copy whose mass properties are the given ones instead of the union's (e.g. a true tube's).

        ``mass`` in kg, ``center_of_mass`` in m and ``inertia`` (3x3, kg m^2, about the centre of
        mass) in the body frame. :meth:`mass_properties` then returns them whatever the density.
        """
        return MultiSphere(self.centers, self.radii, _checked_mass_properties(mass, center_of_mass, inertia))

    @property
    def has_explicit_mass_properties(self) -> bool:
        return self._explicit is not None

    def mass_properties(self, density: float) -> MassProperties:
        """(mass kg, centre of mass m, 3x3 inertia about it kg m^2) at ``density`` kg/m^3."""
        if self._explicit is not None:
            return self._explicit
        rho = _density(density)
        cache = self._cache
        if rho not in cache:
            cache[rho] = union_mass_properties(self.centers, self.radii, rho)
        return cache[rho]


def union_mass_properties(centers, radii, density: float, resolution: int = 16) -> MassProperties:
    """Mass properties of the union of spheres by midpoint integration on a regular lattice.

    The lattice spacing is ``h = min(radii) / resolution``. Each lattice point inside the union is
    counted once (it belongs to the lowest-index sphere that contains it) as a cube of side h, whose
    own inertia h^2/6 m is added. With the default resolution the error is far below 1 % for mass
    and inertia (tests compare with closed forms). Cost grows with the number of spheres times
    ``resolution^3``; a sphere needing more than 5e7 lattice points (one about 11 times the smallest
    at the default resolution) is refused: give such a template's mass properties with
    :meth:`MultiSphere.with_mass_properties`.
    """
    centers, radii = _spheres(centers, radii)
    density = _density(density)
    resolution = integer("resolution", resolution, 1, 1024)
    h = radii.min() / resolution
    extent = np.ceil((centers + radii[:, None]) / h) - np.floor((centers - radii[:, None]) / h) + 1.0
    points = np.prod(extent, axis=1)
    if points.max() > _MAX_LATTICE_POINTS:
        i = int(np.argmax(points))
        raise ValueError(f"radii: sphere {i} (radius {radii[i]:g} m, {radii[i] / radii.min():.3g} times the smallest) "
                         f"would need {points[i]:.3g} lattice points (more than {_MAX_LATTICE_POINTS:.0e}) for the "
                         f"union's mass properties at resolution {resolution}: give them with with_mass_properties")
    cell_mass = density * h**3
    # a lattice point lies at (k + 1/2) h = (2 k + 1) h / 2: its coordinates' sums and products are sums of odd
    # integers (exact, in any order, on every CPU), scaled to metres once at the end (BLAS's p^T p summed in an
    # order its CPU-specific kernel chose: docs/physics.md, "Batched worlds")
    count = 0
    first_k = [0, 0, 0]
    second_k = [[0] * 3 for _ in range(3)]
    reach = radii[:, None] + radii[None, :]
    dist = np.linalg.norm(centers[:, None, :] - centers[None, :, :], axis=-1)
    for i, (c, r) in enumerate(zip(centers, radii)):
        lo = np.floor((c - r) / h).astype(np.int64)
        hi = np.ceil((c + r) / h).astype(np.int64)
        odd = [2 * np.arange(lo[k], hi[k] + 1, dtype=np.int64) + 1 for k in range(3)]
        ks = np.stack(np.meshgrid(*odd, indexing="ij"), axis=-1).reshape(-1, 3)
        pts = ks * (0.5 * h)  # the bits of (k + 1/2) h
        inside = np.sum((pts - c) ** 2, axis=1) <= r * r
        for j in np.nonzero((dist[i, :i] < reach[i, :i]))[0]:
            inside &= np.sum((pts - centers[j]) ** 2, axis=1) > radii[j] ** 2
        # about the box's first corner K (Python integers: a sphere far from the origin needs more than 64 bits),
        # d = k - K small: sum k_a k_b = n K_a K_b + K_a sum d_b + K_b sum d_a + sum d_a d_b
        corner = [2 * int(lo[a]) + 1 for a in range(3)]
        d = ks[inside] - np.array(corner, dtype=np.int64)
        n = len(d)
        d_sum = [int(d[:, a].sum()) for a in range(3)]
        count += n
        for a in range(3):
            first_k[a] += n * corner[a] + d_sum[a]
            for b in range(a, 3):
                second_k[a][b] += (n * corner[a] * corner[b] + corner[a] * d_sum[b] + corner[b] * d_sum[a]
                                   + int((d[:, a] * d[:, b]).sum()))
    total_m = cell_mass * count
    first = np.array([cell_mass * (0.5 * h) * float(f) for f in first_k])
    second = np.array([[cell_mass * (0.25 * h * h) * float(second_k[min(a, b)][max(a, b)]) for b in range(3)]
                       for a in range(3)])
    com = first / total_m
    # inertia about the origin from second moments, shifted to the centre of mass
    cov = second - total_m * np.outer(com, com)
    inertia = np.trace(cov) * np.eye(3) - cov + np.eye(3) * total_m * h * h / 6.0
    return MassProperties(total_m, com, inertia)


def tube_mass_properties(outer_diameter: float, wall_thickness: float, length: float, density: float) -> MassProperties:
    """Closed-form mass properties of a hollow circular tube along z, centred at the origin.

    m = rho pi (Ro^2 - Ri^2) L; I_zz = m (Ro^2 + Ri^2) / 2; I_xx = I_yy = m (3 (Ro^2 + Ri^2) + L^2) / 12.
    Lengths in m within [1e-9, 1e6] (``wall_thickness`` at most half the outer diameter), density in
    kg/m^3 within [1e-3, 1e6].
    """
    outer_diameter = _length("outer_diameter", outer_diameter)
    wall_thickness = _length("wall_thickness", wall_thickness)
    if wall_thickness > outer_diameter / 2.0:
        raise ValueError(f"wall_thickness must be at most half of outer_diameter ({outer_diameter / 2.0:g} m), "
                         f"got {wall_thickness:g}")
    length = _length("length", length)
    density = _density(density)
    ro = outer_diameter / 2.0
    ri = ro - wall_thickness
    m = density * math.pi * (ro * ro - ri * ri) * length
    izz = 0.5 * m * (ro * ro + ri * ri)
    ixx = m * (3.0 * (ro * ro + ri * ri) + length * length) / 12.0
    return MassProperties(m, np.zeros(3), np.diag([ixx, ixx, izz]))


def hollow_stem(
    outer_diameter: float = 5.2e-3,
    wall_thickness: float = 1e-3,
    length: float = 25e-3,
    *,
    rings: int | None = None,
    spheres_per_ring: int | None = None,
    stagger: bool = True,
) -> MultiSphere:
    """A hollow stem along the body z axis, centred at the origin, as rings of spheres.

    Each ring is a closed ring of spheres of diameter ``wall_thickness`` on the mid-wall circle of
    radius ``(outer_diameter - wall_thickness) / 2``; neighbours in a ring overlap or touch
    (``spheres_per_ring`` defaults to ``ceil(2 pi R_mid / wall_thickness)``, the fewest that close
    it). The bore stays open. ``rings`` rings are spread evenly so the end spheres are flush with the
    stem's ends; by default their axial pitch is the smallest not above 1.15 sphere diameters
    (22 rings, 308 spheres for the study's 5.2 mm x 1 mm x 25 mm stem). With ``stagger`` every other
    ring is turned by half a pitch, which narrows the gaps between rings. All lengths in m, within
    [1e-9, 1e6]; ``rings`` and ``spheres_per_ring`` are integers (2.5 is refused, not truncated); the
    stem may hold at most :data:`MAX_TEMPLATE_SPHERES` spheres.
    """
    d_out = _length("outer_diameter", outer_diameter)
    t = real_in("wall_thickness", wall_thickness, LENGTH_RANGE[0], d_out / 2.0, low_open=False, high_open=False,
                unit="m")
    L = _length("length", length, low=t)
    boolean("stagger", stagger)
    r_mid = (d_out - t) / 2.0
    r = t / 2.0
    if spheres_per_ring is None:
        n_ring = max(3, math.ceil(2.0 * math.pi * r_mid / t - 1e-9))
        if n_ring > MAX_TEMPLATE_SPHERES:
            raise ValueError(f"wall_thickness {t:g} m is too thin for outer_diameter {d_out:g} m: a ring would need "
                             f"{n_ring} spheres, more than {MAX_TEMPLATE_SPHERES}")
    else:
        n_ring = integer("spheres_per_ring", spheres_per_ring, 3, MAX_TEMPLATE_SPHERES)
    if rings is None:
        n_rings = 1 + math.ceil((L - t) / (1.15 * t) - 1e-9) if L > t else 1
    else:
        n_rings = integer("rings", rings, 1, MAX_TEMPLATE_SPHERES)
    if n_ring * n_rings > MAX_TEMPLATE_SPHERES:
        raise ValueError(f"rings x spheres_per_ring = {n_rings} x {n_ring} = {n_rings * n_ring} spheres, more than "
                         f"{MAX_TEMPLATE_SPHERES} (length {L:g} m, wall_thickness {t:g} m)")
    z = np.linspace(-(L / 2.0 - r), L / 2.0 - r, n_rings) if n_rings > 1 else np.zeros(1)
    centers = []
    for k, zk in enumerate(z):
        phase = (math.pi / n_ring) if (stagger and k % 2) else 0.0
        ang = phase + 2.0 * math.pi * np.arange(n_ring) / n_ring
        cos, sin = cos_sin(ang)  # the math module's: NumPy's SIMD sine rounds otherwise on other CPUs
        centers.append(np.stack([r_mid * cos, r_mid * sin, np.full(n_ring, zk)], axis=1))
    centers = np.concatenate(centers)
    return MultiSphere(centers, np.full(len(centers), r))
