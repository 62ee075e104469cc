#!/usr/bin/env bash
# End-to-end checks of `jamming run --executor slurm` on the one-node cluster
# of up.sh (which must be running):
#   1. the smoke preset through Slurm gives exactly the content hashes of the
#      local executor, and the analysis job writes the local run's report
#      (the same files; the same bytes as `jamming report` of its store);
#   2. a second submission, while the first is queued and after it is done,
#      submits nothing;
#   3. an injected failing job (JAMMING_EXEC_FAIL) is reported with its log,
#      its dependent analysis job is cancelled (not pending forever), and a
#      rerun resumes and completes with the same hashes;
#   0. bad options / [slurm] keys / a changed campaign file exit 2, submit nothing;
#   4. a chain task told it nears its time limit (USR1, as --signal sends) is
#      requeued, restarts and the campaign completes with the same hashes.
# Every wait is bounded (JOB_TIMEOUT per campaign). Last line: "slurm e2e: N
# passed, M failed"; non-zero exit on any failure.
# Env: SLURM_BASE (as up.sh), JAMMING (the binary; default target/release/jamming),
#      JOB_TIMEOUT (default 600 s), WORK (scratch dir; default $SLURM_BASE/e2e).
set -uo pipefail

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)
BASE=${SLURM_BASE:-/tmp/jslurm}
JOB_TIMEOUT=${JOB_TIMEOUT:-600}
JAMMING=${JAMMING:-$ROOT/target/release/jamming}
WORK=${WORK:-$BASE/e2e}
# shellcheck disable=SC1091
source "$BASE/env.sh"
rm -rf "$WORK"; mkdir -p "$WORK"
cd "$ROOT"

log() { echo "[slurm e2e] $*"; }
now() { date +%s; }
pass=0; nfail=0
check() {
  local name=$1; shift
  local t0; t0=$(now)
  if "$@"; then pass=$((pass+1)); log "PASS $name ($(( $(now) - t0 )) s)"
  else nfail=$((nfail+1)); log "FAIL $name ($(( $(now) - t0 )) s)"; squeue || true; fi
}

# hashes STORE: "stage key content-hash" per artefact, sorted: what must be
# identical between executors.
# (`store show KEY` prints the primary table's provenance; its top-level
# content_hash and output_hash cover every table of the run.)
hashes() {
  local s=$1 st k h
  "$JAMMING" --store "$s" store ls | awk 'NR > 1 {print $1, $2}' | sort -u | while read -r st k; do
    h=$("$JAMMING" --store "$s" store show "$k" 2>/dev/null | grep -E '^  "(content_hash|output_hash)"' | tr -d ' ",' | tr '\n' ' ')
    [ -n "$h" ] || { echo "no hashes for $st/$k"; return 1; }
    echo "$st $k $h"
  done
}

# our_jobs: jamming jobs still in the queue.
our_jobs() { squeue --me -h -o '%i %j %T %k' | grep ' jamming:' || true; }

slurm_run() { # STORE [extra args...]: submit and wait (bounded)
  local store=$1; shift
  # --reports: never the checkout's own reports/ (the committed laptop campaign).
  timeout $((JOB_TIMEOUT + 60)) "$JAMMING" --store "$store" --reports "$store-reports" run --preset smoke --executor slurm \
    --wait --wait-timeout "$JOB_TIMEOUT" "$@"
}

t_local_reference() {
  timeout "$JOB_TIMEOUT" "$JAMMING" --store "$WORK/local" --reports "$WORK/local-reports" \
    run --preset smoke --executor local >"$WORK/local.out" 2>&1 || { tail -20 "$WORK/local.out"; return 1; }
  hashes "$WORK/local" >"$WORK/local.hashes" && [ -s "$WORK/local.hashes" ]
}

t_same_hashes() {
  # Submit, then at once submit again: the second finds every unit queued.
  "$JAMMING" --store "$WORK/slurm" --reports "$WORK/slurm-reports" run --preset smoke --executor slurm \
    >"$WORK/submit1.out" 2>&1 || { cat "$WORK/submit1.out"; return 1; }
  "$JAMMING" --store "$WORK/slurm" --reports "$WORK/slurm-reports" run --preset smoke --executor slurm \
    >"$WORK/submit2.out" 2>&1 || { cat "$WORK/submit2.out"; return 1; }
  cat "$WORK/submit1.out" "$WORK/submit2.out"
  grep -q 'submitted 0 jobs' "$WORK/submit2.out" && grep -q 'already queued or running' "$WORK/submit2.out" \
    || { log "second submission while queued submitted jobs (or did not see them queued)"; return 1; }
  slurm_run "$WORK/slurm" --reports "$WORK/slurm-reports" >"$WORK/wait.out" 2>&1 || { cat "$WORK/wait.out"; return 1; }
  grep -q 'submitted 0 jobs' "$WORK/wait.out" || { log "waiting run submitted jobs"; cat "$WORK/wait.out"; return 1; }
  hashes "$WORK/slurm" >"$WORK/slurm.hashes"
  diff "$WORK/local.hashes" "$WORK/slurm.hashes" || { log "content hashes differ from the local run"; return 1; }
  log "$(wc -l <"$WORK/slurm.hashes") artefacts, identical hashes"
}

# report_files DIR: every file of a report folder but its stamp, sorted.
report_files() { (cd "$1" && find . -type f ! -name .report-stamp | sort); }

# differing A B: the files of report folder A whose bytes differ in B.
differing() {
  local f
  report_files "$1" | while read -r f; do cmp -s "$1/$f" "$2/$f" || echo "$f"; done
}

t_same_reports() {
  # The analysis job writes the whole report, as a local run does: the
  # same files (figures, report.md, index.html, the forecast), and byte
  # for byte what a local `jamming report` writes from the cluster's store.
  report_files "$WORK/local-reports" >"$WORK/local.files"
  report_files "$WORK/slurm-reports" >"$WORK/slurm.files"
  [ -s "$WORK/local.files" ] && grep -qx './index.html' "$WORK/slurm.files" \
    && grep -qx './report.md' "$WORK/slurm.files" || { log "no full report from the Slurm run"; return 1; }
  diff "$WORK/local.files" "$WORK/slurm.files" || { log "the Slurm run's report files differ from the local run's"; return 1; }
  "$JAMMING" --store "$WORK/slurm" --reports "$WORK/slurm-again" report --preset smoke >"$WORK/again.out" 2>&1 \
    || { cat "$WORK/again.out"; return 1; }
  local d; d=$(differing "$WORK/slurm-reports" "$WORK/slurm-again")
  [ -z "$d" ] || { log "the Slurm run's report differs from \`jamming report\` of its store in: $d"; return 1; }
  # Against the local run's store, only what prints the runs' recorded wall
  # times may differ (two runs never take the same seconds).
  d=$(differing "$WORK/local-reports" "$WORK/slurm-reports" \
    | grep -vxE '\./(report\.md|index\.html|figures/forecast-budget\.(png|svg))' || true)
  [ -z "$d" ] || { log "the Slurm run's report differs from the local run's in: $d"; return 1; }
  log "$(wc -l <"$WORK/slurm.files") report files, the local run's list; bytes as \`jamming report\` of the same store"
}

t_second_submission_after_done() {
  local before after
  before=$(ls "$WORK/slurm/slurm/jobs" | wc -l)
  "$JAMMING" --store "$WORK/slurm" --reports "$WORK/slurm-reports" run --preset smoke --executor slurm >"$WORK/submit3.out" 2>&1 \
    || { cat "$WORK/submit3.out"; return 1; }
  after=$(ls "$WORK/slurm/slurm/jobs" | wc -l)
  cat "$WORK/submit3.out"
  grep -q 'submitted 0 jobs' "$WORK/submit3.out" && [ "$before" = "$after" ] && [ -z "$(our_jobs)" ]
}

t_failure_cancels_dependents() {
  local st
  # Every chain task fails (the injected fault names the target prefix); the
  # analysis job must be cancelled by Slurm, and --wait must report it.
  JAMMING_EXEC_FAIL=chain slurm_run "$WORK/fail" >"$WORK/fail.out" 2>&1
  local rc=$?
  cat "$WORK/fail.out"
  [ "$rc" != 0 ] || { log "a failed campaign exited 0"; return 1; }
  [ -z "$(our_jobs)" ] || { log "jobs left in the queue after a failure"; return 1; }
  st=$("$JAMMING" --store "$WORK/fail" status --preset smoke 2>&1)
  echo "$st"
  echo "$st" | grep -E 'chain.*failed.*\.out' >/dev/null || { log "failed chain not reported with its log"; return 1; }
  echo "$st" | grep -E 'cancelled +analysis .*DependencyNeverSatisfied' >/dev/null || { log "dependent analysis not reported cancelled"; return 1; }
  # Its log exists and names the injected fault.
  grep -rl 'JAMMING_EXEC_FAIL' "$WORK/fail/slurm/logs" >/dev/null || { log "log does not show the failure"; return 1; }
  # Rerun without the fault: resumes and completes with the local hashes.
  slurm_run "$WORK/fail" >"$WORK/rerun.out" 2>&1 || { cat "$WORK/rerun.out"; return 1; }
  hashes "$WORK/fail" >"$WORK/rerun.hashes"
  diff "$WORK/local.hashes" "$WORK/rerun.hashes"
}

t_time_limit_requeue() {
  # Bundled chains make tasks long enough to be caught running. USR1 is what
  # --signal=B:USR1@lead sends before the time limit: the task must requeue
  # itself and the campaign still end with the local hashes.
  local store=$WORK/requeue id="" log
  "$JAMMING" --store "$store" --reports "$store-reports" run --preset smoke --executor slurm --bundle 10 >"$WORK/rq.out" 2>&1 \
    || { cat "$WORK/rq.out"; return 1; }
  local deadline=$(( $(now) + 120 ))
  while [ "$(now)" -lt "$deadline" ]; do
    id=$(squeue --me -h -r -t RUNNING -o '%i %j' | awk '$2 ~ /^jm-sim-/ {print $1; exit}')
    # Signal only once exec has finished a target: its handler is surely
    # set, so the stop is the cooperative one this check is about (a signal
    # during start-up is handled too, but by the script's fallback).
    if [ -n "$id" ] && grep -qs '^exec ' "$store"/slurm/logs/*-"$id".out \
      && scancel --signal=USR1 --batch "$id" 2>/dev/null; then break; fi
    id=""; sleep 0.2
  done
  [ -n "$id" ] || { log "no running chain task to signal"; return 1; }
  log "sent USR1 to $id"
  # Slurm holds a requeued job ~2 min before it is eligible; release it
  # sooner, but not within the second of the requeue: slurmd compares the
  # revoked credential's time in whole seconds and would kill the restart
  # ("Job credential revoked", seen here).
  for _ in $(seq 100); do
    if squeue --me -h -r -j "${id%%_*}" -o '%i %T %r' | grep -q "^$id PENDING"; then
      sleep 2
      scontrol update JobId="$id" StartTime=now >/dev/null 2>&1 && break
    fi
    sleep 0.2
  done
  slurm_run "$store" --bundle 10 >"$WORK/rq-wait.out" 2>&1 || { cat "$WORK/rq-wait.out"; return 1; }
  log=$(ls "$store"/slurm/logs/*-"$id".out 2>/dev/null | head -1)
  # exec stopped cooperatively (checkpoint written mid-run, or between runs),
  # the script requeued the task, and it ran again.
  [ -n "$log" ] && grep -qE 'stopped on request after writing its checkpoint|stop requested after' "$log" \
    && grep -q 'requeueing' "$log" && grep -q 'restart 1' "$log" \
    || { log "task $id was not requeued and restarted (log: ${log:-none})"; cat "$log" 2>/dev/null; return 1; }
  hashes "$store" >"$WORK/rq.hashes"
  diff "$WORK/local.hashes" "$WORK/rq.hashes"
}

t_bad_input_exits_2() {
  local rc out
  # A newline in an option would inject script lines: refused before sbatch.
  out=$("$JAMMING" --store "$WORK/bad" run --preset smoke --executor slurm --partition "$(printf 'a\nb')" 2>&1); rc=$?
  [ "$rc" = 2 ] && grep -q 'partition' <<<"$out" || { log "bad --partition: rc=$rc: $out"; return 1; }
  # An unknown key under [slurm] names the file and the key.
  cp pipeline.toml "$WORK/bad.toml"; printf '\n[slurm]\npartitoin = "x"\n' >>"$WORK/bad.toml"
  out=$("$JAMMING" --store "$WORK/bad" run --config "$WORK/bad.toml" --preset smoke --executor slurm 2>&1); rc=$?
  [ "$rc" = 2 ] && grep -q 'partitoin' <<<"$out" && grep -q 'bad.toml' <<<"$out" || { log "bad [slurm]: rc=$rc: $out"; return 1; }
  # A job whose campaign file changed since submission refuses to run.
  out=$("$JAMMING" --store "$WORK/bad" exec --preset smoke --config-hash 00 --target analysis 2>&1); rc=$?
  [ "$rc" = 2 ] && grep -q 'changed since submission' <<<"$out" || { log "config hash: rc=$rc: $out"; return 1; }
  [ -z "$(our_jobs)" ] && [ ! -e "$WORK/bad/slurm/jobs" ]
}

check "bad slurm input exits 2 and submits nothing" t_bad_input_exits_2
check "local reference run" t_local_reference
check "slurm = local content hashes; resubmission while queued submits nothing" t_same_hashes
check "slurm reports = local reports (files; bytes but the recorded wall times)" t_same_reports
check "second submission after done submits nothing" t_second_submission_after_done
check "failed job reported, dependents cancelled, rerun resumes" t_failure_cancels_dependents
check "USR1 before the time limit requeues the task; it resumes" t_time_limit_requeue

echo "slurm e2e: $pass passed, $nfail failed"
[ "$nfail" = 0 ]
