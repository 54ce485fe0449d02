"""Bad input is refused with a ValueError naming the field and its range; unstable runs stop loudly."""

import math

import numpy as np
import pytest

import warpdem as wd
from helpers import DEVICE, GLASS, ball_scene


@pytest.mark.parametrize("kwargs, match", [
    (dict(poisson=0.5 + 1e-9, shear_modulus=1e7, density=1000), r"poisson must lie in \(-1, 0.5\]"),
    (dict(poisson=-1.0, shear_modulus=1e7, density=1000), r"poisson must lie in \(-1, 0.5\]"),
    (dict(poisson=0.3, shear_modulus=0.0, density=1000), r"shear_modulus must lie in \[0.001, 1e\+15\] Pa"),
    (dict(poisson=0.3, shear_modulus=1e7, density=-1), r"density must lie in \[0.001, 1e\+06\] kg/m\^3"),
    (dict(poisson=float("nan"), shear_modulus=1e7, density=1000), "poisson must be finite"),
])
def test_material_ranges(kwargs, match):
    with pytest.raises(ValueError, match=match):
        wd.Material(**kwargs)


@pytest.mark.parametrize("kwargs, match", [
    (dict(restitution=0.0, static_friction=0.3, rolling_friction=0.1), r"restitution must lie in \(0, 1\]"),
    (dict(restitution=1.2, static_friction=0.3, rolling_friction=0.1), r"restitution must lie in \(0, 1\]"),
    (dict(restitution=0.5, static_friction=-0.1, rolling_friction=0.1), r"static_friction must lie in \[0, 1e\+06\]"),
    (dict(restitution=0.5, static_friction=0.3, rolling_friction=-1e-3), r"rolling_friction must lie in \[0, 1e\+06\]"),
    (dict(restitution=0.5, static_friction=math.inf, rolling_friction=0.1), "static_friction must be finite"),
])
def test_interaction_ranges(kwargs, match):
    with pytest.raises(ValueError, match=match):
        wd.Interaction(**kwargs)


def test_incompressible_poisson_ratio_is_accepted_with_finite_moduli_and_time_step():
    soft = wd.Material(poisson=0.5, shear_modulus=70e6, density=758.0)  # the study's upper stem value
    assert soft.youngs_modulus == pytest.approx(3.0 * 70e6)  # E = 2 G (1 + v)
    e_star = wd.materials.effective_youngs_modulus(soft, soft)
    g_star = wd.materials.effective_shear_modulus(soft, soft)
    assert e_star == pytest.approx(3.0 * 70e6 / (2 * 0.75))  # 1/E* = 2 (1 - v^2) / E
    assert g_star == pytest.approx(70e6 / (2 * 1.5))  # 1/G* = 2 (2 - v) / G
    t_r = wd.rayleigh_time_step(soft, 1e-3)
    assert t_r == pytest.approx(math.pi * 1e-3 * math.sqrt(758.0 / 70e6) / (0.1631 * 0.5 + 0.8766))
    assert all(math.isfinite(v) and v > 0 for v in (e_star, g_star, t_r))


def test_values_are_immutable():
    m = wd.Material(poisson=0.3, shear_modulus=1e7, density=1000)
    with pytest.raises(AttributeError):
        m.poisson = 0.2


def test_shape_and_particle_input():
    with pytest.raises(ValueError, match="radii must be > 0"):
        wd.MultiSphere([[0, 0, 0]], [0.0])
    with pytest.raises(ValueError, match="radii must be > 0"):
        wd.MultiSphere([[0, 0, 0], [1, 0, 0]], [1e-3, -1e-3])
    with pytest.raises(ValueError, match="centers must be finite"):
        wd.MultiSphere([[0, np.nan, 0]], [1e-3])
    scene = ball_scene()
    ball = wd.MultiSphere([[0, 0, 0]], [1e-3])
    with pytest.raises(ValueError, match="material 'sand' is not a known material"):
        scene.add_particles(ball, "sand", positions=[[0, 0, 0.1]])
    with pytest.raises(ValueError, match="positions must be finite"):
        scene.add_particles(ball, "glass", positions=[[0, 0, np.inf]])
    with pytest.raises(ValueError, match="orientations must be unit quaternions"):
        scene.add_particles(ball, "glass", positions=[[0, 0, 0.1]], orientations=[[0, 0, 0, 2.0]])
    with pytest.raises(ValueError, match="velocities must have one row per position"):
        scene.add_particles(ball, "glass", positions=[[0, 0, 0.1]] * 3, velocities=[[0, 0, 0]] * 2)
    with pytest.raises(ValueError, match="material 'rubber' is not a known material"):
        scene.add_wall(wd.Plane(), material="rubber")
    with pytest.raises(ValueError, match="normal must be a non-zero vector"):
        wd.Plane(normal=(0, 0, 0))
    with pytest.raises(ValueError, match=r"radius must lie in \[1e-09, 1e\+06\] m"):
        wd.Cylinder(radius=-0.1)


def test_missing_interaction_and_empty_scene():
    scene = wd.Scene()
    scene.add_material("a", GLASS)
    scene.add_material("b", GLASS)
    scene.add_wall(wd.Plane(), material="b")
    with pytest.raises(ValueError, match="scene has no particles"):
        wd.Simulation(scene, device=DEVICE)
    scene.add_particles(wd.MultiSphere([[0, 0, 0]], [1e-3]), "a", positions=[[0, 0, 0.1]])
    with pytest.raises(ValueError, match="interaction between 'a' and 'a' is missing"):
        wd.Simulation(scene, device=DEVICE)
    scene.set_interaction("a", "a", wd.Interaction(0.5, 0.3, 0.1))
    with pytest.raises(ValueError, match="interaction between 'a' and 'b' is missing"):
        wd.Simulation(scene, device=DEVICE)


def test_simulation_arguments():
    scene = ball_scene()
    scene.add_particles(wd.MultiSphere([[0, 0, 0]], [1e-3]), "glass", positions=[[0, 0, 0.1]])
    with pytest.raises(ValueError, match=r"rayleigh_fraction must lie in \(0, "):
        wd.Simulation(scene, device=DEVICE, rayleigh_fraction=1.5)
    with pytest.raises(ValueError, match=r"dt must lie in \(0, inf\)"):
        wd.Simulation(scene, device=DEVICE, dt=0.0)
    with pytest.raises(ValueError, match=r"world must lie in \[0, 0\]"):
        wd.Simulation(scene, device=DEVICE).state(world=1)


def _unstable_batch():
    scenes = []
    for v in (0.01, 20.0):
        s = ball_scene(restitution=0.5)
        s.add_particles(wd.MultiSphere([[0, 0, 0]], [1e-3]), "glass", positions=[[0, 0, 1.5e-3]], velocities=[[0, 0, -v]])
        scenes.append(s)
    return scenes


def test_unstable_world_is_named_with_its_step():
    """World 1 of a batch is run at a huge time step onto the floor; the error names world 1 and its step,
    the same step whatever the segments' length (the clock advances once a segment, up to the failed step),
    and the state is the one a run of exactly the steps before it ends with."""
    steps = set()
    for segment in (40, 7, 1):
        sim = wd.Simulation(_unstable_batch(), device=DEVICE, dt=1e-4, allow_large_dt=True, segment_steps=segment)
        with pytest.raises(wd.SimulationError) as info:
            sim.step(100)
        err = info.value
        assert err.world == 1
        assert 0 < err.step < 100
        assert f"world 1, step {err.step}" in str(err)
        assert sim.step_count == err.step  # the state is kept as it was after the last good step
        steps.add(err.step)
        good = wd.Simulation(_unstable_batch(), device=DEVICE, dt=1e-4, allow_large_dt=True, segment_steps=segment)
        good.step(err.step)
        for w in range(2):
            np.testing.assert_array_equal(sim.state(w).centers_of_mass, good.state(w).centers_of_mass)
            np.testing.assert_array_equal(sim.state(w).velocities, good.state(w).velocities)
    assert len(steps) == 1


def test_non_finite_state_is_reported():
    scene = ball_scene()
    scene.add_particles(wd.MultiSphere([[0, 0, 0]], [1e-3]), "glass", positions=[[0, 0, 0.1]])
    sim = wd.Simulation(scene, device=DEVICE)
    sim.state_arrays.body_v.assign(np.array([[np.nan, 0.0, 0.0]]))
    with pytest.raises(wd.SimulationError, match="world 0, step 0, body 0: the state became non-finite"):
        sim.step(5)


@pytest.mark.parametrize("scenes", [5, 2.5, None, "scene", {"a": 1}])
def test_simulation_refuses_what_is_neither_a_scene_nor_a_list_of_scenes_by_name(scenes):
    with pytest.raises(ValueError, match="^scenes must be a warpdem.Scene or a list of them"):
        wd.Simulation(scenes, device=DEVICE)


@pytest.mark.parametrize("span", [1e3, 1e6])
def test_the_hash_grid_stays_within_its_cap_for_extreme_size_ratios(span):
    """A 1 nm sphere and one 1 km (1000 km) away: 4e11 (3e16) cells a side, whose int64 product overflows."""
    from warpdem.simulation import _MAX_CELLS

    scene = ball_scene()
    scene.add_particles(wd.MultiSphere([[0, 0, 0]], [1e-9]), "glass", positions=[[0, 0, 1e-3], [span, span, span]])
    sim = wd.Simulation(scene, device=DEVICE)
    dims = sim._grid_dims()
    assert all(d >= 1 for d in dims)
    assert math.prod(dims) <= _MAX_CELLS["cuda" if sim.device.is_cuda else "cpu"]
