"""Property-based tests (Hypothesis) of input handling over the public API, the envs and the CLI.

Every invalid input raises ValueError (or a warpdem error; the CLI exits with a message) naming
the argument, at the call that received it; every valid input is accepted. The catalogue of entry
points, the specification of valid values and the strategies are the package ``tests/fuzz`` (the
harness that ``scripts/reliability.py`` runs to write the table in docs/reliability.md); here each
entry point gets a few Hypothesis examples. Then properties of the shared validators, and one
regression test per example of project issue 11, points 7 and 8. Nothing here simulates more than a
few steps of one sphere.
"""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import fuzz
import warpdem as wd
from helpers import DEVICE, ball_scene
from warpdem import _checks

ENTRIES = fuzz.catalogue()
FAST = settings(max_examples=25, deadline=None, database=None, suppress_health_check=list(HealthCheck))


@pytest.mark.filterwarnings("ignore")
@pytest.mark.parametrize("entry", ENTRIES, ids=lambda e: e.name)
@settings(FAST, max_examples=40)
@given(data=st.data())
def test_every_entry_point_accepts_valid_input_and_refuses_invalid_input_by_name(entry, data):
    case = data.draw(entry.cases(), label="case")
    out = fuzz.run_case(entry, case, seconds=20.0)
    assert out.cls in fuzz.GOOD, f"{out.cls}: {case!r} -> {out.detail}"


# -- the shared validators ---------------------------------------------------------------------------------

NOT_REAL = st.sampled_from([None, True, False, np.bool_(True), "0.5", b"1", [0.5], (0.5,), {}, 1 + 2j,
                            np.complex128(1), np.array([0.5]), object()])


@FAST
@given(value=NOT_REAL)
def test_real_refuses_what_is_not_a_real_number_by_name(value):
    with pytest.raises(ValueError, match="^speed must be a real number"):
        _checks.real("speed", value)


@FAST
@given(value=st.one_of(st.floats(allow_nan=False, allow_infinity=False), st.integers(-10**300, 10**300)))
def test_real_returns_finite_reals_unchanged(value):
    assert _checks.real("x", value) == float(value)


@FAST
@given(value=st.one_of(st.just(math.nan), st.just(math.inf), st.just(-math.inf), st.just(10**400)))
def test_real_refuses_non_finite_values(value):
    with pytest.raises(ValueError, match="^x must be finite"):
        _checks.real("x", value)


@FAST
@given(value=st.floats(allow_nan=True, allow_infinity=True).filter(lambda x: not x.is_integer()))
def test_integer_refuses_non_integers_instead_of_truncating(value):
    with pytest.raises(ValueError, match="^count must be an integer"):
        _checks.integer("count", value)


@FAST
@given(value=st.integers(-10**30, 10**30))
def test_integer_returns_integers_and_integral_floats(value):
    assert _checks.integer("n", value) == value
    assert _checks.integer("n", np.int64(value % 2**62)) == value % 2**62
    if abs(value) < 2**53:
        assert _checks.integer("n", float(value)) == value


@pytest.mark.parametrize("value", [True, False, np.bool_(False)])
def test_integer_refuses_bools(value):
    with pytest.raises(ValueError, match="^n must be an integer"):
        _checks.integer("n", value)


@FAST
@given(shape=st.lists(st.integers(0, 4), max_size=3).filter(lambda s: tuple(s) != (3,)))
def test_vector_refuses_every_other_shape(shape):
    with pytest.raises(ValueError, match=r"^v must have shape \(3,\)"):
        _checks.vector("v", np.zeros(shape))


@FAST
@given(dtype=st.sampled_from([bool, complex, str, object]))
def test_arrays_refuse_non_real_dtypes(dtype):
    with pytest.raises(ValueError, match="^v must"):
        _checks.finite_array("v", np.ones((2, 3)).astype(dtype), (3,))


@FAST
@given(v=st.lists(st.floats(-1e300, 1e300), min_size=3, max_size=3).filter(lambda v: any(v)),
       scale=st.sampled_from([1.0, 1e-200, 1e200, 1e-300]))
def test_unit_vectors_are_normalised_safely_whatever_their_scale(v, scale):
    with np.errstate(over="ignore"):
        a = np.array(v) * scale
    if not np.any(a) or not np.all(np.isfinite(a)):
        return
    u = np.array(wd.Plane(normal=a).normal)
    assert np.isclose(np.linalg.norm(u), 1.0, rtol=1e-12)
    big = np.argmax(np.abs(a))
    assert np.sign(u[big]) == np.sign(a[big])


@FAST
@given(v=st.lists(st.floats(-1e3, 1e3), min_size=3, max_size=3).filter(lambda v: np.linalg.norm(v) > 1e-100))
def test_unit_vectors_of_a_safe_norm_are_divided_as_before_bit_for_bit(v):
    a = np.array(v)
    assert wd.Plane(normal=a).normal == tuple(a / float(np.linalg.norm(a)))


# -- regression tests: project issue 11, point 7 (silent coercions) ------------------------------------------

@pytest.fixture(scope="module")
def sim():
    scene = ball_scene()
    scene.add_particles(wd.MultiSphere([[0, 0, 0]], [1e-3]), "glass", positions=[[0, 0, 0.1]])
    return wd.Simulation(scene, device=DEVICE)


@pytest.mark.parametrize("n", [2.5, 0.5, True, "3", None, -1, 2**31])
def test_step_refuses_non_integer_and_out_of_range_counts(sim, n):
    before = sim.step_count
    with pytest.raises(ValueError, match="^n must"):
        sim.step(n)
    assert sim.step_count == before
    sim.step(2.0)  # an integral float is an integer
    assert sim.step_count == before + 2


@pytest.mark.parametrize("call", ["state", "wall_origins", "factory_reports"])
@pytest.mark.parametrize("world", [1.9, 0.5, None, "0", True, -1, 1])
def test_world_indices_are_integers_in_range(sim, call, world):
    with pytest.raises(ValueError, match="^world must"):
        getattr(sim, call)(world)


def test_counts_are_not_truncated():
    with pytest.raises(ValueError, match="^rings must be an integer, got 2.5"):
        wd.hollow_stem(rings=2.5)
    with pytest.raises(ValueError, match="^spheres_per_ring must be an integer"):
        wd.hollow_stem(spheres_per_ring=12.5)
    ball = wd.MultiSphere([[0, 0, 0]], [1e-3])
    with pytest.raises(ValueError, match="^count must be an integer, got 2.5"):
        wd.Factory(ball, "glass", wd.Box((0, 0, 0), (1, 1, 1)), rate=1.0, count=2.5)
    assert wd.hollow_stem(rings=3.0).sphere_count == 3 * wd.hollow_stem(rings=1).sphere_count


@pytest.mark.parametrize("make, name", [
    (lambda v: wd.Plane(normal=v), "normal"),
    (lambda v: wd.Plane(point=v), "point"),
    (lambda v: wd.Cylinder(axis=v), "axis"),
    (lambda v: wd.Cylinder(center=v), "center"),
    (lambda v: wd.Scene(gravity=v), "gravity"),
    (lambda v: wd.Box(lower=v, upper=(1, 1, 1)), "lower"),
    (lambda v: ball_scene().add_wall(wd.Plane(), "steel", velocity=v), "velocity"),
])
def test_vectors_must_have_shape_3_not_a_first_row(make, name):
    with pytest.raises(ValueError, match=rf"^{name} must have shape \(3,\), got \(2, 3\)"):
        make([[0, 0, 1], [0, 1, 0]])


def test_huge_and_tiny_normals_are_normalised_not_zeroed():
    assert wd.Plane(normal=(1e200, 0, 0)).normal == (1.0, 0.0, 0.0)
    assert wd.Plane(normal=(1e-200, 0, 0)).normal == (1.0, 0.0, 0.0)
    assert wd.Cylinder(axis=(0, 1e200, 1e200)).axis == pytest.approx((0.0, math.sqrt(0.5), math.sqrt(0.5)))
    with pytest.raises(ValueError, match="normal must be a non-zero vector"):
        wd.Plane(normal=(0.0, -0.0, 0.0))


def test_a_nan_stop_time_is_refused_not_taken_for_never():
    scene = ball_scene()
    with pytest.raises(ValueError, match="^stop_time must be finite, got nan"):
        scene.add_wall(wd.Plane(), "steel", stop_time=math.nan)
    assert scene.walls[-1].stop_time == math.inf  # only the floor: the default stop time is "never"
    assert scene.add_wall(wd.Plane(), "steel", start_time=math.inf, stop_time=math.inf) == 1


def test_a_multisphere_needs_a_sphere():
    with pytest.raises(ValueError, match="^centers must hold between 1 and"):
        wd.MultiSphere(np.zeros((0, 3)), [])


def _env(**kw):
    import gymnasium as gym

    import envs
    return gym.make(envs.ENV_ID, **{"preset": "tiny", "device": "cpu", **kw})


@pytest.mark.parametrize("action", [np.array([0.3 + 1j, 0.5]), np.array([0.3, 0.5], dtype=complex),
                                    np.array(["0.3", "0.5"]), np.array([True, False])])
def test_a_complex_boolean_or_string_action_is_refused_not_cast(action):
    env = _env(params=["stem_stem_static_friction", "stem_stem_rolling_friction"])
    env.unwrapped._vec._run = fuzz.fake_results
    env.reset(seed=0)
    with pytest.raises(ValueError, match="^action must hold real numbers|^action must be an array"):
        env.step(action)
    assert env.step(np.array([0.3, 0.1]))[0][0] == pytest.approx(30.0)  # the stub's angle: a valid action runs


@pytest.mark.parametrize("angle", [True, False, "30", None, 1 + 0j, math.nan, 90.5])
def test_target_angle_is_a_real_number_of_degrees(angle):
    with pytest.raises(ValueError, match="^target_angle must"):
        _env(target_angle=angle)
    assert _env(target_angle=np.float32(30.5)).unwrapped.target_angle == 30.5


# -- regression tests: project issue 11, point 8 (wrong error types) -----------------------------------------

@pytest.mark.parametrize("name", [["glass"], {"glass": 1}, None, 5])
def test_material_names_must_be_strings(name):
    scene = ball_scene()
    ball = wd.MultiSphere([[0, 0, 0]], [1e-3])
    with pytest.raises(ValueError, match="^material must be a material name"):
        scene.add_particles(ball, name, positions=[[0, 0, 0.1]])
    with pytest.raises(ValueError, match="^material must be a material name"):
        scene.add_wall(wd.Plane(), name)
    with pytest.raises(ValueError, match="^material a must be a material name"):
        scene.set_interaction(name, "glass", wd.Interaction(0.5, 0.3, 0.1))
    with pytest.raises(ValueError, match="^material b must be a material name"):
        scene.set_interaction("glass", name, wd.Interaction(0.5, 0.3, 0.1))
    with pytest.raises(ValueError, match="^material must be a non-empty string"):
        wd.Factory(ball, name, wd.Box((0, 0, 0), (1, 1, 1)), rate=1.0, count=1)


def test_state_none_and_fractional_worlds_and_walls(sim):
    with pytest.raises(ValueError, match="^world must be an integer, got None"):
        sim.state(None)
    with pytest.raises(ValueError, match="^world must be an integer, got 0.5"):
        sim.set_wall_motion(0.5, 0, start_time=1.0)
    with pytest.raises(ValueError, match="^wall must be an integer"):
        sim.set_wall_motion(0, 0.5, start_time=1.0)
    with pytest.raises(ValueError, match="^worlds must be None or a sequence"):
        sim.states(0)
    with pytest.raises(ValueError, match=r"^worlds must lie in \[0, 0\], got 5"):
        sim.states([5])
    sim.set_wall_motion(0, 0, start_time=math.inf, stop_time=math.inf)  # "never" is a time


def test_a_negative_factory_seed_fails_at_the_factory():
    with pytest.raises(ValueError, match=r"^seed must lie in \[0, inf\), got -1"):
        wd.Factory(wd.MultiSphere([[0, 0, 0]], [1e-3]), "glass", wd.Box((0, 0, 0), (1, 1, 1)), rate=1.0, count=1,
                   seed=-1)


@pytest.mark.parametrize("radius", [1e-200, 1e200, 0.0, -1e-3])
def test_radii_outside_the_representable_range_are_refused(radius):
    with pytest.raises(ValueError, match=r"^radii must"):
        wd.MultiSphere([[0, 0, 0]], [radius])
    with pytest.raises(ValueError, match=r"^radius must"):
        wd.rayleigh_time_step(wd.Material(0.3, 1e7, 1000), radius)


def test_a_1e200_m_cylinder_and_overflowing_numbers():
    with pytest.raises(ValueError, match=r"^radius must lie in \[1e-09, 1e\+06\] m"):
        wd.Cylinder(radius=1e200)
    with pytest.raises(ValueError, match="^height must lie in"):
        wd.Cylinder(height=1e200)
    with pytest.raises(ValueError, match="^poisson must be finite"):
        wd.Material(10**400, 1e7, 1000)
    with pytest.raises(ValueError, match="^outer_diameter must be a real number"):
        wd.tube_mass_properties("a", 1e-3, 1e-3, 1000)
    with pytest.raises(ValueError, match="^material must be a warpdem.Material"):
        wd.rayleigh_time_step(None, 1e-3)


def test_a_lattice_too_fine_for_the_union_is_refused():
    shape = wd.MultiSphere([[0, 0, 0], [0.1, 0, 0]], [1e-3, 5e-2])
    with pytest.raises(ValueError, match="^radii: sphere 1 .* with_mass_properties"):
        shape.mass_properties(1000.0)


@pytest.mark.filterwarnings("ignore:.*render_mode")
@pytest.mark.parametrize("kw, name", [
    (dict(device="gpu7"), "device"), (dict(device=["cpu"]), "device"), (dict(device="cuda:7"), "device"),
    (dict(log="/no/such/folder/run.rrd"), "log"), (dict(log=5), "log"), (dict(render_mode="human"), "render_mode"),
    (dict(params="stem_poisson"), "params"), (dict(params=5), "params"), (dict(fixed=[0.3]), "fixed"),
    (dict(preset=["tiny"]), "preset"),
])
def test_env_arguments_fail_at_construction(kw, name):
    with pytest.raises(ValueError, match=f"^{name}"):
        _env(**kw)
    from envs import CylinderLiftVectorEnv
    with pytest.raises(ValueError, match=f"^{name}"):
        CylinderLiftVectorEnv(2, **{"preset": "tiny", "device": "cpu", **kw})


@pytest.mark.parametrize("num_envs", [2.5, True, 0, None, "2", 2**21])
def test_num_envs(num_envs):
    from envs import CylinderLiftVectorEnv
    with pytest.raises(ValueError, match="^num_envs must"):
        CylinderLiftVectorEnv(num_envs, preset="tiny", device="cpu")


@pytest.mark.parametrize("kw, name", [
    (dict(seed=-1), "seed"), (dict(seed=2.5), "seed"), (dict(preset=["tiny"]), "preset"),
    (dict(params=[0.3]), "params"), (dict(device="gpu7"), "device"), (dict(log="/no/such/dir/x.rrd"), "log"),
    (dict(checkpoint_interval=0), "checkpoint_interval"), (dict(wall_limit=10.0), "wall_limit"),
    (dict(progress="no"), "progress"),
])
def test_the_scenario_refuses_bad_arguments_before_building_anything(kw, name):
    with pytest.raises(ValueError, match=f"^{name}"):
        wd.scenarios.cylinder_lift(**{"preset": "tiny", "device": "cpu", **kw})


@pytest.mark.parametrize("args, message", [
    (["--seed=-1"], "argument --seed: the seed must be an integer >= 0"),
    (["--seed=2.5"], "argument --seed"),
    (["--device=gpu7"], "argument --device: device 'gpu7' is not a Warp device here"),
    (["--preset=huge"], "argument --preset: invalid choice"),
])
def test_cli_arguments_are_refused_while_parsing(args, message, capsys):
    from warpdem import cli
    with pytest.raises(SystemExit) as done:
        cli.main(["pile"] + args)
    assert done.value.code == 2
    assert message in capsys.readouterr().err


def test_cli_refuses_a_parameter_set_twice():
    from warpdem import cli
    with pytest.raises(SystemExit, match="--set stem_poisson is given more than once"):
        cli.parse_set(["stem_poisson=0.3", " stem_poisson=0.4"])
