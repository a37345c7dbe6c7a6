#!/usr/bin/env bash
# Soak: 20 UAVs (Table A1 copied into 2 clusters: 18 ring UAVs, each one
# `uav_nodes` process with its follower and its trajectory node at 50 Hz, and
# 2 centres that only transmit), the fake formation and the leader, a round
# every 1.5 s, for DURATION_S seconds (default 600), inside a private network
# and pid namespace with only loopback (nothing can leave the machine). Every
# SAMPLE_S seconds it records each process's VmRSS, thread count and open file
# descriptors; at the end every node logs the samples it published and received
# per topic, and benches/soak_report.py writes docs/soak.md from both.
# Not part of `cargo test` (it takes 10 minutes).
#   cargo build --release --bins && bash benches/soak.sh
#   DURATION_S=60 WARMUP_S=20 OUT=/tmp/soak.md bash benches/soak.sh   # a short run
set -euo pipefail
here="$(cd "$(dirname "$0")/.." && pwd)"
bin="${BIN_DIR:-${CARGO_TARGET_DIR:-$here/target}/release}"
duration_s="${DURATION_S:-600}"
warmup_s="${WARMUP_S:-120}"
sample_s="${SAMPLE_S:-10}"
out="${OUT:-$here/docs/soak.md}"
work="${WORK:-$(mktemp -d /tmp/soak.XXXXXX)}"

if [ -z "${SOAK_INSIDE:-}" ]; then
    for exe in fake_formation_node leader_assignment_node uav_nodes; do
        [ -x "$bin/$exe" ] || { echo "soak: $bin/$exe missing (cargo build --release --bins)" >&2; exit 2; }
    done
    # A private network namespace (only lo) and pid namespace with its own /proc,
    # so /proc/PID is the process the script started and every node dies with it.
    SOAK_INSIDE=1 BIN_DIR="$bin" DURATION_S="$duration_s" WARMUP_S="$warmup_s" \
        SAMPLE_S="$sample_s" OUT="$out" WORK="$work" \
        unshare -n -p -f --mount-proc -- bash "$0"
    exit $?
fi

ip link set lo up
ip link set lo multicast on
ip route add 224.0.0.0/4 dev lo
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_DOMAIN_ID=41
# soak_report.py reads the nodes' lines in rcutils' default console format.
unset RCUTILS_CONSOLE_OUTPUT_FORMAT
# The nodes' log files (as rcl writes them) stay under target/ unless asked.
export ROS_LOG_DIR="${ROS_LOG_DIR:-$here/target/soak_ros_log}"
sed 's/clusters: 1/clusters: 2/' "$here/config/cumcm_table_a1.yaml" > "$work/soak.yaml"
common=(--ros-args --params-file "$work/soak.yaml"
        -p simulation.bearing_noise_deg:=0.1 -p bearing_noise_deg:=0.1 -p simulation.seed:=5)
declare -A names=()
pids=()
start() { # name exe args...
    local name="$1" exe="$2"; shift 2
    "$bin/$exe" "$@" 2>"$work/$name.log" >/dev/null &
    pids+=("$!"); names[$!]="$name"
}
start fake_formation_node fake_formation_node "${common[@]}"
for c in 0 1; do
    for k in $(seq 1 9); do
        id=$((10 * c + k)); ns="$(printf fy%02d "$id")"
        start "$ns" uav_nodes "${common[@]}" -r "__ns:=/$ns" -p "uav_id:=$id" \
            -p trajectory_duration_s:=0.8 -p pool_timeout_s:=0.6 -p setpoint_rate_hz:=50.0
    done
done
sleep 3   # discovery before the first round, as tests/system.rs does
start leader_assignment_node leader_assignment_node "${common[@]}" -p round_period_s:=1.5
leader_pid="${pids[-1]}"
t0=$(date +%s)
echo "t_s,process,pid,rss_kb,threads,fds" > "$work/samples.csv"
sample() {
    local t=$(( $(date +%s) - t0 ))
    for p in "${pids[@]}"; do
        [ -r "/proc/$p/status" ] || { echo "soak: ${names[$p]} (pid $p) is gone at ${t} s" >&2; continue; }
        rss=$(awk '/^VmRSS:/ {print $2}' "/proc/$p/status" 2>/dev/null || true)
        thr=$(awk '/^Threads:/ {print $2}' "/proc/$p/status" 2>/dev/null || true)
        fds=$( (ls "/proc/$p/fd" 2>/dev/null || true) | wc -l)
        echo "$t,${names[$p]},$p,$rss,$thr,$fds" >> "$work/samples.csv"
    done
}
echo "soak: ${#pids[@]} processes, ${duration_s} s, logs in $work" >&2
while [ $(( $(date +%s) - t0 )) -lt "$duration_s" ]; do
    sample
    sleep "$sample_s"
done
sample
# The leader first, so the last round's bearings and targets arrive before the
# others stop; then the rest (each logs its per-topic counts when it stops).
kill -TERM "$leader_pid"; wait "$leader_pid" || true
sleep 3
for p in "${pids[@]}"; do [ "$p" = "$leader_pid" ] || kill -TERM "$p" 2>/dev/null || true; done
for p in "${pids[@]}"; do wait "$p" || echo "soak: ${names[$p]} exited with status $?" >&2; done
python3 "$here/benches/soak_report.py" "$work" "$duration_s" "$warmup_s" > "$out"
echo "soak: report in $out" >&2
