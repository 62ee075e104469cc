#!/usr/bin/env bash
# Bring up a one-node Slurm cluster (slurmctld + slurmd [+ munged]) on this host,
# without systemd and without cgroups, for `jamming run --executor slurm` in CI.
# The settings are those a single host without systemd or cgroups needs
# (cgroup-free plugins, proctrack/linuxproc, state under SLURM_BASE).
# Idempotent: re-running with the daemons already up only re-checks them.
# Bounded in time: every wait has a timeout.
#
# Env knobs:
#   SLURM_BASE   where config/state/logs/pidfiles live (default: /tmp/jslurm; keep it
#                short: slurmstepd's unix socket paths live under it, 108-byte limit)
#   SLURM_AUTH   munge (default) or none  (none => AuthType=auth/none, no munged)
#   SLURM_NODE   node name (default: short hostname)
#   UP_TIMEOUT   seconds to wait for each daemon (default 60)
#
# After it succeeds:  source "$SLURM_BASE/env.sh"   (exports SLURM_CONF)
set -euo pipefail

BASE=${SLURM_BASE:-/tmp/jslurm}
AUTH=${SLURM_AUTH:-munge}
NODE=${SLURM_NODE:-$(hostname -s)}
UP_TIMEOUT=${UP_TIMEOUT:-60}
CONF=$BASE/etc/slurm.conf
export SLURM_CONF=$CONF

now() { date +%s.%N; }
since() { awk -v a="$1" -v b="$(now)" 'BEGIN{printf "%.2f", b-a}'; }
log() { echo "[up.sh] $*"; }
die() { echo "[up.sh] ERROR: $*" >&2; exit 1; }
# alive PIDFILE: pid exists, is not a zombie (kill -0 succeeds on zombies) and
# is the daemon named by the pidfile (guards against a reused pid).
alive() {
  local st pid
  [ -s "$1" ] || return 1
  pid=$(cat "$1")
  [ "$(cat /proc/"$pid"/comm 2>/dev/null)" = "$(basename "$1" .pid)" ] || return 1
  st=$(sed 's/.*) //' /proc/"$pid"/stat 2>/dev/null | cut -d' ' -f1) || return 1
  [ -n "$st" ] && [ "$st" != Z ]
}

T_ALL=$(now)

# ---------------------------------------------------------------- 1. install
T=$(now)
need=()
command -v slurmctld >/dev/null || need+=(slurmctld)
command -v slurmd    >/dev/null || need+=(slurmd)
command -v sbatch    >/dev/null || need+=(slurm-client)
if [ "$AUTH" = munge ]; then command -v munged >/dev/null || need+=(munge); fi
if [ ${#need[@]} -gt 0 ]; then
  log "installing: ${need[*]}"
  export DEBIAN_FRONTEND=noninteractive
  # Waits up to 300 s for a dpkg lock held by someone else (seen in practice).
  timeout 300 apt-get -o DPkg::Lock::Timeout=240 update -qq
  # The packages' postinst calls invoke-rc.d start; on this image the Docker-style
  # /usr/sbin/policy-rc.d denies it. We start the daemons ourselves below.
  # (slurmctld Depends: munge, so munge is installed even with SLURM_AUTH=none.)
  timeout 600 apt-get -o DPkg::Lock::Timeout=240 install -y -qq --no-install-recommends \
    "${need[@]}" >/dev/null
  log "install took $(since "$T") s"
else
  log "packages already installed"
fi

mkdir -p "$BASE"/{etc,state/ctld,state/slurmd,log,run}
# slurmstepd listens on $BASE/state/slurmd/<node>_<job>.<step> (unix socket,
# 108-byte path limit): keep SLURM_BASE short.
[ ${#BASE} -le 60 ] || log "WARNING: SLURM_BASE is ${#BASE} chars; step socket paths may exceed 108 bytes"

# ---------------------------------------------------------------- 2. config
# Hardware seen by slurmd; fall back to nproc.
CPUS=$(nproc)
HW=$(slurmd -C 2>/dev/null | head -1 || true)
MEM=$(sed -n 's/.*RealMemory=\([0-9]*\).*/\1/p' <<<"$HW"); MEM=${MEM:-1000}
CTLD_HOST=$(hostname -s)
if [ "$AUTH" = none ]; then
  AUTHLINES=$'AuthType=auth/none\nCredType=cred/none'
else
  AUTHLINES=$'AuthType=auth/munge\nCredType=cred/munge'
fi
NEWCONF=$(cat <<EOF
# written by up.sh -- one-node, no systemd, no cgroups
ClusterName=ci
SlurmctldHost=${CTLD_HOST}(127.0.0.1)
SlurmUser=root
SlurmdUser=root
SlurmctldPort=6817
SlurmdPort=6818
${AUTHLINES}
StateSaveLocation=$BASE/state/ctld
SlurmdSpoolDir=$BASE/state/slurmd
SlurmctldPidFile=$BASE/run/slurmctld.pid
SlurmdPidFile=$BASE/run/slurmd.pid
SlurmctldLogFile=$BASE/log/slurmctld.log
SlurmdLogFile=$BASE/log/slurmd.log
SlurmctldDebug=info
SlurmdDebug=info
# cgroup-free plugins
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
# jobcomp/filetxt: one line per finished job (sacct needs slurmdbd, not set up)
JobCompType=jobcomp/filetxt
JobCompLoc=$BASE/log/jobcomp.txt
MpiDefault=none
SwitchType=switch/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SchedulerType=sched/backfill
# default batch_sched_delay=3 s delays start of each submitted batch job
SchedulerParameters=batch_sched_delay=0
# a job whose afterok dependency failed is cancelled instead of pending forever
# (Reason=DependencyNeverSatisfied). In 22.05 this lives here, not in
# SchedulerParameters (accepted there but has no effect).
DependencyParameters=kill_invalid_depend
MailProg=/bin/true
ReturnToService=2
MinJobAge=600
InactiveLimit=0
KillWait=5
SlurmdTimeout=60
NodeName=${NODE} NodeAddr=127.0.0.1 NodeHostname=$(hostname -s) CPUs=${CPUS} RealMemory=${MEM} State=UNKNOWN
PartitionName=debug Nodes=${NODE} Default=YES MaxTime=INFINITE State=UP OverSubscribe=NO
EOF
)
if [ ! -f "$CONF" ] || [ "$(cat "$CONF")" != "$NEWCONF" ]; then
  if alive "$BASE/run/slurmctld.pid" || alive "$BASE/run/slurmd.pid"; then
    die "config changed while daemons run; run down.sh first"
  fi
  printf '%s\n' "$NEWCONF" >"$CONF"
  log "wrote $CONF (CPUs=$CPUS RealMemory=$MEM node=$NODE auth=$AUTH)"
fi
# The Debian packages read /etc/slurm/plugstack.conf by default; harmless.
printf 'export SLURM_CONF=%q\n' "$CONF" >"$BASE/env.sh"

# ---------------------------------------------------------------- 3. munge
if [ "$AUTH" = munge ]; then
  T=$(now)
  if timeout 5 munge -n </dev/null 2>/dev/null | timeout 5 unmunge >/dev/null 2>&1; then
    log "munged already answering"
  else
    if [ ! -s /etc/munge/munge.key ]; then
      mungekey --create --keyfile=/etc/munge/munge.key
    fi
    chown munge:munge /etc/munge/munge.key; chmod 0600 /etc/munge/munge.key
    install -d -o munge -g munge -m 0755 /run/munge      # /run is empty after boot
    for d in /var/lib/munge /var/log/munge; do [ -d $d ] || install -d -o munge -g munge -m 0700 $d; done
    # munged forks and writes /run/munge/munged.pid itself. --force: start even
    # if a stale socket is left by a munged that was killed.
    runuser -u munge -- /usr/sbin/munged --force
    touch "$BASE/run/munge.started-by-up"
    ok=
    for _ in $(seq $((UP_TIMEOUT * 5))); do
      if timeout 5 munge -n </dev/null 2>/dev/null | timeout 5 unmunge >/dev/null 2>&1; then ok=1; break; fi
      sleep 0.2
    done
    [ -n "$ok" ] || die "munged did not answer within ${UP_TIMEOUT}s (see /var/log/munge/munged.log)"
    log "munged up in $(since "$T") s (pid $(cat /run/munge/munged.pid))"
  fi
fi

# ---------------------------------------------------------------- 4. slurmctld
T=$(now)
if alive "$BASE/run/slurmctld.pid"; then
  log "slurmctld already running (pid $(cat "$BASE/run/slurmctld.pid"))"
else
  # -c: clear saved jobs from an earlier run; -i: ignore unreadable state.
  slurmctld -f "$CONF" -c -i
  ok=
  for _ in $(seq $((UP_TIMEOUT * 5))); do
    if timeout 5 scontrol ping 2>/dev/null | grep -q 'is UP'; then ok=1; break; fi
    sleep 0.2
  done
  [ -n "$ok" ] || { tail -20 "$BASE/log/slurmctld.log" >&2; die "slurmctld not UP within ${UP_TIMEOUT}s"; }
  log "slurmctld up in $(since "$T") s (pid $(cat "$BASE/run/slurmctld.pid"))"
fi

# ---------------------------------------------------------------- 5. slurmd
T=$(now)
if alive "$BASE/run/slurmd.pid"; then
  log "slurmd already running (pid $(cat "$BASE/run/slurmd.pid"))"
else
  slurmd -f "$CONF" -N "$NODE"
fi
ok=
for _ in $(seq $((UP_TIMEOUT * 5))); do
  st=$(timeout 5 sinfo -h -n "$NODE" -o %t 2>/dev/null | head -1 || true)
  case "$st" in idle|mix|alloc) ok=1; break;; esac
  sleep 0.2
done
if [ -z "$ok" ]; then
  tail -20 "$BASE/log/slurmd.log" >&2
  timeout 5 scontrol show node "$NODE" >&2 || true
  die "node $NODE not idle within ${UP_TIMEOUT}s (state: ${st:-?})"
fi
log "slurmd up, node $NODE state=$st in $(since "$T") s (pid $(cat "$BASE/run/slurmd.pid"))"
log "cluster ready in $(since "$T_ALL") s total; use: source $BASE/env.sh"
