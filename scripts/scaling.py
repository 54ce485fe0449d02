"""How the cost of a step grows with the work: batches of 1..64 worlds and beds of 100..2000 stems.

    python scripts/scaling.py [--device cuda] [--worlds 1,2,4,8,16,32,64] [--stems 100,250,500,1000,2000]
        [--world-stems 500] [--steps 1000] [--warmup 300] [--body-block 64] [--json PATH]

Each row runs the bench's settling bed (scripts/bench.py) in its own Simulation: ``--world-stems``
stems per world for the batch rows, one world for the stem rows. Prints a markdown table of
spheres, sphere-steps/s, ms per step, wall seconds per simulated second (of the whole batch),
neighbour-list builds in the timed steps and the device memory the run holds, per sphere.

Tiny mode (three rows of a few stems, a few seconds on a CPU; its numbers measure nothing useful):

    python scripts/scaling.py --device cpu --worlds 1,2 --world-stems 2 --stems 3 --steps 3 --warmup 1 --json rows.json
"""

from __future__ import annotations

import argparse
import gc
import json
import sys

import warp as wp

import warpdem as wd
from bench import run_warpdem


def _ints(text: str) -> list[int]:
    return [int(v) for v in text.split(",") if v]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--device", default=None)
    ap.add_argument("--worlds", default="1,2,4,8,16,32,64")
    ap.add_argument("--stems", default="100,250,500,1000,2000")
    ap.add_argument("--world-stems", type=int, default=500, help="stems per world in the batch rows")
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--warmup", type=int, default=300)
    ap.add_argument("--body-block", type=int, default=wd.Simulation.__init__.__kwdefaults__["body_block"],
                    help="threads integrating a body on CUDA (Simulation(body_block=...))")
    ap.add_argument("--contact-block", type=int, default=wd.Simulation.__init__.__kwdefaults__["contact_block"],
                    help="threads of a block of the contact kernel on CUDA (Simulation(contact_block=...))")
    ap.add_argument("--kernel-registers", type=int, default=wd.Simulation.__init__.__kwdefaults__["kernel_registers"],
                    help="registers a thread of the two heavy kernels on CUDA, 128 or 64 "
                         "(Simulation(kernel_registers=...))")
    ap.add_argument("--json", default=None, help="also write the rows to this file")
    args = ap.parse_args(argv)
    wp.config.quiet = True
    wp.init()
    device = wp.get_device(args.device or wd.default_device())
    cases = [(w, args.world_stems) for w in _ints(args.worlds)] + [(1, n) for n in _ints(args.stems)
                                                                     if (1, n) != (1, args.world_stems)]
    rows = []
    print(f"device: {device.alias} ({device.name})  warp {wp.config.version}  body blocks of "
          f"{args.body_block if device.is_cuda else 1}, contact blocks of {args.contact_block if device.is_cuda else 1}, "
          f"{args.kernel_registers if device.is_cuda else '-'} registers")
    print("| worlds | stems/world | spheres | sphere-steps/s | ms/step | wall s per simulated s | list builds | B/sphere |")
    print("|---|---|---|---|---|---|---|---|")
    for worlds, stems in cases:
        sim, spheres, elapsed, builds, used = run_warpdem(device, worlds, stems, args.steps, args.warmup, 0,
                                                             body_block=args.body_block,
                                                             contact_block=args.contact_block,
                                                             kernel_registers=args.kernel_registers)
        row = {"worlds": worlds, "stems": stems, "spheres": spheres, "steps": args.steps, "seconds": elapsed,
               "sphere_steps_per_s": spheres * args.steps / elapsed, "ms_per_step": elapsed / args.steps * 1e3,
               "wall_per_sim_s": elapsed / (args.steps * sim.dt), "builds": builds,
               "bytes_per_sphere": None if used is None else used / spheres, "kernel_registers": sim.kernel_registers}
        rows.append(row)
        mem = "-" if used is None else f"{row['bytes_per_sphere']:.0f}"
        print(f"| {worlds} | {stems} | {spheres:,} | {row['sphere_steps_per_s']:.3g} | {row['ms_per_step']:.3f} | "
              f"{row['wall_per_sim_s']:.4g} | {builds} | {mem} |", flush=True)
        del sim
        gc.collect()
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"device": device.name, "warp": wp.config.version, "body_block": args.body_block,
                       "contact_block": args.contact_block,
                       "kernel_registers": args.kernel_registers, "rows": rows}, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
