#!/usr/bin/env python3
"""Two or more pbf-server builds timed against each other, interleaved, on one scene.

Usage:
    python3 scripts/bench_ab.py [--rounds 10] [--particles 32000] [--steps 10] [--threads 1]
                                [--scene dam_break] BINARY BINARY [BINARY ...]

Each round runs every binary once, in turn:
    BINARY bench --scene SCENE --particles N --steps S --threads T --json
and at the end prints, per binary, the fastest and the median of the rounds for the whole
step and for each stage (ms per step, as `bench --scene` reports them).

Why interleaved rounds and the fastest: on the shared 2-core VMs this project is developed on,
single runs of the same binary move by up to 1.6 times (other tenants' load on caches and
memory; the guest sees almost no steal time, and user CPU time moves with the wall clock, so
neither helps). Runs of the builds side by side in the same minutes see the same machine, and
the fastest of several is the least disturbed. Compare builds only within one invocation.

Copy each build out of target/ first (cp target/release/pbf-server /tmp/pbf-before), since
the next `cargo build` overwrites it. Python 3 standard library only.
"""

import argparse
import json
import os
import statistics
import subprocess
import sys

STAGES = ("constraint_solve", "neighbour_search", "velocity_and_post", "viscosity", "prediction")


def run_once(binary, args):
    command = [
        binary,
        "bench",
        "--scene",
        args.scene,
        "--particles",
        str(args.particles),
        "--steps",
        str(args.steps),
        "--threads",
        str(args.threads),
        "--json",
    ]
    result = subprocess.run(command, capture_output=True, text=True)
    if result.returncode != 0:
        sys.exit(f"bench_ab: {' '.join(command)} failed: {result.stderr.strip()}")
    lines = [line for line in result.stdout.splitlines() if line.startswith("{")]
    if not lines:
        sys.exit(f"bench_ab: {' '.join(command)} printed no JSON line")
    report = json.loads(lines[-1])
    row = {"step": report["ms_per_step"]}
    row.update({stage: report["stages"].get(stage, 0.0) for stage in STAGES})
    return row, report.get("simd", "?")


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("binaries", nargs="+", help="pbf-server executables to compare")
    parser.add_argument("--rounds", type=int, default=10)
    parser.add_argument("--scene", default="dam_break")
    parser.add_argument("--particles", type=int, default=32000)
    parser.add_argument("--steps", type=int, default=10)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    if len(args.binaries) < 2:
        sys.exit("bench_ab: give at least two binaries")
    if args.rounds < 1:
        sys.exit("bench_ab: --rounds must be at least 1")
    for binary in args.binaries:
        if not os.access(binary, os.X_OK):
            sys.exit(f"bench_ab: {binary} is not an executable file")

    rows = {binary: [] for binary in args.binaries}
    paths = {}
    for round_number in range(1, args.rounds + 1):
        for binary in args.binaries:
            row, simd = run_once(binary, args)
            rows[binary].append(row)
            paths[binary] = simd
        print(f"round {round_number}/{args.rounds} done", file=sys.stderr, flush=True)

    columns = ("step",) + STAGES
    print(
        f"{args.scene}, {args.particles} particles, {args.steps} timed steps, "
        f"{args.threads} thread(s), {args.rounds} interleaved rounds: "
        "ms per step, fastest (median)"
    )
    print("binary".ljust(28) + "".join(c.rjust(22) for c in columns))
    for binary in args.binaries:
        cells = []
        for column in columns:
            values = [row[column] for row in rows[binary]]
            cells.append(f"{min(values):.1f} ({statistics.median(values):.1f})".rjust(22))
        label = f"{os.path.basename(binary)} [{paths[binary]}]"
        print(label.ljust(28) + "".join(cells))


if __name__ == "__main__":
    main()
