"""The host's work between chunks, timed alone: the energy check (``Simulation.energy.check``) and the status
read, on a bed of study stems after a few steps, beside nothing else; or (``--fill T``) the factories of
the preset's fill.

    python scripts/bench_checks.py [--device D] [--worlds W] [--stems N] [--repeats K]
    python scripts/bench_checks.py --fill T [--preset paper] [--override FIELD=VALUE ...] [--device D] [--worlds W]
        [--max-lookahead N]

The first prints one line a check: its mean time in ms over K calls (after 5 untimed ones). The second
runs the cylinder-lifting fill of W worlds (seeds 0 .. W-1 at the study's optimum) to T s of simulated time
and prints the factories' host time (their share of the wall time), the stems placed and the poses
rejected, and a hash of every world's stem poses: two trees (or two lookaheads) whose hashes agree placed
the same stems to the bit. Tiny mode (a second or two on a CPU): ``python scripts/bench_checks.py --device cpu --stems 3
--repeats 3`` and ``python scripts/bench_checks.py --device cpu --fill 0.02 --preset tiny``.
"""

from __future__ import annotations

import argparse
import hashlib
import sys
import time

import numpy as np
import warp as wp

import warpdem as wd
from warpdem.study import STUDY_OPTIMUM, settling_bed_scene


def _time(fn, repeats: int) -> float:
    for _ in range(5):
        fn()
    t0 = time.perf_counter()
    for _ in range(repeats):
        fn()
    return (time.perf_counter() - t0) / repeats * 1e3


def fill(args) -> int:
    """The preset's fill to ``args.fill`` s: the factories' host time, placements and the poses' hash."""
    from warpdem.scenarios import preset_variant, stem_template
    from warpdem.scenarios.cylinder_lift import build_scene, resolve_parameters

    try:
        pr = preset_variant(args.preset, args.override)
    except ValueError as e:
        raise SystemExit(f"bench_checks: --override: {e}") from None
    stem = stem_template(pr)
    params = resolve_parameters(dict(STUDY_OPTIMUM))
    sim = wd.Simulation([build_scene(pr, params, w, stem) for w in range(args.worlds)],
                        device=args.device or wd.simulation.default_device(), dt=pr.time_step(stem))
    if args.max_lookahead is not None:  # batches of poses drawn ahead (a speed setting: the same stems)
        sim.spawner.max_lookahead = args.max_lookahead
    spent, run = [0.0], sim._run_factories

    def timed_factories():
        t = time.perf_counter()
        run()
        spent[0] += time.perf_counter() - t

    sim._run_factories = timed_factories
    check = max(1, int(round(pr.check_period / sim.dt)))
    t0 = time.perf_counter()
    while sim.time < args.fill:
        sim.step(check)
    wall = time.perf_counter() - t0
    reports = [sim.factory_reports(w)[0] for w in range(args.worlds)]
    digest = hashlib.sha256()
    for st in sim.states():
        e = st.existing()
        digest.update(np.ascontiguousarray(e.positions).tobytes() + np.ascontiguousarray(e.orientations).tobytes())
    print(f"device {sim.device}, warp {wp.config.version}: {args.worlds} world(s) of {pr.name}, fill to "
          f"t = {sim.time:.4f} s in {wall:.1f} s; poses drawn up to {sim.spawner.max_lookahead} batch(es) ahead")
    print(f"factories: {spent[0]:.2f} s ({100 * spent[0] / wall:.1f} % of the wall time), "
          f"{spent[0] / args.worlds:.2f} s a world; placed {sum(r.placed for r in reports)}, "
          f"{sum(r.failed_attempts for r in reports)} poses rejected")
    print(f"stem poses sha256 {digest.hexdigest()[:16]}")
    return 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--device", default=None, help="Warp device (default: cuda if present, else cpu)")
    p.add_argument("--worlds", type=int, default=1)
    p.add_argument("--stems", type=int, default=500, help="stems per world")
    p.add_argument("--repeats", type=int, default=300, help="timed calls of each check")
    p.add_argument("--fill", type=float, default=None, metavar="T", help="time the factories of a fill to T s instead")
    p.add_argument("--preset", default="paper", choices=sorted(wd.scenarios.PRESETS), help="the fill's preset (with --fill)")
    p.add_argument("--override", action="append", default=[], metavar="FIELD=VALUE", help="a preset field (with --fill)")
    p.add_argument("--max-lookahead", type=int, default=None, metavar="N",
                   help="with --fill: batches of poses a factory may draw and test at once (default: the device's)")
    args = p.parse_args(argv)
    for name in ("worlds", "stems", "repeats"):
        if getattr(args, name) < 1:
            p.error(f"--{name} must be >= 1, got {getattr(args, name)}")
    if args.fill is not None:
        if not 0 < args.fill <= 10:
            p.error(f"--fill must be a simulated time in (0, 10] s, got {args.fill}")
        from warpdem.spawner import MAX_LOOKAHEAD
        if args.max_lookahead is not None and not 1 <= args.max_lookahead <= MAX_LOOKAHEAD:
            p.error(f"--max-lookahead must lie in [1, {MAX_LOOKAHEAD}], got {args.max_lookahead}")
        return fill(args)
    sim = wd.Simulation([settling_bed_scene(args.stems, seed=w, gap=2e-5) for w in range(args.worlds)],
                        device=args.device or wd.simulation.default_device())
    sim.step(10)
    s = sim.state_arrays
    print(f"device {sim.device}, warp {wp.config.version}: {args.worlds} world(s) x {args.stems} stems, "
          f"{sim.model.num_bodies} bodies")
    energy = _time(lambda: sim.energy.check(s, sim.step_count), args.repeats)
    print(f"energy check: {energy:.3f} ms")
    status = _time(lambda: (s.step.numpy(), s.status.numpy()), args.repeats)
    print(f"status read (step and status): {status:.3f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
