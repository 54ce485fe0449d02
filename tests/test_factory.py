"""Particle factories: scheduled creation, no overlaps at creation, seeded placement, honest reports."""

import numpy as np
import pytest

import warpdem as wd
from helpers import DEVICE, ball_scene, rod


def _factory_scene(seed, count=12, rate=2000.0, region=None, gravity=(0, 0, 0)):
    scene = ball_scene(gravity=gravity)
    scene.add_wall(wd.Cylinder(center=(0, 0, 0), radius=0.02, height=0.03, thickness=2e-3), material="steel")
    scene.add_particles(rod(), "glass", positions=[[0.0, 0.0, 0.012]])  # something to avoid
    region = region or wd.Box(lower=(-0.012, -0.012, 0.004), upper=(0.012, 0.012, 0.02))
    scene.add_factory(wd.Factory(rod(), material="glass", region=region, rate=rate, count=count, seed=seed))
    return scene


def _overlaps(state, walls):
    """Smallest gap (m) between spheres of different bodies, and between spheres and the walls."""
    s = state.existing()
    x, r, b = s.sphere_positions, s.sphere_radii, s.sphere_body
    d = np.linalg.norm(x[:, None] - x[None], axis=2) - (r[:, None] + r[None])
    d[b[:, None] == b[None]] = np.inf
    gaps = [spec.geometry.distance(x, origin) - r for spec, origin in zip(walls, s.wall_origins)]
    return d.min(), min(g.min() for g in gaps)


def test_factory_creates_on_schedule_without_overlaps():
    sim = wd.Simulation(_factory_scene(seed=3), device=DEVICE, dt=1e-5)
    sim.step(300)  # 3 ms: 12 bodies due at 0.5 ms intervals by 5.5 ms
    report = sim.factory_reports(0)[0]
    assert report.placed == 6 and not report.done
    np.testing.assert_allclose(report.times, np.arange(6) / 2000.0, atol=1.5e-5)
    sim.step(600)
    report = sim.factory_reports(0)[0]
    assert report.done and report.behind_since is None
    state = sim.state(0)
    assert state.active.all()
    gap_bodies, gap_walls = _overlaps(state, sim.model.wall_specs)
    assert gap_bodies > 0.0 and gap_walls > 0.0  # nothing moves without gravity: creation gaps persist


def test_same_seed_places_the_same_bodies():
    states = []
    for seed in (5, 5, 6):
        sim = wd.Simulation(_factory_scene(seed=seed), device=DEVICE, dt=1e-5)
        sim.step(700)
        states.append(sim.state(0).existing())
    np.testing.assert_array_equal(states[0].positions, states[1].positions)
    np.testing.assert_array_equal(states[0].orientations, states[1].orientations)
    assert not np.allclose(states[0].positions, states[2].positions)


def test_factory_that_cannot_keep_its_rate_keeps_trying_and_reports():
    small = wd.Box(lower=(-0.004, -0.004, 0.02), upper=(0.004, 0.004, 0.022))
    sim = wd.Simulation(_factory_scene(seed=1, count=20, rate=1e4, region=small, gravity=(0, 0, -9.81)),
                        device=DEVICE, dt=1e-5)
    sim.step(200)
    report = sim.factory_reports(0)[0]
    assert 0 < report.placed < 20
    assert report.behind_since is not None and report.failed_attempts > 0
    assert "fell behind its rate" in report.summary()
    placed = report.placed
    sim.step(3000)  # bodies fall away from the region and the factory catches up
    report = sim.factory_reports(0)[0]
    assert report.placed > placed
    assert report.times == sorted(report.times)


def test_factory_input_is_checked():
    with pytest.raises(ValueError, match=r"rate must lie in \(0, inf\)"):
        wd.Factory(rod(), material="glass", region=wd.Disc(center=(0, 0, 0.1), radius=0.01), rate=0.0, count=3)
    with pytest.raises(ValueError, match="region must be a warpdem.Box or warpdem.Disc"):
        wd.Factory(rod(), material="glass", region=(0, 0, 0), rate=10.0, count=3)
    scene = ball_scene()
    with pytest.raises(ValueError, match="factory material 'sand' is not a known material"):
        scene.add_factory(wd.Factory(rod(), material="sand", region=wd.Disc(center=(0, 0, 0.1), radius=0.01),
                                     rate=10.0, count=3))


def test_sphere_tops_reduce_the_existing_spheres_of_each_world_on_the_device():
    """The lift's pile top comes from a device reduction: it equals the host's max of z + r over the existing
    bodies' spheres (reserved factory bodies left out), world by world, and is -inf for a world with none."""
    empty = ball_scene()
    empty.add_factory(wd.Factory(rod(), material="glass", region=wd.Box(lower=(0, 0, 0.01), upper=(0.01, 0.01, 0.02)),
                                 rate=1.0, count=1, start_time=1.0))
    sim = wd.Simulation([_factory_scene(seed=3, gravity=(0, 0, -9.81)), _factory_scene(seed=4), empty],
                        device=DEVICE, dt=1e-5)
    sim.step(250)
    tops = sim.sphere_tops()
    for w, state in enumerate(sim.states()[:2]):
        ex = state.existing()
        assert 0 < len(ex.masses) < len(state.masses)  # some reserved bodies not yet created
        assert tops[w] == np.max(ex.sphere_positions[:, 2] + ex.sphere_radii)
    assert tops[2] == -np.inf
    kept = tops.copy()
    sim.step(50)
    later = sim.sphere_tops()
    assert later[0] != kept[0]  # world 0 falls under gravity
    np.testing.assert_array_equal(tops, kept)  # an earlier result is not overwritten by a later call
    with pytest.raises(ValueError, match="bodies must be a bool array of one flag a body"):
        sim.state(0).restricted([0, 1])


@pytest.mark.parametrize("region", [wd.Box(lower=(-0.006, -0.006, 0.016), upper=(0.006, 0.006, 0.022)),
                                    wd.Disc(center=(0.0, 0.0, 0.016), radius=0.007, height=0.006)])
def test_drawing_batches_ahead_places_the_same_bodies_as_one_batch_at_a_time(region, monkeypatch):
    """The lookahead (several batches of poses drawn and tested at once, the generator set back to the chosen
    pose's batch) is a speed setting: one batch at a time (what the search did before it), the adaptive
    lookahead and always the most give the same bodies, failed attempts and random states, to the bit."""
    from warpdem import spawner

    results = []
    adaptive = spawner._lookahead
    for rule in (lambda needed, most: 1, lambda needed, most: adaptive(needed, spawner.MAX_LOOKAHEAD),
                 lambda needed, most: spawner.MAX_LOOKAHEAD):
        monkeypatch.setattr(spawner, "_lookahead", rule)  # whatever the device's own cap
        scene = _factory_scene(seed=4, count=30, rate=2e4, region=region, gravity=(0, 0, -9.81))
        scene.factories[0] = wd.Factory(rod(), material="glass", region=region, rate=2e4, count=30, seed=4,
                                        max_attempts=100)
        sim = wd.Simulation(scene, device=DEVICE, dt=1e-5)
        sim.step(3000)
        report = sim.factory_reports(0)[0]
        runs = sim.spawner.state_dict()["runs"]
        results.append((sim.state(0), report, runs[0]["rng"], [r.lookahead for r in sim.spawner.runs]))
    (ref, ref_report, ref_rng, _), *others = results
    # crowded: searches of several batches, and searches that fail (the factory falls behind and tries again)
    assert ref_report.failed_attempts > 200 and ref_report.placed >= 5 and ref_report.behind_since is not None
    assert results[2][3] == [spawner.MAX_LOOKAHEAD]
    for state, report, rng, _ in others:
        assert (report.placed, report.failed_attempts, report.times) == \
            (ref_report.placed, ref_report.failed_attempts, ref_report.times)
        assert rng == ref_rng
        for name in ("positions", "orientations", "velocities", "angular_velocities"):
            assert np.array_equal(getattr(state, name), getattr(ref, name)), name


def test_two_factories_of_one_world_due_together_do_not_place_into_each_other():
    """Bodies one factory creates in a round are not in the grid yet: the world's other factories due in the
    same round test against them too (before, each factory saw only its own)."""
    region = wd.Box(lower=(-0.01, -0.01, 0.02), upper=(0.01, 0.01, 0.03))
    for seeds in ((1, 5), (2, 7), (3, 3)):
        scene = ball_scene()
        for seed in seeds:
            scene.add_factory(wd.Factory(rod(), material="glass", region=region, rate=10.0, count=3, seed=seed))
        sim = wd.Simulation(scene, device=DEVICE, dt=1e-5)
        sim.step(1)
        assert [r.placed for r in sim.factory_reports(0)] == [1, 1]
        gap_bodies, _ = _overlaps(sim.state(0), sim.model.wall_specs)
        assert gap_bodies > 0.0, seeds
