"""Does a world's cylinder-lifting run depend on what runs beside it or on how its steps are scheduled?

    python scripts/batch_identity.py --preset quick --seed 0 [--batch 4] [--again] [--saves] [--segment-steps 17]
        [--skin 0.5] [--body-block 256] [--override FIELD=VALUE ...] [--device cpu|cuda] [--out identity.json]

Runs seed ``--seed`` of the preset at the study's claimed optimum several ways and compares them with
the first, the world alone with the default options:

- ``batch``: as world 0 of a batch of ``--batch`` worlds (the others seeds seed+1 ...);
- ``segment``: alone with segments of ``--segment-steps`` steps (default 17; the simulation's own are 40);
- ``skin``: alone with a neighbour-list skin of ``--skin`` (a fraction of the smallest radius);
- ``block``: alone with ``--body-block`` threads integrating each body on CUDA (>= 64; the sum of a body's
  forces keeps its 64 lanes, so the bits; on the CPU a body is one thread whatever the block);
- ``saves`` (``--saves``): alone with a checkpoint file saved every 0.5 s of wall time and the progress line on, as
  ``noise_budget.py --checkpoint`` runs (a save copies the whole state to the host; it must change nothing);
- ``again`` (``--again``): the batch way once more in the same process, compared with the batch way (world 0
  at every check, and every world's angle to the bit): does a batch repeat itself on this device?

By design none of these changes the world's results (docs/physics.md: the batch, the segment length, the
skin and the body block change the speed only). After every check (``preset.check_period`` of simulated time) each run
keeps world 0's body poses and velocities (float64, copied from the device, which changes nothing in the
run). The report says, for each way, whether every check equals the reference's to the bit and
otherwise the first check that differs (its time, phase and the largest difference of a body's centre,
m), and the angles. On the CPU every way is expected to be the same bits; on a GPU this is the test that
is to show where a batch's world 0 parts from the world alone (docs/gpu_plan.md).

Exit code 0 when every way equals the reference, 1 when one differs.

Tiny mode on a CPU (about a minute):

    python scripts/batch_identity.py --preset tiny --seed 3 --batch 2 --segment-steps 13 --override stems=12
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time

from pathlib import Path

import numpy as np
import warp as wp

import warpdem as wd
from warpdem.kernels_bodies import checked_body_block
from warpdem.scenarios import cylinder_lift_batch, preset_variant
from warpdem.study import STUDY_OPTIMUM


class _Trace:
    """World 0's bodies after every check up to the one that measures its pile: the time, its phase,
    (x, q, v, w) as one float64 array and which bodies exist (factory bodies wait parked far away)."""

    def __init__(self):
        self.times, self.phases, self.bodies, self.active = [], [], [], []

    def __call__(self, sim, phases) -> None:
        if self.phases and self.phases[-1] == "done":  # world 0 was measured; a batch steps on for the others
            return
        s, m = sim.state_arrays, sim.model
        b0, b1 = int(m.world_body_start[0]), int(m.world_body_start[1])
        arrays = [a.numpy()[b0:b1].reshape(b1 - b0, -1) for a in (s.body_x, s.body_q, s.body_v, s.body_w)]
        self.times.append(sim.time)
        self.phases.append(phases[0])
        self.bodies.append(np.concatenate(arrays, axis=1).astype(np.float64))
        self.active.append(s.body_active.numpy()[b0:b1] != 0)


def _run(pr, seeds, device, options, saves=False):
    trace = _Trace()
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        kwargs = dict(progress=True, checkpoint=str(Path(tmp) / "saves.npz"), checkpoint_interval=0.5) if saves else \
            dict(progress=False)
        results = cylinder_lift_batch([dict(STUDY_OPTIMUM)] * len(seeds), preset=pr, seeds=seeds, device=device,
                                      observer=trace, simulation_options=options, **kwargs)
    return trace, results, time.perf_counter() - t0


def compare(ref: _Trace, other: _Trace) -> dict:
    """Where ``other`` first parts from ``ref``: None if every common check is equal to the bit."""
    n = min(len(ref.bodies), len(other.bodies))
    for k in range(n):
        a, b = ref.bodies[k], other.bodies[k]
        if a.shape != b.shape or not np.array_equal(a.view(np.uint64), b.view(np.uint64)):
            both = ref.active[k] & other.active[k] if a.shape == b.shape else np.zeros(0, bool)
            dx = float(np.max(np.linalg.norm(a[both, :3] - b[both, :3], axis=1))) if both.any() else float("nan")
            return {"check": k, "time": ref.times[k], "phase": ref.phases[k], "max_centre_difference_m": dx,
                    "bodies_created": [int(ref.active[k].sum()), int(other.active[k].sum())]}
    if len(ref.bodies) != len(other.bodies):
        return {"check": n, "time": ref.times[n - 1], "phase": "its end (one way measured the pile at another check)",
                "max_centre_difference_m": 0.0, "checks": [len(ref.bodies), len(other.bodies)]}
    return None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--preset", default="quick", choices=sorted(wd.scenarios.PRESETS))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--batch", type=int, default=4, help="worlds of the batch way (>= 2; 0: skip it)")
    ap.add_argument("--segment-steps", type=int, default=17, help="the segment way's length (0: skip it)")
    ap.add_argument("--skin", type=float, default=0.0, help="the skin way's skin (0: skip it)")
    ap.add_argument("--body-block", type=int, default=0, help="the block way's body_block (0: skip; >= 64)")
    ap.add_argument("--saves", action="store_true", help="a way alone with checkpoint saves every 0.5 s of wall time")
    ap.add_argument("--again", action="store_true", help="run the batch way twice: does a batch repeat itself?")
    ap.add_argument("--override", action="append", default=[], metavar="FIELD=VALUE", help="a preset field")
    ap.add_argument("--device", default=None)
    ap.add_argument("--out", default=None, help="JSON report")
    args = ap.parse_args(argv)
    if args.seed < 0:
        raise SystemExit(f"batch_identity: --seed must be >= 0, got {args.seed}")
    if args.batch == 1 or args.batch < 0:
        raise SystemExit(f"batch_identity: --batch must be 0 (skip) or >= 2, got {args.batch}")
    if not 0 <= args.segment_steps <= 1000:
        raise SystemExit(f"batch_identity: --segment-steps must be in [0, 1000] (0: skip), got {args.segment_steps}")
    if args.again and not args.batch:
        raise SystemExit("batch_identity: --again repeats the batch way: give --batch >= 2 with it")
    if args.skin < 0:
        raise SystemExit(f"batch_identity: --skin must be >= 0 (0: skip), got {args.skin}")
    if args.body_block:
        try:
            checked_body_block(args.body_block, "--body-block", neutral=True)
        except ValueError as e:
            raise SystemExit(f"batch_identity: {e} (0: skip)") from None
    try:
        pr = preset_variant(args.preset, args.override)
    except ValueError as e:
        raise SystemExit(f"batch_identity: --override: {e}") from None

    ways = {"alone": ([args.seed], {})}
    if args.batch:
        ways["batch"] = ([args.seed + i for i in range(args.batch)], {})
    if args.segment_steps:
        ways["segment"] = ([args.seed], {"segment_steps": args.segment_steps})
    if args.skin:
        ways["skin"] = ([args.seed], {"skin": args.skin})
    if args.body_block:
        ways["block"] = ([args.seed], {"body_block": args.body_block})
    if args.saves:
        ways["saves"] = ([args.seed], {})
    if args.again:
        ways["again"] = (ways["batch"][0], {})
    report = {"preset": pr.to_dict(), "seed": args.seed, "device": None, "warp": wp.config.version, "ways": {}}
    traces = {}
    for name, (seeds, options) in ways.items():
        trace, results, wall = _run(pr, seeds, args.device, options, saves=name == "saves")
        result = results[0]
        traces[name] = trace
        entry = {"seeds": seeds, "options": options, "checkpoint_saves": name == "saves", "angle": result.angle,
                 "phases": result.phases, "checks": len(trace.bodies), "wall_time": wall,
                 "angles": [r.angle for r in results]}
        if name == "again":  # the batch once more: world 0's checks against the batch's, and every world's angle
            entry["first_difference"] = compare(traces["batch"], trace)
            first = report["ways"]["batch"]["angles"]
            entry["worlds_with_other_angles"] = [w for w, (a, b) in enumerate(zip(first, entry["angles"]))
                                                 if np.float64(a).tobytes() != np.float64(b).tobytes()]
        elif name != "alone":
            entry["first_difference"] = compare(traces["alone"], trace)
        report["ways"][name] = entry
        report["device"] = result.device
        diff = entry.get("first_difference")
        where = "" if name == "alone" else "  same bits at every check" if diff is None else \
            (f"  parts at check {diff['check']} (t = {diff['time']:.4f} s, {diff['phase']}; the centres of the bodies "
             f"both hold up to {diff['max_centre_difference_m']:.3g} m apart; bodies created "
             f"{diff.get('bodies_created')})")
        print(f"{name:8s} seeds {seeds} {options or ''}: angle {result.angle!r} deg, {len(trace.bodies)} checks, "
              f"{wall:.1f} s{where}", flush=True)
        if name == "again":
            print(f"again    every world's angle against the batch's: {len(entry['worlds_with_other_angles'])} of "
                  f"{len(seeds)} differ {entry['worlds_with_other_angles']}", flush=True)
    if args.out:
        with open(args.out, "w") as f:
            json.dump(report, f, indent=1, default=float)
    return 0 if all(w.get("first_difference") is None and not w.get("worlds_with_other_angles")
                    for w in report["ways"].values()) else 1


if __name__ == "__main__":
    sys.exit(main())
