"""Multi-sphere templates: geometry of the hollow stem and mass properties of sphere unions."""

import dataclasses
import math

import numpy as np
import pytest

import warpdem as wd

RHO = 758.0


def _lens_volume(r1, r2, d):
    """Volume of the intersection of two spheres whose centres are d apart."""
    if d >= r1 + r2:
        return 0.0
    return math.pi * (r1 + r2 - d) ** 2 * (d * d + 2 * d * (r1 + r2) - 3 * (r1 - r2) ** 2) / (12 * d)


def _monte_carlo_union(centers, radii, density, samples_per_sphere, seed):
    """Independent estimate: uniform samples in each sphere weighted by 1 / (spheres containing them)."""
    rng = np.random.default_rng(seed)
    mass, first, second = 0.0, np.zeros(3), np.zeros((3, 3))
    for c, r in zip(centers, radii):
        u = rng.normal(size=(samples_per_sphere, 3))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        p = c + u * r * rng.random(samples_per_sphere)[:, None] ** (1 / 3)
        near = np.nonzero(np.linalg.norm(centers - c, axis=1) < radii + r)[0]
        cover = np.sum(np.linalg.norm(p[:, None, :] - centers[near][None], axis=2) <= radii[near][None], axis=1)
        w = density * (4 / 3 * math.pi * r**3) / samples_per_sphere / cover
        mass += w.sum()
        first += (w[:, None] * p).sum(axis=0)
        second += (w[:, None] * p).T @ p
    com = first / mass
    cov = second - mass * np.outer(com, com)
    return mass, com, np.trace(cov) * np.eye(3) - cov


def test_single_sphere_mass_properties():
    r = 3e-3
    mass, com, inertia = wd.MultiSphere([[0.1, 0.0, -0.2]], [r]).mass_properties(RHO)
    m = RHO * 4 / 3 * math.pi * r**3
    assert mass == pytest.approx(m, rel=0.01)
    np.testing.assert_allclose(com, [0.1, 0.0, -0.2], atol=1e-3 * r)
    np.testing.assert_allclose(inertia, 0.4 * m * r * r * np.eye(3), rtol=0.01, atol=1e-2 * 0.4 * m * r * r)


def test_dumbbell_parallel_axis_and_overlap_lens():
    r, d = 1e-3, 1.5e-3  # overlapping pair
    mass, com, inertia = wd.MultiSphere([[0, 0, -d / 2], [0, 0, d / 2]], [r, r]).mass_properties(RHO)
    v = 2 * 4 / 3 * math.pi * r**3 - _lens_volume(r, r, d)
    assert mass == pytest.approx(RHO * v, rel=0.01)
    np.testing.assert_allclose(com, 0.0, atol=1e-3 * r)
    r2, d2 = 1e-3, 5e-3  # disjoint pair: exact parallel-axis values
    mass, com, inertia = wd.MultiSphere([[0, 0, -d2 / 2], [0, 0, d2 / 2]], [r2, r2]).mass_properties(RHO)
    m1 = RHO * 4 / 3 * math.pi * r2**3
    assert inertia[2, 2] == pytest.approx(2 * 0.4 * m1 * r2 * r2, rel=0.01)
    assert inertia[0, 0] == pytest.approx(2 * (0.4 * m1 * r2 * r2 + m1 * (d2 / 2) ** 2), rel=0.01)


def test_hollow_stem_geometry():
    stem = wd.hollow_stem(outer_diameter=5.2e-3, wall_thickness=1e-3, length=25e-3)
    assert 280 <= stem.sphere_count <= 360
    np.testing.assert_allclose(stem.radii, 0.5e-3)
    rho = np.hypot(stem.centers[:, 0], stem.centers[:, 1])
    np.testing.assert_allclose(rho, 2.1e-3, rtol=1e-12)  # mid-wall circle
    z = stem.centers[:, 2]
    assert z.min() == pytest.approx(-12.5e-3 + 0.5e-3) and z.max() == pytest.approx(12.5e-3 - 0.5e-3)
    # each ring is closed: neighbours on a ring touch or overlap
    ring = stem.centers[np.isclose(z, z.min())]
    ang = np.sort(np.arctan2(ring[:, 1], ring[:, 0]))
    chord = 2 * 2.1e-3 * np.sin(np.diff(np.append(ang, ang[0] + 2 * np.pi)) / 2)
    assert np.all(chord <= 1e-3 + 1e-12)
    # ring count and spacing are arguments
    other = wd.hollow_stem(rings=10, spheres_per_ring=20)
    assert other.sphere_count == 200


def test_hollow_stem_mass_properties_match_independent_integration():
    stem = wd.hollow_stem()
    mass, com, inertia = stem.mass_properties(RHO)
    # inclusion-exclusion: only neighbours within a ring overlap pairwise (no triple overlaps)
    c, r = stem.centers, stem.radii
    d = np.linalg.norm(c[:, None] - c[None], axis=2)
    lenses = sum(_lens_volume(r[i], r[j], d[i, j]) for i in range(len(r)) for j in range(i + 1, len(r)))
    exact_mass = RHO * (np.sum(4 / 3 * math.pi * r**3) - lenses)
    assert mass == pytest.approx(exact_mass, rel=0.01)
    mc_mass, mc_com, mc_inertia = _monte_carlo_union(c, r, RHO, 4000, seed=1)
    assert mass == pytest.approx(mc_mass, rel=0.01)
    np.testing.assert_allclose(com, 0.0, atol=1e-3 * 25e-3)
    np.testing.assert_allclose(np.diag(inertia), np.diag(mc_inertia), rtol=0.01)
    # principal axes: the stem axis is the axis of the smallest moment
    moments, axes = np.linalg.eigh(inertia)
    assert abs(axes[:, 0] @ [0, 0, 1]) == pytest.approx(1.0, abs=1e-6)


def test_explicit_mass_properties_override_the_union():
    tube = wd.tube_mass_properties(5.2e-3, 1e-3, 25e-3, RHO)
    stem = wd.hollow_stem().with_mass_properties(tube.mass, tube.center_of_mass, tube.inertia)
    mass, com, inertia = stem.mass_properties(RHO)
    assert mass == pytest.approx(RHO * math.pi * (2.6e-3**2 - 1.6e-3**2) * 25e-3)
    np.testing.assert_allclose(inertia, tube.inertia)
    with pytest.raises(ValueError, match="inertia must be positive definite"):
        stem.with_mass_properties(1.0, [0, 0, 0], np.diag([1.0, 1.0, -1.0]))


def test_preset_variants_set_the_stem_template():
    """A preset's template fields reach the template: rings, spheres per ring and stagger, each read
    from text by its field's type; a template that cannot be built is refused with the field named."""
    from warpdem.scenarios import PRESETS, preset_variant, stem_template

    base = stem_template(PRESETS["paper"])
    assert len(base.radii) == 22 * 14
    touching = preset_variant("paper", ["stem_rings=25"])
    assert touching.name == "paper[stem_rings=25]" and len(stem_template(touching).radii) == 25 * 14
    z = np.unique(np.round(stem_template(touching).centers[:, 2], 12))
    assert np.allclose(np.diff(z), 1e-3)  # touching rings: pitch = one sphere diameter
    plain = stem_template(preset_variant("paper", ["stem_stagger=false", "stem_spheres_per_ring=16"]))
    ring0, ring1 = plain.centers[:16], plain.centers[16:32]
    np.testing.assert_allclose(ring0[:, :2], ring1[:, :2], atol=1e-15)  # no stagger: rings aligned
    staggered = stem_template(PRESETS["paper"]).centers
    assert not np.allclose(staggered[:14, :2], staggered[14:28, :2])
    assert preset_variant("paper", ["stem_rings=none"]) == dataclasses.replace(PRESETS["paper"],
                                                                               name="paper[stem_rings=None]")
    assert preset_variant("tiny", []) is PRESETS["tiny"]
    assert preset_variant("tiny", ["stiffness_scale=0.1234567"]).name == "tiny[stiffness_scale=0.1234567]"  # exact
    with pytest.raises(ValueError, match="preset must be one of paper, quick, tiny or a Preset, got 'huge'"):
        preset_variant("huge", [])
    for bad, match in [(["stem_stagger=maybe"], "stem_stagger takes true or false"),
                       (["stem_rings=2.5"], "stem_rings takes an integer or none"),
                       (["stems=ten"], "stems takes an integer"), (["colour=3"], "FIELD a preset field"),
                       (["stems=3", "stems=4"], "overridden twice"), (["stems=0"], "stems must be an integer >= 1"),
                       (["stiffness_scale=nan"], "stiffness_scale must be finite"),
                       (["lift_time_limit=-1"], r"lift_time_limit must lie in \(0, 1e\+12\]"),
                       (["stem_spheres_per_ring=2"], "stem template: stem_spheres_per_ring must lie in \\[3")]:
        with pytest.raises(ValueError, match=match):
            preset_variant("paper", bad)
