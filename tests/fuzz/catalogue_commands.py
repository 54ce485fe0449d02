"""The catalogue's preset variants and command-line options: :func:`warpdem.scenarios.preset_variant`
(one ``FIELD=VALUE`` override of the tiny preset at a time), the outputs, limits and overrides of
``warpdem pile``, the options of ``warpdem settle`` and of ``warpdem calibrate``. Where a valid call
would start simulating, a stub raises :class:`~fuzz.outcomes.Accepted`.

The specification of a valid override is written here from the documented rules (the preset's field
types and ranges, the stem template's, and the step count a preset's time limits give at its time
step, from the Rayleigh formula), not from the code under test."""

from __future__ import annotations

import dataclasses
import math
import os
from unittest import mock

from hypothesis import strategies as st

from warpdem.scenarios import PRESETS, Preset

from .fixtures import fixtures
from .outcomes import Accepted, Arg, Entry
from .strategies import junk

__all__ = ["command_entries", "override_ok"]

INT32 = 2**31 - 1
#: s: warpdem settle's time step, 20 % of the Rayleigh step of the study's stem sphere (radius 0.5 mm) at the
#: middle of the study's ranges (shear modulus 70 MPa, Poisson's ratio 0.35, 758 kg/m^3)
SETTLE_DT = 0.2 * math.pi * 0.5e-3 * math.sqrt(758.0 / 70e6) / (0.1631 * 0.35 + 0.8766)
BASE = PRESETS["tiny"]  # the preset every override varies (its values are data, not the checks)
FIELDS = {f.name: str(f.type).replace(" ", "") for f in dataclasses.fields(Preset) if f.name != "name"}
LENGTHS = ("tube_radius", "tube_height", "tube_thickness", "fill_height", "fill_radius", "fill_slab")
SPEEDS = ("lift_speed", "rest_speed", "fill_velocity")
TEMPLATE = ("stem_outer_diameter", "stem_wall_thickness", "stem_length")  # not varied: hollow_stem's own rules
VARIED = [n for n in FIELDS if n not in TEMPLATE]
FLAGS_TEXT = {"true": True, "1": True, "yes": True, "on": True, "false": False, "0": False, "no": False, "off": False}


def _number_texts() -> st.SearchStrategy:
    return st.one_of(st.floats().map(repr), st.integers(-3, 10**6).map(str), st.floats(0, 2).map(str),
                     st.sampled_from(["2.5", "-1", "", "abc", "1e3", " 7 ", "nan", "inf", "-inf", "1e999", "0", "1",
                                      "3", "0.4", "0.41", "1e-12", "1e-9", "1e6", "1e7", "3600", "3601", "none", "None",
                                      "99999999999999999999999", "16666", "16667", "25000", "25001", "1e4", "1e5"]))


def _value_texts(field: str) -> st.SearchStrategy:
    kind = FIELDS[field]
    if kind == "bool":
        return st.sampled_from(list(FLAGS_TEXT) + ["maybe", "", "2", "True ", "none"])
    if kind.startswith("str"):
        return st.sampled_from(["body", "sphere", "cone", "flank", "silhouette", "", "Body", "none", "x"])
    return _number_texts()


def _parse(field: str, text: str):
    """The documented reading of an override's value by the field's type (ValueError or KeyError if it
    does not read): "none" for an optional field, else the type's own reading of the stripped text."""
    kind, value = FIELDS[field], text.strip()
    if kind.endswith("|None") and value.lower() == "none":
        return None
    read = {"str": str, "bool": lambda t: FLAGS_TEXT[t.lower()], "int": int, "float": float}
    return read[kind.partition("|")[0]](value)


def _template_spheres(v: dict) -> tuple[int, int] | None:
    """(rings, spheres a ring) of the stem template of settings ``v``, or None if the template is impossible."""
    t, d, length = v["stem_wall_thickness"], v["stem_outer_diameter"], v["stem_length"]
    per_ring = v["stem_spheres_per_ring"]
    if per_ring is None:
        per_ring = max(3, math.ceil(2 * math.pi * (d - t) / 2 / t - 1e-9))
    rings = v["stem_rings"]
    if rings is None:
        rings = 1 + math.ceil((length - t) / (1.15 * t) - 1e-9) if length > t else 1
    if not (3 <= per_ring <= 100000 and 1 <= rings <= 100000 and per_ring * rings <= 100000):
        return None
    return rings, per_ring


def _settings_ok(v: dict) -> bool:
    """Whether a preset of settings ``v`` can run (the documented rules of every field)."""
    def real(x, lo, hi, lo_open=False):
        return isinstance(x, float) and math.isfinite(x) and (x > lo if lo_open else x >= lo) and x <= hi

    for name, kind in FIELDS.items():
        x = v[name]
        if kind.startswith("int"):
            if x is None and kind.endswith("|None"):
                continue
            if not isinstance(x, int) or x < 1:
                return False
        elif kind.startswith("float"):
            if x is None and kind.endswith("|None"):
                continue
            x = float(x)
            if name in LENGTHS + TEMPLATE and not real(x, 1e-9, 1e6):
                return False
            if name in SPEEDS and not real(x, 0.0, 1e6, lo_open=name != "fill_velocity"):
                return False
            if name not in LENGTHS + TEMPLATE + SPEEDS and not real(x, 0.0, 1e12, lo_open=True):
                return False
    if v["measure_method"] not in ("flank", "silhouette", "cone") or v["rolling_arm"] not in ("body", "sphere"):
        return False
    if v["settle_until"] is not None and not v["settle_until"] <= 1e4:
        return False
    if v["floor_radius"] is not None and not (v["tube_radius"] + v["tube_thickness"] <= v["floor_radius"] <= 10.0):
        return False
    template = _template_spheres(v)
    if template is None or v["stems"] > INT32 // (template[0] * template[1]):
        return False
    scale, fraction = v["stiffness_scale"], v["rayleigh_fraction"]
    if not (1e-3 / 50e6 <= scale <= 1e15 / 90e6) or not fraction <= 0.4:
        return False
    # the time step: rayleigh_fraction of the Rayleigh step of the stem's sphere (radius: half the wall) at the
    # study's stiffest stem (shear modulus 90 MPa x scale, Poisson's ratio 0.5, 758 kg/m^3)
    radius = v["stem_wall_thickness"] / 2
    rayleigh = math.pi * radius * math.sqrt(758.0 / (90e6 * scale)) / (0.1631 * 0.5 + 0.8766)
    dt = fraction * rayleigh
    total = v["fill_time_limit"] + v["lift_time_limit"] + v["settle_time_limit"]
    if v["settle_until"] is not None:
        total = max(v["fill_time_limit"] + v["lift_time_limit"], v["settle_until"])
    if total / dt > INT32 or v["check_period"] > total:
        return False
    return (v["measure_sectors"] <= 3600 and v["measure_min_points"] >= 2
            and real(float(v["measure_bin_width"]), 1e-9, 1e6))


def override_ok(items) -> bool:
    """Whether ``items`` is a valid sequence (not a string or a mapping) of ``FIELD=VALUE`` overrides of the
    tiny preset."""
    if isinstance(items, (str, bytes, dict)) or (hasattr(items, "ndim") and items.ndim != 1):
        return False
    try:
        items = list(items)
    except TypeError:
        return False
    v = dataclasses.asdict(BASE)
    seen = set()
    for item in items:
        if not isinstance(item, str):
            return False
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or key not in FIELDS or key in seen:
            return False
        seen.add(key)
        try:
            v[key] = _parse(key, text)
        except (ValueError, KeyError, OverflowError):
            return False
    return _settings_ok(v)


def _overrides() -> st.SearchStrategy:
    one = st.sampled_from(VARIED + [" stems", "stem", "name", ""]).flatmap(
        lambda f: (_value_texts(f.strip()) if f.strip() in FIELDS else _number_texts()).map(
            lambda t, f=f: f"{f}={t}" if f else t))
    return st.one_of(st.lists(one, min_size=1, max_size=2), st.lists(one, min_size=1, max_size=1).map(tuple),
                     st.just(["stems=8", "stems=9"]), one, junk)


def _names(items) -> tuple:
    """The names a refusal of ``items`` may give: the fields it names, or the argument itself."""
    names = ["overrides", "override"]
    for item in items if isinstance(items, (list, tuple)) else []:
        if isinstance(item, str):
            names.append(item.partition("=")[0].strip())
    return tuple(n for n in names if n)


def _path_texts() -> st.SearchStrategy:
    return st.sampled_from(["r.json", "out.json", "nodir/r.json", ".", "", "/proc/r.json", "/", "x/../r.json",
                            "existing_dir", "existing_dir/r.json", "result.json", "c.npz"])


def _path_ok(text: str) -> bool:
    """Whether ``text`` names a file that can be written, relative to the fixture folder (the calls' cwd)."""
    if text.strip() == "":
        return False
    p = fixtures().tmp / text
    if p.is_dir():
        return False
    folder = p.resolve().parent
    return folder.is_dir() and str(folder).startswith(str(fixtures().tmp.resolve()))


def _in_fixture_folder(fn):
    (fixtures().tmp / "existing_dir").mkdir(exist_ok=True)
    cwd = os.getcwd()
    os.chdir(fixtures().tmp)
    try:
        return fn()
    finally:
        os.chdir(cwd)


def _stub(*args, **kwargs):
    raise Accepted()


def command_entries() -> list[Entry]:
    """Preset variants and the command lines' options, in the table's order."""
    from warpdem import cli
    from warpdem.scenarios import preset_variant

    def variant(arg, value):
        return preset_variant("tiny", value)

    def pile(arg, value):
        with mock.patch("warpdem.scenarios.cylinder_lift", _stub):
            return _in_fixture_folder(lambda: cli.main(["pile", "--preset", "tiny", "--quiet"] + list(value)))

    from warpdem.study import settling_bed_scene

    def bed(stems, **kwargs):  # one stem's scene is made (its time step is checked); a larger bed is not
        return settling_bed_scene(1) if stems == 1 else None

    def settle(arg, value):  # the bed (seconds for 1e5 stems) and the simulation stubbed
        with mock.patch("warpdem.study.settling_bed_scene", bed), mock.patch("warpdem.Simulation", _stub):
            return _in_fixture_folder(lambda: cli.main(["settle", "--device", "cpu"] + list(value)))

    def calibrate(arg, value):
        with mock.patch("calibration.cli._bayes", _stub):
            return _in_fixture_folder(lambda: cli.main(["calibrate", "bayes", "--preset", "tiny", "--device", "cpu",
                                                        "--out", "cal"] + list(value)))

    def option(name, texts):
        return lambda: texts().map(lambda t: [f"{name}={t}"])

    def value_of(argv) -> str:
        return argv[-1].partition("=")[2]

    def number(text, lo=0.0, lo_open=True, hi=math.inf, integral=False):
        try:
            x = int(text) if integral else float(text)
        except ValueError:
            return False
        return math.isfinite(x) and (x > lo if lo_open else x >= lo) and x <= hi

    overrides_argv = _overrides().map(lambda items: [f"--override={i}" for i in items]
                                      if isinstance(items, (list, tuple)) and all(isinstance(i, str) for i in items)
                                      else ["--override=stems"])
    wall_limit = _number_texts().flatmap(lambda t: st.sampled_from([["--checkpoint=c.npz", f"--wall-limit={t}"],
                                                                   [f"--wall-limit={t}"]]))
    return [
        Entry("scenarios.preset_variant", variant, {
            "overrides": Arg(_overrides, override_ok, ("override",) + tuple(FIELDS)),
        }),
        Entry("cli: warpdem pile (outputs, overrides)", pile, {
            "--out": Arg(option("--out", _path_texts), lambda v: _path_ok(value_of(v))),
            "--checkpoint": Arg(option("--checkpoint", _path_texts),
                                lambda v: _path_ok(value_of(v)) and (fixtures().tmp / value_of(v)).resolve()
                                != (fixtures().tmp / "result.json").resolve(), ("--out",)),
            "--wall-limit": Arg(lambda: wall_limit, lambda v: len(v) == 2 and number(value_of(v))),
            "--override": Arg(lambda: overrides_argv,
                              lambda v: override_ok([a.partition("=")[2] for a in v]) and v != ["--override=stems"],
                              tuple(FIELDS) + ("override",)),
            "--rolling-arm": Arg(option("--rolling-arm", lambda: st.sampled_from(["body", "sphere", "", "Body", "x"])),
                                 lambda v: value_of(v) in ("body", "sphere")),
        }, cli=True),
        Entry("cli: warpdem settle", settle, {
            "--stems": Arg(option("--stems", _number_texts), lambda v: number(value_of(v), 1, False, 100000, True)),
            "--time": Arg(option("--time", _number_texts), lambda v: number(value_of(v), hi=INT32 * SETTLE_DT)),
            "--min-time": Arg(option("--min-time", _number_texts), lambda v: number(value_of(v), 0.0, False, 1e200)),
            "--rest-energy": Arg(option("--rest-energy", _number_texts), lambda v: number(value_of(v), hi=1e200)),
            "--report": Arg(option("--report", _number_texts), lambda v: number(value_of(v), hi=1e200)),
            "--out": Arg(option("--out", _path_texts), lambda v: _path_ok(value_of(v))),
        }, cli=True),
        Entry("cli: warpdem calibrate bayes", calibrate, {
            "--target": Arg(option("--target", _number_texts), lambda v: number(value_of(v), 0.0, True, 89.999999)),
            "--target-sd": Arg(option("--target-sd", _number_texts), lambda v: number(value_of(v), 0.0, False, 89.999999)),
            # a budget of --max-runs (64) must hold a first batch and a best guess: (batch + 1) x replicates
            "--replicates": Arg(option("--replicates", _number_texts),
                                lambda v: number(value_of(v), 1, False, 64 // 9, True), ("--max-runs", "max_runs")),
            "--batch": Arg(option("--batch", _number_texts), lambda v: number(value_of(v), 2, False, 63, True),
                           ("--max-runs", "max_runs")),
            "--max-runs": Arg(option("--max-runs", _number_texts), lambda v: number(value_of(v), 9, False, 10**6, True)),
            "--seed": Arg(option("--seed", _number_texts), lambda v: number(value_of(v), 0, False, integral=True)),
            "--wall-limit": Arg(option("--wall-limit", _number_texts), lambda v: number(value_of(v))),
            "--ray-gpus": Arg(option("--ray-gpus", _number_texts), lambda v: value_of(v).strip() in ("0", "0.0")
                              or (number(value_of(v), 0.0, False) and float(value_of(v)) == 0), ("--ray",)),
            "--override": Arg(lambda: overrides_argv,
                              lambda v: override_ok([a.partition("=")[2] for a in v]) and v != ["--override=stems"],
                              tuple(FIELDS) + ("override",)),
        }, cli=True),
    ]

