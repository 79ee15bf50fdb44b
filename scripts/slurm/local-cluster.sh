#!/usr/bin/env bash
# A one-node Slurm cluster on this machine, for testing scripts/slurm/submit.sh (and
# anything else that talks to sbatch) without a real cluster.
#
#   local-cluster.sh up DIR     start munged, slurmctld and slurmd; wait until the node is idle
#   local-cluster.sh down DIR   stop the daemons `up DIR` started (by the PIDs recorded in DIR)
#   local-cluster.sh env DIR    print the `export SLURM_CONF=…` line the clients need
#
# It uses the distribution's packages (Debian/Ubuntu: munge slurmctld slurmd slurm-client)
# and touches no system-wide configuration: the munge key, a generated slurm.conf, all
# state, spool, log, socket and pid files live under DIR, and every daemon is pointed there
# by its command line (munged --key-file/--socket/--pid-file/…, slurmctld and slurmd -f
# DIR/slurm.conf); the clients find the configuration through SLURM_CONF and the munge
# socket through AuthInfo in slurm.conf. Nothing is written outside DIR. munged wants every
# directory above its socket to be searchable by all, so `up` does `chmod go+x DIR`.
#
# The node is `hostname -s` at 127.0.0.1 with CPUs = nproc, in one partition `local`;
# there is no accounting, proctrack/linuxproc and task/none (no cgroup plugin, so no
# cgroup.conf is read and it runs in a container). The daemons run as the user who calls
# `up`: as root, jobs run as whoever submits them; as an ordinary user (tried as `nobody`),
# only that user's jobs run.
#
# Environment: LOCAL_SLURM_TIMEOUT (seconds `up` waits for the node, default 60),
# LOCAL_SLURM_CTLD_PORT / LOCAL_SLURM_D_PORT (default 16817 / 16818, away from the 6817 /
# 6818 of a real install on the same machine).
#
# `up` stops what it started when bring-up fails, after showing the logs' tails. `down`
# cancels the jobs still queued or running, stops slurmd, slurmctld and munged by the PIDs
# recorded in DIR (never by name; a PID that now belongs to another program is left
# alone), waits for each to exit, checks with ps that none is left, and is safe to call
# twice or after a failed `up`.
set -euo pipefail

die() {
  echo "local-cluster.sh: $*" >&2
  exit 1
}

usage() {
  sed -n '2,7p' "$0" | sed 's/^# \{0,1\}//' >&2
  exit 2
}

[ $# -eq 2 ] || usage
cmd=$1
dir=$2
ctld_port=${LOCAL_SLURM_CTLD_PORT:-16817}
d_port=${LOCAL_SLURM_D_PORT:-16818}

# The daemons, in the order `up` starts them.
daemons=(munged slurmctld slurmd)

pid_file() {
  echo "$dir/run/$1.pid"
}

# The PID recorded for daemon $1 if that process is alive and still is that daemon of this
# DIR (its command line names a file in DIR: another cluster's daemon that got the PID is
# not ours).
live_pid() {
  local f pid comm args
  f=$(pid_file "$1")
  [ -s "$f" ] || return 1
  pid=$(tr -dc '0-9' <"$f")
  [ -n "$pid" ] || return 1
  comm=$(ps -o comm= -p "$pid" 2>/dev/null) || return 1
  [ "$comm" = "$1" ] || return 1
  args=$(ps -o args= -p "$pid" 2>/dev/null) || return 1
  case $args in
    *"$dir/"*) echo "$pid" ;;
    *) return 1 ;;
  esac
}

tails() {
  local f
  for f in "$dir"/log/*.log; do
    [ -f "$f" ] || continue
    echo "---- last lines of $f" >&2
    tail -n 25 "$f" >&2
  done
}

# Sends SIGTERM to the live ones of daemons "$@" and waits for them to exit (SIGKILL after
# 20 s); appends to `left` the ones still there after that.
stop_group() {
  local d pid pids=() names=() deadline k
  for d in "$@"; do
    pid=$(live_pid "$d") || continue
    kill -TERM "$pid" 2>/dev/null || true
    pids+=("$pid")
    names+=("$d")
  done
  for k in "${!pids[@]}"; do
    pid=${pids[k]}
    d=${names[k]}
    deadline=$((SECONDS + 20))
    while ps -p "$pid" >/dev/null 2>&1 && [ $SECONDS -lt $deadline ]; do
      sleep 0.1
    done
    if ps -p "$pid" >/dev/null 2>&1; then
      echo "local-cluster.sh: $d (pid $pid) ignored SIGTERM for 20 s; sending SIGKILL" >&2
      kill -KILL "$pid" 2>/dev/null || true
      sleep 1
    fi
    if ps -p "$pid" >/dev/null 2>&1; then
      left+=("$d (pid $pid)")
    else
      echo "stopped $d (pid $pid)" >&2
    fi
  done
}

# Stops every daemon recorded in DIR that is still running.
stop_all() {
  local deadline
  left=()
  if [ -f "$dir/slurm.conf" ] && live_pid slurmctld >/dev/null; then
    # Jobs still queued or running would leave slurmstepd processes behind.
    SLURM_CONF="$dir/slurm.conf" scancel --quiet --user="$(id -un)" 2>/dev/null || true
    deadline=$((SECONDS + 15))
    while [ -n "$(SLURM_CONF="$dir/slurm.conf" squeue -h -o %i 2>/dev/null)" ] &&
      [ $SECONDS -lt $deadline ]; do
      sleep 0.5
    done
  fi
  # slurmd and slurmctld together (each takes a second or two to save its state and go),
  # then munged, which they use until they exit.
  stop_group slurmd slurmctld
  stop_group munged
  [ ${#left[@]} -eq 0 ] || die "still running after SIGKILL: ${left[*]}"
}

# Shows the logs' tails, stops what was started and exits with the message "$*".
fail() {
  echo "local-cluster.sh: $*" >&2
  tails
  stop_all || true
  exit 1
}

need() {
  local missing=() c
  for c in "$@"; do
    command -v "$c" >/dev/null 2>&1 || missing+=("$c")
  done
  [ ${#missing[@]} -eq 0 ] ||
    die "not found: ${missing[*]} (Debian/Ubuntu: apt-get install munge slurmctld slurmd slurm-client)"
}

# Fails if something already listens on TCP port $1 of 127.0.0.1 (the daemon could not
# bind it).
port_free() {
  if (exec 3<>"/dev/tcp/127.0.0.1/$1") 2>/dev/null; then
    die "port $1 is in use (another cluster?); set LOCAL_SLURM_CTLD_PORT / LOCAL_SLURM_D_PORT"
  fi
}

write_conf() {
  local node=$1 cpus=$2 user=$3
  cat >"$dir/slurm.conf" <<EOF
# Generated by scripts/slurm/local-cluster.sh: a one-node test cluster, everything under
# $dir.
ClusterName=gaitfind-local
SlurmctldHost=$node(127.0.0.1)
SlurmctldPort=$ctld_port
SlurmdPort=$d_port
SlurmUser=$user
SlurmdUser=$user
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$dir/run/munge.socket
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/run/slurmctld.pid
SlurmdPidFile=$dir/run/slurmd.pid
SlurmctldLogFile=$dir/log/slurmctld.log
SlurmdLogFile=$dir/log/slurmd.log
SlurmctldDebug=info
SlurmdDebug=info
PlugStackConfig=$dir/plugstack.conf
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
MpiDefault=none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
ReturnToService=2
MailProg=/bin/true
NodeName=$node NodeAddr=127.0.0.1 CPUs=$cpus State=UNKNOWN
PartitionName=local Nodes=$node Default=YES MaxTime=INFINITE State=UP
EOF
  # No SPANK plugins (instead of whatever /etc/slurm/plugstack.conf lists).
  : >"$dir/plugstack.conf"
}

# Starts daemon $1 with the command line "${@:2}" (which forks into the background and
# writes the pid file) and waits for the pid file to name a live process.
start() {
  local d=$1 deadline=$((SECONDS + 20))
  shift
  "$@" </dev/null >>"$dir/log/$d.log" 2>&1 || fail "$d failed to start: $*"
  while ! live_pid "$d" >/dev/null; do
    [ $SECONDS -lt $deadline ] || fail "$d did not start (no live pid in $(pid_file "$d") after 20 s)"
    sleep 0.1
  done
}

# Waits up to $LOCAL_SLURM_TIMEOUT seconds for the node to be idle, failing as soon as a
# daemon exits.
wait_idle() {
  local node=$1 timeout=${LOCAL_SLURM_TIMEOUT:-60} state="" d
  local deadline=$((SECONDS + timeout))
  while [ $SECONDS -lt $deadline ]; do
    for d in "${daemons[@]}"; do
      live_pid "$d" >/dev/null || fail "$d exited during start-up (its log is below)"
    done
    state=$(SLURM_CONF="$dir/slurm.conf" sinfo -h -N -n "$node" -o %T 2>/dev/null || true)
    [ "$state" = idle ] && return 0
    sleep 0.25
  done
  fail "node $node not idle after $timeout s (sinfo says '${state:-nothing}')"
}

up() {
  need munged mungekey munge unmunge slurmctld slurmd sinfo squeue scancel
  local d pid node cpus user
  for d in "${daemons[@]}"; do
    if pid=$(live_pid "$d"); then
      die "$d (pid $pid) of $dir is already running; run 'down $dir' first"
    fi
  done
  port_free "$ctld_port"
  port_free "$d_port"
  node=$(hostname -s)
  cpus=$(nproc)
  user=$(id -un)
  mkdir -p "$dir"/{run,log,state,spool}
  dir=$(cd "$dir" && pwd -P)
  chmod go+x "$dir"
  chmod 700 "$dir/state" "$dir/spool"
  rm -f "$dir"/run/*.pid
  write_conf "$node" "$cpus" "$user"
  [ -f "$dir/run/munge.key" ] || mungekey --create --keyfile="$dir/run/munge.key"
  start munged munged --key-file="$dir/run/munge.key" --socket="$dir/run/munge.socket" \
    --pid-file="$dir/run/munged.pid" --log-file="$dir/log/munged.log" \
    --seed-file="$dir/run/munged.seed"
  munge -n -S "$dir/run/munge.socket" | unmunge -S "$dir/run/munge.socket" >/dev/null ||
    fail "munge credentials do not round-trip through $dir/run/munge.socket"
  export SLURM_CONF="$dir/slurm.conf"
  start slurmctld slurmctld -f "$SLURM_CONF"
  start slurmd slurmd -f "$SLURM_CONF" -N "$node"
  wait_idle "$node"
  echo "cluster up: node $node ($cpus CPUs), munged $(live_pid munged)," \
    "slurmctld $(live_pid slurmctld), slurmd $(live_pid slurmd)" >&2
  echo "export SLURM_CONF=$SLURM_CONF"
}

case $cmd in
  up) up ;;
  down)
    if [ -d "$dir" ]; then
      dir=$(cd "$dir" && pwd -P)
      stop_all
    fi
    ;;
  env)
    [ -f "$dir/slurm.conf" ] || die "no $dir/slurm.conf: run 'up $dir' first"
    echo "export SLURM_CONF=$(cd "$dir" && pwd -P)/slurm.conf"
    ;;
  *) usage ;;
esac
