"""The Gymnasium environments on the CPU with the tiny preset."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import envs
from envs import CylinderLiftEnv, CylinderLiftVectorEnv, PARAMETER_NAMES
from helpers import DEVICE
from warpdem.study import MEASURED_ANGLE, STUDY_SPACE

ACTION = np.array([0.3, 0.5])  # stem_stem_static_friction, stem_stem_rolling_friction (X4, X5)
PARAMS = ["stem_stem_rolling_friction", "stem_stem_static_friction"]  # any order: the action is in Table 2's


def _make(**kw):
    return gym.make(envs.ENV_ID, preset="tiny", device=DEVICE, **kw)


def test_registration_and_spaces():
    env = _make()
    assert isinstance(env.unwrapped, CylinderLiftEnv)
    assert env.unwrapped.param_names == PARAMETER_NAMES
    np.testing.assert_allclose(env.action_space.low, [0.2, 50e6, 0.1, 0.2, 0.05, 0.4, 0.3, 0.2])
    np.testing.assert_allclose(env.action_space.high, [0.5, 90e6, 0.6, 0.6, 0.15, 0.8, 0.6, 0.4])
    assert env.observation_space == gym.spaces.Box(-90.0, 90.0, (1,), np.float32)
    sub = _make(params=PARAMS, fixed={"stem_steel_rolling_friction": 0.26})
    assert sub.unwrapped.param_names == ("stem_stem_static_friction", "stem_stem_rolling_friction")
    np.testing.assert_allclose(sub.unwrapped.to_coded([0.4, 0.1]), [0.0, 0.0])
    np.testing.assert_allclose(sub.unwrapped.to_physical([-1.0, 1.0]), [0.2, 0.15])
    vec = gym.make_vec(envs.ENV_ID, num_envs=3, preset="tiny", device=DEVICE)
    assert isinstance(vec, CylinderLiftVectorEnv)
    assert vec.action_space.shape == (3, 8) and vec.observation_space.shape == (3, 1)
    assert vec.metadata["autoreset_mode"] == gym.vector.AutoresetMode.DISABLED


def test_bad_actions_and_arguments_are_refused():
    env = _make(params=PARAMS)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"stem_stem_static_friction must lie in \[0.2, 0.6\], got 0.7"):
        env.step(np.array([0.7, 0.1]))
    with pytest.raises(ValueError, match="stem_stem_rolling_friction must be finite"):
        env.step(np.array([0.3, np.nan]))
    with pytest.raises(ValueError, match="action must have shape"):
        env.step(np.array([0.3, 0.1, 0.2]))
    with pytest.raises(ValueError, match="unknown parameter 'friction' in params"):
        _make(params=["friction"])
    with pytest.raises(ValueError, match=r"fixed\['stem_poisson'\] must lie in \[0.2, 0.5\]"):
        _make(params=PARAMS, fixed={"stem_poisson": 0.7})
    with pytest.raises(ValueError, match="unknown parameter 'friction' in fixed"):
        _make(params=PARAMS, fixed={"friction": 0.3})
    with pytest.raises(ValueError, match=r"fixed\['stem_stem_static_friction'\]: .* is an action coefficient"):
        _make(params=PARAMS, fixed={"stem_stem_static_friction": 0.3})
    vec = CylinderLiftVectorEnv(2, preset="tiny", device=DEVICE)
    with pytest.raises(RuntimeError, match="call reset"):
        vec.step(vec.action_space.sample())
    with pytest.raises(ValueError, match=r"preset must be one of paper, quick, tiny or a Preset, got 'huge'"):
        CylinderLiftVectorEnv(1, preset="huge", device=DEVICE)
    with pytest.raises(ValueError, match=r"wall_limit must lie in \(0, 1e\+200\] s \(or math.inf: never\), got -1"):
        _make(wall_limit=-1)
    with pytest.raises(ValueError, match="checkpoint_dir must be a folder path, got 3"):
        _make(checkpoint_dir=3)


@pytest.fixture(scope="module")
def runs():
    """Two single envs (seeds 7 and 8) and one vector env of two (seed 7), the same actions."""
    phys = CylinderLiftEnv(preset="tiny", device=DEVICE, params=PARAMS).to_physical(ACTION)
    singles = []
    for seed in (7, 8):
        env = _make(params=PARAMS)
        env.reset(seed=seed)
        singles.append(env.step(phys))
    vec = gym.make_vec(envs.ENV_ID, num_envs=2, preset="tiny", device=DEVICE, params=PARAMS)
    vec.reset(seed=7)
    batch = vec.step(np.stack([phys, phys]))
    return phys, singles, batch


def test_step_is_a_whole_test(runs):
    phys, singles, _ = runs
    obs, reward, terminated, truncated, info = singles[0]
    assert obs.shape == (1,) and obs.dtype == np.float32 and 0 < obs[0] < 90
    assert reward == pytest.approx(-abs(info["angle"] - 30.82))  # the study's measured angle, the default target
    assert terminated is True and truncated is False
    assert info["params"]["stem_stem_static_friction"] == pytest.approx(phys[0])
    assert info["params"]["stem_poisson"] == pytest.approx(0.35)  # the middle of the study's 0.2-0.5
    assert "wall_time" not in info  # no part of the result: two equal runs have equal info dicts
    assert info["seed"] == 7 and info["simulated_time"] > 0
    assert len(info["sector_angles"]) + len(info["excluded_sectors"]) == 4 and len(info["sector_angles"]) >= 3


def test_vector_env_runs_the_batch_as_worlds_matching_single_envs(runs):
    _, singles, (obs, reward, terminated, truncated, info) = runs
    assert obs.shape == (2, 1) and terminated.all() and not truncated.any()
    np.testing.assert_array_equal(info["seed"], [7, 8])
    np.testing.assert_allclose(obs[:, 0], [s[0][0] for s in singles], atol=0.05)
    assert obs[0, 0] != obs[1, 0]  # different seeds, different piles
    assert isinstance(info["wall_time"], float) and info["wall_time"] > 0


def test_same_seed_and_action_give_the_same_angle(runs):
    phys, singles, _ = runs
    env = _make(params=PARAMS)
    env.reset(seed=7)
    again = env.step(phys)
    assert again[0][0] == singles[0][0][0]
    assert env.unwrapped.last_wall_time > 0


def test_gymnasium_environment_checks():
    env = CylinderLiftEnv(preset="tiny", device=DEVICE, params=["stem_stem_static_friction"])
    with pytest.warns(UserWarning, match="normalized"):  # physical units, as documented
        check_env(env, skip_render_check=True)


def test_action_table_in_the_docstring_is_the_study_space():
    assert CylinderLiftEnv(preset="tiny", device=DEVICE).target_angle == MEASURED_ANGLE
    rows = [line.split("|")[1:-1] for line in CylinderLiftEnv.__doc__.splitlines() if line.strip().startswith("| X")]
    assert [r[1].strip() for r in rows] == list(STUDY_SPACE.names)
    np.testing.assert_allclose([[float(r[3]), float(r[4])] for r in rows], np.c_[STUDY_SPACE.low, STUDY_SPACE.high])


def test_replicates_run_as_worlds_on_distinct_seeds_and_report_their_spread():
    """Stand-in (known response plus seeded noise): the structure of replicates, exactly."""
    from calibration.standin import StandInVectorEnv, known_response
    env = StandInVectorEnv(2, params=["stem_stem_static_friction"], replicates=3)
    env.reset(seed=[5, 9])
    obs, reward, _, _, info = env.step(np.array([[0.3], [0.5]]))
    np.testing.assert_array_equal(info["replicate_seeds"], [[15, 16, 17], [27, 28, 29]])
    expected = np.array([[known_response({"stem_stem_static_friction": mu}) + np.random.default_rng(s).normal(0, 0.1)
                          for s in seeds] for mu, seeds in zip([0.3, 0.5], info["replicate_seeds"])])
    np.testing.assert_allclose(info["replicate_angles"], expected)
    np.testing.assert_allclose(obs[:, 0], expected.mean(axis=1), rtol=1e-6)
    np.testing.assert_allclose(info["angle_sd"], expected.std(axis=1, ddof=1))
    lo, hi = info["angle_interval"].T
    assert np.all((lo < info["angle"]) & (info["angle"] < hi))
    np.testing.assert_allclose(reward, -np.abs(expected.mean(axis=1) - env.target_angle))
    assert info["sector_angles"].shape == (2, 3 * 4)
    with pytest.raises(ValueError, match="replicates must"):
        CylinderLiftVectorEnv(2, preset="tiny", device=DEVICE, replicates=0)


def test_a_replicate_is_the_run_of_its_seed_alone():
    env = _make(params=PARAMS, replicates=2)
    env.reset(seed=4)
    obs, _, _, _, info = env.step(np.array([0.3, 0.08]))
    assert info["replicate_seeds"] == [8, 9] and obs[0] == pytest.approx(np.mean(info["replicate_angles"]))
    assert info["angle_sd"] == pytest.approx(np.std(info["replicate_angles"], ddof=1))
    assert set(info["method_angles"]) == {"flank", "silhouette", "cone"}
    alone = _make(params=PARAMS)
    alone.reset(seed=9)
    single = alone.step(np.array([0.3, 0.08]))
    if DEVICE == "cpu":
        assert single[0][0] == np.float32(info["replicate_angles"][1])


def test_a_bed_too_small_for_a_pile_gives_a_negative_angle_inside_the_observation_space():
    """12 short stems (a tiny variant) at the study's first path step, seed 1: the flank fit slopes
    the other way; the observation reports it unclipped, and it lies in the observation space."""
    from warpdem.scenarios import preset_variant

    env = CylinderLiftEnv(preset=preset_variant("tiny", ["stems=12"]), device=DEVICE, params=PARAMS + [
        "stem_steel_rolling_friction"])
    env.reset(seed=1)
    obs, *_ = env.step(np.array([0.2, 0.05, 0.2]))
    assert env.observation_space.contains(obs)
    if DEVICE == "cpu":
        assert obs[0] < 0  # -4.24 deg on the CPU (deterministic)
