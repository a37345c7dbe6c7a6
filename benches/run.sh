#!/usr/bin/env bash
# Runs every library benchmark of issue 5 and writes docs/benchmarks.md:
# builds release, runs the criterion benches pinned to one core, installs
# SciPy in a venv under the target directory and times the same fixes with
# it, then renders the report (benches/report.py).
#
#   bash benches/run.sh                 # everything, about fifteen minutes
#   SKIP_DDS=1 bash benches/run.sh      # the library benches only
#   CARGO_TARGET_DIR=/elsewhere bash benches/run.sh
#
# Not part of .ci/run: CI builds the benches (clippy --all-targets) but never
# times them. On a shared machine, run it while nothing else builds: the
# figures are wall-clock medians.
set -euo pipefail
cd "$(dirname "$0")/.."

TARGET="${CARGO_TARGET_DIR:-target}"
mkdir -p "$TARGET"
TARGET="$(cd "$TARGET" && pwd)"
export CARGO_TARGET_DIR="$TARGET"
BENCHES=(fix monte_carlo assignment trajectory cooperative)
# Short but stable: criterion's defaults (3 s warm-up, 5 s measurement) would
# double the run for no change in the medians; the slow benches lower their
# sample counts in code.
CRITERION_ARGS=(--warm-up-time 1 --measurement-time 3)

if command -v taskset >/dev/null 2>&1; then
    PIN=(taskset -c 0)
else
    PIN=()
fi

echo "== machine"
cpu="$(lscpu 2>/dev/null | sed -n 's/^Model name:[[:space:]]*//p' | head -n 1)"
# A VM's model name ("AMD EPYC") does not tell its hosts apart, and the same
# code reads up to 2x apart on two of them: the family, model and caches do.
lscpu_field() { lscpu 2>/dev/null | sed -n "s/^$1:[[:space:]]*//p" | head -n 1; }
family="$(lscpu_field 'CPU family')"
model="$(lscpu_field 'Model')"
l2="$(lscpu_field 'L2 cache')"
l3="$(lscpu_field 'L3 cache')"
if [ -n "$family$model" ]; then
    cpu="${cpu:-unknown} (family ${family:-?}, model ${model:-?}; L2 ${l2:-?}, L3 ${l3:-?})"
fi
cores="$(nproc)"
rustc_version="$(rustc --version)"
load="$(cut -d' ' -f1-3 /proc/loadavg 2>/dev/null || echo unknown)"
echo "$cpu, $cores cores, $rustc_version, load $load"

echo "== build (release)"
cargo build --release --locked
bench_flags=()
for b in "${BENCHES[@]}"; do bench_flags+=(--bench "$b"); done
cargo bench --locked --no-run "${bench_flags[@]}"

echo "== criterion benches${PIN:+ (pinned: ${PIN[*]})}"
# Old estimates of renamed benches must not reach the report.
rm -rf "$TARGET/criterion"
"${PIN[@]}" cargo bench --locked "${bench_flags[@]}" -- "${CRITERION_ARGS[@]}"
load_after="$(cut -d' ' -f1-3 /proc/loadavg 2>/dev/null || echo unknown)"

echo "== SciPy reference (venv in $TARGET/bench-venv)"
VENV="$TARGET/bench-venv"
if [ ! -x "$VENV/bin/python" ]; then
    python3 -m venv "$VENV"
fi
if ! "$VENV/bin/python" -c 'import numpy, scipy' >/dev/null 2>&1; then
    "$VENV/bin/python" -m pip install --quiet --upgrade pip
    "$VENV/bin/python" -m pip install --quiet numpy scipy
fi
"${PIN[@]}" "$VENV/bin/python" benches/scipy_fix.py "$TARGET/fix_inputs.json" "$TARGET/scipy_fix.json"

if [ "${SKIP_DDS:-0}" != 1 ]; then
    # Over DDS, separate processes in a private network namespace (needs root
    # for unshare), then the demo's scale; SKIP_DDS=1 keeps the last figures.
    echo "== DDS end to end (benches/pipeline.rs), about eight minutes"
    cargo bench --locked --bench pipeline -- --out "$TARGET/benchmarks_dds.md"
    echo "== demo scale"
    bash benches/demo_scale.sh "$TARGET/release/formation" > "$TARGET/demo_scale.md"
    cat "$TARGET/benchmarks_dds.md" "$TARGET/demo_scale.md" benches/dds_notes.md \
        > docs/benchmarks_dds.md
fi

echo "== docs/benchmarks.md"
machine="$TARGET/bench_machine.json"
CPU="$cpu" CORES="$cores" RUSTC="$rustc_version" LOAD="$load" LOAD_AFTER="$load_after" \
    PIN_TEXT="${PIN[*]:-not pinned (no taskset)}" \
    CRITERION_TEXT="${CRITERION_ARGS[*]}" \
    python3 - "$machine" <<'EOF'
import datetime, json, os, sys
json.dump({
    "cpu": os.environ["CPU"] or "unknown",
    "cores": os.environ["CORES"],
    "rustc": os.environ["RUSTC"],
    "load": os.environ["LOAD"],
    "load_after": os.environ["LOAD_AFTER"],
    "pin": os.environ["PIN_TEXT"],
    "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
    "command": "bash benches/run.sh",
    "criterion_args": "cargo bench --bench <each> -- " + os.environ["CRITERION_TEXT"],
}, open(sys.argv[1], "w"))
EOF
python3 benches/report.py "$TARGET" "$machine" docs/benchmarks.md
echo "wrote docs/benchmarks.md"
