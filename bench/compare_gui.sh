#!/usr/bin/env bash
# Side-by-side console frame time of two builds of Tonus (`tonus bench gui`), run alternately
# in one run on the same machine so the load of this VM's neighbours falls on both alike.
#
# Usage: bench/compare_gui.sh OLD_TONUS NEW_TONUS [ROUNDS]
#   OLD_TONUS, NEW_TONUS: two release `tonus` binaries (see bench/compare.sh for how to build
#   an older commit's).
# Prints, per build, the median over ROUNDS (default 5) of each run's median frame time with
# the recorded minute of 1 kHz traces on screen, of the live session's, and of the telemetry
# lag, then the new/old ratios.
set -euo pipefail
old=$1
new=$2
rounds=${3:-5}
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT

run() {
    # One line per run: static p50, live p50, telemetry lag p50, all ms.
    "$1" bench gui --json | python3 -c 'import json, sys
r = json.load(sys.stdin)
print(r["static_60s_traces"]["p50_ms"], r["live"]["p50_ms"], r["telemetry_lag"]["p50_ms"])'
}

: > "$dir/old"
: > "$dir/new"
for _ in $(seq "$rounds"); do
    run "$old" >> "$dir/old"
    run "$new" >> "$dir/new"
done

median() { sort -n | awk '{ a[NR] = $1 } END { print a[int((NR + 1) / 2)] }'; }
col() { awk -v c="$2" '{ print $c }' "$1" | median; }
echo "tonus bench gui, $rounds alternate runs each (medians of the runs' p50, ms):"
for c in 1 2 3; do
    name=$(echo "static-60s-traces live telemetry-lag" | cut -d' ' -f"$c")
    o=$(col "$dir/old" "$c")
    n=$(col "$dir/new" "$c")
    awk -v name="$name" -v o="$o" -v n="$n" 'BEGIN { printf "  %-18s old %.3f  new %.3f  new/old %.3f\n", name, o, n, n / o }'
done
