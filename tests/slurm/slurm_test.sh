#!/usr/bin/env bash
# The SLURM route against a real SLURM (scripts/slurm-local.sh): ctest runs
# each scenario as its own test (label `slurm`).
#
#   slurm_test.sh up|down                 the fixture: start / stop the local cluster
#   slurm_test.sh OCTBENCH SCENARIO WORK  array | requeue | retry | cache | ensemble | decide
#
# A scenario exits 77 (skipped) when no cluster can be reached (`up` could not
# start one: not root, or no slurm packages).
set -uo pipefail
SRC=$(cd "$(dirname "$0")/../.." && pwd)
SUITE=$SRC/tests/slurm/suite.toml
export SLURM_CONF=${SLURM_CONF:-${OCTBENCH_SLURM_DIR:-${OCTB_SLURM_DIR:-/tmp/octbench-slurm}}/slurm.conf}
MARK=${OCTBENCH_SLURM_DIR:-${OCTB_SLURM_DIR:-/tmp/octbench-slurm}}/started-by-ctest

# On a failure, the scenario's job logs go to the test's output: a flaky
# failure in CI can be read afterwards (a crash prints its backtrace there).
fail() {
  echo "FAIL: $*" >&2
  local f
  for f in "${WORK:-/nonexistent}"/*/slurm/logs/*.out; do
    [ -f "$f" ] && { echo "--- $f" >&2; tail -n 40 "$f" >&2; }
  done
  exit 1
}

case ${1:-} in
  up)
    if sinfo -h >/dev/null 2>&1; then echo "a SLURM cluster is up"; exit 0; fi
    # the scenarios skip themselves (77) when no cluster answers
    [ "$(id -u)" -eq 0 ] || { echo "not root: cannot start a local SLURM; the slurm tests skip"; exit 0; }
    bash "$SRC/scripts/slurm-local.sh" up || { echo "the local SLURM did not start; the slurm tests skip"; exit 0; }
    touch "$MARK"
    exit 0 ;;
  down)
    # only a cluster this fixture started
    if [ -f "$MARK" ]; then rm -f "$MARK"; bash "$SRC/scripts/slurm-local.sh" down; fi
    exit 0 ;;
esac

OCTB=$1 SCENARIO=$2 WORK=$3
sinfo -h >/dev/null 2>&1 || { echo "no SLURM cluster reachable (SLURM_CONF=$SLURM_CONF): skipped"; exit 77; }
rm -rf "$WORK" && mkdir -p "$WORK" && cd "$WORK" || exit 1

# Waits until none of the run folder's jobs is known to squeue (or 600 s).
wait_jobs() {
  local dir=$1 ids
  ids=$(python3 -c 'import json,sys; j=json.load(open(sys.argv[1])); print(",".join(s["array_job"]+","+s["merge_job"] for s in j["submissions"]))' "$dir/slurm/jobs.json")
  for _ in $(seq 600); do
    [ -z "$(squeue -h -j "$ids" 2>/dev/null)" ] && return 0
    sleep 1
  done
  squeue; fail "jobs $ids did not end in 600 s"
}

# Waits until no job of the run folder is known to squeue and no decide job
# has submitted another round meanwhile (jobs.json unchanged), or 900 s.
wait_rounds() {
  local dir=$1 ids before
  for _ in $(seq 900); do
    before=$(md5sum < "$dir/slurm/jobs.json")
    ids=$(python3 -c 'import json,sys; j=json.load(open(sys.argv[1])); print(",".join(s["array_job"]+","+s["merge_job"] for s in j["submissions"]))' "$dir/slurm/jobs.json")
    if [ -z "$(squeue -h -j "$ids" 2>/dev/null)" ] && [ "$before" = "$(md5sum < "$dir/slurm/jobs.json")" ]; then
      return 0
    fi
    sleep 1
  done
  squeue; fail "the rounds of $dir did not end in 900 s"
}

# The tables of two run folders, with timings and paths masked.
same_tables() {
  local a=$1 b=$2 f
  for f in table.txt table.md table.csv table.tex; do
    [ -f "$a/$f" ] || fail "$a/$f missing"
    diff <(sed -E 's/[0-9.]+ s\b/<s>/g' "$a/$f") <(sed -E 's/[0-9.]+ s\b/<s>/g' "$b/$f") >/dev/null ||
      { diff "$a/$f" "$b/$f" | head -20 >&2; fail "$f of $a and $b differ"; }
  done
  # every cell's numbers, bit for bit
  python3 - "$a" "$b" <<'EOF' || fail "cell metrics of $a and $b differ"
import json, sys
a, b = (json.load(open(d + "/run.json")) for d in sys.argv[1:3])
ca = {c["name"]: c for c in a["cells"]}
cb = {c["name"]: c for c in b["cells"]}
assert ca.keys() == cb.keys(), (sorted(ca), sorted(cb))
for n in ca:
    assert ca[n]["status"] == cb[n]["status"] == "ok", (n, ca[n]["status"], cb[n]["status"])
    assert ca[n]["metrics"] == cb[n]["metrics"], n
EOF
}

single() {  # the reference: one process, one thread, no cache
  "$OCTB" --threads 1 run "$SUITE" --scale "$1" --out "$2" --no-cache ${3:+--cells "$3"} >"$2.log" 2>&1 ||
    { tail -20 "$2.log" >&2; fail "single-process run failed"; }
}

t0=$SECONDS
case $SCENARIO in
  array)
    single smoke single
    "$OCTB" submit "$SUITE" --slurm --scale smoke --out array --cpus-per-task 1 --no-cache || fail "submit"
    wait_jobs array
    "$OCTB" status array || fail "status of a finished array is not 0"
    same_tables single array
    ls array/slurm/logs/array-*_{0,1,2,3}.out >/dev/null || fail "one log per task"
    grep -q "4 cells, 0 failed" array/slurm/logs/merge-*.out || fail "merge log"
    echo "array: 4 cells through SLURM equal the single-process run ($((SECONDS - t0)) s)" ;;

  requeue)
    cell=markerB-inception-vol-3d-s1
    single slow single "$cell"
    "$OCTB" submit "$SUITE" --slurm --scale slow --out rq --cells "$cell" --cpus-per-task 1 --no-cache ||
      fail "submit"
    job=$(python3 -c 'import json; print(json.load(open("rq/slurm/jobs.json"))["submissions"][0]["array_job"])')
    for _ in $(seq 300); do  # mid-cell: after the first epoch's checkpoint, before the end
      [ -f "rq/cells/$cell/checkpoint-0.pt" ] && break
      sleep 0.2
    done
    [ -f "rq/cells/$cell/checkpoint-0.pt" ] || fail "no checkpoint within 60 s"
    [ -f "rq/cells/$cell/metrics.json" ] && fail "the cell ended before it could be requeued"
    scontrol requeue "${job}_0" || fail "scontrol requeue"
    # SLURM holds a requeued job for about two minutes (its begin time); release it now
    for _ in $(seq 60); do
      squeue -h -j "${job}_0" -o %T | grep -q PENDING && scontrol update JobId="${job}_0" StartTime=now 2>/dev/null && break
      sleep 0.5
    done
    wait_jobs rq
    grep -q "stop requested" rq/slurm/logs/array-*.out || fail "the task did not see the signal"
    grep -q "resumes here; exiting with 75" rq/slurm/logs/array-*.out || fail "no checkpoint at the stop"
    grep -q '"SLURM_RESTART_COUNT": "1"' "rq/cells/$cell/task.json" || fail "the cell did not run again after the requeue"
    st=$("$OCTB" status --json rq)  # exit 1: the suite's other cells were not submitted
    echo "$st" | grep -q '"done": 1' || fail "the requeued cell is not done"
    python3 - "$cell" <<'EOF' || fail "the requeued cell's metrics differ from the single-process run"
import json, sys
a = json.load(open("single/cells/%s/metrics.json" % sys.argv[1]))["metrics"]
b = json.load(open("rq/cells/%s/metrics.json" % sys.argv[1]))["metrics"]
assert a == b
EOF
    echo "requeue: requeued mid-cell, resumed to the same numbers ($((SECONDS - t0)) s)" ;;

  ensemble)
    # the array runs the two seeds; the merge job combines them into the ensemble cell
    "$OCTB" submit "$SRC/tests/slurm/ensemble.toml" --slurm --scale smoke --out en --cpus-per-task 1 --no-cache ||
      fail "submit"
    [ "$(wc -l < en/slurm/tasks-0.txt)" = 2 ] || fail "the ensemble cell should not be an array task"
    wait_jobs en
    "$OCTB" status en || fail "status of a finished ensemble run is not 0"
    grep -q "3 cells, 0 failed" en/slurm/logs/merge-*.out || fail "merge log"
    python3 - <<'PY' || fail "the ensemble cell's record"
import json
run = json.load(open("en/run.json"))
e = [c for c in run["cells"] if c["name"].endswith("-ensemble")]
assert len(e) == 1 and e[0]["status"] == "ok", e
assert e[0]["metrics"]["uncertainty"]["kind"] == "ensemble"
PY
    echo "ensemble: 2 array tasks, the ensemble combined by the merge job ($((SECONDS - t0)) s)" ;;

  retry)
    bad=markerB-inception-md-3d-s2
    OCTBENCH_INJECT_FAILURE=$bad "$OCTB" submit "$SUITE" --slurm --scale smoke --out rt --no-cache || fail "submit"
    wait_jobs rt
    out=$("$OCTB" status rt) && fail "status is 0 with a failed cell"
    echo "$out" | grep -E "$bad +failed .*injected failure" >/dev/null || { echo "$out"; fail "status does not name the failure"; }
    echo "$out" | grep -c " done " | grep -qx 3 || { echo "$out"; fail "3 cells should be done"; }
    grep -q "$bad" rt/run.json || fail "the merged run.json does not name the failed cell"
    before=$(stat -c %Y rt/cells/*/metrics.json | sort | md5sum)
    "$OCTB" submit --retry-failed rt || fail "retry"
    [ "$(cat rt/slurm/tasks-1.txt)" = "$bad" ] || fail "the retry submitted more than the failed cell"
    wait_jobs rt
    "$OCTB" status rt || fail "status after the retry"
    ok=$(python3 -c 'import json; print(sum(c["status"]=="ok" for c in json.load(open("rt/run.json"))["cells"]))')
    [ "$ok" = 4 ] || fail "run.json after the retry has $ok ok cells"
    echo "retry: the failed cell was named and rerun alone ($((SECONDS - t0)) s)" ;;

  cache)
    "$OCTB" submit "$SUITE" --slurm --scale smoke --out c1 --cache cache || fail "submit 1"
    wait_jobs c1
    "$OCTB" cache ls --cache cache | grep -q "4 cells" || fail "the cache should hold 4 cells"
    "$OCTB" submit "$SUITE" --slurm --scale smoke --out c2 --cache cache || fail "submit 2"
    wait_jobs c2
    n=$(grep -h "in the cell cache, not trained" c2/slurm/logs/array-*.out | wc -l)
    [ "$n" = 4 ] || fail "the second submit trained something ($n of 4 from the cache)"
    ls c2/cells/*/task.json >/dev/null 2>&1 && fail "a cell of the second submit was trained"
    same_tables c1 c2
    "$OCTB" cache gc --cache cache --max-size 1K --dry-run | grep -q "would remove" || fail "cache gc --dry-run"
    echo "cache: the second submit trained nothing ($((SECONDS - t0)) s)" ;;

  decide)
    # one array and one decide job per round; the same rounds, seeds and verdict as `run --decide`
    DSUITE=$SRC/tests/slurm/decide.toml
    "$OCTB" --threads 1 run "$DSUITE" --decide --decide-all --max-seeds 4 --jobs 1 --no-cache --out single >single.log 2>&1 ||
      { tail -20 single.log >&2; fail "run --decide failed"; }
    "$OCTB" submit "$DSUITE" --slurm --decide --decide-all --max-seeds 4 --out sd --cpus-per-task 1 --no-cache || fail "submit"
    wait_rounds sd
    "$OCTB" status sd || fail "status of a decided run is not 0"
    "$OCTB" status sd | grep -q -- "--decide: [0-9] rounds\? of added seeds; claims: 1 " || fail "status does not say where --decide stands"
    python3 - <<'PY' || fail "decide.json of the SLURM rounds differs from run --decide's"
import json
a, b = (json.load(open(d + "/decide.json")) for d in ("single", "sd"))
assert a["rounds"] == b["rounds"], (a["rounds"], b["rounds"])
assert [(c["text"], c["verdict"], c["seeds"]) for c in a["claims"]] == \
       [(c["text"], c["verdict"], c["seeds"]) for c in b["claims"]], (a["claims"], b["claims"])
assert abs(a["claims"][0]["mean"] - b["claims"][0]["mean"]) < 1e-12
jobs = json.load(open("sd/slurm/jobs.json"))["submissions"]
assert len(jobs) == len(b["rounds"]) + 1, (len(jobs), len(b["rounds"]))
assert all(s["then"] == "decide" for s in jobs)
seeds = len(b["claims"][0]["seeds"])
assert len(json.load(open("sd/run.json"))["cells"]) == 2 * seeds
PY
    n=$(ls sd/slurm/logs/decide-*.out | wc -l)
    grep -q -- "--decide: done after" sd/slurm/logs/decide-*.out || fail "no decide job said it was done"
    same_tables single sd
    # a cell of round 1 fails: the decide job takes no look and names it; a retry goes on
    bad=b-inception-m1-6d-s2
    OCTBENCH_INJECT_FAILURE=$bad "$OCTB" submit "$DSUITE" --slurm --decide --decide-all --max-seeds 4 --out rf --cpus-per-task 1 --no-cache ||
      fail "submit with a failing cell"
    wait_rounds rf
    "$OCTB" status rf >/dev/null && fail "status is 0 with a failed cell of a round"
    grep -q "cells are not done ($bad)" rf/slurm/logs/decide-*.out || fail "the decide job does not name the failed cell"
    grep -q '"stopped": "1 cells not done"' rf/decide.json || fail "decide.json does not say why it stopped"
    st=$("$OCTB" status rf)  # exit 1: a cell failed
    echo "$st" | grep -q "(stopped: 1 cells not done)" || fail "status does not say why --decide stopped"
    "$OCTB" submit --retry-failed rf || fail "retry"
    wait_rounds rf
    "$OCTB" status rf >/dev/null || fail "status after the retry"
    python3 - <<'PY' || fail "decide.json after the retry differs from run --decide's"
import json
a, b = (json.load(open(d + "/decide.json")) for d in ("single", "rf"))
assert a["rounds"] == b["rounds"] and "stopped" not in b, b
assert [(c["verdict"], c["seeds"]) for c in a["claims"]] == [(c["verdict"], c["seeds"]) for c in b["claims"]]
PY
    echo "decide: $n decide jobs, the same rounds and verdict as run --decide; a failed cell held the rounds until retried ($((SECONDS - t0)) s)" ;;

  *) fail "unknown scenario '$SCENARIO'" ;;
esac
