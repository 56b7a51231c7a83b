#!/usr/bin/env python3
"""pbf-server, SPlisHSPlasH (PBF) and salva3d (DFSPH) on the same dam break, side by side.

Usage:
    python3 peers/compare.py [--particles 32000,128000] [--steps 20] [--threads N]
                             [--only pbf-server,splishsplash,salva] [--build] [--json]

Runs, one process at a time (never two solvers at once), for each size:
  1. pbf-server:   target/release/pbf-server bench --particles N --steps S --json
                   (equal-work sub-steps of 1/120 s, then the sane-frame search: slow at 128k)
  2. SPlisHSPlasH: target/peers-venv/bin/python peers/splishsplash/dam_break.py
                       --particles N --steps S --json
  3. salva:        cargo run --release --manifest-path peers/salva/Cargo.toml -- N S
                   (it prints its own pbf-server figure too, measured alternating in-process)
and prints one table: ms per sub-step of each, pbf-server's ms per sane 1/60 s frame, and the
ratios SPlisHSPlasH / pbf-server and salva / pbf-server per sub-step (both against the
pbf-server bench figure), with the machine and the exact commands. --json prints the combined
result as one JSON object instead.

What it sets up when missing: target/release/pbf-server (cargo build --release), the venv
target/peers-venv with peers/splishsplash/requirements.txt, and salva's build (its own
workspace: peers/salva/target). Python 3 standard library only. Run it by hand on a quiet
machine: the figures are wall clock, and SPlisHSPlasH's OpenMP barriers suffer far more than
rayon from any other load (at 8000 particles on 2 cores its median step went from about 22 ms
to over 200 ms with a compile running beside it). --threads N is passed to all three (pbf-server --threads,
OMP_NUM_THREADS for SPlisHSPlasH, RAYON_NUM_THREADS for salva); default: all cores.
"""

import argparse
import json
import os
import platform
import re
import shlex
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PBF_SERVER = os.path.join(ROOT, "target", "release", "pbf-server")
VENV = os.path.join(ROOT, "target", "peers-venv")
VENV_PYTHON = os.path.join(VENV, "bin", "python")
SPLISHSPLASH = os.path.join(ROOT, "peers", "splishsplash", "dam_break.py")
REQUIREMENTS = os.path.join(ROOT, "peers", "splishsplash", "requirements.txt")
SALVA_MANIFEST = os.path.join(ROOT, "peers", "salva", "Cargo.toml")
SOLVERS = ("pbf-server", "splishsplash", "salva")

# peer-salva's line per size (peers/salva/src/main.rs).
SALVA_LINE = re.compile(
    r"^\s*(?P<particles>\d+) particles: pbf-server\s+(?P<ours>[\d.]+) ms, salva3d\s+(?P<salva>[\d.]+) ms"
    r" per sub-step \((?P<substeps>[\d.]+) internal sub-steps per step\), salva / pbf-server = (?P<ratio>[\d.]+)"
)
SALVA_THREADS = re.compile(r"^threads (\d+);")


def log(message):
    print(f"[{time.strftime('%H:%M:%S')}] {message}", file=sys.stderr, flush=True)


def rel(path):
    return os.path.relpath(path, ROOT)


def show(cmd, env=None):
    prefix = "".join(f"{k}={v} " for k, v in (env or {}).items())
    return prefix + " ".join(shlex.quote(rel(c) if os.path.isabs(c) and c.startswith(ROOT) else c) for c in cmd)


def run(cmd, env_extra=None, capture=True):
    """Runs `cmd` in the repository root; returns (stdout, stderr, seconds). Raises on failure."""
    env = dict(os.environ, **(env_extra or {}))
    started = time.monotonic()
    proc = subprocess.run(cmd, cwd=ROOT, env=env, text=True, capture_output=capture)
    seconds = time.monotonic() - started
    if proc.returncode != 0:
        tail = ((proc.stdout or "") + (proc.stderr or ""))[-3000:] if capture else ""
        raise RuntimeError(f"`{show(cmd, env_extra)}` failed with exit {proc.returncode}\n{tail}")
    return proc.stdout or "", proc.stderr or "", seconds


def machine():
    model, cores_listed = None, 0
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name") and model is None:
                    model = line.split(":", 1)[1].strip()
                if line.startswith("processor"):
                    cores_listed += 1
    except OSError:
        pass
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:
        usable = os.cpu_count()
    return {
        "cpu": model or platform.processor() or "unknown",
        "logical_cores": cores_listed or os.cpu_count(),
        "usable_cores": usable,
        "os": f"{platform.system()} {platform.release()}",
        "load_average": [round(x, 2) for x in os.getloadavg()] if hasattr(os, "getloadavg") else None,
    }


def git_state():
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
        dirty = bool(subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=ROOT,
                                    capture_output=True, text=True).stdout.strip())
        return {"commit": commit or None, "dirty": dirty}
    except OSError:
        return {"commit": None, "dirty": None}


# --------------------------------------------------------------------------------------------
# Setup
# --------------------------------------------------------------------------------------------


def newest_source():
    """Modification time of the newest Rust source or manifest pbf-server is built from."""
    newest = 0.0
    for top in ("src", "crates"):
        for d, dirs, files in os.walk(os.path.join(ROOT, top)):
            dirs[:] = [x for x in dirs if x != "target"]
            for f in files:
                if f.endswith(".rs") or f == "Cargo.toml":
                    newest = max(newest, os.path.getmtime(os.path.join(d, f)))
    for f in ("Cargo.toml", "Cargo.lock"):
        if os.path.exists(os.path.join(ROOT, f)):
            newest = max(newest, os.path.getmtime(os.path.join(ROOT, f)))
    return newest


def ensure_pbf_server(commands, build):
    if os.path.exists(PBF_SERVER) and not build:
        if newest_source() > os.path.getmtime(PBF_SERVER):
            log("warning: target/release/pbf-server is older than its sources; timing it as it is "
                "(pass --build to rebuild first)")
        return
    cmd = ["cargo", "build", "--release"]
    log(f"building pbf-server: {show(cmd)}")
    commands.append(show(cmd))
    run(cmd, capture=False)


def ensure_venv(commands):
    if os.path.exists(VENV_PYTHON):
        probe = subprocess.run([VENV_PYTHON, "-c", "import importlib.metadata as m; print(m.version('pysplishsplash'))"],
                               capture_output=True, text=True)
        if probe.returncode == 0 and probe.stdout.strip():
            return
    for cmd in ([sys.executable, "-m", "venv", VENV], [VENV_PYTHON, "-m", "pip", "install", "-r", REQUIREMENTS]):
        log(f"setting up SPlisHSPlasH: {show(cmd)}")
        commands.append(show(cmd))
        run(cmd, capture=False)


def ensure_salva(commands):
    cmd = ["cargo", "build", "--release", "--manifest-path", SALVA_MANIFEST]
    log(f"building salva's peer (a no-op once built): {show(cmd)}")
    commands.append(show(cmd))
    run(cmd, capture=False)


# --------------------------------------------------------------------------------------------
# The three solvers, one size each
# --------------------------------------------------------------------------------------------


def pbf_server(particles, steps, threads, commands):
    cmd = [PBF_SERVER, "bench", "--particles", str(particles), "--steps", str(steps), "--json"]
    if threads:
        cmd += ["--threads", str(threads)]
    commands.append(show(cmd))
    out, _, seconds = run(cmd)
    reports = [json.loads(l) for l in out.splitlines() if l.startswith("{")]
    report = next((r for r in reports if r.get("particles") == particles), None)
    if report is None:
        raise RuntimeError(f"pbf-server bench printed no report for {particles}: {out[-2000:]}")
    report["wall_s"] = round(seconds, 1)
    return report


def splishsplash(particles, steps, threads, commands):
    cmd = [VENV_PYTHON, SPLISHSPLASH, "--particles", str(particles), "--steps", str(steps), "--json"]
    if threads:
        cmd += ["--threads", str(threads)]
    commands.append(show(cmd))
    out, _, seconds = run(cmd)
    reports = [json.loads(l) for l in out.splitlines() if l.startswith("{")]
    if not reports:
        raise RuntimeError(f"the SPlisHSPlasH harness printed no report: {out[-2000:]}")
    report = reports[-1]
    report["wall_s"] = round(seconds, 1)
    return report


def salva(particles, steps, threads, commands):
    cmd = ["cargo", "run", "--quiet", "--release", "--manifest-path", SALVA_MANIFEST, "--", str(particles), str(steps)]
    env = {"RAYON_NUM_THREADS": str(threads)} if threads else None
    commands.append(show(cmd, env))
    out, _, seconds = run(cmd, env)
    report = None
    threads_seen = None
    for line in out.splitlines():
        m = SALVA_THREADS.match(line)
        if m:
            threads_seen = int(m.group(1))
        m = SALVA_LINE.match(line)
        if m and int(m.group("particles")) == particles:
            report = {
                "solver": "salva3d",
                "version": "0.11.0",
                "method": "DFSPH",
                "particles": particles,
                "threads": threads_seen,
                "ms_per_substep": float(m.group("salva")),
                "internal_substeps_per_step": float(m.group("substeps")),
                "pbf_server_ms_alternating": float(m.group("ours")),
                "ratio_alternating": float(m.group("ratio")),
                "steps": steps,
            }
    if report is None:
        raise RuntimeError(f"no salva line for {particles} particles in its output:\n{out[-2000:]}")
    report["wall_s"] = round(seconds, 1)
    return report


RUNNERS = {"pbf-server": pbf_server, "splishsplash": splishsplash, "salva": salva}


# --------------------------------------------------------------------------------------------
# Output
# --------------------------------------------------------------------------------------------


def ratio(a, b):
    return round(a / b, 3) if a is not None and b else None


def fmt(value, digits=2, suffix=""):
    return "-" if value is None else f"{value:.{digits}f}{suffix}"


def table(result):
    rows = [
        (
            "particles",
            "pbf-server ms/sub-step",
            "pbf-server ms/sane frame",
            "SPlisHSPlasH ms/step",
            "salva ms/sub-step",
            "SPlisHSPlasH / pbf-server",
            "salva / pbf-server",
        )
    ]
    notes = []
    for size in result["sizes"]:
        ours, sph, sal = size.get("pbf-server"), size.get("splishsplash"), size.get("salva")
        frame = None
        if ours:
            setting = f"{ours['substeps_per_frame']} sub-steps"
            if ours.get("frame_iterations"):
                setting += f" x {ours['frame_iterations']} it."
            frame = f"{ours['ms_per_frame']:.2f} ({setting})" if ours.get("sane") else "none sane"
        rows.append(
            (
                str(size["particles"]),
                fmt(ours and ours["ms_per_substep"]),
                frame or "-",
                fmt(sph and sph["ms_per_step"]),
                fmt(sal and sal["ms_per_substep"]),
                fmt(size["ratios"]["splishsplash_per_pbf_server"], suffix=" x"),
                fmt(size["ratios"]["salva_per_pbf_server"], suffix=" x"),
            )
        )
        if sph:
            notes.append(
                f"{size['particles']}: SPlisHSPlasH after {sph['simulated_s']:.3f} s: y in "
                f"[{sph['y_min']:.3f}, {sph['y_max']:.3f}] m, {sph['outside']} particles outside its tank"
            )
        if sph and sph["particles"] != size["particles"]:
            notes.append(f"{size['particles']}: SPlisHSPlasH made {sph['particles']} particles (whole 20 x 20 layers)")
        if sal:
            notes.append(
                f"{size['particles']}: salva's own in-process figure, alternating steps: pbf-server "
                f"{sal['pbf_server_ms_alternating']:.2f} ms, salva / pbf-server = {sal['ratio_alternating']:.2f} "
                f"({sal['internal_substeps_per_step']:.2f} internal CFL sub-steps per 1/120 s step)"
            )
        for solver, error in size.get("errors", {}).items():
            notes.append(f"{size['particles']}: {solver} failed: {error.splitlines()[0]}")
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = ["  ".join(cell.rjust(w) for cell, w in zip(row, widths)) for row in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return lines, notes


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--particles", default="32000,128000", help="comma-separated counts (default 32000,128000)")
    parser.add_argument("--steps", type=int, default=20, help="timed sub-steps per size and solver (default 20)")
    parser.add_argument("--threads", type=int, default=None, help="threads for all three (default: all cores)")
    parser.add_argument("--only", default=",".join(SOLVERS), help="solvers to run (default all: pbf-server,splishsplash,salva)")
    parser.add_argument("--build", action="store_true", help="run cargo build --release first even when pbf-server exists")
    parser.add_argument("--json", action="store_true", help="print the combined result as one JSON object")
    args = parser.parse_args()
    sizes = [int(s) for s in args.particles.split(",") if s.strip()]
    if not sizes or min(sizes) < 1:
        parser.error("--particles needs one or more counts of at least 1")
    if args.steps < 1:
        parser.error("--steps must be at least 1")
    solvers = [s.strip() for s in args.only.split(",") if s.strip()]
    unknown = sorted(set(solvers) - set(SOLVERS))
    if unknown or not solvers:
        parser.error(f"--only takes some of {','.join(SOLVERS)}; unknown: {unknown}")

    setup_commands, commands = [], []
    if "pbf-server" in solvers:
        ensure_pbf_server(setup_commands, args.build)
    if "splishsplash" in solvers:
        ensure_venv(setup_commands)
    if "salva" in solvers:
        ensure_salva(setup_commands)

    result = {
        "machine": machine(),
        "git": git_state(),
        "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "particles": sizes,
        "steps": args.steps,
        "threads": args.threads or "all cores",
        "sizes": [],
        "setup_commands": setup_commands,
        "commands": commands,
    }
    for particles in sizes:
        size = {"particles": particles, "errors": {}}
        for solver in SOLVERS:
            if solver not in solvers:
                continue
            log(f"{particles} particles: {solver}")
            try:
                size[solver] = RUNNERS[solver](particles, args.steps, args.threads, commands)
                log(f"{particles} particles: {solver} done in {size[solver]['wall_s']} s")
            except (RuntimeError, OSError, ValueError) as e:
                size[solver] = None
                size["errors"][solver] = str(e)
                log(f"{particles} particles: {solver} FAILED: {e}")
        ours = size.get("pbf-server")
        base = ours["ms_per_substep"] if ours else None
        sph, sal = size.get("splishsplash"), size.get("salva")
        size["ratios"] = {
            "splishsplash_per_pbf_server": ratio(sph and sph["ms_per_step"], base),
            "salva_per_pbf_server": ratio(sal and sal["ms_per_substep"], base),
        }
        result["sizes"].append(size)
    result["finished"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    if hasattr(os, "getloadavg"):
        result["machine"]["load_average_at_end"] = [round(x, 2) for x in os.getloadavg()]

    if args.json:
        print(json.dumps(result, indent=1))
        return
    m = result["machine"]
    print(f"Dam break, {args.steps} timed sub-steps of 1/120 s per size after 3 of warm-up (medians), one solver at a time")
    g = result["git"]
    print(f"Tree: {g['commit']}{' (with uncommitted changes)' if g['dirty'] else ''}")
    print(f"Machine: {m['cpu']}, {m['logical_cores']} logical cores ({m['usable_cores']} usable), {m['os']}; "
          f"load average {m.get('load_average')} at the start, {m.get('load_average_at_end')} at the end")
    first = next((s for s in result["sizes"] if s.get("pbf-server")), None)
    if first:
        o = first["pbf-server"]
        print(f"pbf-server: {o['threads']} threads, SIMD {o['simd']}, {o['iterations']} density iterations")
    first = next((s for s in result["sizes"] if s.get("splishsplash")), None)
    if first:
        s = first["splishsplash"]
        print(f"SPlisHSPlasH {s['version']}: {s['method']}, {s['threads']} OpenMP threads, {s['iterations']} iterations, "
              f"kernel {s['kernel']}, boundary {s['boundary']}")
    first = next((s for s in result["sizes"] if s.get("salva")), None)
    if first:
        s = first["salva"]
        print(f"salva3d {s['version']}: {s['method']}, {s['threads']} threads, 4 pressure + 1 divergence iterations "
              f"per internal sub-step")
    print()
    lines, notes = table(result)
    print("\n".join(lines))
    if notes:
        print()
        print("\n".join(notes))
    print()
    print("Commands (in the repository root):")
    for c in setup_commands + commands:
        print(f"  {c}")


if __name__ == "__main__":
    main()
