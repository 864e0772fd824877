#!/usr/bin/env bash
# A real one-node Slurm cluster on this machine, for the sharding tests and
# for trying `tcs campaign slurm` locally.
#
#   scripts/slurm-local.sh up     install (Debian slurm-wlm, munge) if needed,
#                                 configure, start munged, slurmctld, slurmd,
#                                 wait until the node is idle
#   scripts/slurm-local.sh down   stop the daemons by their pid files
#
# Needs root and Debian's packages. No systemd or cgroups: process tracking
# by /proc (proctrack/linuxproc), no task plugin, no accounting.
set -euo pipefail

CONF_DIR=/etc/slurm
RUN_DIR=/run/tcs-slurm
SPOOL=/var/spool/tcs-slurm
LOG_DIR=/var/log/tcs-slurm

is_daemon() { # pidfile name: is the pid in the file really that daemon?
  local pid
  [ -f "$1" ] || return 1
  pid=$(cat "$1" 2>/dev/null) || return 1
  [ -n "$pid" ] && [ -r "/proc/$pid/comm" ] && [ "$(cat "/proc/$pid/comm")" = "$2" ]
}

stop() { # pidfile name
  if is_daemon "$1" "$2"; then
    local pid; pid=$(cat "$1")
    kill "$pid" 2>/dev/null || true
    for _ in $(seq 50); do [ -d "/proc/$pid" ] || break; sleep 0.1; done
    [ -d "/proc/$pid" ] && kill -9 "$pid" 2>/dev/null || true
  fi
  rm -f "$1"
}

up() {
  if ! command -v slurmctld >/dev/null || ! command -v munged >/dev/null || ! command -v sbatch >/dev/null; then
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends slurm-wlm munge >/dev/null
  fi
  local host node
  host=$(hostname -s)
  node=$(slurmd -C | head -n 1)
  mkdir -p "$CONF_DIR" "$RUN_DIR" "$SPOOL/ctld" "$SPOOL/d" "$LOG_DIR" /run/munge
  chown munge:munge /run/munge
  chmod 0755 /run/munge
  if [ ! -s /etc/munge/munge.key ]; then mungekey --create; fi
  chown munge:munge /etc/munge/munge.key
  chmod 0600 /etc/munge/munge.key
  cat > "$CONF_DIR/slurm.conf" <<CONF
ClusterName=tcs-local
SlurmctldHost=$host
SlurmUser=root
AuthType=auth/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SchedulerParameters=batch_sched_delay=0
MailProg=/bin/true
ReturnToService=2
SlurmctldPidFile=$RUN_DIR/slurmctld.pid
SlurmdPidFile=$RUN_DIR/slurmd.pid
StateSaveLocation=$SPOOL/ctld
SlurmdSpoolDir=$SPOOL/d
SlurmctldLogFile=$LOG_DIR/slurmctld.log
SlurmdLogFile=$LOG_DIR/slurmd.log
MinJobAge=300
$node State=UNKNOWN
PartitionName=local Nodes=$host Default=YES MaxTime=INFINITE State=UP
CONF
  if ! is_daemon /run/munge/munged.pid munged; then
    rm -f /run/munge/munged.pid
    su -s /bin/sh munge -c "munged --pid-file=/run/munge/munged.pid" || runuser -u munge -- munged
  fi
  if ! is_daemon "$RUN_DIR/slurmctld.pid" slurmctld; then slurmctld; fi
  for _ in $(seq 100); do scontrol ping >/dev/null 2>&1 && break; sleep 0.1; done
  if ! is_daemon "$RUN_DIR/slurmd.pid" slurmd; then slurmd; fi
  for _ in $(seq 300); do
    state=$(sinfo -h -N -o %t 2>/dev/null | head -n 1 || true)
    case "$state" in
      idle|mix|alloc) echo "slurm-local: node $host is $state"; return 0 ;;
      down*|drain*) scontrol update NodeName="$host" State=RESUME >/dev/null 2>&1 || true ;;
    esac
    sleep 0.1
  done
  echo "slurm-local: node $host did not become idle; see $LOG_DIR" >&2
  return 1
}

down() {
  stop "$RUN_DIR/slurmd.pid" slurmd
  stop "$RUN_DIR/slurmctld.pid" slurmctld
  stop /run/munge/munged.pid munged
  echo "slurm-local: stopped"
}

case "${1:-}" in
  up) up ;;
  down) down ;;
  *) echo "usage: $0 up|down" >&2; exit 2 ;;
esac
