"""The host's check of a chunk, timed alone: the energy check (``Simulation.energy.check``) and the status
read, on a bed of study stems after a few steps, beside nothing else.

    python scripts/bench_checks.py [--device D] [--worlds W] [--stems N] [--repeats K]

Prints one line a check: its mean time in ms over K calls (after 5 untimed ones). Tiny mode (a second
on a CPU): ``python scripts/bench_checks.py --device cpu --stems 3 --repeats 3``.
"""

from __future__ import annotations

import argparse
import sys
import time

import warp as wp

import warpdem as wd
from warpdem.study import settling_bed_scene


def _time(fn, repeats: int) -> float:
    for _ in range(5):
        fn()
    t0 = time.perf_counter()
    for _ in range(repeats):
        fn()
    return (time.perf_counter() - t0) / repeats * 1e3


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--device", default=None, help="Warp device (default: cuda if present, else cpu)")
    p.add_argument("--worlds", type=int, default=1)
    p.add_argument("--stems", type=int, default=500, help="stems per world")
    p.add_argument("--repeats", type=int, default=300, help="timed calls of each check")
    args = p.parse_args(argv)
    for name in ("worlds", "stems", "repeats"):
        if getattr(args, name) < 1:
            p.error(f"--{name} must be >= 1, got {getattr(args, name)}")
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
