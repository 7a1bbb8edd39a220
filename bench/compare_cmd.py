#!/usr/bin/env python3
"""Side by side, any command of two builds of Tonus, run alternately in one run on the same
machine so the load of this VM's neighbours falls on both alike.

Usage: bench/compare_cmd.py OLD_TONUS NEW_TONUS [--rounds N] -- ARGS...
  OLD_TONUS, NEW_TONUS: two release `tonus` binaries (bench/compare.sh says how to build an
    older commit's).
  ARGS: the command, as for `tonus` (e.g. `bench gui --json`, `report F --json`,
    `simulate ... --fast --overwrite --out /tmp/x.session`).
Prints, for each build, the median over the rounds (default 5) of the whole process's time and
peak resident memory (from wait4's rusage), and, when the command prints JSON, of every number
in it (nested keys joined with dots), then new/old.
"""

import json
import os
import statistics
import subprocess
import sys
import time


def run(binary, args):
    """One run: (wall seconds, peak RSS bytes, the numbers of its JSON output by key)."""
    start = time.monotonic()
    proc = subprocess.Popen([binary, *args], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)
    out = proc.stdout.read()
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.monotonic() - start
    code = os.waitstatus_to_exitcode(status)
    if code != 0:
        sys.exit(f"{binary} {' '.join(args)} exited {code}")
    numbers = {"wall_secs": wall, "peak_rss_bytes": usage.ru_maxrss * 1024}
    try:
        flatten("", json.loads(out), numbers)
    except ValueError:
        pass
    return numbers


def flatten(prefix, value, into):
    """Every number of a JSON value, under its dotted key."""
    if isinstance(value, bool):
        return
    if isinstance(value, (int, float)):
        into[prefix] = float(value)
    elif isinstance(value, dict):
        for k, v in value.items():
            flatten(f"{prefix}.{k}" if prefix else k, v, into)


def main(argv):
    if "--" not in argv:
        sys.exit(__doc__)
    at = argv.index("--")
    head, args = argv[:at], argv[at + 1 :]
    rounds = 5
    if "--rounds" in head:
        i = head.index("--rounds")
        rounds = int(head[i + 1])
        del head[i : i + 2]
    if len(head) != 2 or not args or rounds < 1:
        sys.exit(__doc__)
    old, new = head
    runs = {"old": [], "new": []}
    for _ in range(rounds):
        runs["old"].append(run(old, args))
        runs["new"].append(run(new, args))
    keys = [k for k in runs["old"][0] if all(k in r for r in runs["old"] + runs["new"])]
    print(f"tonus {' '.join(args)}: {rounds} alternate runs each, medians")
    print(f"  {'':40} {'old':>14} {'new':>14} {'new/old':>8}")
    for k in keys:
        o = statistics.median(r[k] for r in runs["old"])
        n = statistics.median(r[k] for r in runs["new"])
        ratio = f"{n / o:.3f}" if o else "-"
        print(f"  {k:40} {o:14.6g} {n:14.6g} {ratio:>8}")


if __name__ == "__main__":
    main(sys.argv[1:])
