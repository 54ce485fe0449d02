"""Every script's tiny mode, run on the CPU."""

import csv
import runpy
import sys
from pathlib import Path

import pytest

from helpers import DEVICE

SCRIPTS = Path(__file__).resolve().parent.parent / "scripts"


def _run(script, *args):
    argv = sys.argv
    sys.argv = [str(SCRIPTS / script), *args]
    try:
        with pytest.raises(SystemExit) as done:
            runpy.run_path(str(SCRIPTS / script), run_name="__main__")
        return done.value.code
    finally:
        sys.argv = argv


def test_optimize_angle_tiny(tmp_path, capsys):
    pytest.importorskip("scipy")
    out = tmp_path / "ev.csv"
    code = _run("optimize_angle.py", "--preset", "tiny", "--params", "stem_stem_static_friction", "--popsize", "1",
                "--generations", "0", "--device", DEVICE, "--out", str(out))
    assert code == 0
    text = capsys.readouterr().out
    assert "best evaluations:" in text and "simulated tests" in text
    rows = list(csv.DictReader(out.open()))
    assert len(rows) == 5  # scipy's smallest population: one vector-env step of 5 worlds
    assert all(0.2 <= float(r["stem_stem_static_friction"]) <= 0.6 and 0 < float(r["angle"]) < 90 for r in rows)


def test_bench_tiny(capsys):
    sys_argv = ["--device", DEVICE, "--stems", "3", "--steps", "3", "--warmup", "1", "--baseline-frames", "1"]
    argv = sys.argv
    sys.argv = [str(SCRIPTS / "bench.py"), *sys_argv]
    try:
        runpy.run_path(str(SCRIPTS / "bench.py"), run_name="__main__")
    finally:
        sys.argv = argv
    last = capsys.readouterr().out.strip().splitlines()[-1]
    assert last.startswith("sphere-steps/s: ") and "  baseline: " in last and "  ratio: " in last
