#!/usr/bin/env bash
# A one-machine Slurm cluster for the tests: munged + slurmctld + slurmd (Debian's slurm-wlm and munge, which
# .ci/run installs), everything under DIR, the daemons on loopback ports.
#
#   local-cluster.sh start DIR CTLD_PORT SLURMD_PORT   # prints `export SLURM_CONF=DIR/slurm.conf`
#   local-cluster.sh stop DIR                          # stops the daemons it started (by their pid files)
#
# Runs as whoever starts it (root or not): the daemons and the jobs run as that user. The jobs get this machine's
# CPUs; memory is not enforced (no cgroups).
set -euo pipefail
cmd=${1:?start|stop}; dir=${2:?DIR}
mkdir -p "$dir"; dir=$(cd "$dir" && pwd)

stop() {
    for d in slurmd slurmctld munged; do
        if [ -f "$dir/run/$d.pid" ]; then
            pid=$(cat "$dir/run/$d.pid")
            kill "$pid" 2>/dev/null || true
            for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
            kill -9 "$pid" 2>/dev/null || true
            rm -f "$dir/run/$d.pid"
        fi
    done
}

case "$cmd" in
stop) stop; exit 0 ;;
start) ;;
*) echo "usage: $0 start DIR CTLD_PORT SLURMD_PORT | stop DIR" >&2; exit 2 ;;
esac
ctld_port=${3:?CTLD_PORT}; slurmd_port=${4:?SLURMD_PORT}
for b in munged slurmctld slurmd sbatch sinfo; do
    command -v "$b" >/dev/null || { echo "$b not found: install Debian's slurm-wlm and munge (.ci/run does)" >&2; exit 3; }
done
# The daemons run as the invoking user (root or not); jobs then run as that user too.
me=$(id -un)
host=$(hostname -s)
mkdir -p "$dir"/{run,log,state,spool}
head -c 1024 /dev/urandom > "$dir/munge.key"; chmod 600 "$dir/munge.key"
cat > "$dir/slurm.conf" <<CONF
ClusterName=mcnav-test
SlurmctldHost=$host(127.0.0.1)
SlurmctldPort=$ctld_port
SlurmdPort=$slurmd_port
SlurmUser=$me
SlurmdUser=$me
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$dir/run/munge.socket
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/run/slurmctld.pid
SlurmdPidFile=$dir/run/slurmd.pid
SlurmctldLogFile=$dir/log/slurmctld.log
SlurmdLogFile=$dir/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
MpiDefault=none
NodeName=$host NodeAddr=127.0.0.1 CPUs=$(nproc) RealMemory=1000 State=UNKNOWN
PartitionName=debug Nodes=ALL Default=YES MaxTime=INFINITE State=UP
CONF
export SLURM_CONF="$dir/slurm.conf"
# -f: munged refuses a key or socket folder it does not consider private enough otherwise (tmp folders).
munged -f --socket="$dir/run/munge.socket" --key-file="$dir/munge.key" --log-file="$dir/log/munged.log" \
    --pid-file="$dir/run/munged.pid" --seed-file="$dir/run/munged.seed"
slurmctld -c -i
slurmd
for _ in $(seq 150); do
    if sinfo -h -o %t 2>/dev/null | grep -qx idle; then
        echo "export SLURM_CONF=$dir/slurm.conf"
        exit 0
    fi
    sleep 0.2
done
echo "the local Slurm node did not become idle in 30 s; logs in $dir/log:" >&2
tail -n 20 "$dir"/log/*.log >&2 || true
stop
exit 1
