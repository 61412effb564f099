#!/usr/bin/env bash
# A campaign sharded through a real Slurm (issue 24 §3): a one-node cluster on loopback, the job
# array of examples/slurm/campaign.sbatch on a small plan, `campaign merge` as a job that depends on
# it, and the merged runs.csv compared byte for byte with the same plan run in one process.
#
#   tests/cluster/slurm.sh            # from anywhere; ~1-2 min on 2 cores once built
#
# What it does:
# - installs Debian's slurm-wlm and munge if slurmctld, slurmd, sbatch or munged is missing
#   (apt-get, as root or through sudo; exits 77, "skipped", where neither works);
# - starts munged unless a working one answers (`munge -n | unmunge`), then slurmctld and slurmd
#   with a generated slurm.conf in a scratch folder: node `hostname -s` at 127.0.0.1 with this
#   machine's CPUs, one partition, ports 16817/16818 (SLURM_TEST_PORT_BASE=N for N/N+1), state,
#   spool, logs and pid files in the scratch folder; no accounting, no cgroups;
# - submits the array (3 shards, 1 CPU each) and the merge, waits for the merge (`sbatch --wait`;
#   kill_invalid_depend cancels it if a shard fails), runs the plan unsharded, compares;
# - on exit stops the daemons it started (by their pid files) and keeps the scratch folder only
#   on failure (KEEP=1 keeps it always).
# Needs root (or passwordless sudo) for apt-get and slurmd: slurmd runs the jobs as their user.
set -euo pipefail
cd "$(dirname "$0")/../.."
root="$PWD"

SUDO=""
if [ "$(id -u)" -ne 0 ]; then
  if sudo -n true 2>/dev/null; then SUDO="sudo -n"; else
    echo "slurm.sh: skipped: needs root or passwordless sudo (apt-get, slurmd)" >&2; exit 77
  fi
fi

need=()
for c in slurmctld slurmd sbatch squeue munged munge; do command -v "$c" >/dev/null || need+=("$c"); done
if [ ${#need[@]} -gt 0 ]; then
  echo "== installing slurm-wlm and munge (missing: ${need[*]})"
  if ! { $SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends slurm-wlm munge; }; then
    echo "slurm.sh: skipped: slurm-wlm and munge cannot be installed here" >&2; exit 77
  fi
fi

work="$(mktemp -d "${TMPDIR:-/tmp}/auvspeed-slurm.XXXXXX")"
started=()   # pid files of the daemons this script started
ok=0
cleanup() {
  local f pid i
  for f in "${started[@]}"; do
    [ -s "$f" ] || continue
    pid="$(cat "$f")"
    $SUDO kill "$pid" 2>/dev/null || continue
    # wait for it to exit: slurmctld writes its state on the way out
    for i in $(seq 100); do $SUDO kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
  done
  if [ "$ok" = 1 ] && [ "${KEEP:-0}" != 1 ]; then
    $SUDO rm -rf "$work" || echo "slurm.sh: could not remove $work" >&2
  else
    echo "slurm.sh: scratch folder kept: $work" >&2
  fi
}
trap cleanup EXIT

echo "== munge"
if munge -n 2>/dev/null | unmunge >/dev/null 2>&1; then
  echo "a munged is running: using it"
else
  [ -s /etc/munge/munge.key ] || { $SUDO mungekey --create 2>/dev/null || $SUDO /usr/sbin/create-munge-key -f; }
  $SUDO chown munge:munge /etc/munge/munge.key && $SUDO chmod 400 /etc/munge/munge.key
  $SUDO install -d -o munge -g munge -m 0755 /run/munge
  $SUDO install -d -o munge -g munge -m 0700 /var/lib/munge /var/log/munge
  $SUDO runuser -u munge -- munged --pid-file=/run/munge/auvspeed-test.pid
  started+=(/run/munge/auvspeed-test.pid)
  for _ in $(seq 50); do munge -n 2>/dev/null | unmunge >/dev/null 2>&1 && break; sleep 0.1; done
  munge -n | unmunge >/dev/null
fi

echo "== slurmctld and slurmd on loopback ($work)"
host="$(hostname -s)"
cpus="$(nproc)"
base="${SLURM_TEST_PORT_BASE:-16817}"
mkdir -p "$work/state" "$work/spool" "$work/out"
cat > "$work/slurm.conf" <<CONF
ClusterName=auvspeed-test
SlurmctldHost=$host(127.0.0.1)
SlurmctldPort=$base
SlurmdPort=$((base + 1))
SlurmUser=root
AuthType=auth/munge
StateSaveLocation=$work/state
SlurmdSpoolDir=$work/spool
SlurmctldPidFile=$work/slurmctld.pid
SlurmdPidFile=$work/slurmd.pid
SlurmctldLogFile=$work/slurmctld.log
SlurmdLogFile=$work/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
MpiDefault=none
SchedulerType=sched/builtin
SchedulerParameters=kill_invalid_depend
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
ReturnToService=2
NodeName=$host NodeAddr=127.0.0.1 CPUs=$cpus State=UNKNOWN
PartitionName=test Nodes=$host Default=YES MaxTime=INFINITE State=UP
CONF
export SLURM_CONF="$work/slurm.conf"
$SUDO slurmctld -f "$SLURM_CONF"
started+=("$work/slurmctld.pid")
$SUDO slurmd -f "$SLURM_CONF" -N "$host"
started+=("$work/slurmd.pid")
for _ in $(seq 100); do
  sinfo -h -N -o '%T' 2>/dev/null | grep -qxE '(idle|mixed|allocated)' && break
  sleep 0.2
done
sinfo -N -o '%N %T %c' || { cat "$work/slurmctld.log" "$work/slurmd.log" >&2; exit 1; }
sinfo -h -N -o '%T' | grep -qxE '(idle|mixed|allocated)' || { echo "slurm.sh: the node did not come up" >&2; tail -20 "$work/slurmctld.log" "$work/slurmd.log" >&2; exit 1; }

echo "== the release binary"
cargo build --release --locked -q -p auvspeed
bin="${CARGO_TARGET_DIR:-$root/target}/release/auvspeed"

# A small plan: 4 configurations × 2 seeds × 2 currents = 16 runs of the shipped mission.
cat > "$work/plan.toml" <<PLAN
mission = "$root/params/missions/adcp_sss.waypoints"
params = "$root/params/speed.parm"
vehicle = "$root/params/vehicles/nps_auv.toml"
gains = "$root/params/observer_gains.toml"
strategies = ["switching", "thrust"]
seeds = [1, 2]
timeout_s = 8000
[current]
speeds_mps = [0.0, 0.3]
directions_deg = [90]
[frontier]
speeds_mps = [1.8, 2.4]
PLAN

echo "== submitting: the array (3 shards) and the merge after it"
n=3
jid=$(AUVSPEED="$bin" SHARDS="$work/shards" sbatch --parsable --chdir="$work" --array=1-$n --cpus-per-task=1 \
  --output="$work/out/shard-%A_%a.log" "$root/examples/slurm/campaign.sbatch" "$work/plan.toml")
echo "array job $jid"
t0=$(date +%s)
set +e
sbatch --wait --parsable --chdir="$work" --dependency="afterok:$jid" --output="$work/out/merge.log" \
  --wrap "'$bin' campaign merge $(for k in $(seq $n); do printf "'%s' " "$work/shards/$k-of-$n"; done) --no-figures --out '$work/merged'"
merge_rc=$?
set -e
echo "merge job exit status $merge_rc after $(( $(date +%s) - t0 )) s"
for f in "$work"/out/*.log; do echo "--- $(basename "$f")"; tail -5 "$f"; done
[ "$merge_rc" = 0 ] || { echo "slurm.sh: the array or the merge failed" >&2; exit 1; }

echo "== the same plan in one process"
"$bin" campaign "$work/plan.toml" --quiet --no-figures --jobs "$cpus" --out "$work/whole" >/dev/null
rows=$(($(wc -l < "$work/whole/runs.csv") - 1))
if cmp "$work/merged/runs.csv" "$work/whole/runs.csv"; then
  echo "merged runs.csv ($rows runs from $n Slurm shards) equals the unsharded one byte for byte"
else
  diff "$work/merged/runs.csv" "$work/whole/runs.csv" | head -20 >&2
  exit 1
fi
grep -q ',failed,' "$work/whole/runs.csv" && { echo "slurm.sh: failed runs" >&2; exit 1; }
ok=1
echo "== slurm: passed"
