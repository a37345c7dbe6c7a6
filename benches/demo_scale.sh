#!/usr/bin/env bash
# The demo's scale: `formation demo` (every node on one DDS participant) on
# Table A1 copied into 1, 2, 5, 7 and 10 clusters; prints a Markdown table.
#   bash benches/demo_scale.sh target/release/formation
set -uo pipefail
exe="$1"
cfg="$(mktemp -d)"
# The demo's log files (as rcl writes them) stay under target/ unless asked.
export ROS_LOG_DIR="${ROS_LOG_DIR:-$(cd "$(dirname "$0")/.." && pwd)/target/demo_ros_log}"
echo "### Scale: the demo, every node in one process on one participant"
echo
echo "\`formation demo --config <Table A1 with formation.clusters: N> --rounds 10\`"
echo "(release, noise-free, GNU time): every node of the formation on one DDS"
echo "participant, as a ROS 2 component container composes nodes."
echo
echo "| clusters | UAVs | nodes | outcome | CPU user + sys | max RSS |"
echo "|---|---|---|---|---|---|"
notes=""
for c in 1 2 5 7 10; do
    sed "s/clusters: 1/clusters: $c/" config/cumcm_table_a1.yaml > "$cfg/c.yaml"
    out="$(/usr/bin/time -f 'TIME %U %S %M' timeout 150 "$exe" demo --config "$cfg/c.yaml" --rounds 10 2>&1)"
    nodes="$(echo "$out" | sed -n 's/.* \([0-9]*\) nodes over DDS.*/\1/p' | head -n 1)"
    summary="$(echo "$out" | sed -n 's/^summary: //p' | head -n 1 | cut -d';' -f1)"
    read -r _ user sys rss <<<"$(echo "$out" | grep '^TIME' | tail -n 1)"
    echo "| $c | $((10 * c)) | ${nodes:-?} | ${summary:-no summary} | ${user:-?} + ${sys:-?} s | $(( ${rss:-0} / 1024 )) MiB |"
    case "$summary" in
        converged*) ;;
        *)
            # Why, for the notes below the table: the run's last rounds, any
            # stop or node failure, and the errors it ended with.
            notes+=$'\n'"- $c clusters, the run's last lines:"$'\n\n'
            notes+="$(echo "$out" | grep -v '^TIME' | grep -E '^(round|cluster|a node|summary|Command)' | tail -n 6 | sed 's/^/      /')"$'\n'
            ;;
    esac
done
if [ -n "$notes" ]; then
    echo
    echo "Runs that did not converge:"
    echo "$notes"
fi
rm -rf "$cfg"
