"""Where the time of a step goes, per kernel, on a CUDA device (Warp's CUDA activity timing).

    python scripts/profile_step.py [--device cuda] [--worlds W] [--stems N] [--steps K] [--warmup K0]

Builds the bench's settling bed (scripts/bench.py), runs the warm-up steps, then times K steps
launched one kernel at a time (graph replay off, so every launch is recorded) and prints, per
kernel or built-in operation, its launches, total device time, microseconds per step and share of
the step. The last line gives the summed device time per step against the wall time per step of
the same steps replayed as graphs.
"""

from __future__ import annotations

import argparse
import time
from collections import defaultdict

import warp as wp

import warpdem as wd
from bench import BED_GAP
from warpdem.study import settling_bed_scene


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--device", default="cuda")
    ap.add_argument("--worlds", type=int, default=1)
    ap.add_argument("--stems", type=int, default=500)
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--warmup", type=int, default=20000)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    wp.config.quiet = True
    wp.init()
    device = wp.get_device(args.device)
    if not device.is_cuda:
        raise SystemExit("profile_step.py needs a CUDA device (Warp's activity timing is CUDA only)")
    sim = wd.Simulation([settling_bed_scene(args.stems, seed=args.seed + w, gap=BED_GAP) for w in range(args.worlds)],
                        device=device)
    sim.step(args.warmup)
    wp.synchronize_device(device)
    t0 = time.perf_counter()
    sim.step(args.steps)
    wp.synchronize_device(device)
    graph_wall = (time.perf_counter() - t0) / args.steps

    sim.use_graphs = False
    sim.step(2)  # settle any first-launch work outside the timed window
    wp.timing_begin(cuda_filter=wp.TIMING_ALL & ~wp.TIMING_GRAPH)
    t0 = time.perf_counter()
    sim.step(args.steps)
    results = wp.timing_end()
    eager_wall = (time.perf_counter() - t0) / args.steps
    totals: dict[str, list] = defaultdict(lambda: [0, 0.0])
    for r in results:
        totals[r.name][0] += 1
        totals[r.name][1] += r.elapsed
    device_per_step = sum(t for _, t in totals.values()) / args.steps * 1e3  # us
    print(f"device: {device.alias} ({device.name})  warp {wp.config.version}")
    print(f"{args.worlds} world(s) x {args.stems} stems, {sim.model.num_spheres} spheres, {args.steps} steps after "
          f"{args.warmup + 2}; dt {sim.dt:.4g} s")
    print(f"{'activity':58s} {'count':>7s} {'ms':>9s} {'us/step':>9s} {'share':>6s}")
    for name, (count, ms) in sorted(totals.items(), key=lambda kv: -kv[1][1]):
        us = ms / args.steps * 1e3
        print(f"{name[:58]:58s} {count:7d} {ms:9.3f} {us:9.2f} {us / device_per_step:6.1%}")
    print(f"device time per step {device_per_step:.2f} us (eager wall {eager_wall * 1e6:.1f} us); "
          f"graph replay wall per step {graph_wall * 1e6:.1f} us")


if __name__ == "__main__":
    main()
