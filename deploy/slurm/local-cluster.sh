#!/usr/bin/env bash
# Starts a one-node Slurm cluster on this machine from Debian's packages (munge, slurmctld, slurmd),
# for trying deploy/slurm/phongrt-array.sbatch without a real cluster. Run as root. Idempotent: a
# second run with the cluster up changes nothing; one after a reboot (or a killed daemon) starts what
# is missing. No systemd needed (the daemons are started directly, so it also works in a container).
#
#   sudo deploy/slurm/local-cluster.sh            # install if missing, configure, start, wait for the node
#   sudo deploy/slurm/local-cluster.sh --stop     # stop slurmd, slurmctld and munged again
#   sudo deploy/slurm/local-cluster.sh --stop slurmd slurmctld   # stop only these
#   deploy/slurm/local-cluster.sh --running       # print the daemons that are up, one per line
#
# Environment: LOCAL_SLURM_INSTALL=0 never runs apt-get (fails instead when a package is missing);
# LOCAL_SLURM_CONF (default /etc/slurm/slurm.conf) is where the configuration goes.
#
# The node is this host with the CPUs and memory `slurmd -C` reports, in partition `local`. Process
# tracking is proctrack/linuxproc and task/none: no cgroups, which containers often lack. Jobs share
# the node's cores (select/cons_tres, CR_Core): each array task gets the CPUs it asks for.
set -euo pipefail

conf=${LOCAL_SLURM_CONF:-/etc/slurm/slurm.conf}
say() { echo "local-cluster: $*" >&2; }

# Each daemon is known by its pid file (never by name, so other processes are left alone).
pidfile() {
  case "$1" in
    munged) echo /run/munge/munged.pid ;;
    *) echo "/run/$1.pid" ;;
  esac
}
pid_of() {
  local f pid
  f=$(pidfile "$1")
  [ -s "$f" ] || return 1
  pid=$(cat "$f")
  [ -n "$pid" ] && kill -0 "$pid" 2>/dev/null && [ "$(cat "/proc/$pid/comm" 2>/dev/null)" = "$1" ] \
    && echo "$pid"
}
running() { pid_of "$1" >/dev/null; }
stop() {
  local pid
  pid=$(pid_of "$1") || return 0
  kill -TERM "$pid" 2>/dev/null || true
  for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || return 0; sleep 0.1; done
}

daemons=(slurmd slurmctld munged)

if [ "${1:-}" = "--running" ]; then
  for d in "${daemons[@]}"; do running "$d" && echo "$d"; done
  exit 0
fi

if [ "$(id -u)" != 0 ]; then
  say "must run as root (it writes $conf and starts munged, slurmctld and slurmd)"
  exit 2
fi

if [ "${1:-}" = "--stop" ]; then
  shift
  [ $# -gt 0 ] || set -- "${daemons[@]}"
  for d in "$@"; do
    case "$d" in
      slurmd | slurmctld | munged) ;;
      *) say "--stop: unknown daemon '$d' (known: ${daemons[*]})"; exit 2 ;;
    esac
  done
  # In this order whatever order they were named in: slurmd, slurmctld, then munged.
  for d in "${daemons[@]}"; do
    for want in "$@"; do [ "$d" = "$want" ] && stop "$d"; done
  done
  say "stopped: $*"
  exit 0
fi

# 1. Packages.
missing=()
command -v munged >/dev/null 2>&1 || missing+=(munge)
command -v slurmctld >/dev/null 2>&1 || missing+=(slurmctld)
command -v slurmd >/dev/null 2>&1 || missing+=(slurmd)
command -v sbatch >/dev/null 2>&1 || missing+=(slurm-client)
if [ ${#missing[@]} -gt 0 ]; then
  if [ "${LOCAL_SLURM_INSTALL:-1}" = 0 ] || ! command -v apt-get >/dev/null 2>&1; then
    say "missing: ${missing[*]} (Debian: apt-get install slurm-wlm munge)"
    exit 1
  fi
  say "installing slurm-wlm munge"
  apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq slurm-wlm munge >/dev/null
fi

# 2. munge: one key shared by every daemon and client (here one machine).
if [ ! -s /etc/munge/munge.key ]; then
  say "creating /etc/munge/munge.key"
  mkdir -p /etc/munge
  dd if=/dev/urandom of=/etc/munge/munge.key bs=1024 count=1 status=none
fi
chown munge:munge /etc/munge/munge.key 2>/dev/null || true
chmod 400 /etc/munge/munge.key
mkdir -p /run/munge /var/log/munge /var/lib/munge
chown munge:munge /run/munge /var/log/munge /var/lib/munge 2>/dev/null || true
if ! munge -n </dev/null 2>/dev/null | unmunge >/dev/null 2>&1; then
  stop munged
  say "starting munged"
  if id munge >/dev/null 2>&1; then
    su -s /bin/sh munge -c "munged --force" 2>/dev/null || munged --force
  else
    munged --force
  fi
  for _ in $(seq 50); do munge -n </dev/null 2>/dev/null | unmunge >/dev/null 2>&1 && break; sleep 0.1; done
fi

# 3. slurm.conf for this host (rewritten, and the daemons restarted, only when it changes).
host=$(hostname -s)
node=$(slurmd -C | head -1)                  # NodeName=HOST CPUs=... RealMemory=...
# The loopback address, so that nothing depends on this host's name resolving.
node=${node/NodeName=* CPUs=/NodeName=$host NodeAddr=127.0.0.1 CPUs=}
want=$(cat <<EOF
# One-node cluster written by phongrt's deploy/slurm/local-cluster.sh.
ClusterName=phongrt-local
SlurmctldHost=$host(127.0.0.1)
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SchedulerType=sched/backfill
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
MpiDefault=none
ReturnToService=2
SlurmctldPidFile=/run/slurmctld.pid
SlurmdPidFile=/run/slurmd.pid
StateSaveLocation=/var/spool/slurmctld
SlurmdSpoolDir=/var/spool/slurmd
SlurmctldLogFile=/var/log/slurm/slurmctld.log
SlurmdLogFile=/var/log/slurm/slurmd.log
SlurmctldTimeout=30
SlurmdTimeout=30
InactiveLimit=0
MinJobAge=300
KillWait=10
$node State=UNKNOWN
PartitionName=local Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF
)
mkdir -p "$(dirname "$conf")" /var/spool/slurmctld /var/spool/slurmd /var/log/slurm
changed=0
if [ ! -f "$conf" ] || [ "$(cat "$conf")" != "$want" ]; then
  say "writing $conf"
  printf '%s\n' "$want" >"$conf.tmp"
  mv "$conf.tmp" "$conf"
  changed=1
fi
if [ "$changed" = 1 ]; then
  stop slurmd
  stop slurmctld
fi

# 4. Daemons.
export SLURM_CONF=$conf
if ! running slurmctld; then
  say "starting slurmctld"
  slurmctld -f "$conf"
fi
for _ in $(seq 100); do scontrol -Q ping 2>/dev/null | grep -q UP && break; sleep 0.2; done
if ! running slurmd; then
  say "starting slurmd"
  slurmd -f "$conf"
fi

# 5. Wait for the node to take jobs (a node left DOWN or DRAIN by an earlier run is resumed).
for i in $(seq 150); do
  state=$(sinfo -h -n "$host" -o '%T' 2>/dev/null | head -1 || true)
  case "$state" in
    idle* | mixed* | allocated* | completing*)
      say "up: node $host is $state (SLURM_CONF=$conf)"
      exit 0
      ;;
    down* | drain* | fail*)
      [ $((i % 10)) = 1 ] && scontrol update NodeName="$host" State=RESUME 2>/dev/null || true
      ;;
  esac
  sleep 0.2
done
say "the node did not come up (state: ${state:-unknown}); see /var/log/slurm/slurmd.log and slurmctld.log"
exit 1
