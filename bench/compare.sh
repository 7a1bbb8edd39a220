#!/usr/bin/env bash
# Side-by-side timing of two builds of Tonus, run alternately in one run on the same machine so
# the load of this VM's neighbours falls on both alike (issue 9: "no slower").
#
# Usage: bench/compare.sh OLD_TONUS NEW_TONUS [ROUNDS] [OLD_TICK_BENCH NEW_TICK_BENCH]
#   OLD_TONUS, NEW_TONUS: two release `tonus` binaries (e.g. one built from an older commit
#     with `CARGO_TARGET_DIR=/tmp/old cargo build --release -p tonus` in a worktree).
#   OLD_TICK_BENCH, NEW_TICK_BENCH: the criterion executables of `control-core/benches/tick.rs`
#     (`cargo bench -p control-core --bench tick --no-run` prints their paths).
# Prints, per build, the whole-process time of a 100 s `simulate --fast` (best and median of
# ROUNDS runs, default 10) and the controller tick median (criterion's estimate, one
# measurement per round, TICK_ROUNDS rounds, default 5), then the new/old ratios.
set -euo pipefail
old=$1
new=$2
rounds=${3:-10}
old_tick=${4:-}
new_tick=${5:-}
tick_rounds=${TICK_ROUNDS:-5}
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT

run_simulate() {
    local bin=$1 seed=$2 start end
    start=$(date +%s%N)
    "$bin" simulate --stage active-assistive --patient healthy --duration 100 --seed "$seed" --fast \
        --overwrite --out "$dir/bench.session" > /dev/null
    end=$(date +%s%N)
    echo $(( (end - start) / 1000 ))
}

: > "$dir/old_sim"
: > "$dir/new_sim"
for i in $(seq "$rounds"); do
    run_simulate "$old" "$i" >> "$dir/old_sim"
    run_simulate "$new" "$i" >> "$dir/new_sim"
done

tick_median_ns() {
    # criterion prints "time:   [low est high]" with units; take the estimate in ns.
    "$1" --bench controller_tick --warm-up-time 1 --measurement-time 3 2>/dev/null \
        | awk '/time:/ { for (i = 1; i <= NF; i++) if ($i == "time:") break; v = $(i + 3); u = $(i + 4);
                if (u == "ps") v /= 1000; if (u == "µs" || u == "us") v *= 1000; if (u == "ms") v *= 1e6; print v; exit }'
}

: > "$dir/old_tick"
: > "$dir/new_tick"
if [ -n "$old_tick" ] && [ -n "$new_tick" ]; then
    for _ in $(seq "$tick_rounds"); do
        tick_median_ns "$old_tick" >> "$dir/old_tick"
        tick_median_ns "$new_tick" >> "$dir/new_tick"
    done
fi

stats() { sort -n "$1" | awk '{ a[NR] = $1 } END { if (NR == 0) { print "- -"; exit } printf "%s %s\n", a[1], a[int((NR + 1) / 2)] }'; }
read -r old_best old_med < <(stats "$dir/old_sim")
read -r new_best new_med < <(stats "$dir/new_sim")
echo "simulate --fast, 100 s at 1 kHz, whole process, $rounds alternate runs each:"
awk -v ob="$old_best" -v om="$old_med" -v nb="$new_best" -v nm="$new_med" 'BEGIN {
    printf "  old: best %.1f ms, median %.1f ms\n  new: best %.1f ms, median %.1f ms\n  new/old: best %.3f, median %.3f\n",
        ob / 1e3, om / 1e3, nb / 1e3, nm / 1e3, nb / ob, nm / om }'
if [ -s "$dir/old_tick" ]; then
    read -r _ old_tmed < <(stats "$dir/old_tick")
    read -r _ new_tmed < <(stats "$dir/new_tick")
    echo "controller tick (criterion estimate), median of $tick_rounds alternate measurements each:"
    awk -v o="$old_tmed" -v n="$new_tmed" 'BEGIN {
        printf "  old: %.1f ns\n  new: %.1f ns\n  new/old: %.3f\n", o, n, n / o }'
fi
