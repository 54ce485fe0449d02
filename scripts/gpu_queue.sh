#!/usr/bin/env bash
# The GPU runs still to make (docs/gpu_plan.md), as a queue of resumable tasks for the lent device:
# each call runs, in order, what is not done yet on this machine, within BUDGET seconds.
#
#   source .gpu2/activate && bash scripts/gpu_queue.sh BUDGET   # the first call after the stage
#   bash scripts/gpu_queue.sh BUDGET                              # the next calls on the same warm machine
#   bash scripts/gpu_queue.sh BUDGET TASK...                      # only these tasks, in this order
#
# The default order (rewritten 2026-12-22, thirteenth session, after the levers' lines ran), ORDER below:
#  1. the GPU tests (gputests) and compute-sanitizer's checks over a tiny batch (sanitize);
#  2. where one world's two heavy kernels wait, by SASS line (g1lay, ncusrc1);
#  (issue 12's last cheap-scale levers at the optimum, cs_coarse: the quick preset's coarse stem, and cs_stems250: half
#  the stems, 8 seeds each, ran on an H200 on 2026-12-22 and now run by name only: on an H100, for its wall times;
#  cs_coarse2, by name after cs_coarse on the same machine, is the same batch again: whether a GPU batch repeats itself)
#  3. the batch-identity checks (bid_tiny, bid_quick: seed 0 alone, in a batch of 4, with other segments, skin and
#     blocks of 256 threads a body, and the batch of 4 once more: does a batch repeat itself?);
#  4. the factories of a fill drawing poses ahead and one batch at a time (fill4, fill4one), and one paper world on
#     the previous tree (one_s0prev: the same pile to the bit, if the read-ahead keeps the GPU's arithmetic; since
#     warpdem._exact a .prev from before it has other body frames, so other bits: `touch $HOME/done/one_s0prev`
#     skips it until .prev is a tree with the exact host arithmetic);
#  5. the paper world alone, in a batch of 2 and with blocks of 256 (bid_paper: the identity where it failed);
#  6. issue 14's study path for both rolling arms (path_body, path_sphere: several calls each) and its levers at the
#     optimum (lev_*: 4 seeds each);
#  7. issue 15's campaign (study: several sessions) and issue 16's Bayesian calibration (bayes);
#  8. the bench lines again (measured on an H200 and an H100 on 2026-12-22: docs/performance.md): this tree at both
#     register caps, the previous tree (.prev: the contact kernel before its row read ahead), the contact blocks of
#     64 and 128 and the body blocks of 128 and 256, one world and sixteen; the scaling over 1-64 worlds (scale;
#     scale256 at body blocks of 256 by name only: that block is slower);
#  9. the baseline lines (g1base, g16base), the host's checks (chk16, chk16prev), the other profiles (ncu16, ncu1,
#     ncu1prev, ncu1r128, ncu1bb256) and the skin50 lines (this tree at the skin of 0.5 smallest radii it had before
#     0.25 became the default, as the baseline tree runs).
# The benches lay their bed once (g1lay, g16lay) and time a fresh copy of it for each line: this tree (g1off,
# g16off), the tree before the latest kernel change (g1prev, g16prev, where one came in .prev) and the baseline
# tree (g1base, g16base, where one came in .base), with the grid every segment (on demand it fails on CUDA).
# ncu16 and ncu16prev (ncu1, ncu1prev) profile the 16-world (1-world) bed's kernels with Nsight Compute for this
# tree and the previous one. Each of .base and .prev is `git archive COMMIT warpdem scripts | tar -x -C DIR`,
# carried; docs/gpu_plan.md names the commits. Name tasks after BUDGET to run only those, in that order: the
# pieces that are done (opt_s0, opt_s4, mid_s0, mid_s4, g01_s0, g01_s4) and one_s0 run only by name.
#
# A task that is done leaves a mark in $HOME/done; a noise budget that pauses at its wall-time limit
# continues from its checkpoint in $HOME at the next call on the same machine, and its checkpoint and
# profiles come back as NAME.paused.tar (in parts of 15 MiB, NAME.paused.tar.part-NN, if larger): put
# them in .resume (ignored) and carry it, and a later machine resumes the piece from there (with the same
# commit: a checkpoint records the run, not the code). $OUT gets times.txt (one line a task), log.txt
# (every task's output) and a tar of each finished piece's budget, piles and profiles (at most 8 files
# come back a call).
set -u
# THIS: the tree the tests, pieces and "this" lines run (default this one; THIS=$HOME/prev runs the pieces
# and lines on the tree before the latest kernel change, should its GPU tests fail)
THIS=${THIS:-$PWD}; export PYTHONUNBUFFERED=1 PYTHONPATH=$HOME/.warp-site:$THIS
T0=$(date +%s); BUDGET=${1:-540}; D=$HOME/done; RES=$HOME/res; BASE=${BASE:-$PWD/.base}; PREV=${PREV:-$PWD/.prev}
RESUME=${RESUME:-$PWD/.resume}; mkdir -p $D $RES
# the baseline tree is carried in the first call only: keep a copy in $HOME for the later calls
if [ -d $BASE/warpdem ]; then rm -rf $HOME/base && cp -r $BASE $HOME/base; fi; BASE=$HOME/base
# the tree before the latest kernel change (.prev, carried like .base) for the g1prev and g16prev lines
if [ -d $PREV/warpdem ]; then rm -rf $HOME/prev && cp -r $PREV $HOME/prev; fi; PREV=$HOME/prev
# the tree's sources by content (the device's copy of .git may be older than its files: 838152b was shown
# for 4cc8d68 on 2026-12-19); here `LC_ALL=C bash -c 'cat warpdem/*.py warpdem/scenarios/*.py' | sha256sum` at a
# commit matches it (in the C locale's file order: the device's own collation sorted them otherwise on 2026-12-20)
# the host's CPU and the kernels OpenBLAS and NumPy chose on it: before warpdem._exact a run's inputs followed them
{ nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader; date -u
  echo "host $(lscpu 2> /dev/null | sed -n 's/^Model name: *//p' | head -1); $(python -c 'import numpy
from threadpoolctl import threadpool_info
from numpy._core import _multiarray_umath as m
print("numpy", numpy.__version__, "sin", m.__cpu_targets_info__["sin"]["dd"]["current"], "blas",
      [i.get("architecture") for i in threadpool_info() if i.get("user_api") == "blas"])' 2> /dev/null)"
  echo "warpdem sources sha256 $(cd $THIS && LC_ALL=C bash -c 'cat warpdem/*.py warpdem/scenarios/*.py' | sha256sum | cut -c1-16)"
} >> $OUT/times.txt
left() { echo $(( BUDGET - ($(date +%s) - T0) )); }
log() { echo "$(date -u +%FT%TZ) $*" >> $OUT/times.txt; }
timed() { # timed NAME SECONDS cmd...: the command's output to $OUT/log.txt, its rc and duration to times.txt;
  # returns the command's rc
  local n=$1 s=$2 t=$(date +%s) rc; shift 2; echo "=== $n: $*" >> $OUT/log.txt
  timeout $s "$@" >> $OUT/log.txt 2>&1; rc=$?; log "$n rc=$rc $(( $(date +%s) - t )) s: $*"; return $rc; }
failed() { # failed NAME: a test task failed; the queue stops, since the rest would run code that fails its tests
  log "$1 failed: the queue stops here (the next call runs it again)"; return 1; }
split_big() { # split_big FILE: FILE in parts of 15 MiB (FILE.part-NN) if it is larger (a file comes back up to 16 MiB)
  [ $(stat -c %s $1) -gt 15728640 ] && split -b 15M -d $1 $1.part- && rm $1; true; }
carried() { # carried FILE: .resume's FILE (whole, or joined from its parts) on stdout; 1 if .resume has neither
  if ls $RESUME/$1.part-* > /dev/null 2>&1; then cat $RESUME/$1.part-*
  elif [ -e $RESUME/$1 ]; then cat $RESUME/$1
  else return 1; fi; }
unpack() { # unpack NAME: a paused piece's checkpoint and profiles carried from an earlier machine, if any
  local n=$1; [ -e $HOME/$n.npz ] && return 0
  carried $n.paused.tar > $RES/$n.paused.tar || { rm -f $RES/$n.paused.tar; return 0; }
  tar -C $RES -xf $RES/$n.paused.tar && mv $RES/$n.npz $HOME/$n.npz && log "$n: resumes the carried $n.paused.tar"
  rm -f $RES/$n.paused.tar; }
pack_paused() { # pack_paused NAME: a paused piece's checkpoint and profiles into $OUT (parts of 15 MiB if larger)
  local n=$1; [ -e $HOME/$n.npz ] || return 0
  cp $HOME/$n.npz $RES/$n.npz; tar -C $RES -cf $OUT/$n.paused.tar $(cd $RES && ls $n.npz prof_$n.* 2>/dev/null)
  rm -f $RES/$n.npz; split_big $OUT/$n.paused.tar
  log "$n: paused; back in $OUT: $(cd $OUT && ls $n.paused.tar* | tr '\n' ' ')"; }
nb() { # nb NAME POINT SEED REPLICATES [OVERRIDE...]: a paper noise budget piece (of the preset's variant with
  # these FIELD=VALUE overrides), profiled, checkpointed
  local n=$1 p=$2 sd=$3 k=$4 l ov=() o; shift 4; [ -e $D/$n ] && return 0; l=$(left); [ $l -lt 240 ] && return 1
  for o in "$@"; do ov+=(--override "$o"); done
  unpack $n
  timed $n $(( l - 10 )) python -m cProfile -o $RES/prof_$n.$(date +%s%N).pstats $THIS/scripts/noise_budget.py \
    --preset paper --replicates $k --seed $sd --point $p --device cuda --checkpoint $HOME/$n.npz \
    --wall-limit $(( l - 40 )) --out $RES/$n.json --piles $RES/${n}_piles.npz ${ov[@]+"${ov[@]}"}
  [ -e $RES/$n.json ] || { pack_paused $n; return 1; }
  touch $D/$n; tar -C $RES -cf $OUT/$n.tar $(cd $RES && ls $n.json ${n}_piles.npz prof_$n.*); }
pack_ckpt() { # pack_ckpt NAME DIR: the checkpoint of a campaign's cut batch (DIR/checkpoints) into
  # $OUT/NAME.ckpt.tar (parts of 15 MiB if larger), so that a new machine resumes the batch instead of running it again
  local n=$1 dir=$2; ls $dir/checkpoints/*.npz > /dev/null 2>&1 || return 0
  tar -C $dir -cf $OUT/$n.ckpt.tar checkpoints; split_big $OUT/$n.ckpt.tar
  log "$n: its cut batch's checkpoint is back: $(cd $OUT && ls $n.ckpt.tar* | tr '\n' ' ')"; }
st() { # st NAME MIN DONE CMD...: a resumable campaign, CMD with --out $HOME/NAME and a wall-time limit, started
  # with at least MIN s left and finished when it has written DONE: issue 14's study path (path_*: scripts/study_path.py),
  # issue 15's campaign (study: scripts/reproduce_study.py) or issue 16's Bayesian calibration (bayes: warpdem
  # calibrate bayes). Its stores come back every call ($OUT/NAME.store.tar; NAME.tar with its reports, tables and
  # plots and the stores once done), and a cut batch's checkpoint with them (pack_ckpt); the checkpoint also stays in
  # $HOME/NAME/checkpoints for the next call on this machine. On a new machine it continues from the stores carried
  # in .resume ($RESUME/NAME.store.tar: finished runs are kept) and the cut batch from its carried checkpoint.
  local n=$1 min=$2 done=$3 l dir=$HOME/$1 stores; shift 3; [ -e $D/$n ] && return 0; l=$(left); [ $l -lt $min ] && return 1
  if [ ! -d $dir ] && [ -e $RESUME/$n.store.tar ]; then
    mkdir -p $dir && tar -C $dir -xf $RESUME/$n.store.tar && log "$n: continues the carried $n.store.tar"
    carried $n.ckpt.tar | tar -C $dir -xf - 2> /dev/null && log "$n: resumes its cut batch from the carried $n.ckpt.tar"
  fi
  timed $n $(( l - 10 )) "$@" --out $dir --wall-limit $(( l - 40 ))
  stores=$(cd $dir 2>/dev/null && ls *.sqlite 2>/dev/null)
  if [ -e $dir/$done ]; then
    touch $D/$n; tar -C $dir -cf $OUT/$n.tar $(cd $dir && ls *.md *.json *.csv *.png 2>/dev/null) $stores
  elif [ -n "$stores" ]; then tar -C $dir -cf $OUT/$n.store.tar $stores; log "$n: paused; its stores are back"
    pack_ckpt $n $dir
  fi
  [ -e $D/$n ]; }
sp() { # sp NAME OVERRIDE...: issue 14's study path (the paper preset, 3 replicates, batches of 7 worlds), as st runs it
  local n=$1 ov=() o; shift; for o in "$@"; do ov+=(--override "$o"); done
  st $n 240 path.json python $THIS/scripts/study_path.py --preset paper --replicates 3 --device cuda --batch-size 7 \
    --quiet ${ov[@]+"${ov[@]}"}; }
use_base() { # use_base [TREE]: point py (the tree's root) and pp (its PYTHONPATH) of the caller at TREE
  # (default $BASE; 1 if none came)
  local t=${1:-$BASE}; [ -d $t/warpdem ] || return 1; py=$t; pp=$HOME/.warp-site:$t; }
pick_tree() { # pick_tree NAME this|base|prev: the caller's py and pp for that tree; 1 (NAME marked done, with
  # the reason in times.txt) where the tree did not come
  case $2 in
    base) use_base || { log "$1: no baseline tree in $BASE"; touch $D/$1; return 1; } ;;
    prev) use_base $PREV || { log "$1: no previous tree in $PREV"; touch $D/$1; return 1; } ;;
  esac; }
laid() { # laid NAME BED WHAT: whether the bed was laid; 1 (NAME marked done: no bed to WHAT) if not
  [ -e $HOME/$2.npz ] || { log "$1: no bed $2 to $3"; touch $D/$1; return 1; }; }
lay() { # lay NAME SECONDS BED args...: the benches' bed, laid once (20,000 steps) into $HOME/BED.npz, by the
  # baseline tree where one came (its checkpoint format is one both trees read)
  local n=$1 s=$2 bed=$3 py=$THIS pp=$PYTHONPATH; shift 3; [ -e $D/$n ] && return 0; [ $(left) -lt $(( s + 5 )) ] && return 1
  use_base || true
  PYTHONPATH=$pp timed $n $s python $py/scripts/bench.py --device cuda --stems 500 --steps 10 --checkpoint $HOME/$bed.npz "$@"
  [ -e $HOME/$bed.npz ] || log "$n: no bed was laid"; touch $D/$n; }
bench() { # bench NAME SECONDS BED this|base|prev args...: one bench line of this tree, the baseline tree in
  # $BASE or the previous tree in $PREV, from a fresh copy of the laid bed, so that every line times the same bed
  local n=$1 s=$2 bed=$3 tree=$4 py=$THIS pp=$PYTHONPATH; shift 4; [ -e $D/$n ] && return 0
  pick_tree $n $tree || return 0; laid $n $bed time || return 0; [ $(left) -lt $(( s + 5 )) ] && return 1
  cp $HOME/$bed.npz $HOME/run_$bed.npz
  PYTHONPATH=$pp timed $n $s python $py/scripts/bench.py --device cuda --stems 500 --checkpoint $HOME/run_$bed.npz "$@"
  touch $D/$n; }
ncu_lines() { # ncu_lines NAME SECONDS BED this|prev WORLDS [bench args...]: Nsight Compute's per-kernel figures
  # (bandwidth, occupancy) of 12 launches of the step's kernels on a fresh copy of the laid bed of WORLDS worlds, into
  # $OUT/NAME.csv
  local n=$1 s=$2 bed=$3 tree=$4 worlds=$5 py=$THIS pp=$PYTHONPATH; shift 5; [ -e $D/$n ] && return 0
  pick_tree $n $tree || return 0
  command -v ncu > /dev/null || { log "$n: no ncu on this machine"; touch $D/$n; return 0; }
  laid $n $bed profile || return 0; [ $(left) -lt $(( s + 5 )) ] && return 1
  cp $HOME/$bed.npz $HOME/run_$bed.npz
  PYTHONPATH=$pp timed $n $s ncu --clock-control none \
    -k regex:"sphere_contacts|integrate_bodies|build_neighbors|list_active|spheres_from_bodies|advance_clock" \
    --launch-skip 30 --launch-count 12 --section SpeedOfLight --section Occupancy --section LaunchStats \
    --section MemoryWorkloadAnalysis --csv --page details --log-file $OUT/$n.csv python $py/scripts/bench.py \
    --device cuda --worlds $worlds --stems 500 --steps 20 --warmup 20 --baseline-frames 1 --checkpoint $HOME/run_$bed.npz \
    --grid-on-demand off "$@"
  touch $D/$n; }
ncu_source() { # ncu_source NAME SECONDS BED WORLDS [bench args...]: where the step's two heavy kernels wait, by SASS
  # line: Nsight Compute's warp-state sampling (WarpStateStats, SourceCounters) of one launch of each on a fresh copy
  # of the laid bed, its source page as CSV in $OUT/NAME_sass.csv and its summary in $OUT/NAME.csv
  local n=$1 s=$2 bed=$3 worlds=$4; shift 4; [ -e $D/$n ] && return 0
  command -v ncu > /dev/null || { log "$n: no ncu on this machine"; touch $D/$n; return 0; }
  laid $n $bed profile || return 0; [ $(left) -lt $(( s + 5 )) ] && return 1
  cp $HOME/$bed.npz $HOME/run_$bed.npz; rm -f $HOME/$n.ncu-rep
  timed $n $s ncu --clock-control none -k regex:"sphere_contacts|integrate_bodies" --launch-skip 30 --launch-count 2 \
    --section WarpStateStats --section SourceCounters -o $HOME/$n python $THIS/scripts/bench.py --device cuda \
    --worlds $worlds --stems 500 --steps 20 --warmup 20 --baseline-frames 1 --checkpoint $HOME/run_$bed.npz \
    --grid-on-demand off "$@"
  if [ -e $HOME/$n.ncu-rep ]; then
    timed ${n}_page 60 sh -c "ncu -i $HOME/$n.ncu-rep --page source --csv --print-source sass > $OUT/${n}_sass.csv"
    timed ${n}_details 60 sh -c "ncu -i $HOME/$n.ncu-rep --page details --csv > $OUT/$n.csv"
    split_big $OUT/${n}_sass.csv
  fi
  touch $D/$n; }
checks() { # checks NAME this|prev: scripts/bench_checks.py (this tree's script) on 16 paper worlds, with the
  # package of this tree or of the previous one
  local n=$1 tree=$2 py pp=$PYTHONPATH; [ -e $D/$n ] && return 0; [ $(left) -lt 95 ] && return 1
  pick_tree $n $tree || return 0
  PYTHONPATH=$pp timed $n 90 python $THIS/scripts/bench_checks.py --device cuda --worlds 16; touch $D/$n; }
scaling() { # scaling NAME SECONDS [args...]: scripts/scaling.py over 1-64 worlds of 500 stems into $OUT/NAME.json
  local n=$1 s=$2; shift 2; [ -e $D/$n ] && return 0; [ $(left) -lt $(( s + 5 )) ] && return 1
  timed $n $s python $THIS/scripts/scaling.py --device cuda --worlds 1,2,4,8,16,32,64 --stems "" --steps 500 \
    --warmup 3000 --json $OUT/$n.json "$@"; touch $D/$n; }
bid() { # bid NAME SECONDS PRESET args...: scripts/batch_identity.py (seed 0 alone, in a batch, with other
  # segments and skin) into $OUT/NAME.json: does a world's pile on the GPU depend on its batch or schedule?
  local n=$1 s=$2 pr=$3; shift 3; [ -e $D/$n ] && return 0; [ $(left) -lt $(( s + 5 )) ] && return 1
  timed $n $s python $THIS/scripts/batch_identity.py --preset $pr --seed 0 --device cuda --out $OUT/$n.json "$@"
  touch $D/$n; }
fill() { # fill NAME [args...]: the factories of 4 paper worlds' fill to 0.12 s (G x 0.1): their host time and the
  # stems' hash (equal hashes: the same stems), with the device's lookahead or the args' (--max-lookahead 1)
  local n=$1; shift; [ -e $D/$n ] && return 0; [ $(left) -lt 185 ] && return 1
  timed $n 180 python $THIS/scripts/bench_checks.py --device cuda --worlds 4 --fill 0.12 \
    --override stiffness_scale=0.1 "$@"; touch $D/$n; }
sanitize() { # compute-sanitizer's initcheck (reads of device memory never written), racecheck (shared-memory races:
  # the tiles) and synccheck (barriers) over a tiny batch of 2 and its world alone: is a kernel's result left to
  # chance? (paper seed 0 alone read 34.46 deg on the trees of 56f03dc and dd11c78 and 38.36 on 3ac131f's, whose
  # kernels compile the same; a batch of 8 repeats on H100s and gives other piles on an H200: docs/physics.md)
  [ -e $D/sanitize ] && return 0
  local cs tool; cs=$(command -v compute-sanitizer || ls /usr/local/cuda*/bin/compute-sanitizer 2> /dev/null | head -1)
  [ -n "$cs" ] || { log "sanitize: no compute-sanitizer on this machine"; touch $D/sanitize; return 0; }
  [ $(left) -lt 260 ] && return 1
  for tool in initcheck racecheck synccheck; do
    timed sanitize_$tool 80 $cs --tool $tool --error-exitcode 9 --print-limit 30 python $THIS/scripts/batch_identity.py \
      --preset tiny --seed 0 --batch 2 --segment-steps 0 --override stems=12 --device cuda --out $OUT/sanitize_$tool.json
  done; touch $D/sanitize; }
gputests() {
  [ -e $D/gputests ] && return 0; [ $(left) -lt 190 ] && return 1
  WARPDEM_TEST_DEVICE=cuda timed gputests 180 python -m pytest -q -x tests/test_normal_contact.py tests/test_friction.py \
    tests/test_bodies_and_batches.py tests/test_wall_prefilter.py tests/test_active_spheres.py tests/test_checkpoint.py tests/test_factory.py tests/test_retire.py \
    || { failed gputests; return 1; }
  touch $D/gputests; }
gpuquick() { # the step's own tests only (fused placement, failures), for a short lease
  [ -e $D/gpuquick ] && return 0; [ $(left) -lt 100 ] && return 1
  WARPDEM_TEST_DEVICE=cuda timed gpuquick 90 python -m pytest -q -x tests/test_bodies_and_batches.py tests/test_active_spheres.py \
    tests/test_bad_input.py || { failed gpuquick; return 1; }
  touch $D/gpuquick; }
task() { # task NAME: one task of the queue (1 when it did not finish)
  case $1 in
    gpuquick) gpuquick ;;
    g1lay) lay g1lay 150 bed1 ;;
    g1off) bench g1off 60 bed1 this --steps 4000 --warmup 1000 --grid-on-demand off ;;
    g1base) bench g1base 60 bed1 base --steps 4000 --warmup 1000 --grid-on-demand off ;;
    g1prev) bench g1prev 60 bed1 prev --steps 4000 --warmup 1000 --grid-on-demand off ;;
    g1bb128) bench g1bb128 60 bed1 this --steps 4000 --warmup 1000 --grid-on-demand off --body-block 128 ;;
    g1bb256) bench g1bb256 60 bed1 this --steps 4000 --warmup 1000 --grid-on-demand off --body-block 256 ;;
    # the contact kernel's block (its active spheres are its first threads: one world's fill ~110 blocks of 256)
    g1cb64) bench g1cb64 60 bed1 this --steps 4000 --warmup 1000 --grid-on-demand off --contact-block 64 ;;
    g1cb128) bench g1cb128 60 bed1 this --steps 4000 --warmup 1000 --grid-on-demand off --contact-block 128 ;;
    g1cb64bb256) bench g1cb64bb256 60 bed1 this --steps 4000 --warmup 1000 --grid-on-demand off --contact-block 64 \
      --body-block 256 ;;
    # the heavy kernels at 128 registers a thread (no spills on sm_90, half the threads a multiprocessor; the default
    # since 2026-12-22) and at 64 (the default before)
    g1r64) bench g1r64 60 bed1 this --steps 4000 --warmup 1000 --grid-on-demand off --kernel-registers 64 ;;
    g1r128) bench g1r128 60 bed1 this --steps 4000 --warmup 1000 --grid-on-demand off --kernel-registers 128 ;;
    g1r128cb64) bench g1r128cb64 60 bed1 this --steps 4000 --warmup 1000 --grid-on-demand off --kernel-registers 128 \
      --contact-block 64 ;;
    g16r128) bench g16r128 90 bed16 this --worlds 16 --steps 1000 --warmup 1000 --grid-on-demand off --kernel-registers 128 ;;
    g16cb64) bench g16cb64 90 bed16 this --worlds 16 --steps 1000 --warmup 1000 --grid-on-demand off --contact-block 64 ;;
    g1skin50) bench g1skin50 60 bed1 this --steps 4000 --warmup 1000 --grid-on-demand off --skin 0.5 ;;
    g16lay) lay g16lay 150 bed16 --worlds 16 ;;
    g16off) bench g16off 90 bed16 this --worlds 16 --steps 1000 --warmup 1000 --grid-on-demand off ;;
    g16base) bench g16base 90 bed16 base --worlds 16 --steps 1000 --warmup 1000 --grid-on-demand off ;;
    g16prev) bench g16prev 90 bed16 prev --worlds 16 --steps 1000 --warmup 1000 --grid-on-demand off ;;
    g16bb128) bench g16bb128 90 bed16 this --worlds 16 --steps 1000 --warmup 1000 --grid-on-demand off --body-block 128 ;;
    g16bb256) bench g16bb256 90 bed16 this --worlds 16 --steps 1000 --warmup 1000 --grid-on-demand off --body-block 256 ;;
    g16skin50) bench g16skin50 90 bed16 this --worlds 16 --steps 1000 --warmup 1000 --grid-on-demand off --skin 0.5 ;;
    # issue 13's scaling over 1-64 worlds on this tree (the bench's bed after 3000 steps, as the 2026-12-13 table)
    scale) scaling scale 240 ;;
    scale256) scaling scale256 240 --body-block 256 ;;
    path_body) sp path_body ;;
    path_sphere) sp path_sphere rolling_arm=sphere ;;
    # issue 15's campaign at full stiffness (the paper preset for every stage, 3 runs of the study's own
    # optimum), after issue 14's paths; then issue 16's Bayesian calibration to the same target (4 settings x 2
    # replicates a batch, 32 runs at most), whose runs to the target are compared with the campaign's
    study) st study 300 summary.json python $THIS/scripts/reproduce_study.py --preset paper --transfer 3 --batch-size 8 \
      --device cuda ;;
    bayes) st bayes 300 summary.json python -m warpdem.cli calibrate bayes --target 30.82 --preset paper --replicates 2 \
      --batch 4 --max-runs 32 --device cuda ;;
    fill4) fill fill4 ;;
    fill4one) fill fill4one --max-lookahead 1 ;;
    chk16) checks chk16 this ;;
    chk16prev) checks chk16prev prev ;;
    ncu16) ncu_lines ncu16 150 bed16 this 16 ;;
    ncu16prev) ncu_lines ncu16prev 150 bed16 prev 16 ;;
    ncu1) ncu_lines ncu1 120 bed1 this 1 ;;
    ncu1prev) ncu_lines ncu1prev 120 bed1 prev 1 ;;
    ncu1r128) ncu_lines ncu1r128 120 bed1 this 1 --kernel-registers 128 ;;  # the wide kernels' one-world profile
    # where one world's two heavy kernels wait, line by line of their SASS (the default: the wide kernels)
    ncusrc1) ncu_source ncusrc1 150 bed1 1 ;;
    g16r64) bench g16r64 90 bed16 this --worlds 16 --steps 1000 --warmup 1000 --grid-on-demand off --kernel-registers 64 ;;
    ncu1bb256) ncu_lines ncu1bb256 120 bed1 this 1 --body-block 256 ;;  # the wider block's one-world profile
    gputests) gputests ;;
    sanitize) sanitize ;;
    bid_tiny) bid bid_tiny 180 tiny --batch 4 --segment-steps 17 --skin 0.5 --body-block 256 --again --saves ;;
    bid_quick) bid bid_quick 360 quick --batch 4 --segment-steps 17 --skin 0.5 --body-block 256 --again --saves ;;
    # the paper world alone (the one-world run's wall time, issue 13's 90 s) and as world 0 of a batch of 2: the
    # identity check where the batch dependence was seen (about 5.5 minutes on an H200)
    # and alone with blocks of 256 threads a body (the same bits, since 95ac0dc; its wall time is the wider block's
    # one-world run): about 7.5 minutes on an H200, so it wants a call of its own
    bid_paper) bid bid_paper 540 paper --batch 2 --segment-steps 0 --body-block 256 ;;
    opt_s0) nb opt_s0 optimum 0 4 ;;
    opt_s4) nb opt_s4 optimum 4 4 ;;
    one_s0) nb one_s0 optimum 0 1 ;;  # issue 13: one paper world's wall time (fill, lift, settle) and its host work
    # the same world on the tree before the latest kernel change: the same pile to the bit, if the change keeps
    # the GPU's arithmetic as it keeps the CPU's
    one_s0prev) THIS=$PREV PYTHONPATH=$HOME/.warp-site:$PREV nb one_s0prev optimum 0 1 ;;
    mid_s0) nb mid_s0 middle 0 4 ;;
    mid_s4) nb mid_s4 middle 4 4 ;;
    # issue 12's cheap scale at today's time step: the stem shear modulus x 0.1, at the optimum (8 seeds)
    g01_s0) nb g01_s0 optimum 0 4 stiffness_scale=0.1 ;;
    g01_s4) nb g01_s4 optimum 4 4 stiffness_scale=0.1 ;;
    # issue 14's template and protocol levers at the optimum, seeds 0-3 (paired with opt_s0's): rings touching,
    # no stagger, 16 spheres a ring, a tube of no thickness (as EDEM's shells), the settle to the study's 6 s,
    # a finite floor of 0.1 m radius (the finite-floor test failed on CUDA once: read this one with care)
    lev_rings25) nb lev_rings25 optimum 0 4 stem_rings=25 ;;
    lev_nostagger) nb lev_nostagger optimum 0 4 stem_stagger=false ;;
    lev_spr16) nb lev_spr16 optimum 0 4 stem_spheres_per_ring=16 ;;
    lev_thin) nb lev_thin optimum 0 4 tube_thickness=1e-9 ;;
    lev_settle6) nb lev_settle6 optimum 0 4 settle_until=6 ;;
    lev_floor) nb lev_floor optimum 0 4 floor_radius=0.1 ;;
    # issue 12's other levers for a cheap scale at the paper geometry, at the optimum, 8 seeds each: a coarser
    # template (the quick preset's stem: 2 mm spheres, 66 a stem instead of 308, at twice the time step: about a
    # ninth of the sphere-steps) and half the stems (250)
    cs_coarse) nb cs_coarse optimum 0 8 stem_wall_thickness=2e-3 ;;
    # the same batch again, on the machine that ran cs_coarse: does a batched GPU run repeat itself to the bit? (an
    # H100 and an H200 gave other piles for every seed of it on 2026-12-22, one world alone the same bits)
    cs_coarse2) nb cs_coarse2 optimum 0 8 stem_wall_thickness=2e-3 ;;
    cs_stems250) nb cs_stems250 optimum 0 8 stems=250 ;;
    # the paper preset at half its time step, seeds 0-3 at the optimum (paired with opt_s0): does the step move the
    # paper angle? (tiny and quick at half the step moved within their noise, docs/precision.md); by name only
    ts_half) nb ts_half optimum 0 4 rayleigh_fraction=0.1 ;;
    *) log "no task $1"; return 1 ;;
  esac; }
shift || true
ORDER=${*:-gputests sanitize g1lay ncusrc1 bid_tiny bid_quick fill4 fill4one one_s0prev bid_paper path_body path_sphere lev_rings25 lev_nostagger lev_spr16 lev_thin lev_settle6 lev_floor study bayes g1off g1r64 g1prev g1cb64 g1r128 g1bb256 g1cb64bb256 g1r128cb64 g1bb128 g1cb128 g16lay g16off g16r64 g16prev g16cb64 g16r128 g16bb256 g16bb128 scale g1base g16base chk16 chk16prev ncu16 ncu16prev ncu1 ncu1prev ncu1r128 ncu1bb256 g1skin50 g16skin50}
(
  for name in $ORDER; do task $name || exit 1; done
) || log "stopped with $(left) s left"
# at most 8 files come back from a call: beyond that, everything but times.txt and log.txt goes into bundle.tar
extra=$(cd $OUT && ls | grep -v -x -e times.txt -e log.txt)
if [ $(echo "$extra" | grep -c .) -gt 6 ]; then
  (cd $OUT && tar -cf bundle.tar $extra && rm -f $extra) && log "more than 8 files: all but times.txt and log.txt in bundle.tar"
  split_big $OUT/bundle.tar; [ -e $OUT/bundle.tar ] || log "bundle.tar in parts of 15 MiB"
fi
ls $D | tr '\n' ' ' >> $OUT/times.txt; echo >> $OUT/times.txt; cat $OUT/times.txt
[ -e $OUT/log.txt ] && grep -E "^===|sphere-steps|bed:|memory|ms/step|rror|^angle|^wall time|paused|passed|failed|same bits|parts at|^factories|sha256" $OUT/log.txt | tail -60
true
