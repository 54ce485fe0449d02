"""Noise budget of the pile angle: N seeds of one parameter set (or of several) as worlds of one batch.

    python scripts/noise_budget.py --preset quick --replicates 16 [--set stem_stem_static_friction=0.27 ...]
        [--optimum | --point middle --point optimum] [--override stiffness_scale=0.1 ...] [--seed 0]
        [--device cpu|cuda] [--out budget.json] [--piles piles.npz] [--checkpoint run.npz [--wall-limit S]] [--quiet]

Runs the cylinder-lifting test of the preset for seeds seed .. seed + N - 1 at one parameter set
(``--set`` as in ``warpdem pile``; the others at the middle of the study's ranges; ``--optimum``
sets the study's claimed optimum) and reports each world's angle and sector angles, the mean, the
replicate SD, the 95 % t-interval of the mean, the variance between seeds and between sectors of
one pile (:func:`warpdem.replicates.summarize`), and the wall time (in all and per world).
``--point middle --point optimum`` runs both sets as 2 N worlds of one batch (one simulation, so one
GPU call instead of two) with the same seeds at each point, reports each point as above, and the
difference of the last point given minus the first (here optimum - middle) with its paired 95 %
interval (the same seeds at both points remove the seed-to-seed part both share). ``--set`` applies
at every point.
``--override FIELD=VALUE`` changes a field of the preset (e.g. ``stiffness_scale=0.1``, ``stems=250``)
and names the variant after it. ``--piles`` keeps every world's final pile (each stem's pose, :mod:`warpdem.piles`) so
the piles can be measured again later by other methods (with several points, one file a point:
``piles_optimum.npz`` beside ``piles.npz``'s name). With ``--checkpoint`` a run cut off by ``--wall-limit``
(exit code 3) continues where it stopped when run again with the same arguments.

``--merge A.json B.json ... --out C.json`` joins budgets run as separate batches (seeds 0-3 in one GPU
slot, 4-7 in the next: ``--seed 4``) into one, as if one batch had run them all: every run must be of
the same preset settings and, point by point, the same parameters, and no seed may appear twice; the
statistics are computed again from every run's angle and sectors, and the record lists the files,
devices and dates behind it and the summed wall time. Nothing is run.

``--compare A.json B.json [--out D.json]`` sets two single-point budgets side by side (a lever against the
preset, a cheap scale against full stiffness): for every measurement method, A - B as the difference of the
means with its Welch 95 % interval, and seed by seed over the seeds both ran, with its paired interval, and the
preset settings and parameters in which the two differ. Nothing is run.

Tiny mode on a CPU (a few seconds):

    python scripts/noise_budget.py --preset tiny --replicates 2 --override stems=8 --device cpu --quiet
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import sys

from pathlib import Path

import numpy as np

import warpdem as wd
from warpdem.atomic import write_atomically
from warpdem.cli import check_wall_limit, device_arg, distinct_outputs, parse_set, seed_arg, writable
from warpdem.errors import EXIT_PAUSED, WarpDemError
from warpdem.identity import json_safe, source_digest
from warpdem.piles import save_piles
from warpdem.replicates import summarize
from warpdem.scenarios import PRESETS, RunPaused, cylinder_lift_batch, preset_variant, stem_template
from warpdem.study import STUDY_OPTIMUM, STUDY_SPACE

#: the parameter points --point names: the study's middle (every coefficient at the middle of its range)
#: and its claimed optimum
POINTS = {"middle": {}, "optimum": dict(STUDY_OPTIMUM)}


def settle_line(runs) -> str:
    """How still the piles were when measured: the kinetic energy per stem (J) and the angle's drift over the last
    part of the settle (deg), mean and extremes over the runs (nan where a run measured neither)."""
    energy = np.array([r.energy_per_stem for r in runs], dtype=float)
    drift = np.array([r.drift for r in runs], dtype=float)
    window = np.array([r.drift_time for r in runs], dtype=float)
    if not np.isfinite(energy).any():
        return "at measurement: no kinetic energy recorded"
    text = (f"at measurement: kinetic energy per stem {np.nanmean(energy):.3g} J on average "
            f"(at most {np.nanmax(energy):.3g} J)")
    if np.isfinite(drift).any():
        sd = np.nanstd(drift, ddof=1) if np.isfinite(drift).sum() > 1 else math.nan
        text += (f"; the angle drifted {np.nanmean(drift):+.2f} +- {sd:.2f} deg (mean +- SD) over the last "
                 f"{np.nanmin(window):.2g}-{np.nanmax(window):.2g} s of the settle")
    return text


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--preset", default="quick", choices=list(PRESETS))
    ap.add_argument("--replicates", type=int, default=16, help="seeds, each a world of the batch")
    ap.add_argument("--set", action="append", metavar="NAME=VALUE", help="a coefficient (repeatable)")
    ap.add_argument("--optimum", action="store_true", help="the study's claimed optimum (0.27 / 0.07 / 0.26)")
    ap.add_argument("--point", action="append", choices=list(POINTS), default=None,
                    help="a parameter point (repeatable): its N seeds join the batch (default: middle, or optimum)")
    ap.add_argument("--override", action="append", default=[], metavar="FIELD=VALUE", help="a preset field")
    ap.add_argument("--seed", type=seed_arg, default=0, help="first seed (an integer >= 0)")
    ap.add_argument("--device", type=device_arg, default=None)
    ap.add_argument("--out", default=None, help="write the budget as JSON here")
    ap.add_argument("--piles", default=None, help="keep each world's final spheres in this .npz")
    ap.add_argument("--checkpoint", default=None)
    ap.add_argument("--wall-limit", type=float, default=None)
    ap.add_argument("--quiet", action="store_true")
    ap.add_argument("--merge", nargs="+", default=None, metavar="BUDGET.json",
                    help="join these budgets (other batches of the same preset and points) into --out; runs nothing")
    ap.add_argument("--compare", nargs=2, default=None, metavar="BUDGET.json",
                    help="A - B of two single-point budgets by every method, unpaired and paired; runs nothing")
    args = ap.parse_args(argv)
    if args.compare:
        try:
            record = json_safe(compare_budgets(*args.compare))
        except (OSError, ValueError, KeyError) as e:
            raise SystemExit(f"noise_budget: --compare: {e}") from None
        print(f"{record['a']} - {record['b']}; they differ in: {', '.join(record['differs_in']) or 'nothing'}")
        for method, d in record["methods"].items():
            u = d["unpaired"]
            line = (f"  {method:10s} {d['mean_a']:.2f} - {d['mean_b']:.2f} = {u['mean']:+.2f} deg, Welch 95 % "
                    + (f"{u['ci95'][0]:+.2f} .. {u['ci95'][1]:+.2f}" if u["ci95"][0] is not None else "(too few seeds)")
                    + f" ({d['n_a']} and {d['n_b']} seeds)")
            print(line + ("; " + difference_line("paired", d["paired"]) if d["paired"] else ""))
        if args.out:
            writable("--out", args.out, prog="noise_budget")
            write_atomically(args.out, json.dumps(record, indent=2))
            print(f"written to {args.out}")
        return 0
    if args.merge:
        if not args.out:
            raise SystemExit("noise_budget: --merge needs --out for the joined budget")
        try:
            record = json_safe(merge_budgets(args.merge))  # JSON-safe once, for the report and the file
        except (OSError, ValueError, KeyError) as e:
            raise SystemExit(f"noise_budget: --merge: {e}") from None
        writable("--out", args.out, prog="noise_budget")
        report(record)
        write_atomically(args.out, json.dumps(record, indent=2))
        print(f"written to {args.out}")
        return 0
    if args.replicates < 1:
        raise SystemExit(f"noise_budget: --replicates must be >= 1, got {args.replicates}")
    if args.point and args.optimum:
        raise SystemExit("noise_budget: give --optimum or --point, not both")
    _check_outputs(args)
    names = list(dict.fromkeys(args.point or (["optimum"] if args.optimum else ["middle"])))
    extra = parse_set(args.set, prog="noise_budget")
    try:
        points = {name: STUDY_SPACE.resolve({**POINTS[name], **extra}) for name in names}
    except ValueError as e:
        raise SystemExit(f"noise_budget: --set: {e}") from None
    try:
        pr = preset_variant(args.preset, args.override)
    except ValueError as e:
        raise SystemExit(f"noise_budget: --override: {e}") from None
    seeds = list(range(args.seed, args.seed + args.replicates))
    for name, params in points.items():
        print(f"noise budget: preset {pr.name!r}, {args.replicates} seeds ({seeds[0]}..{seeds[-1]}), "
              + (f"point {name}: " if len(points) > 1 else "") + ", ".join(f"{k}={v:g}" for k, v in params.items()),
              flush=True)
    try:
        results = cylinder_lift_batch([p for p in points.values() for _ in seeds], preset=pr, seeds=seeds * len(points),
                                      device=args.device, progress=not args.quiet, checkpoint=args.checkpoint,
                                      wall_limit=args.wall_limit)
    except RunPaused as paused:
        print(f"paused: {paused}")
        return EXIT_PAUSED
    except WarpDemError as e:  # a checkpoint of another run or damaged (CheckpointError), an unstable world
        raise SystemExit(f"noise_budget: {type(e).__name__}: {e}") from None
    wall = results[0].wall_time  # the batch's, with the wall time of the runs it resumed from
    worlds = len(results)
    by_point = {name: results[k * len(seeds):(k + 1) * len(seeds)] for k, name in enumerate(points)}
    records = {}
    for name, runs in by_point.items():
        summary = summarize([r.angle for r in runs], [r.sector_angles for r in runs])
        if len(points) > 1:
            print(f"point {name}:")
        for r in runs:
            sectors = ", ".join("-" if not np.isfinite(a) else f"{a:.1f}" for a in r.sector_angles)
            print(f"  seed {r.seed:4d}: {r.angle:6.2f} deg  (sectors {sectors}; {r.simulated_time:.3f} s simulated; "
                  f"{'; '.join(p['name'] + ' ' + p['reason'] for p in r.phases)})")
        print(f"angle {summary.line()}")
        print(f"variance between seeds {summary.var_between_seeds:.3g} deg^2, between sectors of a pile "
              f"{summary.var_between_sectors:.3g} deg^2 (seeds' share {summary.seed_share:.0%})")
        print(settle_line(runs))
        records[name] = {"params": points[name], "summary": summary.to_dict(),
                         "runs": [json.loads(r.to_json()) for r in runs]}
    difference = None
    if len(points) > 1:
        first, last = names[0], names[-1]
        difference = paired_difference([r.angle for r in by_point[last]], [r.angle for r in by_point[first]])
        print(difference_line(f"{last} - {first}", difference))
    print(f"wall time {wall:.1f} s for {worlds} worlds ({wall / worlds:.1f} s per world) on {results[0].device}")
    if args.out:
        import warp as wp
        record = {"preset": pr.name, "preset_settings": pr.to_dict(), "seeds": seeds, "device": results[0].device,
                  "wall_time": wall, "wall_time_per_world": wall / worlds, "date": datetime.date.today().isoformat(),
                  "warp": wp.config.version, "warpdem": wd.__version__, "warpdem_sources": source_digest()}
        if len(points) == 1:
            record.update(records[names[0]])
        else:
            record["points"] = records
            record["difference"] = {"of": f"{names[-1]} - {names[0]}", **difference}
        write_atomically(args.out, json.dumps(json_safe(record), indent=2))
        print(f"written to {args.out}")
    if args.piles:
        for name, runs in by_point.items():
            path = args.piles if len(points) == 1 else str(Path(args.piles).with_name(
                f"{Path(args.piles).stem}_{name}{Path(args.piles).suffix or '.npz'}"))
            save_piles(path, [r.final_state for r in runs], stem_template(pr), seeds)
            print(f"final piles written to {path}")
    return 0


def _check_outputs(args) -> None:
    """The outputs and the limit, before the batch runs."""
    for option, path in (("--out", args.out), ("--piles", args.piles), ("--checkpoint", args.checkpoint)):
        if path is not None:
            writable(option, path, prog="noise_budget")
    distinct_outputs("noise_budget", **{"--out": args.out, "--piles": args.piles, "--checkpoint": args.checkpoint})
    check_wall_limit("noise_budget", args.wall_limit, needs_checkpoint=True, checkpoint=args.checkpoint)


def _points_of(record: dict) -> dict:
    """{point name: {"params", "runs"}} of a budget record (one point: named after POINTS if it is one)."""
    if "points" in record:
        return {name: {"params": p["params"], "runs": p["runs"]} for name, p in record["points"].items()}
    name = next((n for n, p in POINTS.items() if STUDY_SPACE.resolve(p) == record["params"]), "point")
    return {name: {"params": record["params"], "runs": record["runs"]}}


def merge_budgets(paths) -> dict:
    """One budget record from the budgets in ``paths`` (JSON files this script wrote): the same preset
    settings everywhere, the same parameters at each point, no seed twice at a point; summaries and the
    paired difference computed again from the runs. Raises ValueError naming the file and the field that
    differs."""
    records = []
    for path in paths:
        with open(path) as fh:
            records.append((str(path), json.load(fh)))
    first_path, first = records[0]
    settings = first["preset_settings"]
    points: dict[str, dict] = {}
    for path, rec in records:
        if rec["preset_settings"] != settings:
            diff = sorted(k for k in set(settings) | set(rec["preset_settings"])
                          if settings.get(k) != rec["preset_settings"].get(k))
            raise ValueError(f"{path}: preset settings differ from {first_path}'s in {', '.join(diff)}")
        for name, point in _points_of(rec).items():
            joined = points.setdefault(name, {"params": point["params"], "runs": [], "from": first_path})
            if point["params"] != joined["params"]:
                diff = sorted(k for k in point["params"] if point["params"][k] != joined["params"].get(k))
                raise ValueError(f"{path}: point {name!r} has other parameters than in {joined['from']} "
                                 f"({', '.join(diff)})")
            for run in point["runs"]:
                if run["params"] != point["params"] or run["preset_settings"] != settings:
                    raise ValueError(f"{path}: the run of seed {run['seed']} is not of its budget's parameters "
                                     f"and preset")
                if any(r["seed"] == run["seed"] for r in joined["runs"]):
                    raise ValueError(f"{path}: seed {run['seed']} at point {name!r} is already in another budget")
                joined["runs"].append(run)
    for point in points.values():
        point["runs"].sort(key=lambda r: r["seed"])
        point["summary"] = summarize([r["angle"] for r in point["runs"]],
                                     [r["sector_angles"] for r in point["runs"]]).to_dict()
        del point["from"]
    worlds = sum(len(p["runs"]) for p in points.values())
    wall = sum(rec["wall_time"] for _, rec in records)
    seeds = sorted({r["seed"] for p in points.values() for r in p["runs"]})
    record = {"preset": first["preset"], "preset_settings": settings, "seeds": seeds,
              "device": ", ".join(dict.fromkeys(rec["device"] for _, rec in records)),
              "wall_time": wall, "wall_time_per_world": wall / worlds,
              "date": ", ".join(dict.fromkeys(rec["date"] for _, rec in records)),
              "warp": ", ".join(dict.fromkeys(rec["warp"] for _, rec in records)),
              "warpdem": ", ".join(dict.fromkeys(rec["warpdem"] for _, rec in records)),
              "merged_from": [{"file": Path(path).name, "seeds": rec["seeds"], "device": rec["device"],
                               "date": rec["date"], "wall_time": rec["wall_time"]} for path, rec in records]}
    if len(points) == 1:
        record.update(next(iter(points.values())))
    else:
        record["points"] = points
        names = list(points)
        first_name, last_name = names[0], names[-1]
        a = {r["seed"]: r["angle"] for r in points[last_name]["runs"]}
        b = {r["seed"]: r["angle"] for r in points[first_name]["runs"]}
        common = sorted(set(a) & set(b))
        if common:
            record["difference"] = {"of": f"{last_name} - {first_name}",
                                    **paired_difference([a[k] for k in common], [b[k] for k in common])}
    return record


def _single_point(path: str) -> tuple[dict, dict]:
    with open(path) as fh:
        rec = json.load(fh)
    points = _points_of(rec)
    if len(points) != 1:
        raise ValueError(f"{path}: a budget of {len(points)} points; compare single-point budgets (or merge them first)")
    return rec, next(iter(points.values()))


def welch_difference(a, b) -> dict:
    """Mean of a minus mean of b (deg) with its Welch 95 % t-interval (None with fewer than 2 values a side)."""
    from scipy import stats

    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    mean = float(a.mean() - b.mean())
    if len(a) < 2 or len(b) < 2:
        return {"mean": mean, "se": None, "ci95": [None, None], "df": None}
    va, vb = a.var(ddof=1) / len(a), b.var(ddof=1) / len(b)
    se = float(np.sqrt(va + vb))
    df = float((va + vb) ** 2 / (va ** 2 / (len(a) - 1) + vb ** 2 / (len(b) - 1))) if se > 0 else float("inf")
    h = float(stats.t.ppf(0.975, df)) * se
    return {"mean": mean, "se": se, "ci95": [mean - h, mean + h], "df": df}


def compare_budgets(path_a: str, path_b: str) -> dict:
    """A - B of two single-point budgets (JSON files this script wrote), for every method both record:
    unpaired (Welch) and over the seeds both ran (paired), with what differs between them."""
    rec_a, a = _single_point(path_a)
    rec_b, b = _single_point(path_b)
    sa, sb = rec_a["preset_settings"], rec_b["preset_settings"]
    differs = [f"{k} ({sa.get(k)!r} / {sb.get(k)!r})" for k in sorted(set(sa) | set(sb))
               if k != "name" and sa.get(k) != sb.get(k)]
    differs += [f"{k} ({a['params'].get(k)!r} / {b['params'].get(k)!r})" for k in sorted(set(a["params"]) | set(b["params"]))
                if a["params"].get(k) != b["params"].get(k)]
    methods = [m for m in a["runs"][0]["methods"] if all(m in r["methods"] for r in a["runs"] + b["runs"])]
    out = {}
    for m in methods:
        va = {r["seed"]: r["methods"][m]["angle"] for r in a["runs"]}
        vb = {r["seed"]: r["methods"][m]["angle"] for r in b["runs"]}
        common = sorted(set(va) & set(vb))
        out[m] = {"mean_a": float(np.mean(list(va.values()))), "mean_b": float(np.mean(list(vb.values()))),
                  "n_a": len(va), "n_b": len(vb), "unpaired": welch_difference(list(va.values()), list(vb.values())),
                  "paired": paired_difference([va[k] for k in common], [vb[k] for k in common]) if common else None,
                  "paired_seeds": common}
    return {"a": Path(path_a).name, "b": Path(path_b).name, "preset_a": rec_a["preset"], "preset_b": rec_b["preset"],
            "differs_in": differs, "methods": out}


def report(record: dict) -> None:
    """Print a merged budget: each point's angle line and the paired difference."""
    points = record.get("points") or {"": record}
    for name, p in points.items():
        summary = summarize([r["angle"] for r in p["runs"]])
        print(f"{('point ' + name + ': ') if name else ''}angle {summary.line()}; seeds {[r['seed'] for r in p['runs']]}")
    if "difference" in record:
        print(difference_line(record["difference"]["of"], record["difference"]))
    print(f"from {len(record['merged_from'])} budgets on {record['device']}; wall time {record['wall_time']:.1f} s")


def difference_line(of: str, d: dict) -> str:
    """The printed line of a paired difference ``d`` (:func:`paired_difference`) named ``of``."""
    if d["sd"] is None:
        return f"{of}: {d['mean']:+.2f} deg (one seed: no SD or interval)"
    return (f"{of}: {d['mean']:+.2f} deg, paired 95 % interval {d['ci95'][0]:+.2f} .. {d['ci95'][1]:+.2f} "
            f"(SD of the differences {d['sd']:.2f} deg, {d['n']} seeds)")


def paired_difference(a, b) -> dict:
    """Mean, SD, 95 % t-interval and count of the seed-by-seed differences a - b (deg; the same seeds at
    both points); the SD and the interval are None from one seed."""
    s = summarize(np.asarray(a, dtype=float) - np.asarray(b, dtype=float))
    return json_safe({"mean": s.mean, "sd": s.sd, "ci95": list(s.ci95), "n": s.n})


if __name__ == "__main__":
    sys.exit(main())
