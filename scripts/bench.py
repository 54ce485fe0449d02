"""Throughput of warpdem on a bed of hollow stems settling in the study's tube (laid in layers 20 um
apart, so they are in contact after the warm-up), beside Warp's own
``warp.examples.core.example_dem`` kernels run in the same process at the same sphere count.

    python scripts/bench.py [--device D] [--worlds W] [--stems N] [--steps K] [--skin S] [--segment-steps N] [--grid-on-demand on|off]
        [--checkpoint PATH]

The last line reads ``sphere-steps/s: X  baseline: Y  ratio: X/Y``. The baseline runs
example_dem's ``apply_forces`` and ``integrate`` kernels exactly as its ``Example`` does (a
128^3 hash grid rebuilt once per frame of 64 substeps, the substeps captured as a graph where the
device supports it) on a jittered lattice of single spheres. It is a simpler law (linear springs,
no history, single spheres), so the ratio says what the richer model costs on this device.

Tiny mode (a smoke run of every stage, about a second on a CPU; its numbers measure nothing useful):

    python scripts/bench.py --device cpu --stems 3 --steps 3 --warmup 1 --baseline-frames 1
"""

from __future__ import annotations

import argparse
import math
import platform
import sys
import time
from pathlib import Path

import numpy as np
import warp as wp

import warpdem as wd
from warpdem.simulation import SEGMENT_STEPS
from warpdem.study import settling_bed_scene

BED_GAP = 2e-5  # m between the stems of the bed as laid, so that they are in contact within the warm-up


def run_warpdem(device, worlds: int, stems: int, steps: int, warmup: int, seed: int, checkpoint=None, gap=BED_GAP,
                **options):
    """Build the bed, run ``warmup`` steps, time ``steps``; returns (sim, spheres, seconds, builds in the
    timed steps, device memory held by the run at its end in bytes, or None on the CPU)."""
    device = wp.get_device(device)
    if device.is_cuda:
        wp.synchronize_device(device)
        mem0 = wp.get_mempool_used_mem_current(device)
    scenes = [settling_bed_scene(stems, seed=seed + w, gap=gap) for w in range(worlds)]
    sim = wd.Simulation(scenes, device=device, **options)
    spheres = sim.model.num_spheres
    if checkpoint is not None and Path(checkpoint).exists():
        sim.load_checkpoint(checkpoint)  # continue the same bed where an earlier run stopped
    sim.step(warmup)
    wp.synchronize_device(sim.device)
    builds0 = sim.neighbor_builds
    t0 = time.perf_counter()
    sim.step(steps)
    wp.synchronize_device(sim.device)
    elapsed = time.perf_counter() - t0
    builds = sim.neighbor_builds - builds0
    used = wp.get_mempool_used_mem_current(device) - mem0 if device.is_cuda else None
    if checkpoint is not None:
        sim.save_checkpoint(checkpoint)
    return sim, spheres, elapsed, builds, used


def bed_contacts(sim) -> dict:
    """How much of the bed is in contact (all worlds, on the host): stems touching another stem,
    stems touching a wall (floor or tube), stems touching nothing, and distinct stem-stem contacts
    (touching body pairs) per stem. A bed still falling shows as many stems touching nothing."""
    from warpdem.overlaps import touching_pairs

    model = sim.model
    touching_stem = touching_wall = touching_nothing = stems = pairs = 0
    for w, st in enumerate(sim.states(range(model.num_worlds))):
        x, r, body = st.sphere_positions, st.sphere_radii, st.sphere_body
        n = len(st.positions)
        stems += n
        with_stem = np.zeros(n, dtype=bool)
        i, j, _ = touching_pairs(x, r, body)
        bi, bj = body[i], body[j]
        with_stem[bi] = with_stem[bj] = True
        pairs += len({(min(a, b), max(a, b)) for a, b in zip(bi.tolist(), bj.tolist())})
        with_wall = np.zeros(n, dtype=bool)
        w0, w1 = model.world_wall_start_host[w], model.world_wall_start_host[w + 1]
        for spec, origin in zip(model.wall_specs[w0:w1], sim.wall_origins(w)):
            with_wall[body[spec.geometry.distance(x, origin) < r]] = True
        touching_stem += int(with_stem.sum())
        touching_wall += int(with_wall.sum())
        touching_nothing += int((~with_stem & ~with_wall).sum())
    return {"stems": stems, "touching_a_stem": touching_stem, "touching_a_wall": touching_wall,
            "touching_nothing": touching_nothing, "stem_contacts_per_stem": 2.0 * pairs / max(stems, 1)}


def run_example_dem(device, count: int, frames: int):
    """example_dem's kernels and frame loop at ``count`` spheres; returns sphere-steps/s."""
    from warp.examples.core import example_dem as ed

    substeps, radius = 64, 0.1
    frame_dt = 1.0 / 60.0
    side = max(1, round(count ** (1.0 / 3.0)))
    dims = (side, math.ceil(count / (side * side)), side)
    rng = np.random.default_rng(42)
    g = np.stack(np.meshgrid(*[np.arange(d) for d in dims], indexing="ij"), axis=-1).reshape(-1, 3)[:count]
    points = g * radius * 2.0 + np.array([0.0, 0.5, 0.0]) + rng.random(g.shape) * radius * 0.1
    with wp.ScopedDevice(device):
        x = wp.array(points, dtype=wp.vec3)
        v = wp.array(np.tile([0.0, 0.0, 15.0], (count, 1)), dtype=wp.vec3)
        f = wp.zeros_like(v)
        grid = wp.HashGrid(128, 128, 128)

        def simulate():
            for _ in range(substeps):
                wp.launch(ed.apply_forces, dim=count, inputs=[grid.id, x, v, f, radius, 8000.0, 2.0, 1.0, 100000.0])
                wp.launch(ed.integrate, dim=count, inputs=[x, v, f, (0.0, -9.8, 0.0), frame_dt / substeps, 64.0])

        grid.build(x, radius * 5.0)
        simulate()  # compile and warm up
        graph = None
        try:
            with wp.ScopedCapture() as cap:
                simulate()
            graph = cap.graph
        except Exception:  # noqa: BLE001 - devices without graph support run the loop eagerly
            graph = None
        wp.synchronize()
        t0 = time.perf_counter()
        for _ in range(frames):
            grid.build(x, radius * 5.0)
            if graph is not None:
                wp.capture_launch(graph)
            else:
                simulate()
        wp.synchronize()
        elapsed = time.perf_counter() - t0
    return count * substeps * frames / elapsed, graph is not None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--device", default=None, help="Warp device (default: cuda if present, else cpu)")
    ap.add_argument("--worlds", type=int, default=1, help="independent worlds in the batch")
    ap.add_argument("--stems", type=int, default=500, help="stems per world")
    ap.add_argument("--steps", type=int, default=None, help="timed steps (default 2000 on CUDA, 20 on CPU)")
    ap.add_argument("--warmup", type=int, default=None,
                    help="untimed steps first (default 20000 on CUDA, 5000 on CPU): the layers, laid 20 um apart, "
                         "fall into contact (about 2000 steps for the first), so the timed steps see contacts")
    ap.add_argument("--baseline-frames", type=int, default=None, help="timed frames of 64 substeps for the baseline")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--gap", type=float, default=BED_GAP, help="m between the stems as laid")
    ap.add_argument("--skin", type=float, default=wd.Simulation.__init__.__kwdefaults__["skin"],
                    help="neighbour-list skin, in smallest sphere radii (default: the Simulation's)")
    ap.add_argument("--segment-steps", type=int, default=SEGMENT_STEPS,
                    help="steps a segment (a grid build each; Simulation(segment_steps=...))")
    ap.add_argument("--grid-on-demand", choices=["on", "off"], default=None,
                    help="build the grid only when a list rebuild is due (Simulation(grid_on_demand=...); "
                         "default: the Simulation's, on for the CPU, off on CUDA)")
    ap.add_argument("--body-block", type=int, default=wd.Simulation.__init__.__kwdefaults__["body_block"],
                    help="threads summing a body's sphere forces on CUDA (Simulation(body_block=...))")
    ap.add_argument("--contact-block", type=int, default=wd.Simulation.__init__.__kwdefaults__["contact_block"],
                    help="threads of a block of the contact kernel on CUDA (Simulation(contact_block=...))")
    ap.add_argument("--kernel-registers", type=int, default=wd.Simulation.__init__.__kwdefaults__["kernel_registers"],
                    help="registers a thread of the two heavy kernels on CUDA, 128 or 64 "
                         "(Simulation(kernel_registers=...))")
    ap.add_argument("--checkpoint", default=None, metavar="PATH",
                    help="resume the bed from PATH if it exists, and save it there after the timed steps")
    args = ap.parse_args(argv)
    wp.config.quiet = True
    wp.init()
    device = wp.get_device(args.device or wd.default_device())
    cuda = device.is_cuda
    steps = args.steps or (2000 if cuda else 20)
    warmup = args.warmup if args.warmup is not None else (20000 if cuda else 5000)
    frames = args.baseline_frames or (20 if cuda else 1)

    sim, spheres, elapsed, builds, used = run_warpdem(device, args.worlds, args.stems, steps, warmup, args.seed,
                                                      args.checkpoint, gap=args.gap, skin=args.skin,
                                                      segment_steps=args.segment_steps, body_block=args.body_block,
                                                      contact_block=args.contact_block,
                                                      kernel_registers=args.kernel_registers,
                                                      grid_on_demand=None if args.grid_on_demand is None
                                                      else args.grid_on_demand == "on")
    ours = spheres * steps / elapsed
    base, graphed = run_example_dem(device, spheres, frames)
    name = device.name if cuda else platform.processor() or "cpu"
    print(f"device: {device.alias} ({name})  warp {wp.config.version}  numpy {np.__version__}")
    print(f"warpdem: {args.worlds} world(s) x {args.stems} stems = {sim.model.num_bodies} bodies, {spheres} spheres; "
          f"dt {sim.dt:.4g} s; {steps} steps in {elapsed:.3f} s ({elapsed / steps * 1e3:.3f} ms/step, "
          f"{elapsed / (steps * sim.dt):.4g} s wall per simulated s); neighbour slots {sim.contact_capacity}, "
          f"{builds} list builds in the timed steps (skin {sim.skin * 1e3:.3g} mm; segments of {sim.segment_steps} "
          f"steps, {sim.stale_rebuilds} steps redone; grid {'on demand' if sim.grid_on_demand else 'every segment'}; "
          f"body blocks of {sim.body_block if cuda else 1}, contact blocks of {sim.contact_block if cuda else 1}, "
          f"{sim.kernel_registers if cuda else '-'} registers)")
    i, j, _ = sim.state_arrays.neighbors.pairs()
    x = sim.state_arrays.sphere_x.numpy()
    r = sim.model.sphere_radius_host
    touching = int(np.count_nonzero(np.linalg.norm(x[i] - x[j], axis=1) < r[i] + r[j]))
    fullest = int(np.bincount(i, minlength=spheres).max()) if len(i) else 0
    print(f"contacts: {len(i) / spheres:.2f} listed neighbours and {touching / spheres:.3f} touching per sphere "
          f"at the end; fullest row {fullest} of {sim.contact_capacity} slots; "
          f"{sim.active_spheres / spheres:.1%} of the spheres active (computed by the contact kernel)")
    bed = bed_contacts(sim)
    free = bed["touching_nothing"] / bed["stems"]
    print(f"bed: {bed['touching_a_stem']}/{bed['stems']} stems touch another stem, {bed['touching_a_wall']} a wall, "
          f"{bed['touching_nothing']} ({free:.0%}) nothing; {bed['stem_contacts_per_stem']:.2f} stem-stem contacts per "
          f"stem")
    if free > 0.1:
        print(f"warning: {free:.0%} of the stems touch nothing: the bed is still falling, so the timed steps see "
              f"fewer contacts than a settled bed (raise --warmup, or resume a settled bed with --checkpoint)")
    if used is not None:
        print(f"device memory held by the run: {used / 2**20:.1f} MiB = {used / spheres:.0f} B/sphere")
    print(f"baseline: warp.examples.core.example_dem kernels, {spheres} spheres, {frames} frame(s) x 64 substeps, "
          f"graph capture {'on' if graphed else 'off'}")
    print(f"sphere-steps/s: {ours:.4g}  baseline: {base:.4g}  ratio: {ours / base:.3g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
