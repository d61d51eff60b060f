#!/usr/bin/env bash
# A real single-node Slurm on this machine, for the Slurm tests (tests/python/test_slurm.py) and
# for trying `raylab slurm` out (README.md, "Running on a cluster"):
#
#   scripts/slurm-local.sh start     # munged, slurmctld and slurmd, as root; a few seconds
#   eval "$(scripts/slurm-local.sh env)"   # this shell's sbatch, squeue, ... now use it
#   scripts/slurm-local.sh status
#   scripts/slurm-local.sh stop      # stops the three daemons and removes the folder
#
# Everything lives under one folder, $RAYLAB_SLURM_LOCAL (default /tmp/raylab-slurm-local): a
# munge key and socket of its own (any system munged is left alone), slurm.conf, the state,
# the spool and every log. The daemons listen on free ports of 127.0.0.1 only; the node is
# this host under the name `slurmd -C` reports, with the CPUs it finds. No cgroups
# (proctrack/linuxproc, task/none) and no accounting (squeue shows finished jobs for
# MinJobAge = 1 hour, which is what `raylab slurm status` reads where sacct has nothing).
#
# Exit status: 0 done, 1 a daemon failed to start (the message quotes its log), 3 Slurm cannot
# run here at all (not root, or slurm-wlm / munge not installed): the tests skip on 3 alone.
set -euo pipefail

dir=${RAYLAB_SLURM_LOCAL:-${TMPDIR:-/tmp}/raylab-slurm-local}
conf=$dir/slurm.conf
me=slurm-local

say() { echo "$me: $*" >&2; }
cannot() {
  say "$*"
  exit 3
}

pid_alive() { [[ -s $1 ]] && kill -0 "$(cat "$1")" 2>/dev/null; }

running() {
  [[ -f $conf ]] && pid_alive "$dir/munged.pid" && pid_alive "$dir/slurmctld.pid" &&
    pid_alive "$dir/slurmd.pid"
}

# A TCP port nothing listens on, on 127.0.0.1 (the kernel picks it).
free_port() {
  /usr/bin/python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'
}

log_tail() {
  if [[ -f $1 ]]; then
    echo "--- last lines of $1:" >&2
    tail -n 15 "$1" >&2
  fi
}

# Waits up to $2 tenths of a second for the command $1 to succeed.
wait_for() {
  local i
  for ((i = 0; i < $2; ++i)); do
    if eval "$1" >/dev/null 2>&1; then return 0; fi
    sleep 0.1
  done
  return 1
}

check_can_run() {
  [[ $(id -u) -eq 0 ]] || cannot "needs root (slurmd starts each job as its user); run it with sudo"
  local missing=()
  for b in munged mungekey slurmctld slurmd sbatch squeue scontrol sinfo; do
    command -v "$b" >/dev/null 2>&1 || missing+=("$b")
  done
  ((${#missing[@]} == 0)) ||
    cannot "not installed: ${missing[*]} (Debian packages slurm-wlm, slurm-client and munge: scripts/install-deps.sh)"
}

write_conf() {
  local host cpus ctld_port slurmd_port
  # The node's name and CPUs as slurmd itself sees them, so that it registers without a fuss.
  host=$(slurmd -C | sed -n 's/^NodeName=\([^ ]*\).*/\1/p')
  cpus=$(slurmd -C | sed -n 's/.* CPUs=\([0-9]*\).*/\1/p')
  [[ -n $host && -n $cpus ]] || {
    say "slurmd -C did not say this node's name and CPUs:"
    slurmd -C >&2 || true
    exit 1
  }
  ctld_port=$(free_port)
  slurmd_port=$(free_port)
  while [[ $slurmd_port == "$ctld_port" ]]; do slurmd_port=$(free_port); done
  cat >"$conf" <<EOF
# Written by scripts/slurm-local.sh: a one-node Slurm on 127.0.0.1, state under $dir.
ClusterName=raylab-local
SlurmctldHost=$host(127.0.0.1)
SlurmctldPort=$ctld_port
SlurmdPort=$slurmd_port
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket=$dir/munge/munge.socket.2
CredType=cred/munge
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/log/slurmctld.log
SlurmdLogFile=$dir/log/slurmd.log
SlurmctldDebug=info
SlurmdDebug=info
# No cgroups: the CI machine and containers have none to give.
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
MpiDefault=none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SchedulerType=sched/backfill
SlurmdParameters=config_overrides
ReturnToService=2
# Finished jobs stay in squeue --states=all for an hour: without accounting, that is where
# their state is read.
MinJobAge=3600
KillWait=5
InactiveLimit=0
SlurmctldTimeout=30
SlurmdTimeout=30
MaxArraySize=10001
NodeName=$host NodeAddr=127.0.0.1 CPUs=$cpus State=UNKNOWN
PartitionName=local Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF
  echo "$host" >"$dir/node"
}

start() {
  check_can_run
  if running; then
    say "already running ($conf)"
    return 0
  fi
  stop_daemons
  rm -rf "$dir"
  mkdir -p "$dir"/{munge,state,spool,log}
  chmod 700 "$dir/munge"
  mungekey --create --keyfile="$dir/munge/munge.key" --force >/dev/null 2>&1 ||
    dd if=/dev/urandom of="$dir/munge/munge.key" bs=1024 count=1 status=none
  chmod 400 "$dir/munge/munge.key"
  write_conf

  # --force: munged refuses a key under a world-writable /tmp without it, although the key's
  # own folder is private.
  if ! munged --force --socket="$dir/munge/munge.socket.2" --key-file="$dir/munge/munge.key" \
    --pid-file="$dir/munged.pid" --log-file="$dir/log/munged.log" \
    --seed-file="$dir/munge/munged.seed" 2>"$dir/log/munged.err"; then
    say "munged did not start:"
    cat "$dir/log/munged.err" >&2
    log_tail "$dir/log/munged.log"
    exit 1
  fi
  wait_for "[[ -S '$dir/munge/munge.socket.2' ]]" 50 || {
    say "munged did not open its socket"
    log_tail "$dir/log/munged.log"
    exit 1
  }

  export SLURM_CONF=$conf
  if ! slurmctld -f "$conf" -i 2>"$dir/log/slurmctld.err" || ! wait_for "scontrol ping | grep -q UP" 150; then
    say "slurmctld did not start:"
    cat "$dir/log/slurmctld.err" >&2
    log_tail "$dir/log/slurmctld.log"
    stop_daemons
    exit 1
  fi
  if ! slurmd -f "$conf" -N "$(cat "$dir/node")" 2>"$dir/log/slurmd.err" ||
    ! wait_for "sinfo -h -o %T | grep -Eq '^idle'" 200; then
    say "slurmd did not start or its node did not come up:"
    cat "$dir/log/slurmd.err" >&2
    sinfo -N -l >&2 || true
    log_tail "$dir/log/slurmd.log"
    log_tail "$dir/log/slurmctld.log"
    stop_daemons
    exit 1
  fi
  say "started: node $(cat "$dir/node"), $(sinfo -h -o %c) CPUs, partition local"
  echo "export SLURM_CONF=$conf"
}

# Each daemon by the pid it wrote, never by name: another Slurm may be running here. All three
# are asked at once (slurmctld takes a few seconds to save its state), then killed if need be.
stop_daemons() {
  local name pid pids=() i
  for name in slurmd slurmctld munged; do
    [[ -s $dir/$name.pid ]] || continue
    pid=$(cat "$dir/$name.pid")
    if kill -0 "$pid" 2>/dev/null; then
      kill -TERM "$pid" 2>/dev/null || true
      pids+=("$pid")
    fi
  done
  for pid in "${pids[@]}"; do
    for ((i = 0; i < 100; ++i)); do
      kill -0 "$pid" 2>/dev/null || break
      sleep 0.1
    done
    if kill -0 "$pid" 2>/dev/null; then kill -KILL "$pid" 2>/dev/null || true; fi
  done
  rm -f "$dir"/{slurmd,slurmctld,munged}.pid
}

stop() {
  # Jobs still queued or running end with this Slurm (it is ours alone), so that no job's
  # processes outlive it.
  if running; then
    export SLURM_CONF=$conf
    local jobs
    jobs=$(squeue --noheader --format=%A 2>/dev/null | sort -u | tr '\n' ' ')
    if [[ -n ${jobs// /} ]]; then
      # shellcheck disable=SC2086
      scancel $jobs 2>/dev/null || true
      wait_for "[[ -z \$(squeue --noheader --format=%A 2>/dev/null) ]]" 100 || true
    fi
  fi
  stop_daemons
  rm -rf "$dir"
  say "stopped"
}

status() {
  if running; then
    export SLURM_CONF=$conf
    say "running: $conf"
    sinfo
    squeue --states=all
  else
    say "not running ($dir)"
    return 1
  fi
}

case ${1:-} in
  start) start ;;
  stop) stop ;;
  status) status ;;
  env)
    running || {
      say "not running: start it with $0 start"
      exit 1
    }
    echo "export SLURM_CONF=$conf"
    ;;
  *)
    echo "usage: $0 start|stop|status|env" >&2
    exit 2
    ;;
esac
