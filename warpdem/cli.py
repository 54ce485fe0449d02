"""The ``warpdem`` command line.

    warpdem pile [--preset quick] [--set stem_stem_static_friction=0.27 ...] [--seed 0]
                 [--device cpu|cuda] [--rerun PATH|spawn] [--out result.json]
                 [--checkpoint run.npz [--wall-limit S]]
    warpdem settle [--stems N] [--time T] [--seed S] [--device cpu|cuda] [--out result.json]

``pile`` (the default command) runs the cylinder-lifting angle-of-repose test of the reference
study and prints the angle; with no arguments it runs the quick preset, on CUDA if present.

``settle`` lays study stems in the steel tube and lets them settle under gravity until the bed is
at rest (kinetic energy per body below a threshold) or the time limit is reached, printing the
simulated time and kinetic energy as it goes and the bed's height at the end.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from .atomic import write_atomically
from .identity import source_digest


#: the most stems ``warpdem settle`` lays (31 million spheres)
MAX_SETTLE_STEMS = 100_000


def _check_settle(args) -> None:
    """Every option of ``warpdem settle``, before the bed is built."""
    from ._checks import MAX_TIME

    if not 1 <= args.stems <= MAX_SETTLE_STEMS:
        raise SystemExit(f"warpdem settle: --stems must be an integer in [1, {MAX_SETTLE_STEMS}], got {args.stems}")
    for option, value, unit in (("--time", args.time, "s"), ("--report", args.report, "s"),
                                ("--rest-energy", args.rest_energy, "J")):
        if not (math.isfinite(value) and 0 < value <= MAX_TIME):
            raise SystemExit(f"warpdem settle: {option} must be a finite number of {unit} in (0, {MAX_TIME:g}], got {value}")
    if not (math.isfinite(args.min_time) and 0 <= args.min_time <= MAX_TIME):  # beyond --time: rest is never taken
        raise SystemExit(f"warpdem settle: --min-time must be a finite number of s in [0, {MAX_TIME:g}], got {args.min_time}")
    if args.out is not None:
        writable("--out", args.out, prog="warpdem settle")


def _settle(args) -> int:
    import warp as wp

    import warpdem as wd
    from warpdem.study import settling_bed_scene

    wp.config.log_level = wp.LOG_WARNING
    _check_settle(args)
    from .simulation import RAYLEIGH_FRACTION
    from .state import MAX_STEPS
    dt = RAYLEIGH_FRACTION * settling_bed_scene(1).rayleigh_step()  # the bed's step: one stem's scene tells it
    if args.time / dt > MAX_STEPS:
        raise SystemExit(f"warpdem settle: --time {args.time:g} s is {args.time / dt:.3g} steps of {dt:.3g} s, "
                         f"more than {MAX_STEPS}")
    try:
        scene = settling_bed_scene(args.stems, seed=args.seed)
    except ValueError as e:
        raise SystemExit(f"warpdem settle: --stems {args.stems}: {e}") from None
    sim = wd.Simulation(scene, device=args.device)
    print(f"warpdem {wd.__version__}, warp {wp.config.version}, device {sim.device.alias}: {args.stems} stems, "
          f"{sim.model.num_spheres} spheres, dt {sim.dt:.3g} s ({sim.rayleigh_fraction:.0%} of Rayleigh)", flush=True)
    chunk = max(1, int(round(args.report / sim.dt)))
    t0 = time.perf_counter()
    at_rest = False
    while sim.time < args.time:
        sim.step(min(chunk, int(np.ceil((args.time - sim.time) / sim.dt))))
        energy = float(sim.kinetic_energy()[0])
        per_body = energy / args.stems
        wall = time.perf_counter() - t0
        eta = wall / sim.time * (args.time - sim.time)
        print(f"  t = {sim.time:7.4f} s  kinetic energy {energy:.3e} J  wall {wall:6.1f} s  (ETA <= {eta:5.0f} s)",
              flush=True)
        if sim.time >= args.min_time and per_body < args.rest_energy:
            at_rest = True
            break
    s = sim.state(0)
    top = float(np.max(s.sphere_positions[:, 2] + s.sphere_radii))
    result = {
        "stems": args.stems, "seed": args.seed, "device": sim.device.alias, "dt": sim.dt,
        "simulated_time": sim.time, "wall_time": time.perf_counter() - t0, "at_rest": at_rest,
        "kinetic_energy": float(sim.kinetic_energy()[0]), "bed_height": top,
        "versions": {"warpdem": wd.__version__, "sources": source_digest(), "warp": wp.config.version,
                     "numpy": np.__version__},
    }
    state = "at rest" if at_rest else f"time limit {args.time:g} s reached before rest"
    print(f"bed height {top * 1e3:.2f} mm after {sim.time:.4f} s ({state})")
    if args.out:
        write_atomically(args.out, json.dumps(result, indent=2))
        print(f"result written to {args.out}")
    return 0


def parse_set(items, prog: str = "warpdem pile") -> dict[str, float]:
    """``--set NAME=VALUE`` items as a dict of floats (SystemExit naming the item otherwise)."""
    params = {}
    for item in items or []:
        name, sep, value = item.partition("=")
        if not sep:
            raise SystemExit(f"{prog}: --set takes NAME=VALUE, got {item!r}")
        if name.strip() in params:
            raise SystemExit(f"{prog}: --set {name.strip()} is given more than once")
        try:
            params[name.strip()] = float(value)
        except ValueError:
            raise SystemExit(f"{prog}: --set {name}: {value!r} is not a number") from None
    return params


def seed_arg(text: str) -> int:
    """argparse type of --seed: an integer >= 0 (NumPy's generators take no negative seed)."""
    try:
        seed = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"the seed must be an integer >= 0, got {text!r}") from None
    if seed < 0:
        raise argparse.ArgumentTypeError(f"the seed must be an integer >= 0, got {text!r}")
    return seed


def device_arg(text: str) -> str:
    """argparse type of --device: a Warp device present here ("cpu", "cuda", "cuda:0", ...)."""
    from ._checks import warp_device

    try:
        warp_device("device", text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None
    return text


def writable(option: str, path, prog: str = "warpdem pile") -> None:
    """SystemExit naming ``option`` (of the command ``prog``) unless ``path`` names a file that can be
    written (:func:`warpdem._checks.output_path`; checked before any work)."""
    from ._checks import output_path

    try:
        output_path(option, "" if path is None else path)
    except ValueError as e:
        raise SystemExit(f"{prog}: {e}") from None


def distinct_outputs(prog: str, **paths) -> None:
    """SystemExit unless the output options ``paths`` (option -> path, None where not given) name different
    files: a result written over a checkpoint (or a recording) would lose it."""
    seen = {}
    for option, path in paths.items():
        if path is None or path == "spawn":
            continue
        key = Path(path).expanduser().resolve()
        if key in seen:
            raise SystemExit(f"{prog}: {seen[key]} and {option} name the same file {path}: give each its own")
        seen[key] = option


def _check_outputs(args) -> None:
    """Every output and limit of ``warpdem pile``, before the run starts."""
    writable("--out", args.out)
    if args.checkpoint is not None:
        writable("--checkpoint", args.checkpoint)
    if args.rerun not in (None, "spawn"):
        writable("--rerun", args.rerun)
    distinct_outputs("warpdem pile", **{"--out": args.out, "--checkpoint": args.checkpoint, "--rerun": args.rerun})
    check_wall_limit("warpdem pile", args.wall_limit, needs_checkpoint=True, checkpoint=args.checkpoint)


def check_wall_limit(prog: str, wall_limit, needs_checkpoint: bool = False, checkpoint=None) -> None:
    """SystemExit unless ``--wall-limit`` (None: not given) is a finite number of seconds > 0, and, for a
    command that saves a paused run in ``--checkpoint`` (``needs_checkpoint``), that one is given."""
    if wall_limit is None:
        return
    if needs_checkpoint and checkpoint is None:
        raise SystemExit(f"{prog}: --wall-limit needs --checkpoint PATH (the run is saved there to continue)")
    if not (math.isfinite(wall_limit) and wall_limit > 0):
        raise SystemExit(f"{prog}: --wall-limit must be a finite number of seconds > 0, got {wall_limit}")


def _pile(args) -> int:
    import warp as wp

    from . import scenarios
    from .errors import EXIT_PAUSED, WarpDemError

    wp.config.log_level = wp.LOG_WARNING
    _check_outputs(args)
    try:
        params = scenarios.resolve_parameters(parse_set(args.set))
        preset = scenarios.PRESETS[args.preset]
        overrides = list(args.override or [])
        if args.rolling_arm is not None and any(o.partition("=")[0].strip() == "rolling_arm" for o in overrides):
            raise ValueError("the rolling arm is given twice (--rolling-arm and --override rolling_arm=...): give it once")
        if args.rolling_arm is not None and args.rolling_arm != preset.rolling_arm:
            overrides.append(f"rolling_arm={args.rolling_arm}")
        preset = scenarios.preset_variant(preset, overrides)
    except ValueError as e:
        raise SystemExit(f"warpdem pile: {e}") from None
    print(f"cylinder-lifting test, preset {preset.name!r}, seed {args.seed}"
          + (f"\n  {preset.demonstration}" if preset.demonstration else ""), flush=True)
    print("  " + ", ".join(f"{k}={v:g}" for k, v in params.items()), flush=True)
    try:
        result = scenarios.cylinder_lift(params, preset=preset, seed=args.seed, device=args.device, log=args.rerun,
                                         progress=not args.quiet, checkpoint=args.checkpoint,
                                         wall_limit=args.wall_limit)
    except scenarios.RunPaused as paused:
        print(f"paused: {paused}")
        return EXIT_PAUSED
    except WarpDemError as e:  # a checkpoint of another run or damaged (CheckpointError), an unstable world
        raise SystemExit(f"warpdem pile: {type(e).__name__}: {e}") from None
    for ph in result.phases:
        print(f"  {ph['name']:<7} {ph['start']:7.3f} -> {ph['end']:7.3f} s  ({ph['reason']})")
    print(f"  factory: {result.factory}")
    if preset.floor_radius is not None:
        print(f"  floor: a plate of radius {preset.floor_radius * 1e3:.0f} mm; "
              f"{result.fallen_stems} stem(s) left it and are not in the measured pile")
    if result.limits_reached:
        print(f"  time limit reached in: {', '.join(result.limits_reached)}")
    sectors = ", ".join("-" if a != a else f"{a:.1f}" for a in result.sector_angles)
    print(f"angle of repose: {result.angle:.2f} deg by the {result.method} fit (sectors {sectors}; spread "
          f"{result.spread:.2f} deg), pile {result.pile_height * 1e3:.1f} mm high, {result.pile_radius * 1e3:.1f} mm "
          f"radius; {result.simulated_time:.3f} s simulated in {result.wall_time:.1f} s on {result.device}")
    print("  every method: " + ", ".join(
        f"{name} {m['angle']:.2f} deg (95 % {m['interval'][0]:.1f}-{m['interval'][1]:.1f})" for name, m in
        result.methods.items()) + f"; drift over the last {result.drift_time:.2f} s {result.drift:+.2f} deg")
    print(f"  {args.preset}: {scenarios.REPEATABILITY[args.preset]}: one seed is one draw (see docs/precision.md; "
          f"scripts/noise_budget.py runs replicates)")
    write_atomically(args.out, result.to_json(indent=2))
    print(f"result written to {args.out}" + (f"; rerun recording {args.rerun}" if args.rerun else ""))
    return 0


def main(argv=None) -> int:
    from .errors import EXIT_PAUSED
    from .materials import ROLLING_ARMS
    from .scenarios import PRESETS  # warpdem/__init__.py has imported it already: no cost

    ap = argparse.ArgumentParser(prog="warpdem", description="DEM calibration tools on NVIDIA Warp")
    sub = ap.add_subparsers(dest="command")
    p = sub.add_parser("pile", help="the cylinder-lifting angle-of-repose test (default)")
    p.add_argument("--preset", default="quick", choices=list(PRESETS))
    p.add_argument("--set", action="append", metavar="NAME=VALUE",
                   help="a coefficient by its name (repeatable); the others take the middle of their range")
    p.add_argument("--rolling-arm", choices=list(ROLLING_ARMS), default=None,
                   help="the rolling torque's lever arm: body (EDEM's wording, the default) or sphere")
    p.add_argument("--override", action="append", metavar="FIELD=VALUE",
                   help="a preset field (repeatable), e.g. floor_radius=0.15 or stiffness_scale=0.1: the preset's "
                        "variant, named after it")
    p.add_argument("--seed", type=seed_arg, default=0, help="an integer >= 0 (default 0)")
    p.add_argument("--device", type=device_arg, default=None, help="cpu or cuda (default: cuda if present)")
    p.add_argument("--rerun", default=None, metavar="PATH|spawn", help="write a rerun recording (or spawn a viewer)")
    p.add_argument("--out", default="result.json", help="where to write the result JSON (default result.json)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--checkpoint", default=None, metavar="PATH",
                   help="resume from PATH if it exists; save the run there every minute and at the end")
    p.add_argument("--wall-limit", type=float, default=None, metavar="S",
                   help=f"with --checkpoint: save and stop (exit code {EXIT_PAUSED}) after S s of wall time; rerun to "
                        "continue")
    s = sub.add_parser("settle", help="settle a bed of study stems in the steel tube")
    s.add_argument("--stems", type=int, default=30)
    s.add_argument("--time", type=float, default=0.05, help="time limit, simulated s")
    s.add_argument("--min-time", type=float, default=0.01, help="earliest simulated time to accept rest, s")
    s.add_argument("--rest-energy", type=float, default=1e-9, help="kinetic energy per body counted as rest, J")
    s.add_argument("--report", type=float, default=0.0025, help="simulated s between progress lines")
    s.add_argument("--seed", type=seed_arg, default=0, help="an integer >= 0 (default 0)")
    s.add_argument("--device", type=device_arg, default=None, help="cpu or cuda (default: cuda if present)")
    s.add_argument("--out", default=None, help="write the result as JSON here")
    c = sub.add_parser("calibrate", help="calibrate to a measured angle: the study's DOE path or Bayesian")
    from calibration.cli import add_arguments, calibrate_command
    add_arguments(c, PRESETS)
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] not in ("pile", "settle", "calibrate", "-h", "--help"):
        argv = ["pile"] + argv
    args = ap.parse_args(argv)
    if args.command == "calibrate":
        return calibrate_command(args)
    return _pile(args) if args.command == "pile" else _settle(args)


if __name__ == "__main__":
    sys.exit(main())
