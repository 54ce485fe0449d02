"""Where the wall time of a profiled run goes, from its ``cProfile`` statistics.

    python -m cProfile -o run.pstats scripts/noise_budget.py --preset paper ...
    python scripts/host_profile.py run.pstats [more.pstats ...] [--top 15]

On a GPU the steps are launched asynchronously (CUDA graphs) and the host waits for them where it
first reads the device after a chunk: in ``Simulation._settle`` (the status after every
``check_interval`` steps). So ``_settle`` holds the device's work plus the checks that follow the
read (the energy budget), and everything outside it is host work during which the device idles
once its queue is empty: the launches themselves, the factories' placement rounds, the scenario's
observations between checks (kinetic energy, pile tops, whole states for the drift), the
measurement and the checkpoint saves. Several files (the legs of a resumed run) are added up.
On the CPU every launch runs where it is made, so there the device's work is in ``_run_steps``.

Tiny mode: profile a tiny pile on the CPU and read it back (a few seconds):
``python -m cProfile -o tiny.pstats scripts/noise_budget.py --preset tiny --replicates 1 --device cpu --quiet``,
then ``python scripts/host_profile.py tiny.pstats``.

Times are cumulative seconds of the functions named (a function called inside another is counted
in both: the lines are a breakdown of their parent, indented under it, not a partition of the run).
"""

from __future__ import annotations

import argparse
import pstats
import sys

#: (label, file suffix, function name, depth): the rows of the breakdown, in order
ROWS = [
    ("the run (cylinder_lift_batch)", "scenarios/cylinder_lift.py", "cylinder_lift_batch", 0),
    ("Simulation.step", "warpdem/simulation.py", "step", 1),
    ("launching the steps (_run_steps)", "warpdem/simulation.py", "_run_steps", 2),
    ("graph captures", "warpdem/simulation.py", "_capture", 3),
    ("waiting for a chunk and checking it (_settle)", "warpdem/simulation.py", "_settle", 2),
    ("energy budget checks", "warpdem/energy.py", "check", 3),
    ("factories (_run_factories)", "warpdem/simulation.py", "_run_factories", 2),
    ("kinetic energy per world", "warpdem/simulation.py", "kinetic_energy", 1),
    ("whole states to the host (states)", "warpdem/simulation.py", "states", 1),
    ("pile tops (sphere_tops)", "warpdem/simulation.py", "sphere_tops", 1),
    ("checkpoint saves", "warpdem/checkpoint.py", "save_checkpoint", 1),
    ("measurements (_measure)", "scenarios/cylinder_lift.py", "_measure", 1),
    ("every device read (warp array.numpy)", "warp/_src/types.py", "numpy", 1),
]


def load(paths: list[str]) -> pstats.Stats:
    """The statistics of ``paths`` added up; SystemExit naming a file that is missing or not a profile."""
    stats = None
    for path in paths:
        try:
            if stats is None:
                stats = pstats.Stats(path)
            else:
                stats.add(path)
        except (OSError, TypeError, ValueError, EOFError) as e:
            raise SystemExit(f"host_profile: {path} is not a readable cProfile file ({e})") from None
    return stats


def cumulative(stats: pstats.Stats, suffix: str, name: str) -> tuple[float, int]:
    """Cumulative seconds and calls of every function ``name`` in a file ending with ``suffix``."""
    seconds, calls = 0.0, 0
    for (filename, _, funcname), (_, nc, _, ct, _) in stats.stats.items():
        if funcname == name and filename.replace("\\", "/").endswith(suffix):
            seconds += ct
            calls += nc
    return seconds, calls


def breakdown(stats: pstats.Stats) -> dict[str, tuple[str, int, float, int]]:
    """{function name: (label, depth, seconds, calls)} for each row of :data:`ROWS` that the profile
    holds, in the rows' order (the names in ROWS are distinct)."""
    rows = {}
    for label, suffix, name, depth in ROWS:
        seconds, calls = cumulative(stats, suffix, name)
        if calls:
            rows[name] = (label, depth, seconds, calls)
    return rows


def report(stats: pstats.Stats, top: int) -> str:
    rows = breakdown(stats)
    total = stats.total_tt

    def seconds(name, default=0.0):
        return rows[name][2] if name in rows else default

    run, step, settle = seconds("cylinder_lift_batch", total), seconds("step"), seconds("_settle")
    lines = [f"profiled: {total:.1f} s in all; the run {run:.1f} s", f"{'':52s} {'s':>9s} {'of run':>7s} {'calls':>9s}"]
    for label, depth, secs, calls in rows.values():
        lines.append(f"{'  ' * depth + label:52s} {secs:9.2f} {secs / run:7.1%} {calls:9d}")
    if run > 0:
        lines.append(f"outside Simulation.step: {run - step:.2f} s ({(run - step) / run:.1%} of the run); "
                     f"outside the waits for the chunks (_settle): {run - settle:.2f} s ({(run - settle) / run:.1%})")
    lines.append(f"the {top} functions of most own time:")
    own = sorted(stats.stats.items(), key=lambda kv: kv[1][2], reverse=True)[:top]
    for (filename, lineno, funcname), (_, nc, tt, ct, _) in own:
        short = "/".join(filename.replace("\\", "/").split("/")[-2:])
        lines.append(f"  {tt:9.2f} s own {ct:9.2f} s cumulative {nc:9d} calls  {short}:{lineno}({funcname})")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("profiles", nargs="+", help="cProfile output files (python -m cProfile -o FILE ...)")
    ap.add_argument("--top", type=int, default=15, help="functions of most own time to list")
    args = ap.parse_args(argv)
    if args.top < 0:
        raise SystemExit(f"host_profile: --top must be >= 0, got {args.top}")
    print(report(load(args.profiles), args.top))
    return 0


if __name__ == "__main__":
    sys.exit(main())
