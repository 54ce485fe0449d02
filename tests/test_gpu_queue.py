"""scripts/gpu_queue.sh with a stand-in ``python``: the order of its tasks, what a finished, a
paused and an out-of-budget task leave, and that a second call runs only what is left."""

import os
import stat
import subprocess
import tarfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
QUEUE = ROOT / "scripts" / "gpu_queue.sh"

# records each call; a noise budget writes its --out and --piles unless PAUSE is set (then it pauses)
FAKE_PYTHON = """#!/usr/bin/env bash
args=("$@")
ck=no
if [ "${1:-}" = -c ]; then echo "numpy stand-in"; exit 0; fi  # the queue's note of the host's kernels
if [[ "$*" == *study_path.py* ]]; then  # a study path: its store, and its table unless PAUSE is set (then a cut batch)
  for ((i = 0; i < ${#args[@]}; i++)); do [ "${args[$i]}" = --out ] && o="${args[$((i + 1))]}"; done
  mkdir -p "$o"; echo "store of $$ after $(cat "$o/campaign.sqlite" 2>/dev/null)" > "$o/campaign.sqlite"
  cut="$(cat "$o/checkpoints/batch-1.npz" 2>/dev/null | head -c 40)"
  if [ -z "${PAUSE:-}" ]; then touch "$o/path.json" "$o/path.md"; rm -rf "$o/checkpoints"
  else mkdir -p "$o/checkpoints"; { echo "cut by $$"; [ -n "${BIG:-}" ] && head -c 20000000 /dev/zero; } > "$o/checkpoints/batch-1.npz"; fi
  echo "$* [PYTHONPATH=$PYTHONPATH] [cut batch=$cut]" >> "$CALLS"; exit 0
fi
if [[ "$*" == *reproduce_study.py* || "$*" == *"calibrate bayes"* ]]; then  # a campaign: stores; a report unless PAUSE
  for ((i = 0; i < ${#args[@]}; i++)); do [ "${args[$i]}" = --out ] && o="${args[$((i + 1))]}"; done
  mkdir -p "$o"; for f in campaign.sqlite campaign_verify.sqlite; do echo "store of $$ after $(cat "$o/$f" 2>/dev/null)" > "$o/$f"; done
  [ -z "${PAUSE:-}" ] && touch "$o/summary.json" "$o/report.md" "$o/runs.csv" "$o/pareto.png"
  echo "$* [PYTHONPATH=$PYTHONPATH]" >> "$CALLS"; exit 0
fi
for ((i = 0; i < ${#args[@]}; i++)); do
  case "${args[$i]}" in
    -o) touch "${args[$((i + 1))]}" ;;
    --out|--piles) [ -z "${PAUSE:-}" ] && touch "${args[$((i + 1))]}" ;;
    --checkpoint) c="${args[$((i + 1))]}"; [ -e "$c" ] && ck="$(cat "$c")"
                  [[ "$*" == *bench.py* ]] && echo "bed by $*" > "$c"
                  [ -n "${PAUSE:-}" ] && { [ -n "${BIG:-}" ] && head -c 20000000 /dev/zero > "$c" || echo "saved by $$" > "$c"; } ;;
  esac
done
echo "$* [PYTHONPATH=$PYTHONPATH] [checkpoint=$ck]" >> "$CALLS"
[[ "$*" == *pytest* ]] && [ -n "${FAIL_TESTS:-}" ] && exit 1
[ -n "${PAUSE:-}" ] && echo "paused: stand-in"
exit 0
"""

TASKS = ["gputests", "sanitize", "g1lay", "g1off", "g1prev", "g1r64", "g1cb64", "g1r128", "g1bb256", "g1cb64bb256", "g1r128cb64", "g1bb128",
         "g1cb128", "g16lay", "g16off", "g16prev", "g16cb64", "g16r64", "g16r128", "g16bb256", "g16bb128", "bid_tiny", "bid_quick", "fill4", "fill4one",
         "one_s0prev", "scale", "bid_paper", "path_body", "path_sphere",
         "lev_rings25", "lev_nostagger", "lev_spr16", "lev_thin", "lev_settle6", "lev_floor", "study", "bayes", "g1base",
         "g16base", "chk16", "chk16prev", "ncu16", "ncu16prev", "ncu1", "ncu1prev", "ncu1r128", "ncusrc1", "ncu1bb256", "g1skin50",
         "g16skin50"]  # one_s0 and issue 12's done pieces (CHEAP among them): by name
LEVERS = ["lev_rings25", "lev_nostagger", "lev_spr16", "lev_thin", "lev_settle6", "lev_floor"]
CHEAP = ["cs_coarse", "cs_stems250"]  # issue 12's last levers of a cheap scale (run on an H200; by name for an H100)
PIECES = ["one_s0prev"] + LEVERS


@pytest.fixture
def queue(tmp_path):
    bin_dir, home = tmp_path / "bin", tmp_path / "home"
    bin_dir.mkdir()
    home.mkdir()
    for name, text in (("python", FAKE_PYTHON), ("nvidia-smi", "#!/bin/sh\necho stand-in GPU, 0, 0 MiB\n")):
        (bin_dir / name).write_text(text)
        (bin_dir / name).chmod(stat.S_IRWXU)

    base, prev = tmp_path / "base", tmp_path / "prev"
    (base / "warpdem").mkdir(parents=True)
    (prev / "warpdem").mkdir(parents=True)

    def run(budget, *tasks, pause=False, with_base=True, home_dir=None, resume=None, big=False, fail_tests=False):
        out = tmp_path / f"out{len(list(tmp_path.glob('out*')))}"
        out.mkdir()
        calls = tmp_path / f"{out.name}_calls.txt"  # beside $OUT: the queue bundles what is in it
        h = home if home_dir is None else home_dir
        h.mkdir(exist_ok=True)
        env = dict(os.environ, HOME=str(h), OUT=str(out), CALLS=str(calls), PATH=f"{bin_dir}:{os.environ['PATH']}",
                   BASE=str(base if with_base else tmp_path / "none"), PREV=str(prev if with_base else tmp_path / "none"),
                   RESUME=str(resume or tmp_path / "no_resume"))
        if big:
            env["BIG"] = "1"
        if pause:
            env["PAUSE"] = "1"
        if fail_tests:
            env["FAIL_TESTS"] = "1"
        subprocess.run(["bash", str(QUEUE), str(budget), *tasks], cwd=ROOT, env=env, check=True, capture_output=True, timeout=60)
        lines = calls.read_text().splitlines() if calls.exists() else []
        return out, lines, sorted(p.name for p in (h / "done").iterdir())

    return run


def _task(line):
    """The queue's task of a recorded call."""
    if line.startswith("-m pytest"):
        return "gputests"
    if "noise_budget.py" in line:
        return line.split("--checkpoint ")[1].split()[0].rsplit("/", 1)[1][:-4]
    return None


def test_the_queue_runs_every_task_once_in_order(queue):
    out, calls, done = queue(600)
    assert done == sorted(TASKS)
    assert "host " in (out / "times.txt").read_text() and "numpy stand-in" in (out / "times.txt").read_text()
    benches = [c for c in calls if "bench.py" in c]
    assert len(benches) == 23 and all("--device cuda" in c for c in benches)
    scaling = [c for c in calls if "scaling.py" in c]  # issue 13's 1-64 worlds at the default block (256: by name)
    assert len(scaling) == 1 and all("--worlds 1,2,4,8,16,32,64" in c and "--json" in c for c in scaling)
    assert "--body-block" not in scaling[0]

    def tree(c):  # which tree's bench.py ran, and which package was first on its path
        script, path = c.split()[0], c.split("PYTHONPATH=")[1].split("]")[0]
        for name in ("base", "prev"):
            if script.endswith(f"/{name}/scripts/bench.py"):
                assert path.endswith(f"/{name}"), c  # the script's own package
                return name
        return "this"

    (lay1, off1, r64_1, prev1, cb64_1, r128_1, bb1, cb64bb1, r128cb64_1, bb128_1, cb128_1, lay16, off16, r64_16, prev16,
     cb64_16, r128_16, bb16, bb128_16, base1, base16, skin1, skin16) = benches
    # each bed is laid once, by the baseline tree (whose checkpoint format every tree reads) ...
    assert [tree(c) for c in (lay1, lay16)] == ["base", "base"] and "--steps 10 " in lay1
    assert "/home/bed1.npz " in lay1 and "--worlds 16" in lay16 and "/home/bed16.npz " in lay16
    # ... and every line times a fresh copy of it: the same bed for this tree, the previous one and the baseline
    ones = (off1, prev1, base1, bb128_1, bb1, skin1, cb64_1, cb64bb1, cb128_1, r128_1, r128cb64_1, r64_1)
    sixteens = (off16, prev16, base16, bb128_16, bb16, skin16, cb64_16, r128_16, r64_16)
    assert [tree(c) for c in ones] == ["this", "prev", "base"] + ["this"] * 9
    assert [tree(c) for c in sixteens] == ["this", "prev", "base"] + ["this"] * 6
    for c in ones:
        assert "/home/run_bed1.npz " in c and "--steps 4000 --warmup 1000" in c and "[checkpoint=bed by " in c
        assert c.split("[checkpoint=")[1].startswith("bed by " + lay1.split(" [")[0])  # the laid bed, not an earlier line's
    for c in sixteens:
        assert "--worlds 16" in c and "/home/run_bed16.npz " in c
        assert c.split("[checkpoint=")[1].startswith("bed by " + lay16.split(" [")[0])
    assert all("--grid-on-demand off" in c for c in ones + sixteens)
    assert "--body-block 256" in bb1 and "--body-block 256" in bb16 and "--body-block" not in off1 + off16
    assert "--body-block 128" in bb128_1 and "--body-block 128" in bb128_16
    assert "--contact-block 64" in cb64_1 and "--contact-block 64" in cb64_16 and "--contact-block 128" in cb128_1
    assert "--contact-block 64" in cb64bb1 and "--body-block 256" in cb64bb1 and "--contact-block" not in off1 + off16
    assert "--skin 0.5" in skin1 and "--skin 0.5" in skin16 and "--skin" not in off1 + off16
    assert all("--kernel-registers 128" in c for c in (r128_1, r128cb64_1, r128_16)) and "--contact-block 64" in r128cb64_1
    assert "--kernel-registers 64" in r64_1 and "--kernel-registers 64" in r64_16 and "--kernel-registers" not in off1 + off16 + cb64_1 + prev1 + prev16
    order = [t for t in (_task(c) for c in calls) if t]
    assert order == ["gputests", "one_s0prev", *LEVERS]  # one_s0, the cheap scales and the other done pieces: by name only
    levers = {_task(c): c for c in calls if _task(c) in LEVERS}
    assert all("--replicates 4 --seed 0 --point optimum" in c for c in levers.values())
    assert "--override stem_rings=25" in levers["lev_rings25"] and "--override settle_until=6" in levers["lev_settle6"]
    assert "--override floor_radius=0.1" in levers["lev_floor"] and "--override stem_stagger=false" in levers["lev_nostagger"]
    bids = [c for c in calls if "batch_identity.py" in c]
    assert [c.split("--preset ")[1].split()[0] for c in bids] == ["tiny", "quick", "paper"]
    assert all("--seed 0 --device cuda --out " in c and "--batch 4 --segment-steps 17 --skin 0.5 --body-block 256" in c
               and " --again" in c for c in bids[:2])
    assert "--batch 2 --segment-steps 0 --body-block 256" in bids[2] and "--skin" not in bids[2]
    # the measured benches come after the pieces not yet run (identity, paths, levers, campaigns)
    assert calls.index(bids[2]) < calls.index(off1) and calls.index(lay1) < calls.index(bids[0])
    assert calls.index(bids[1]) < calls.index(next(c for c in calls if _task(c) == "one_s0prev"))
    fills = [c for c in calls if "--fill 0.12" in c]
    assert len(fills) == 2 and all(c.split()[0].startswith(str(ROOT)) and "--worlds 4" in c for c in fills)
    assert ["--max-lookahead 1" in c for c in fills] == [False, True]
    prev_piece = next(c for c in calls if _task(c) == "one_s0prev")
    assert prev_piece.split()[4].endswith("/prev/scripts/noise_budget.py"), prev_piece  # the previous tree's script
    assert prev_piece.split("PYTHONPATH=")[1].split("]")[0].endswith("/prev")  # and its package
    names = sorted(p.name for p in out.iterdir())
    # at most 8 files come back from a call: the pieces', paths' and campaigns' tars went into one bundle
    assert names == ["bundle.tar", "log.txt", "times.txt"] and "in bundle.tar" in (out / "times.txt").read_text()
    with tarfile.open(out / "bundle.tar") as bundle:
        assert sorted(bundle.getnames()) == sorted([f"{t}.tar" for t in PIECES + ["path_body", "path_sphere", "study", "bayes"]]
                                                   + ["bid_tiny.json", "bid_quick.json", "bid_paper.json"])
        bundle.extractall(out, filter="data")
    with tarfile.open(out / "lev_thin.tar") as tar:
        members = sorted(tar.getnames())
    assert members[:2] == ["lev_thin.json", "lev_thin_piles.npz"] and members[2].startswith("prof_lev_thin.")
    _, again, _ = queue(600)
    assert again == []  # nothing is left to run
    _, calls, done = queue(600, "mid_s4", "g01_s4", "one_s0")  # done pieces run by name
    assert "--replicates 4 --seed 4 --point middle" in calls[0] and "--override" not in calls[0]
    assert "--seed 4 --point optimum" in calls[1] and "--override stiffness_scale=0.1" in calls[1]
    assert "--replicates 1 --seed 0 --point optimum" in calls[2] and calls[2].split()[4].startswith(str(ROOT))
    _, calls, done = queue(600, *CHEAP, "cs_coarse2")  # issue 12's cheap scales, by name (an H100's wall times)
    cheap = {_task(c): c for c in calls if _task(c) in CHEAP + ["cs_coarse2"]}
    assert set(CHEAP) <= set(done) and sorted(cheap) == sorted(CHEAP + ["cs_coarse2"])
    def run_of(c):  # what a noise budget runs (its outputs and its time limit, which the clock sets, left out)
        return c.split("noise_budget.py")[1].split("--checkpoint")[0] + c.split("--piles")[1].split(" ", 2)[2]
    assert run_of(cheap["cs_coarse2"]) == run_of(cheap["cs_coarse"])
    assert all("--replicates 8 --seed 0 --point optimum" in c for c in cheap.values())
    assert "--override stem_wall_thickness=2e-3" in cheap["cs_coarse"] and "--override stems=250" in cheap["cs_stems250"]


def test_a_paused_piece_stops_the_queue_and_runs_again_next_call(queue):
    out, calls, done = queue(600, pause=True)
    assert "one_s0prev" not in done and _task(calls[-1]) == "one_s0prev"
    assert [p.name for p in out.glob("*.tar")] == ["one_s0prev.paused.tar"]  # its checkpoint, not a result
    assert "paused: stand-in" in (out / "log.txt").read_text()
    out, calls, done = queue(600)
    assert [_task(c) for c in calls][0] == "one_s0prev" and "one_s0prev" in done
    with tarfile.open(out / "bundle.tar") as bundle:  # (the rest of the queue ran too: its files are bundled)
        bundle.extract("one_s0prev.tar", out, filter="data")
    with tarfile.open(out / "one_s0prev.tar") as tar:  # the profiles of both legs
        assert sum(n.startswith("prof_one_s0prev.") for n in tar.getnames()) == 2


def test_the_profiles_wait_for_ncu_and_name_their_tree(queue, tmp_path):
    _, calls, done = queue(600, "g16lay", "ncu16", "ncu16prev")  # no ncu here: marked done, nothing run
    assert done == ["g16lay", "ncu16", "ncu16prev"] and len(calls) == 1
    _, calls, done = queue(600, "g1lay", "ncu1")
    assert "ncu1" in done and len(calls) == 1
    ncu = tmp_path / "bin" / "ncu"
    ncu.write_text('#!/usr/bin/env bash\nwhile [ "$1" != python ]; do shift; done; shift; exec python "$@"\n')
    ncu.chmod(0o700)
    for mark in ("ncu16", "ncu16prev"):
        (tmp_path / "home" / "done" / mark).unlink()
    out, calls, done = queue(600, "ncu16", "ncu16prev")
    assert len(calls) == 2 and calls[0].split()[0].endswith("/scripts/bench.py")
    assert "/prev/scripts/bench.py" not in calls[0] and calls[1].split()[0].endswith("/prev/scripts/bench.py")
    assert all("--worlds 16" in c and "/home/run_bed16.npz" in c for c in calls)
    log = (out / "times.txt").read_text()
    assert "ncu16 rc=0" in log and "ncu16prev rc=0" in log
    (tmp_path / "home" / "done" / "ncu1").unlink()
    _, calls, done = queue(600, "ncu1", "ncu1bb256")  # the wider block's profile passes its block to the bench
    assert len(calls) == 2 and "--body-block" not in calls[0] and "--grid-on-demand off --body-block 256" in calls[1]


def test_the_sanitizer_checks_run_each_tool_over_a_tiny_batch(queue, tmp_path):
    _, calls, done = queue(600, "sanitize")  # no compute-sanitizer here: marked done, nothing run
    assert done == ["sanitize"] and calls == []
    tool = tmp_path / "bin" / "compute-sanitizer"  # a stand-in: records its tool, runs the program
    tool.write_text('#!/usr/bin/env bash\necho "$2" >> "$CALLS.tools"\nwhile [ "$1" != python ]; do shift; done; shift\n'
                    'exec python "$@"\n')
    tool.chmod(0o700)
    (tmp_path / "home" / "done" / "sanitize").unlink()
    out, calls, done = queue(600, "sanitize")
    assert done == ["sanitize"] and len(calls) == 3
    assert all("batch_identity.py --preset tiny --seed 0 --batch 2 --segment-steps 0 --override stems=12" in c
               for c in calls)
    assert [c.split("--out ")[1].split()[0].rsplit("/", 1)[1] for c in calls] == [
        "sanitize_initcheck.json", "sanitize_racecheck.json", "sanitize_synccheck.json"]
    assert (tmp_path / f"{out.name}_calls.txt.tools").read_text().split() == ["initcheck", "racecheck", "synccheck"]
    log = (out / "times.txt").read_text()
    assert all(f"sanitize_{t} rc=0" in log for t in ("initcheck", "racecheck", "synccheck"))


def test_the_source_profile_samples_both_kernels_and_brings_back_its_pages(queue, tmp_path):
    _, calls, done = queue(600, "g1lay", "ncusrc1")  # no ncu here: marked done, nothing run
    assert done == ["g1lay", "ncusrc1"] and len(calls) == 1
    ncu = tmp_path / "bin" / "ncu"  # a stand-in: writes the report named by -o, prints a page for -i
    ncu.write_text('#!/usr/bin/env bash\nif [ "$1" = -i ]; then echo "page of $2: $*"; exit 0; fi\nout=\n'
                   'while [ "$1" != python ]; do [ "$1" = -o ] && out=$2; shift; done; shift\n'
                   '[ -n "$out" ] && touch "$out.ncu-rep"\nexec python "$@"\n')
    ncu.chmod(0o700)
    (tmp_path / "home" / "done" / "ncusrc1").unlink()
    out, calls, done = queue(600, "ncusrc1")
    assert len(calls) == 1 and "--worlds 1 " in calls[0] and "/home/run_bed1.npz" in calls[0]
    assert "--grid-on-demand off" in calls[0] and "--kernel-registers" not in calls[0]  # the default: the wide kernels
    sass, details = (out / "ncusrc1_sass.csv").read_text(), (out / "ncusrc1.csv").read_text()
    assert "--page source --csv --print-source sass" in sass and "ncusrc1.ncu-rep" in sass
    assert "--page details --csv" in details
    log = (out / "times.txt").read_text()
    assert "ncusrc1 rc=0" in log and "ncusrc1_page rc=0" in log and "ncusrc1_details rc=0" in log


def test_the_checks_run_this_tree_s_script_on_each_package(queue):
    _, calls, done = queue(600, "chk16", "chk16prev")
    assert done == ["chk16", "chk16prev"] and len(calls) == 2
    assert all(c.split()[0] == str(ROOT / "scripts" / "bench_checks.py") and "--worlds 16" in c for c in calls)
    paths = [c.split("PYTHONPATH=")[1].split("]")[0] for c in calls]
    assert paths[0].endswith(str(ROOT)) and paths[1].endswith("/prev")


def _on_a_new_machine(queue, tmp_path, task, out, names):
    """Carry the files ``names`` that call ``out`` brought back (as .resume) to a fresh machine and run ``task``."""
    resume = tmp_path / f"resume_{len(list(tmp_path.glob('resume_*')))}"
    resume.mkdir()
    for name in names:
        (resume / name).write_bytes((out / name).read_bytes())
    return queue(600, task, home_dir=tmp_path / f"fresh_{resume.name}", resume=resume)


def test_a_study_path_brings_its_store_back_every_call_and_continues_from_it(queue, tmp_path):
    out, calls, done = queue(600, "path_sphere", pause=True)
    assert done == [] and len(calls) == 1
    assert "--override rolling_arm=sphere" in calls[0] and "--batch-size 7" in calls[0] and "--wall-limit" in calls[0]
    assert sorted(p.name for p in out.iterdir() if p.suffix == ".tar") == ["path_sphere.ckpt.tar", "path_sphere.store.tar"]
    out, calls, done = _on_a_new_machine(queue, tmp_path, "path_sphere", out, ["path_sphere.store.tar"])
    assert done == ["path_sphere"] and "continues the carried path_sphere.store.tar" in (out / "times.txt").read_text()
    with tarfile.open(out / "path_sphere.tar") as tar:
        assert sorted(tar.getnames()) == ["campaign.sqlite", "path.json", "path.md"]
        assert b"after store of" in tar.extractfile("campaign.sqlite").read()  # the carried store, continued
    _, calls, done = queue(600, "path_body")
    assert "--override" not in calls[0] and "path_body" in done


def test_the_campaign_brings_its_stores_back_every_call_and_continues_from_them(queue, tmp_path):
    out, calls, done = queue(600, "study", pause=True)
    assert done == [] and len(calls) == 1
    for part in ("--preset paper --transfer 3", "--batch-size 8", "--device cuda", "--wall-limit"):
        assert part in calls[0]
    assert [p.name for p in out.iterdir() if p.suffix == ".tar"] == ["study.store.tar"]
    with tarfile.open(out / "study.store.tar") as tar:
        assert sorted(tar.getnames()) == ["campaign.sqlite", "campaign_verify.sqlite"]
    out, calls, done = _on_a_new_machine(queue, tmp_path, "study", out, ["study.store.tar"])
    assert done == ["study"] and "continues the carried study.store.tar" in (out / "times.txt").read_text()
    with tarfile.open(out / "study.tar") as tar:
        names = sorted(tar.getnames())
        assert names == ["campaign.sqlite", "campaign_verify.sqlite", "pareto.png", "report.md", "runs.csv", "summary.json"]
        assert b"after store of" in tar.extractfile("campaign_verify.sqlite").read()  # the carried store, continued


def test_the_bayesian_calibration_runs_after_the_campaign_and_resumes_the_same_way(queue, tmp_path):
    out, calls, done = queue(600, "bayes", pause=True)
    assert done == [] and len(calls) == 1
    c = calls[0]
    assert c.startswith("-m warpdem.cli calibrate bayes --target 30.82 --preset paper --replicates 2 --batch 4")
    assert "--max-runs 32 --device cuda --out " in c and "/home/bayes --wall-limit " in c
    assert [p.name for p in out.iterdir() if p.suffix == ".tar"] == ["bayes.store.tar"]
    out, calls, done = queue(600, "bayes")  # the same machine: its folder is still there
    assert done == ["bayes"]
    with tarfile.open(out / "bayes.tar") as tar:
        assert "summary.json" in tar.getnames() and "campaign.sqlite" in tar.getnames()


@pytest.mark.parametrize("big", [False, True])
def test_a_cut_batch_comes_back_and_a_new_machine_resumes_it(queue, tmp_path, big):
    out, calls, _ = queue(600, "path_body", pause=True, big=big)
    back = sorted(p.name for p in out.iterdir() if ".ckpt.tar" in p.name)
    assert back == (["path_body.ckpt.tar.part-00", "path_body.ckpt.tar.part-01"] if big else ["path_body.ckpt.tar"])
    assert all((out / name).stat().st_size <= 15 * 2**20 for name in back)
    assert "its cut batch's checkpoint is back" in (out / "times.txt").read_text()
    out, calls, done = _on_a_new_machine(queue, tmp_path, "path_body", out, back + ["path_body.store.tar"])
    assert done == ["path_body"] and "resumes its cut batch from the carried" in (out / "times.txt").read_text()
    assert "[cut batch=cut by " in calls[0]  # the campaign found the cut batch's checkpoint where it looks
    assert not any(".ckpt.tar" in p.name for p in out.iterdir())  # finished: nothing cut to bring back


def test_failing_gpu_tests_stop_the_queue_before_any_run(queue):
    out, calls, done = queue(600, fail_tests=True)
    assert done == [] and len(calls) == 1 and _task(calls[0]) == "gputests"
    assert "gputests failed: the queue stops" in (out / "times.txt").read_text()
    out, calls, done = queue(600, "gpuquick", "g1lay", fail_tests=True)
    assert done == [] and len(calls) == 1
    _, calls, done = queue(600, "gputests", "one_s0")  # passing now, the queue goes on
    assert done == ["gputests", "one_s0"]


def test_a_piece_starts_only_with_time_for_it(queue):
    out, calls, done = queue(200)
    # the tests, the bed, the source profile (no ncu here: marked done) and tiny's identity check fit; quick's does
    # not, and the queue stops there, before the fills, the paper pieces and the benches
    assert {"gputests", "sanitize", "g1lay", "ncusrc1", "bid_tiny"} <= set(done) and "bid_quick" not in done
    assert "sanitize: no compute-sanitizer on this machine" in (out / "times.txt").read_text()
    assert "g1off" not in done and "g16lay" not in done
    assert not any(t.startswith(("fill", "scale", "one_", "path_", "lev_", "cs_")) for t in done)
    assert not any("noise_budget" in c or "--preset quick" in c for c in calls)
    assert "stopped with" in (out / "times.txt").read_text()


def test_named_tasks_run_alone_in_the_order_given(queue):
    out, calls, done = queue(600, "one_s0", "g1lay", "g1bb256")
    assert done == ["g1bb256", "g1lay", "one_s0"]
    assert _task(calls[0]) == "one_s0" and "--replicates 1 --seed 0 --point optimum" in calls[0]
    assert "--steps 10 " in calls[1] and "--body-block 256" in calls[2]
    out, calls, done = queue(600, "nonsense", "g16lay")
    assert calls == [] and "no task nonsense" in (out / "times.txt").read_text()


def test_without_a_baseline_tree_its_benches_are_skipped_and_said_so(queue):
    out, calls, done = queue(600, "g1lay", "g1off", "g1base", "g1skin50", with_base=False)
    assert done == ["g1base", "g1lay", "g1off", "g1skin50"]
    assert len(calls) == 3 and not any("/base/" in c.split(" [")[0] for c in calls)  # this tree lays the bed
    assert "/home/bed1.npz " in calls[0] and "/home/run_bed1.npz " in calls[1]
    assert "g1base: no baseline tree in" in (out / "times.txt").read_text()


def test_a_later_call_without_the_carried_baseline_tree_uses_the_copy_the_first_call_kept(queue):
    out, calls, done = queue(600, "g1lay")
    assert done == ["g1lay"] and calls[0].split()[0].endswith("/home/base/scripts/bench.py")
    out, calls, done = queue(600, "g1base", "g1off", with_base=False)
    assert done == ["g1base", "g1lay", "g1off"] and len(calls) == 2
    assert calls[0].split()[0].endswith("/home/base/scripts/bench.py") and "PYTHONPATH=" in calls[0]
    assert calls[0].split("PYTHONPATH=")[1].split("]")[0].endswith("/home/base")
    assert "no baseline tree" not in (out / "times.txt").read_text()


def test_benches_without_a_laid_bed_time_nothing(queue):
    out, calls, done = queue(600, "g16off", "g16bb256")
    assert calls == [] and done == ["g16bb256", "g16off"]
    assert "g16off: no bed bed16 to time" in (out / "times.txt").read_text()


def test_a_paused_piece_comes_back_and_a_later_machine_resumes_it_from_the_carried_file(queue, tmp_path):
    out, calls, done = queue(600, "opt_s0", pause=True)
    assert "[checkpoint=no]" in calls[0]
    with tarfile.open(out / "opt_s0.paused.tar") as tar:
        names = sorted(tar.getnames())
        saved = tar.extractfile("opt_s0.npz").read()
    assert names[0] == "opt_s0.npz" and names[1].startswith("prof_opt_s0.") and len(names) == 2
    assert "opt_s0: paused; back in" in (out / "times.txt").read_text()
    resume = tmp_path / "carried"
    resume.mkdir()
    (resume / "opt_s0.paused.tar").write_bytes((out / "opt_s0.paused.tar").read_bytes())
    out, calls, done = queue(600, "opt_s0", home_dir=tmp_path / "fresh", resume=resume)  # another machine
    assert done == ["opt_s0"] and f"[checkpoint={saved.decode().strip()}]" in calls[0]
    assert "resumes the carried opt_s0.paused.tar" in (out / "times.txt").read_text()
    with tarfile.open(out / "opt_s0.tar") as tar:  # both legs' profiles
        assert sum(n.startswith("prof_opt_s0.") for n in tar.getnames()) == 2


def test_a_large_paused_checkpoint_comes_back_in_parts_that_a_later_machine_joins(queue, tmp_path):
    out, calls, done = queue(600, "mid_s0", pause=True, big=True)
    parts = sorted(out.glob("mid_s0.paused.tar.part-*"))
    assert len(parts) == 2 and not (out / "mid_s0.paused.tar").exists()
    assert all(p.stat().st_size <= 15 * 2**20 for p in parts)
    resume = tmp_path / "carried"
    resume.mkdir()
    for p in parts:
        (resume / p.name).write_bytes(p.read_bytes())
    out, calls, done = queue(600, "mid_s0", home_dir=tmp_path / "fresh", resume=resume)
    assert done == ["mid_s0"] and "[checkpoint=no]" not in calls[0]
