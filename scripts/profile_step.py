"""Where the time of a step goes, per kernel: Warp's CUDA activity timing on a CUDA device, a timer
around each launch on the CPU.

    python scripts/profile_step.py [--device cuda] [--worlds W] [--stems N] [--steps K] [--warmup K0]

Builds the bench's settling bed (scripts/bench.py), runs the warm-up steps, then times K steps
launched one kernel at a time (graph replay off, so every launch is recorded) and prints, per
kernel or built-in operation, its launches, total device time, microseconds per step and share of
the step. The last line gives the summed device time per step against the wall time per step of
the same steps replayed as graphs.

On CUDA the times are Warp's activity timing (``wp.timing_begin``), which records kernels and
built-in operations (the hash-grid build's sort and scan among them) on the device itself. That
timing is CUDA only; on the CPU every ``wp.launch``, ``wp.launch_tiled`` and ``HashGrid.build``
is timed instead with ``time.perf_counter`` around the call and a device synchronize (a CPU launch
runs to completion before it returns), so a CPU time includes Warp's launch overhead in Python.

Tiny mode (a few steps of two stems, seconds on a CPU):

    python scripts/profile_step.py --device cpu --stems 2 --steps 3 --warmup 1
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import defaultdict
from contextlib import contextmanager

import warp as wp

import warpdem as wd
from bench import BED_GAP
from warpdem.study import settling_bed_scene


@contextmanager
def cpu_launch_timer(device):
    """While the block runs, time every ``wp.launch``, ``wp.launch_tiled`` and ``wp.HashGrid.build``
    (perf_counter around the call, then a device synchronize); yields the list of
    (name, milliseconds) it fills. For a CPU device, where Warp's activity timing records nothing."""
    records: list[tuple[str, float]] = []
    launch, launch_tiled, build = wp.launch, wp.launch_tiled, wp.HashGrid.build

    def timed(fn, label):
        def call(*args, **kwargs):
            t0 = time.perf_counter()
            out = fn(*args, **kwargs)
            wp.synchronize_device(device)
            records.append((label(args, kwargs), (time.perf_counter() - t0) * 1e3))
            return out
        return call

    def kernel_name(args, kwargs):
        return f"kernel {getattr(args[0] if args else kwargs['kernel'], 'key', '?')}"

    wp.launch = timed(launch, kernel_name)
    wp.launch_tiled = timed(launch_tiled, kernel_name)
    wp.HashGrid.build = timed(build, lambda args, kwargs: "HashGrid.build")
    try:
        yield records
    finally:
        wp.launch, wp.launch_tiled, wp.HashGrid.build = launch, launch_tiled, build


def profile(sim, steps: int) -> tuple[dict[str, list], float, str]:
    """Run ``steps`` eager steps of ``sim`` (graphs off) under the device's timer; returns
    ({name: [launches, ms]}, wall s per step, the timing method)."""
    sim.use_graphs = False
    sim.step(2)  # settle any first-launch work outside the timed window
    totals: dict[str, list] = defaultdict(lambda: [0, 0.0])
    if sim.device.is_cuda:
        method = "Warp's CUDA activity timing"
        wp.timing_begin(cuda_filter=wp.TIMING_ALL & ~wp.TIMING_GRAPH)
        t0 = time.perf_counter()
        sim.step(steps)
        results = wp.timing_end()
        wall = (time.perf_counter() - t0) / steps
        records = [(r.name, r.elapsed) for r in results]
    else:
        method = "perf_counter around each launch (CPU: Warp's activity timing is CUDA only)"
        with cpu_launch_timer(sim.device) as records:
            t0 = time.perf_counter()
            sim.step(steps)
            wp.synchronize_device(sim.device)
            wall = (time.perf_counter() - t0) / steps
    for name, ms in records:
        totals[name][0] += 1
        totals[name][1] += ms
    return dict(totals), wall, method


def main(argv=None) -> int:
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
    sim = wd.Simulation([settling_bed_scene(args.stems, seed=args.seed + w, gap=BED_GAP) for w in range(args.worlds)],
                        device=device)
    sim.step(args.warmup)
    wp.synchronize_device(device)
    t0 = time.perf_counter()
    sim.step(args.steps)
    wp.synchronize_device(device)
    graph_wall = (time.perf_counter() - t0) / args.steps

    totals, eager_wall, method = profile(sim, args.steps)
    device_per_step = sum(t for _, t in totals.values()) / args.steps * 1e3  # us
    print(f"device: {device.alias} ({device.name})  warp {wp.config.version}  timing: {method}")
    print(f"{args.worlds} world(s) x {args.stems} stems, {sim.model.num_spheres} spheres, {args.steps} steps after "
          f"{args.warmup + args.steps + 2}; dt {sim.dt:.4g} s")
    print(f"{'activity':58s} {'count':>7s} {'ms':>9s} {'us/step':>9s} {'share':>6s}")
    for name, (count, ms) in sorted(totals.items(), key=lambda kv: -kv[1][1]):
        us = ms / args.steps * 1e3
        print(f"{name[:58]:58s} {count:7d} {ms:9.3f} {us:9.2f} {us / device_per_step:6.1%}")
    print(f"device time per step {device_per_step:.2f} us (eager wall {eager_wall * 1e6:.1f} us); "
          f"graph replay wall per step {graph_wall * 1e6:.1f} us")
    return 0


if __name__ == "__main__":
    sys.exit(main())
