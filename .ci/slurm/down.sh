#!/usr/bin/env bash
# Stop the one-node cluster started by up.sh.
# Idempotent and bounded in time.
# Kills only the PIDs recorded in pidfiles, after checking the command name.
# Env: SLURM_BASE (same as up.sh), DOWN_TIMEOUT (default 20 s per daemon),
#      DOWN_PURGE=1 to also delete $SLURM_BASE (state, logs, config).
set -uo pipefail

BASE=${SLURM_BASE:-/tmp/jslurm}
DOWN_TIMEOUT=${DOWN_TIMEOUT:-20}
export SLURM_CONF=$BASE/etc/slurm.conf
log() { echo "[down.sh] $*"; }
now() { date +%s.%N; }
since() { awk -v a="$1" -v b="$(now)" 'BEGIN{printf "%.2f", b-a}'; }
T0=$(now)
# running PID: exists and is not a zombie (PID 1 here may reap late; kill -0
# succeeds on zombies).
running() {
  local st
  st=$(sed 's/.*) //' /proc/"$1"/stat 2>/dev/null | cut -d' ' -f1) || return 1
  [ -n "$st" ] && [ "$st" != Z ]
}
descendants() { local c; for c in $(ps -o pid= --ppid "$1" 2>/dev/null); do echo "$c"; descendants "$c"; done; }

# term PIDFILE EXPECTED_COMM: send TERM if the pid is alive and is EXPECTED_COMM;
# records it in WAIT for reap().
WAIT=()
term() {
  local pf=$1 comm=$2 pid
  [ -s "$pf" ] || return 0
  pid=$(cat "$pf")
  if ! running "$pid"; then rm -f "$pf"; return 0; fi
  if [ "$(cat /proc/"$pid"/comm 2>/dev/null)" != "$comm" ]; then
    log "pid $pid in $pf is not $comm; leaving it alone"; rm -f "$pf"; return 0
  fi
  kill -TERM "$pid" 2>/dev/null && WAIT+=("$pid:$comm:$pf")
}
# reap: wait (bounded) for every TERMed pid; KILL what is left.
reap() {
  local e pid comm pf left
  for _ in $(seq $((DOWN_TIMEOUT * 5))); do
    left=0
    for e in "${WAIT[@]}"; do pid=${e%%:*}; running "$pid" && left=1; done
    [ "$left" = 0 ] && break
    sleep 0.2
  done
  for e in "${WAIT[@]}"; do
    pid=${e%%:*}; comm=${e#*:}; comm=${comm%%:*}; pf=${e##*:}
    if running "$pid"; then
      log "$comm (pid $pid) ignored TERM for ${DOWN_TIMEOUT}s; sending KILL"
      kill -KILL "$pid" 2>/dev/null; sleep 0.5
    else
      log "$comm (pid $pid) stopped at +$(since "$T0") s"
    fi
    rm -f "$pf"
  done
  WAIT=()
}

# 1. Cancel every job and wait (bounded) until slurmctld lists none, so that
#    each slurmstepd can report completion while slurmctld is still up.
if [ -f "$SLURM_CONF" ] && command -v scancel >/dev/null \
   && timeout 5 scontrol ping 2>/dev/null | grep -q 'is UP'; then
  jobs=$(timeout 10 squeue -h -o %i 2>/dev/null | tr '\n' ' ')
  if [ -n "${jobs// /}" ]; then
    log "cancelling jobs: $jobs"
    # shellcheck disable=SC2086
    timeout 10 scancel $jobs >/dev/null 2>&1 || true
    for _ in $(seq $((DOWN_TIMEOUT * 2))); do
      [ -z "$(timeout 5 squeue -h -o %i 2>/dev/null)" ] && break
      sleep 0.5
    done
  fi
fi
# 2. slurmd and slurmctld together (each takes ~2 s to exit on TERM).
term "$BASE/run/slurmd.pid" slurmd
term "$BASE/run/slurmctld.pid" slurmctld
reap
# 3. Any slurmstepd still serving a socket in OUR SlurmdSpoolDir is ours;
#    slurmstepd blocks SIGTERM, so KILL it and what it still runs.
spool=$BASE/state/slurmd
for pid in $(ss -xlpn 2>/dev/null | grep -F "$spool/" | grep -o 'pid=[0-9]*' | cut -d= -f2 | sort -u); do
  [ "$(cat /proc/"$pid"/comm 2>/dev/null)" = slurmstepd ] || continue
  kids=$(descendants "$pid" | tr '\n' ' ')
  log "killing leftover slurmstepd $pid (children: ${kids:-none})"
  # shellcheck disable=SC2086
  kill -KILL "$pid" $kids 2>/dev/null || true
done

# munged: only if up.sh started it.
if [ -f "$BASE/run/munge.started-by-up" ]; then
  term /run/munge/munged.pid munged
  reap
  rm -f "$BASE/run/munge.started-by-up"
fi

if [ "${DOWN_PURGE:-0}" = 1 ]; then rm -rf "$BASE"; log "removed $BASE"; fi
log "done"
exit 0
