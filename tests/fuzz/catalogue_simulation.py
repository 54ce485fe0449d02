"""The catalogue's simulation entry points (:class:`warpdem.Simulation`, its methods) and the
measurement (:func:`warpdem.measure.repose_angle`), each argument with its strategy and its
specification."""

from __future__ import annotations

import math

import numpy as np

from warpdem._checks import MAX_TIME
from warpdem.kernels_bodies import BLOCK_REGISTERS, WIDE_REGISTERS
from hypothesis import strategies as st

import warpdem as wd

from .fixtures import fixtures
from .outcomes import Arg, Entry, kwargs_call
from .strategies import (COORD, INT32, LENGTH, as_array, as_float, as_int, choices, device_ok, devices, flags, int_ok, ints,
                         is_bool, items_ok, junk, real_ok, reals, row_arrays, rows_ok, vec_ok, vectors)

__all__ = ["simulation_entries"]


def _simulation_entries() -> list[Entry]:
    def construct(arg, value):
        return wd.Simulation(fixtures().scene(), **{"device": "cpu", arg: value})

    def method(name, base):
        def call(arg, value):
            kw = dict(base)
            kw[arg] = value
            return getattr(fixtures().sim, name)(**kw)
        return call

    def wall_call(arg, value):
        """set_wall_motion with one argument varied, from walls that start at 0 and never stop (so that a
        start or stop time alone is valid whenever it is a time: stop >= start is then always kept)."""
        sim = fixtures().sim
        for w in range(sim.num_worlds):
            sim.set_wall_motion(w, 0, start_time=0.0, stop_time=math.inf)
        kw = dict(world=0, wall=0, start_time=None)
        kw[arg] = value
        return sim.set_wall_motion(**kw)

    def retire_call(arg, value):
        """retire_world on a fresh simulation of two worlds (no factories), so a retirement leaves the shared one
        as it is."""
        sim = wd.Simulation([fixtures().scene(), fixtures().scene()], device="cpu")
        return sim.retire_world(**{arg: value})

    worlds = lambda: ints(0, 1)  # noqa: E731  (two worlds)

    def worlds_list_ok(v):
        return items_ok(v, lambda items: all(int_ok(w, 0, 1) for w in items))

    time_ok = lambda v: v is None or real_ok(v, 0, MAX_TIME, inf_ok=True)  # noqa: E731
    times = lambda: st.one_of(st.none(), reals(0, math.inf), st.just(math.inf))  # noqa: E731
    return [
        Entry("Simulation", construct, {
            "device": Arg(devices, device_ok),
            "contact_capacity": Arg(lambda: ints(1, 1024, sample_hi=64), lambda v: int_ok(v, 1, _max_capacity())),
            "skin": Arg(lambda: reals(0, 1000), lambda v: real_ok(v, 0, 1000)),
            "cell_size_factor": Arg(lambda: reals(1, 1000), lambda v: real_ok(v, 1, 1000)),
            "max_speed": Arg(lambda: reals(0, math.inf, lo_open=True), lambda v: real_ok(v, 0, lo_open=True)),
            "overlap_limit": Arg(lambda: reals(0, 1, lo_open=True), lambda v: real_ok(v, 0, 1, lo_open=True)),
            "check_interval": Arg(lambda: ints(1, INT32, sample_hi=1000), lambda v: int_ok(v, 1, INT32)),
            "segment_steps": Arg(lambda: ints(1, 1000, sample_hi=40), lambda v: int_ok(v, 1, 1000)),
            "use_graphs": Arg(flags, is_bool),
            "allow_large_dt": Arg(flags, is_bool),
            "grid_on_demand": Arg(lambda: st.one_of(st.none(), flags()), lambda v: v is None or is_bool(v)),
            # whole warps, and above the 64 lanes that sum a body's forces a multiple of 64 (kernels_bodies.SUM_LANES);
            # both blocks at most a CUDA block's registers over the default cap (512 threads at 128 registers)
            "body_block": Arg(lambda: st.one_of(ints(32, 1024, sample_hi=256),
                                                st.sampled_from([32, 64, 96, 128, 160, 256, 512, 1024])),
                              lambda v: int_ok(v, 32, BLOCK_REGISTERS // WIDE_REGISTERS) and int(v) % 32 == 0
                              and (int(v) <= 64 or int(v) % 64 == 0)),
            "contact_block": Arg(lambda: st.one_of(ints(32, 1024, sample_hi=256), st.sampled_from([32, 64, 96, 512, 1024])),
                                 lambda v: int_ok(v, 32, BLOCK_REGISTERS // WIDE_REGISTERS) and int(v) % 32 == 0),
            "kernel_registers": Arg(lambda: st.one_of(ints(0, 512, sample_hi=128), st.sampled_from([64, 128, 96, 255])),
                                    lambda v: int_ok(v) and as_int(v) in (64, 128)),
            "rayleigh_fraction": Arg(lambda: reals(0, 0.4, lo_open=True), lambda v: real_ok(v, 0, 0.4, lo_open=True)),
            "max_initial_overlap": Arg(lambda: reals(0, 0.5), lambda v: real_ok(v, 0, 0.5)),
            "energy_tolerance": Arg(lambda: st.one_of(st.none(), reals(0, math.inf, lo_open=True)),
                                    lambda v: v is None or real_ok(v, 0, lo_open=True)),
        }),
        Entry("Simulation.step", method("step", {}), {
            "n": Arg(lambda: ints(0, INT32, sample_hi=3), lambda v: int_ok(v, 0, INT32 - fixtures().sim.step_count)),
        }),
        Entry("Simulation.state", method("state", {}), {"world": Arg(worlds, lambda v: int_ok(v, 0, 1))}),
        Entry("Simulation.states", method("states", {}), {
            "worlds": Arg(lambda: st.one_of(st.none(), st.lists(worlds(), max_size=3), st.lists(worlds()).map(tuple),
                                            st.sampled_from([range(2), np.arange(2), "01", 1, 1.0]), junk),
                          worlds_list_ok)}),
        Entry("Simulation.wall_origins", method("wall_origins", {}), {"world": Arg(worlds, lambda v: int_ok(v, 0, 1))}),
        Entry("Simulation.factory_reports", method("factory_reports", {}),
              {"world": Arg(worlds, lambda v: int_ok(v, 0, 1))}),
        Entry("Simulation.retire_world", retire_call, {"world": Arg(worlds, lambda v: int_ok(v, 0, 1))}),
        Entry("Simulation.set_wall_motion", wall_call, {
            "world": Arg(worlds, lambda v: int_ok(v, 0, 1)),
            "wall": Arg(lambda: ints(0, 0), lambda v: int_ok(v, 0, 0)),
            "start_time": Arg(times, time_ok),
            "stop_time": Arg(times, time_ok),
        }),
    ]


def _max_capacity() -> int:
    from warpdem.state import MAX_CAPACITY
    return MAX_CAPACITY


def _measure_entries() -> list[Entry]:
    METHODS = getattr(wd.measure, "METHODS", ("flank",))  # noqa: N806

    def base():
        f = fixtures()
        return dict(sphere_positions=f.pile, sphere_radii=f.pile_radii)

    span = float(np.max(np.ptp(fixtures().pile[:, :2], axis=0)))

    def flank_ok(v):
        if v is None:
            return True
        if isinstance(v, (str, bytes, dict)) or (isinstance(v, np.ndarray) and v.ndim != 1) \
                or not hasattr(v, "__len__") or len(v) != 2:
            return False
        lo, hi = v
        return real_ok(lo, 0, 1, hi_open=True) and real_ok(hi, 0, 1) and as_float(hi) > as_float(lo)

    def radii_ok(v):
        a = as_array(v)
        if a is None:
            return False
        a = a.reshape(-1)
        return len(a) == 400 and bool(np.all(np.isfinite(a))) and bool(np.all((a >= LENGTH[0]) & (a <= LENGTH[1])))

    def positions_ok(v):
        a = rows_ok(v, 3, COORD)
        return a is not None and len(a) == 400

    pile = fixtures().pile
    top = float(np.max(pile[:, 2] + fixtures().pile_radii))
    return [Entry("measure.repose_angle", kwargs_call(wd.measure.repose_angle, base), {
        "sphere_positions": Arg(lambda: st.one_of(st.just(pile), st.just(pile[:10]), st.just(pile * 1e200),
                                                  st.just(pile + 2e6), st.just(pile.astype(complex)),
                                                  st.just(np.zeros((0, 3))), row_arrays(3)), positions_ok,
                                ("sphere_radii",)),
        "sphere_radii": Arg(lambda: st.one_of(st.just(np.full(400, 1e-3)), st.just(np.full(400, 1e-200)),
                                              st.just(np.full(400, True)), st.just(np.full(400, -1e-3)),
                                              st.just(np.full(399, 1e-3)), st.just(np.full(400, 2e6)), junk),
                            radii_ok),
        "floor_z": Arg(lambda: st.one_of(reals(-COORD, COORD), st.floats(0.0, 0.05)),
                       lambda v: real_ok(v, -COORD, COORD) and float(v) < top),
        "center": Arg(lambda: st.one_of(st.none(), vectors(2, 0.01)), lambda v: v is None or vec_ok(v, 2, COORD)),
        "sectors": Arg(lambda: ints(1, 3600, sample_hi=64), lambda v: int_ok(v, 1, 3600)),
        "views": Arg(lambda: ints(1, 3600, sample_hi=16), lambda v: int_ok(v, 1, 3600)),
        "min_points": Arg(lambda: ints(2, None, sample_hi=50), lambda v: int_ok(v, 2)),
        "method": Arg(lambda: choices(METHODS), lambda v: isinstance(v, str) and v in METHODS),
        "bin_width": Arg(lambda: st.one_of(st.none(), reals(1e-3, 0.05), st.just(1e-8)),
                         lambda v: v is None or (real_ok(v, *LENGTH) and span / float(v) <= 1e6)),
        "flank": Arg(lambda: st.one_of(st.none(), st.tuples(st.floats(), st.floats()),
                                       st.tuples(st.floats(0, 1), st.floats(0, 1)), st.lists(st.floats(0, 1)), junk),
                     flank_ok, ("flank[0]", "flank[1]")),
    })]


def simulation_entries() -> list[Entry]:
    """The simulation's entry points and the measurement, in the table's order."""
    return _simulation_entries() + _measure_entries()
