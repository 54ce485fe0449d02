"""Throw randomized bad (and good) inputs at every public entry point and classify what comes back.

    python scripts/reliability.py [--examples 200] [--seed 0] [--only NAME ...] [--time-limit 20]
                                  [--markdown table.md] [--show 3] [--no-isolate]

Tiny mode: ``python scripts/reliability.py --examples 5`` (a few seconds on two CPU cores; the
tests run it so).

Each entry point (a constructor, a method, a function, the Gymnasium envs' constructors and
``step``, the ``warpdem pile`` command line) is called with one argument varied at a time, the
others at a valid baseline. The varied value is drawn by Hypothesis from the argument's
specification (valid values, edges of its range and just beyond them) and from a pool of wrong
values: None, bools, strings, bytes, lists, dicts, complex numbers, NumPy arrays of the wrong shape
or dtype, NaN, +-inf, 0, negatives, 1e-200, 1e200, 10**400, 2.5 where an integer is needed,
vectors of shape (2, 3). An independent *specification* (in the harness, tests/fuzz/, not the code
under test) says whether the input is valid, and the outcome is classified as accepted-valid,
refused-clearly (an invalid input refused by a ValueError, a warpdem error or a command-line exit
that names the argument), silent, wrong-type, unnamed, refused-valid, hang (past ``--time-limit``),
crash (each entry point runs in a forked child unless ``--no-isolate``) or oracle-error; the
classes are defined in ``tests/fuzz/__init__.py``.

Calls that would simulate are cut short where they would start: ``scenarios.cylinder_lift``'s
``Simulation``, the envs' ``_run`` and the command line's ``scenarios.cylinder_lift`` are replaced
by stubs, so only the checks made before a run starts are exercised (fast on the CPU). The table
(one row per entry point) goes to stdout and, with ``--markdown``, to a file; the exit code is 1 if
a class other than accepted-valid and refused-clearly is non-empty. The catalogue, the specification
and the classification live in the package ``tests/fuzz`` (this script runs it and prints the
table); ``tests/test_properties.py`` runs the same catalogue as Hypothesis property tests.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
# tests/ holds the harness (the package fuzz): it needs Hypothesis, a test extra, and covers warpdem, envs and the CLI
for _path in (ROOT, ROOT / "tests"):
    if str(_path) not in sys.path:
        sys.path.insert(0, str(_path))

import warp as wp  # noqa: E402

wp.config.quiet = True

import fuzz  # noqa: E402
import warpdem as wd  # noqa: E402
from fuzz import BAD  # noqa: E402


@dataclass
class Row:
    """One entry point's line of the table: the count of each class and a few bad examples."""

    name: str
    counts: Counter = field(default_factory=Counter)
    examples: dict = field(default_factory=dict)


def run_all(entries, examples, seed, seconds, isolate, show=3) -> list[Row]:
    """``examples`` cases of each entry point (each in a forked child if ``isolate``), counted by class."""
    rows = []
    for entry in entries:
        row = Row(entry.name)
        if isolate:
            records = fuzz.explore_isolated(entry, examples, seed, seconds)
        else:
            records = [(o.cls, repr(o.case), o.detail) for o in fuzz.explore(entry, examples, seed, seconds)]
        for cls, case, detail in records:
            row.counts[cls] += 1
            if cls in BAD:
                row.examples.setdefault(cls, [])
                if len(row.examples[cls]) < show:
                    row.examples[cls].append(f"{case} -> {detail}")
        rows.append(row)
    return rows


def table(rows: list[Row]) -> str:
    """The markdown table: one row per entry point, then the totals."""
    head = ["entry point", "tried", "accepted-valid", "refused-clearly", "silent", "wrong-type", "unnamed",
            "refused-valid", "hangs", "crashes", "oracle errors"]
    keys = ["accepted-valid", "refused-clearly", "silent", "wrong-type", "unnamed", "refused-valid", "hang", "crash",
            "oracle-error"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    total = Counter()
    for r in rows:
        total.update(r.counts)
        lines.append(f"| {r.name} | {sum(r.counts.values())} | " + " | ".join(str(r.counts[k]) for k in keys) + " |")
    lines.append(f"| **all** | **{sum(total.values())}** | " + " | ".join(f"**{total[k]}**" for k in keys) + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--examples", type=int, default=200, help="cases per entry point (tiny mode: 5)")
    ap.add_argument("--seed", type=int, default=0, help="Hypothesis seed (the same seed draws the same cases)")
    ap.add_argument("--only", nargs="*", default=None, help="entry points whose name contains one of these")
    ap.add_argument("--time-limit", type=float, default=20.0, help="seconds one call may take before it is a hang")
    ap.add_argument("--markdown", default=None, help="also write the table to this file")
    ap.add_argument("--show", type=int, default=3, help="examples of each bad class to print per entry point")
    ap.add_argument("--no-isolate", action="store_true", help="run in this process (a crash then ends the run)")
    args = ap.parse_args(argv)
    entries = fuzz.catalogue()
    if args.only:
        entries = [e for e in entries if any(o in e.name for o in args.only)]
    isolate = not args.no_isolate and hasattr(os, "fork")
    wp.init()  # once, before any child is forked
    fuzz.fixtures()
    t0 = time.perf_counter()
    rows = run_all(entries, args.examples, args.seed, args.time_limit, isolate, args.show)
    wall = time.perf_counter() - t0
    text = table(rows)
    print(text)
    total = Counter()
    for r in rows:
        total.update(r.counts)
    print(f"\n{sum(total.values())} calls at {len(rows)} entry points in {wall:.1f} s "
          f"(--examples {args.examples} --seed {args.seed}; warpdem {wd.__version__}, warp {wp.config.version}, "
          f"{'isolated' if isolate else 'in process'})")
    bad = {k: total[k] for k in BAD if total[k]}
    for r in rows:
        for cls, ex in r.examples.items():
            for line in ex:
                print(f"  {cls}: {line}")
    if args.markdown:
        Path(args.markdown).write_text(text + "\n")
    print("every class closed" if not bad else f"open: {bad}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
