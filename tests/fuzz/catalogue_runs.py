"""The catalogue's entry points that start a run: the scenario functions, the Gymnasium envs
(constructors and ``step``) and the ``warpdem pile`` command line. Where a valid call would start
simulating, a stub raises :class:`~fuzz.outcomes.Accepted` (or returns :func:`fake_results`), so only
the checks made before a run starts are exercised."""

from __future__ import annotations

import importlib
import math
import os
from pathlib import Path
from types import SimpleNamespace
from unittest import mock

import numpy as np
from hypothesis import strategies as st

from warpdem.scenarios import PRESETS
from warpdem._checks import MAX_TIME
from warpdem.study import STUDY_SPACE

from .fixtures import fixtures
from .outcomes import Accepted, Arg, Entry, warnings_off
from .strategies import (as_array, choices, device_names, device_ok, devices, flags, int_ok, ints, is_bool, items_ok,
                         junk, log_ok, logs, real_ok, reals)

__all__ = ["ACTION_NAME", "fake_results", "run_entries"]

ACTION_NAME = "stem_stem_static_friction"  # the env's action when ``fixed`` is varied
STUDY_NAMES = tuple(STUDY_SPACE.names)  # the names a refusal of a parameter dictionary may give


def _study_params(names):
    keys = st.sampled_from(list(STUDY_SPACE.names) + ["poisson", ""] + ([5] if "int" in names else []))
    vals = st.one_of(st.floats(0.0, 1.0), st.floats(), st.sampled_from([7e7, 1e9, True, "0.3", None, 1 + 0j]))
    return st.dictionaries(keys, vals, max_size=3)


def _params_ok(v) -> bool:
    if v is None:
        return True
    if not isinstance(v, dict):
        return False
    for k, x in v.items():
        if not isinstance(k, str) or k not in STUDY_SPACE.names:
            return False
        lo, hi = STUDY_SPACE.ranges[k]
        if not real_ok(x, lo, hi):
            return False
    return True


def _scenario_entries() -> list[Entry]:
    module = importlib.import_module("warpdem.scenarios.cylinder_lift")

    def stub(*args, **kwargs):
        raise Accepted()

    def call(fn_name, base):
        def run(arg, value):
            kw = dict(base)
            if arg == "wall_limit":
                kw["checkpoint"] = str(fixtures().tmp / "run.npz")
            kw[arg] = value
            with mock.patch.object(module, "Simulation", stub):
                return getattr(module, fn_name)(**kw)
        return run

    keys_named = ("params", "unknown parameter")
    positive_time = lambda v: real_ok(v, 0, MAX_TIME, lo_open=True, inf_ok=True)  # noqa: E731
    common = {
        "preset": Arg(lambda: choices(PRESETS), lambda v: isinstance(v, str) and v in PRESETS),
        "device": Arg(devices, device_ok),
        "log": Arg(logs, log_ok),
        "progress": Arg(flags, is_bool),
        "checkpoint_interval": Arg(lambda: st.one_of(reals(0, math.inf, lo_open=True), st.just(math.inf)),
                                   positive_time),
        "wall_limit": Arg(lambda: st.one_of(st.none(), reals(0, math.inf, lo_open=True), st.just(math.inf)),
                          lambda v: v is None or positive_time(v)),
    }

    single = dict(common, params=Arg(lambda: st.one_of(st.none(), _study_params(()), junk), _params_ok,
                                     keys_named + STUDY_NAMES),
                  seed=Arg(lambda: ints(0, None), lambda v: int_ok(v, 0)))

    def seeds_ok(v):
        if isinstance(v, np.ndarray) and v.ndim != 1:
            return False
        if isinstance(v, (list, tuple, np.ndarray)):
            return len(v) == 2 and all(int_ok(s, 0) for s in v)
        return int_ok(v, 0)

    def plist_ok(v):
        return isinstance(v, (list, tuple)) and len(v) >= 1 and all(_params_ok(p) for p in v)

    batch = {
        "params_list": Arg(lambda: st.one_of(st.lists(st.one_of(st.none(), _study_params(("int",))), max_size=3),
                                             junk), plist_ok, keys_named + STUDY_NAMES),
        "seeds": Arg(lambda: st.one_of(ints(0, None), st.lists(ints(0, None), max_size=3)), seeds_ok),
        "log_world": Arg(lambda: ints(0, 1), lambda v: int_ok(v, 0, 1)),
    }
    return [
        Entry("scenarios.cylinder_lift", call("cylinder_lift", dict(params=None, preset="tiny", device="cpu",
                                                                    progress=False)), single),
        Entry("scenarios.cylinder_lift_batch", call("cylinder_lift_batch", dict(params_list=[None, None], preset="tiny",
                                                                                device="cpu", progress=False)),
              batch),
    ]


def _folder_ok(v) -> bool:
    """None, or a folder path (str or path-like) that exists or can be made, relative to the current folder."""
    if v is None:
        return True
    if isinstance(v, bytes) or not isinstance(v, (str, os.PathLike)) or not os.fspath(v):
        return False
    path = Path(os.path.abspath(os.fspath(v)))
    existing = next(p for p in (path, *path.parents) if p.exists())
    return existing.is_dir() and not str(existing).startswith(("/proc", "/sys")) and os.access(existing, os.W_OK)


def fake_results(params, seeds):
    """The envs' ``_run`` stub: one pile result of 30 deg per parameter set, without simulating."""
    return [SimpleNamespace(angle=30.0, spread=1.0, sector_angles=[30.0, 30.0], pile_height=0.01, pile_radius=0.02,
                            simulated_time=1.0, wall_time=0.0, excluded_sectors={}) for _ in params]


def _env_entries() -> list[Entry]:
    import gymnasium as gym

    import envs
    from envs import CylinderLiftVectorEnv

    def make(arg, value):
        kw = dict(preset="tiny", device="cpu")
        if arg == "fixed":
            kw["params"] = [ACTION_NAME]
        kw[arg] = value
        with warnings_off():
            return gym.make(envs.ENV_ID, **kw)

    def make_vec(arg, value):
        kw = dict(num_envs=2, preset="tiny", device="cpu")
        kw[arg] = value
        return CylinderLiftVectorEnv(**kw)

    def params_ok(v):
        return items_ok(v, lambda items: len(items) >= 1 and all(isinstance(n, str) and n in STUDY_SPACE.names
                                                                  for n in items) and len(set(items)) == len(items))

    low, high = STUDY_SPACE.low, STUDY_SPACE.high

    def action_ok(rows):
        def ok(v):
            a = as_array(v)
            if a is None:
                return False
            if rows == 1 and a.shape == (8,):
                a = a[None]
            return a.shape == (rows, 8) and bool(np.all(np.isfinite(a) & (a >= low) & (a <= high)))
        return ok

    def actions(rows):
        inside = st.lists(st.floats(0, 1), min_size=8, max_size=8).map(lambda u: low + np.array(u) * (high - low))
        beyond = st.lists(st.floats(-0.5, 1.5), min_size=8, max_size=8).map(lambda u: low + np.array(u) * (high - low))
        shaped = st.one_of(inside, beyond)
        one = st.one_of(shaped, shaped.map(list), shaped.map(lambda a: a.astype(complex)),
                        shaped.map(lambda a: a + 1j), shaped.map(lambda a: a.astype(str)), shaped.map(lambda a: a[:7]),
                        shaped.map(lambda a: a > 0))
        return st.one_of(one, st.lists(shaped, min_size=rows, max_size=rows).map(np.array),
                         st.lists(shaped, min_size=1, max_size=3).map(np.array), junk)

    def step_single(arg, value):
        with warnings_off():
            env = gym.make(envs.ENV_ID, preset="tiny", device="cpu")
        env.unwrapped._vec._run = fake_results
        env.reset(seed=0)
        with warnings_off():
            return env.step(value)

    def step_vec(arg, value):
        env = CylinderLiftVectorEnv(2, preset="tiny", device="cpu")
        env._run = fake_results
        env.reset(seed=0)
        return env.step(value)

    fixed_ok = lambda v: v is None or (isinstance(v, dict) and _params_ok(v) and ACTION_NAME not in v)  # noqa: E731
    named = ("unknown parameter",)
    return [
        Entry("env CylinderLift-v0 (gym.make)", make, {
            "preset": Arg(lambda: choices(PRESETS), lambda v: isinstance(v, str) and v in PRESETS),
            "device": Arg(devices, device_ok),
            "params": Arg(lambda: st.one_of(st.none(), st.lists(st.sampled_from(list(STUDY_SPACE.names) + ["friction"]),
                                                                max_size=3), junk), params_ok, named),
            "fixed": Arg(lambda: st.one_of(st.none(), _study_params(()), junk), fixed_ok, named + STUDY_NAMES),
            "target_angle": Arg(lambda: reals(0, 90), lambda v: real_ok(v, 0, 90)),
            "log": Arg(logs, log_ok),
            "render_mode": Arg(lambda: st.sampled_from([None, "human", "rgb_array", ""]), lambda v: v is None),
        }),
        Entry("env CylinderLiftVectorEnv", make_vec, {
            "render_mode": Arg(lambda: st.one_of(st.sampled_from([None, "human", ""]), junk), lambda v: v is None),
            "num_envs": Arg(lambda: ints(1, 1 << 20, sample_hi=64), lambda v: int_ok(v, 1, 1 << 20)),
            "target_angle": Arg(lambda: reals(0, 90), lambda v: real_ok(v, 0, 90)),
            "replicates": Arg(lambda: ints(1, 1 << 19, sample_hi=8), lambda v: int_ok(v, 1, 1 << 19)),  # 2 envs
            "rolling_arm": Arg(lambda: st.one_of(st.none(), choices(["body", "sphere"])),
                               lambda v: v is None or (isinstance(v, str) and v in ("body", "sphere"))),
            "wall_limit": Arg(lambda: st.one_of(st.none(), reals(0, math.inf, lo_open=True), st.just(math.inf)),
                              lambda v: v is None or real_ok(v, 0, MAX_TIME, lo_open=True, inf_ok=True)),
            "checkpoint_dir": Arg(lambda: st.one_of(st.none(), st.sampled_from(
                ["ck", "a/b/c", "", "/proc/ck", "/etc/passwd/ck", str(fixtures().tmp)]), junk), _folder_ok),
        }),
        Entry("env.step (single)", step_single, {"action": Arg(lambda: actions(1), action_ok(1))}),
        Entry("env.step (vector, 2 envs)", step_vec, {"actions": Arg(lambda: actions(2), action_ok(2), ("action",))}),
    ]


def _cli_entries() -> list[Entry]:
    from warpdem import cli

    def stub(*args, **kwargs):
        raise Accepted()

    def run(arg, value):
        argv = ["pile", "--preset", "tiny", "--quiet"] + list(value)
        cwd = os.getcwd()
        os.chdir(fixtures().tmp)
        try:
            with mock.patch("warpdem.scenarios.cylinder_lift", stub):
                return cli.main(argv)
        finally:
            os.chdir(cwd)

    def numbers_text():
        return st.one_of(st.floats().map(repr), st.integers(-3, 10**6).map(str), st.floats(0, 1).map(str),
                         st.sampled_from(["2.5", "-1", "", "abc", "1e3", " 7 ", "+3", "0x1f", "nan", "inf", "-inf",
                                          "1e999", "99999999999999999999999", "0.3 ", "1_0", "\u0661"]))

    def seed_ok(argv):
        text = argv[0].partition("=")[2]
        try:
            return int(text) >= 0
        except ValueError:
            return False

    def set_ok(argv):
        seen = set()
        for item in argv:
            name, sep, value = item.partition("=")[2].partition("=")
            name = name.strip()
            if not sep or name in seen or name not in STUDY_SPACE.names:
                return False
            seen.add(name)
            try:
                x = float(value)
            except ValueError:
                return False
            lo, hi = STUDY_SPACE.ranges[name]
            if not (math.isfinite(x) and lo <= x <= hi):
                return False
        return True

    set_items = st.builds(lambda n, sep, v: f"--set={n}{sep}{v}",
                          st.sampled_from(list(STUDY_SPACE.names) + ["stem_friction", "", " stem_poisson"]),
                          st.sampled_from(["=", "=", ":", ""]), numbers_text())
    devices_text = st.sampled_from(["cpu", "cuda", "cuda:0", "cuda:7", "gpu", "CPU", "", " cpu", "0"])
    return [Entry("cli: warpdem pile", run, {
        "--seed": Arg(lambda: numbers_text().map(lambda t: [f"--seed={t}"]), seed_ok),
        "--set": Arg(lambda: st.lists(set_items, min_size=1, max_size=2), set_ok, ("unknown parameter",) + STUDY_NAMES),
        "--preset": Arg(lambda: st.one_of(st.sampled_from(list(PRESETS)), st.text(max_size=5)).map(
            lambda t: [f"--preset={t}"]), lambda v: v[0].partition("=")[2] in PRESETS),
        "--device": Arg(lambda: devices_text.map(lambda t: [f"--device={t}"]),
                        lambda v: v[0].partition("=")[2] in device_names()),
    }, cli=True)]


def run_entries() -> list[Entry]:
    """The entry points that start a run, in the table's order."""
    return _scenario_entries() + _env_entries() + _cli_entries()
