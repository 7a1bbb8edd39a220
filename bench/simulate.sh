#!/usr/bin/env bash
# Real-time factor of `tonus simulate --fast` for a 100 s session, whole process including
# writing the file (SPEC §9: target ≥ 1000×). Usage: bench/simulate.sh [RUNS]
set -euo pipefail
cd "$(dirname "$0")/.."
runs=${1:-10}
cargo build --release --quiet -p tonus
bin=target/release/tonus
out=$(mktemp -d)/bench.session
best=""
total=0
for i in $(seq "$runs"); do
    start=$(date +%s%N)
    "$bin" simulate --stage active-assistive --patient healthy --duration 100 --seed "$i" --fast --overwrite --out "$out" > /dev/null
    end=$(date +%s%N)
    ns=$((end - start))
    total=$((total + ns))
    if [ -z "$best" ] || [ "$ns" -lt "$best" ]; then best=$ns; fi
done
mean=$((total / runs))
echo "tonus simulate, 100 s at 1 kHz, whole process incl. file ($(stat -c %s "$out") bytes), $runs runs:"
awk -v b="$best" -v m="$mean" 'BEGIN { printf "  best %.1f ms (%.0fx real time), mean %.1f ms (%.0fx real time)\n", b/1e6, 100e9/b, m/1e6, 100e9/m }'
