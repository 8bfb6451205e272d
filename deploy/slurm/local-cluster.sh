#!/usr/bin/env bash
# A private one-node Slurm cluster on this machine from Debian's packages (munge, slurmctld, slurmd),
# for trying deploy/slurm/phongrt-array.sbatch without a real cluster. Everything it writes is in one
# state folder (slurm.conf, the munge key and socket, pid files, spool, state and logs): it never
# writes /etc/slurm or /etc/munge, never touches daemons it did not start, and refuses to start when
# its ports are taken (a cluster this script did not start runs there). No systemd needed (the
# daemons are started directly, so it also works in a container). Run as root.
#
#   sudo deploy/slurm/local-cluster.sh [--dir DIR]            # start (install if missing), wait for the node
#   sudo deploy/slurm/local-cluster.sh [--dir DIR] --stop     # stop slurmd, slurmctld and munged again
#   sudo deploy/slurm/local-cluster.sh [--dir DIR] --stop slurmd slurmctld   # stop only these
#   deploy/slurm/local-cluster.sh [--dir DIR] --running      # the daemons that are up, one a line
#   deploy/slurm/local-cluster.sh --help
#
# Then point Slurm's commands at it: export SLURM_CONF=DIR/slurm.conf (the start prints it).
#
# Environment: LOCAL_SLURM_DIR (default /var/tmp/phongrt-local-cluster) is the state folder, --dir
# wins over it; LOCAL_SLURM_PORTS="CTLD SLURMD" the two TCP ports (default "6817 6818", Slurm's own);
# LOCAL_SLURM_INSTALL=0 never runs apt-get (fails instead when a package is missing).
#
# Idempotent: a second start with the cluster up changes nothing; one after a reboot (or a killed
# daemon) starts what is missing. The start checks that every daemon is still alive once the node
# takes jobs, and says which one died (with its log's end) when one did.
#
# The node is this host with the CPUs and memory `slurmd -C` reports, named phongrt-local, in
# partition `local`. Process tracking is proctrack/linuxproc and task/none: no cgroups, which
# containers often lack. Jobs share the node's cores (select/cons_tres, CR_Core).
set -euo pipefail

say() { echo "local-cluster: $*" >&2; }
usage() { sed -n '2,/^set -euo/{/^set -euo/d;s/^# \{0,1\}//;p}' "$0"; }

dir=${LOCAL_SLURM_DIR:-/var/tmp/phongrt-local-cluster}
action=start
names=()
while [ $# -gt 0 ]; do
  case "$1" in
    -h | --help) usage; exit 0 ;;
    --dir) [ $# -ge 2 ] || { say "--dir needs a folder"; exit 2; }; dir=$2; shift 2 ;;
    --dir=*) dir=${1#--dir=}; shift ;;
    --stop) action=stop; shift ;;
    --running) action=running; shift ;;
    slurmd | slurmctld | munged)
      [ "$action" = stop ] || { say "$1: a daemon name is only for --stop (see --help)"; exit 2; }
      names+=("$1"); shift ;;
    *) say "unknown argument '$1' (see --help)"; exit 2 ;;
  esac
done
case "$dir" in /*) ;; *) dir=$PWD/$dir ;; esac
read -r ctld_port slurmd_port <<<"${LOCAL_SLURM_PORTS:-6817 6818}"
conf=$dir/slurm.conf
node=phongrt-local
daemons=(slurmd slurmctld munged)

# Each daemon is known by its pid file in $dir (never by name, so other processes are left alone).
pidfile() { echo "$dir/run/$1.pid"; }
# Whether process $1 lives: it exists and is not a zombie (a killed daemon whose parent has not
# reaped it still answers kill -0).
alive() {
  local state
  state=$(sed -n 's/^[^)]*) \([A-Za-z]\).*/\1/p' "/proc/$1/stat" 2>/dev/null) || return 1
  [ -n "$state" ] && [ "$state" != Z ] && [ "$state" != X ]
}
pid_of() {
  local f pid
  f=$(pidfile "$1")
  [ -s "$f" ] || return 1
  pid=$(cat "$f")
  [ -n "$pid" ] && alive "$pid" && [ "$(cat "/proc/$pid/comm" 2>/dev/null)" = "$1" ] \
    && echo "$pid"
}
running() { pid_of "$1" >/dev/null; }
stop() {
  local pid
  pid=$(pid_of "$1") || return 0
  kill -TERM "$pid" 2>/dev/null || true
  for _ in $(seq 100); do alive "$pid" || { rm -f "$(pidfile "$1")"; return 0; }; sleep 0.1; done
  say "$1 (pid $pid) did not stop in 10 s"
  return 1
}
# Whether something listens on TCP port $1 (any address), from /proc/net/tcp{,6}.
port_in_use() {
  local hex
  hex=$(printf '%04X' "$1")
  awk -v p=":$hex" 'NR > 1 && $4 == "0A" && substr($2, length($2) - 4) == p { f = 1 } END { exit !f }' \
    /proc/net/tcp /proc/net/tcp6 2>/dev/null
}

if [ "$action" = running ]; then
  for d in "${daemons[@]}"; do running "$d" && echo "$d"; done
  exit 0
fi

if [ "$(id -u)" != 0 ]; then
  say "must run as root (it starts munged, slurmctld and slurmd)"
  exit 2
fi

if [ "$action" = stop ]; then
  [ ${#names[@]} -gt 0 ] || names=("${daemons[@]}")
  # In this order whatever order they were named in: slurmd, slurmctld, then munged.
  failed=0
  for d in "${daemons[@]}"; do
    for want in "${names[@]}"; do [ "$d" = "$want" ] && { stop "$d" || failed=1; }; done
  done
  say "stopped: ${names[*]} (of $dir)"
  exit $failed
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

# 2. Someone else's cluster on our ports: refuse to take it over (the daemons we started are known by
# their pid files; a port held while ours are down is another cluster's).
for pair in "slurmctld $ctld_port" "slurmd $slurmd_port"; do
  read -r d port <<<"$pair"
  if ! running "$d" && port_in_use "$port"; then
    say "TCP port $port (for $d) is in use by a process this script did not start: a Slurm cluster already runs here"
    say "refusing to take it over; give other ports (LOCAL_SLURM_PORTS=\"CTLD SLURMD\") for a private cluster beside it"
    exit 1
  fi
done

# 3. munge: a private key, socket and daemon.
mkdir -p "$dir/munge" "$dir/run" "$dir/log" "$dir/spool/slurmctld" "$dir/spool/slurmd"
chmod 700 "$dir/munge"
if [ ! -s "$dir/munge/munge.key" ]; then
  dd if=/dev/urandom of="$dir/munge/munge.key" bs=1024 count=1 status=none
fi
chmod 400 "$dir/munge/munge.key"
socket=$dir/munge/munge.socket
munge_ok() { munge -S "$socket" -n </dev/null 2>/dev/null | unmunge -S "$socket" >/dev/null 2>&1; }
if ! running munged || ! munge_ok; then
  stop munged
  say "starting munged"
  # --force: the state folder may lie below a world-writable /tmp.
  munged --force --key-file="$dir/munge/munge.key" --socket="$socket" \
    --pid-file="$(pidfile munged)" --log-file="$dir/log/munged.log" --seed-file="$dir/munge/munged.seed"
  for _ in $(seq 50); do munge_ok && break; sleep 0.1; done
fi

# 4. slurm.conf (rewritten, and the daemons restarted, only when it changes).
host=$(hostname -s)
hw=$(slurmd -C | head -1)                  # NodeName=HOST CPUs=... RealMemory=...
# The loopback address, so that nothing depends on this host's name resolving.
hw=${hw/NodeName=* CPUs=/NodeName=$node NodeHostname=$host NodeAddr=127.0.0.1 Port=$slurmd_port CPUs=}
want=$(cat <<EOF
# One-node cluster written by phongrt's deploy/slurm/local-cluster.sh (state in $dir).
ClusterName=phongrt-local
SlurmctldHost=$host(127.0.0.1)
SlurmctldPort=$ctld_port
SlurmdPort=$slurmd_port
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$socket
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
SlurmctldPidFile=$(pidfile slurmctld)
SlurmdPidFile=$(pidfile slurmd)
StateSaveLocation=$dir/spool/slurmctld
SlurmdSpoolDir=$dir/spool/slurmd
SlurmctldLogFile=$dir/log/slurmctld.log
SlurmdLogFile=$dir/log/slurmd.log
SlurmctldTimeout=30
SlurmdTimeout=30
InactiveLimit=0
MinJobAge=300
KillWait=10
$hw State=UNKNOWN
PartitionName=local Nodes=$node Default=YES MaxTime=INFINITE State=UP
EOF
)
if [ ! -f "$conf" ] || [ "$(cat "$conf")" != "$want" ]; then
  say "writing $conf"
  printf '%s\n' "$want" >"$conf.tmp"
  mv "$conf.tmp" "$conf"
  stop slurmd
  stop slurmctld
fi

# 5. Daemons.
export SLURM_CONF=$conf
if ! running slurmctld; then
  say "starting slurmctld"
  slurmctld -f "$conf"
fi
for _ in $(seq 100); do scontrol -Q ping 2>/dev/null | grep -q UP && break; sleep 0.2; done
if ! running slurmd; then
  say "starting slurmd"
  slurmd -f "$conf" -N "$node"
fi

# What truly runs: every daemon alive, or which one died and why.
check_alive() {
  local d dead=0
  for d in munged slurmctld slurmd; do
    if ! running "$d"; then
      dead=1
      say "$d is not running; the end of its log ($dir/log/$d.log):"
      tail -n 5 "$dir/log/$d.log" 2>/dev/null | sed 's/^/  /' >&2 || true
    fi
  done
  return $dead
}

# 6. Wait for the node to take jobs (a node left DOWN or DRAIN by an earlier run is resumed).
state=
for i in $(seq 150); do
  check_alive >/dev/null 2>&1 || break
  state=$(sinfo -h -n "$node" -o '%T' 2>/dev/null | head -1 || true)
  case "$state" in
    idle* | mixed* | allocated* | completing*)
      sleep 0.5 # a daemon that dies at once after start-up has done so by now
      if check_alive; then
        say "up: node $node is $state; munged pid $(pid_of munged), slurmctld pid $(pid_of slurmctld) (port $ctld_port), slurmd pid $(pid_of slurmd) (port $slurmd_port)"
        say "use it with: export SLURM_CONF=$conf"
        exit 0
      fi
      exit 1
      ;;
    down* | drain* | fail*)
      [ $((i % 10)) = 1 ] && scontrol update NodeName="$node" State=RESUME 2>/dev/null || true
      ;;
  esac
  sleep 0.2
done
check_alive || exit 1
say "the node did not come up (state: ${state:-unknown}); see $dir/log/slurmd.log and slurmctld.log"
exit 1
