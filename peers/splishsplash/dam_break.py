#!/usr/bin/env python3
"""SPlisHSPlasH 2.19.0 (PyPI pysplishsplash) running its PBF solver on pbf-server's dam break.

Usage:
    target/peers-venv/bin/python peers/splishsplash/dam_break.py \
        [--particles 32000,128000] [--steps 20] [--threads T] \
        [--boundary bender2019|koschier2017|akinci2012] [--json] [--verbose]

Set up the venv once:
    python3 -m venv target/peers-venv
    target/peers-venv/bin/pip install -r peers/splishsplash/requirements.txt

The scene is `Preset::DamBreak.build(Some(n))` of crates/pbf-sim/src/presets.rs: a 1 m x 1 m
column (x, y) of particles 0.05 m apart, as many 0.05 m layers deep (z) as the count needs (at
least 2), in a 3.2 m x 2 m tank exactly that deep. SPlisHSPlasH fills whole blocks, so the count
is rounded up to whole layers of 400 (the real count is reported). The timing is that of
`pbf-server bench` (crates/pbf-validate/src/bench/mod.rs): single steps of 1/120 s from the start
of the flow, 3 of warm-up, then the median of --steps wall-clock step times; PBF with exactly 4
density iterations. See peers/splishsplash/README.md for every setting and why.

Each size runs in its own child process (SPlisHSPlasH keeps global singletons, and OpenMP reads
OMP_NUM_THREADS when it loads). --json prints one JSON object per size on stdout.
"""

import argparse
import ctypes
import ctypes.util
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time

VERSION = "2.19.0"
SPACING = 0.05  # m: the preset's particle spacing (params.rs: particle_spacing)
RADIUS = SPACING / 2.0  # SPlisHSPlasH's particleRadius; its support radius is 4 r = 0.1 m = our h
TIME_STEP = 1.0 / 120.0  # s: the bench's sub-step (FRAME / 2)
ITERATIONS = 4  # the dam break's density iterations
XSPH = 0.01  # the dam break's XSPH coefficient (presets.rs dam_break_params)
TANK = (3.2, 2.0)  # x, y of the tank, m (presets.rs: open_box([3.2, 2.0, depth], 0.0))
COLUMN = 1.0  # m: the column's width (x) and height (y)
PER_LAYER = 20 * 20  # particles in one 0.05 m layer of the column
WARMUP = 3
# m: how much further from the fluid SPlisHSPlasH's walls stand than ours (floor, x = 0 wall and
# both z walls; the far x wall stays at 3.2 m). Our walls are analytic and the preset's first
# layer rests half a spacing (0.025 m) from them. SPlisHSPlasH's boundary maps are not at rest
# there: with the walls at 0.025 m its first PBF step throws particles at 5 to 17 m/s and
# through the walls (at 8000 particles, with Bender 2019 volume maps, Koschier 2017 density maps
# and Akinci 2012 boundary particles alike). 0.05 m more (the first layer 3 r = 0.075 m from the
# walls; SPlisHSPlasH's own dam break leaves 4 r) gives a calm start: the fluid drops about 2 cm
# onto the floor and the front then follows the dam-break experiments (x = 2.4 m at 0.45 s).
WALL_GAP = 0.05

# SPlisHSPlasH's enum values, as the 2.19.0 wheel defines them (pysplishsplash.SimulationMethods,
# pysplishsplash.BoundaryHandlingMethods); the child checks them against the wheel at run time.
PBF = 2
BOUNDARY = {"akinci2012": 0, "koschier2017": 1, "bender2019": 2}

# The unit cube of SPlisHSPlasH's data/models/UnitBox.obj (same vertices and winding).
UNIT_BOX_OBJ = """v -0.5 -0.5 0.5
v 0.5 -0.5 0.5
v -0.5 0.5 0.5
v 0.5 0.5 0.5
v -0.5 0.5 -0.5
v 0.5 0.5 -0.5
v -0.5 -0.5 -0.5
v 0.5 -0.5 -0.5
f 1 2 3
f 3 2 4
f 3 4 5
f 5 4 6
f 5 6 7
f 7 6 8
f 7 8 1
f 1 8 2
f 2 8 4
f 4 8 6
f 7 1 5
f 5 1 3
"""


def depth_layers(particles):
    """The preset's z layers for a particle count: count.div_ceil(400).max(2)."""
    return max(2, -(-particles // PER_LAYER))


def scene_json(particles, boundary):
    """The SPlisHSPlasH scene of the dam break at `particles`, and its real particle count."""
    nz = depth_layers(particles)
    depth = nz * SPACING
    # SPlisHSPlasH puts the first particle of a block 2 r inside its start and fills
    # round(extent / 2r) - 1 particles per axis: a block half a spacing larger on each side than
    # ours puts its particles on exactly our sites (0.025, 0.075, ... in each axis).
    half = SPACING / 2.0
    # The tank: ours, [0, 3.2] x [0, 2] x [0, depth], with the walls the fluid touches moved out
    # by WALL_GAP (closed at y = 2: the flow never reaches it).
    lo = (-WALL_GAP, -WALL_GAP, -WALL_GAP)
    hi = (TANK[0], TANK[1], depth + WALL_GAP)
    tank = (lo, hi)
    cells = lambda extent: max(4, math.ceil(extent / (2.0 * SPACING)))
    scene = {
        "Configuration": {
            "particleRadius": RADIUS,
            "simulationMethod": PBF,
            "gravitation": [0.0, -9.81, 0.0],
            "timeStepSize": TIME_STEP,
            "cflMethod": 0,
            "boundaryHandlingMethod": BOUNDARY[boundary],
            "PBF": {
                "minIterations": ITERATIONS,
                "maxIterations": ITERATIONS,
                "maxError": 0.01,
                "velocityUpdateMethod": 0,
            },
            "enablePartioExport": False,
            "enableVTKExport": False,
            "enableRigidBodyExport": False,
            "enableRigidBodyOBJExport": False,
            "enableRigidBodyPLYExport": False,
            "enableRigidBodyVTKExport": False,
            "enableStateExport": False,
            "enableAsyncExport": False,
        },
        "Materials": [
            {
                "id": "Fluid",
                "density0": 1000.0,
                "XSPH": {"xsph": XSPH, "xsphBoundary": 0.0},
                "viscosityMethod": 0,
                "vorticityMethod": 0,
                "surfaceTensionMethod": 0,
                "dragMethod": 0,
                "elasticityMethod": 0,
            }
        ],
        "RigidBodies": [
            {
                "geometryFile": "box.obj",
                "translation": [(lo[a] + hi[a]) / 2.0 for a in range(3)],
                "rotationAxis": [1.0, 0.0, 0.0],
                "rotationAngle": 0.0,
                "scale": [hi[a] - lo[a] for a in range(3)],
                "isDynamic": False,
                "isWall": True,
                "mapInvert": True,
                "mapThickness": 0.0,
                # Cells of 2 spacings (the support radius), as SPlisHSPlasH's DamBreakModel.json.
                "mapResolution": [cells(hi[a] - lo[a]) for a in range(3)],
            }
        ],
        "FluidBlocks": [
            {
                "id": "Fluid",
                "denseMode": 0,
                "start": [-half, -half, -half],
                "end": [COLUMN + half, COLUMN + half, depth + half],
            }
        ],
    }
    return scene, PER_LAYER * nz, tank


# --------------------------------------------------------------------------------------------
# The child: one size, in this process.
# --------------------------------------------------------------------------------------------


def load_wheel():
    """Imports pysplishsplash. The wheel bundles its own libGLdispatch but links the system's
    libGL.so.1 when there is one; the two GL dispatch libraries then crash the import
    (segfault in __glDispatchInit). Loading the system libGL first, globally, makes every GL
    symbol resolve to the system's copy. Nothing here draws: the GL libraries only load."""
    gl = ctypes.util.find_library("GL")
    if gl:
        try:
            ctypes.CDLL(gl, mode=ctypes.RTLD_GLOBAL)
        except OSError:
            pass
    import pysplishsplash  # noqa: E402

    return pysplishsplash


def openmp_threads():
    """omp_get_max_threads() of the libgomp the wheel loaded (None when not found)."""
    try:
        with open("/proc/self/maps") as maps:
            for line in maps:
                path = line.split()[-1]
                if "libgomp" in path:
                    return int(ctypes.CDLL(path).omp_get_max_threads())
    except (OSError, ValueError):
        pass
    return None


def parameters(obj):
    """Every parameter of a SPlisHSPlasH ParameterObject: name -> value (enums as 'id (name)')."""
    out = {}
    if obj is None:
        return out
    for i in range(obj.numParameters()):
        name = obj.getName(i)
        kind = obj.getType(i).name
        try:
            if kind == "BOOL":
                value = obj.getValueBool(i)
            elif kind == "ENUM":
                value = obj.getValueInt(i)
                names = {e.id: e.name for e in obj.getEnumValues(i)}
                value = f"{value} ({names.get(value, '?')})"
            elif kind in ("FLOAT", "DOUBLE"):
                value = round(obj.getValueFloat(i), 9)
            elif kind.startswith("UINT"):
                value = obj.getValueUInt(i)
            elif kind.startswith("INT"):
                value = obj.getValueInt(i)
            elif kind == "VEC_FLOAT" or kind == "VEC_DOUBLE":
                value = [round(float(v), 6) for v in obj.getVec3ValueReal(i).flatten()]
            elif kind == "STRING":
                value = obj.getValueString(i)
            else:
                continue
        except Exception:  # a parameter this binding cannot read back
            continue
        out[name] = value
    return out


def check_settings(settings, boundary):
    """Fails unless SPlisHSPlasH read back every setting this benchmark depends on."""
    sim, step, model, xsph = (settings[k] for k in ("Simulation", "TimeStep", "FluidModel", "XSPH"))
    enum_id = lambda v: int(str(v).split()[0])
    close = lambda a, b: abs(float(a) - float(b)) <= 1e-6 * max(1.0, abs(float(b)))
    checks = {
        "simulationMethod is PBF": enum_id(sim["simulationMethod"]) == PBF and "PBF" in sim["simulationMethod"],
        "cflMethod is None": sim["cflMethod"] == "0 (None)",
        "boundaryHandlingMethod": enum_id(sim["boundaryHandlingMethod"]) == BOUNDARY[boundary],
        "particleRadius 0.025": close(sim["particleRadius"], RADIUS),
        "support radius 0.1": close(settings["support_radius"], 4 * RADIUS),
        "gravitation": all(close(a, b) for a, b in zip(sim["gravitation"], (0.0, -9.81, 0.0))),
        "time step 1/120 s": close(settings["TimeManager"]["timeStepSize"], TIME_STEP),
        "minIterations": step["minIterations"] == ITERATIONS,
        "maxIterations": step["maxIterations"] == ITERATIONS,
        "first-order velocity update": step["velocityUpdateMethod"] == "0 (First Order Update)",
        "density0 1000": close(model["density0"], 1000.0),
        "xsph": close(xsph["xsph"], XSPH) and close(xsph["xsphBoundary"], 0.0),
    }
    for method in ("viscosity", "vorticity", "surfaceTension", "drag", "elasticity"):
        checks[f"{method}Method None"] = model[f"{method}Method"] == "0 (None)"
    failed = [name for name, ok in checks.items() if not ok]
    if failed:
        raise SystemExit(f"SPlisHSPlasH did not take these settings: {failed}; it read {settings}")


def run_child(particles, steps, boundary, verbose):
    sph = load_wheel()
    # The enum values this script writes into the scene, checked against the wheel.
    if sph.SimulationMethods.PBF.value != PBF:
        raise SystemExit(f"pysplishsplash: PBF is {sph.SimulationMethods.PBF.value}, not {PBF}")
    wheel_boundary = {
        "akinci2012": sph.BoundaryHandlingMethods.Akinci2012.value,
        "koschier2017": sph.BoundaryHandlingMethods.Koschier2017.value,
        "bender2019": sph.BoundaryHandlingMethods.Bender2019.value,
    }
    if wheel_boundary != BOUNDARY:
        raise SystemExit(f"pysplishsplash: boundary methods are {wheel_boundary}")

    scene, expected, tank = scene_json(particles, boundary)
    total = WARMUP + steps
    with tempfile.TemporaryDirectory(prefix="splishsplash-dam-break-") as tmp:
        with open(os.path.join(tmp, "box.obj"), "w") as f:
            f.write(UNIT_BOX_OBJ)
        scene_file = os.path.join(tmp, "dam_break.json")
        with open(scene_file, "w") as f:
            json.dump(scene, f, indent=1)
        output = os.path.join(tmp, "output")

        started = time.perf_counter()
        base = sph.Exec.SimulatorBase()
        # Headless: no GUI, no boundary cache, output (the log only) into the temp dir; stop
        # half a step after the last timed step (it stops once time > stopAt).
        base.init(
            sceneFile=scene_file,
            programName="peer-splishsplash",
            useCache=False,
            outputDir=output,
            initialPause=False,
            useGui=False,
            stopAt=(total - 0.5) * TIME_STEP,
        )
        for exporter in list(base.getParticleExporters()) + list(base.getRigidBodyExporters()):
            base.activateExporter(exporter.name, False)

        stamps = []
        iterations = []

        def on_step():
            stamps.append(time.perf_counter())
            step = sph.Simulation.getCurrent().getTimeStep()
            if hasattr(step, "getNumIterations"):
                iterations.append(step.getNumIterations())

        base.setTimeStepCB(on_step)
        base.initSimulation()
        sim = sph.Simulation.getCurrent()
        model = sim.getFluidModel(0)
        settings = {
            "Simulation": parameters(sim),
            "TimeStep": parameters(sim.getTimeStep()),
            "TimeManager": parameters(sph.TimeManager.getCurrent()),
            "FluidModel": parameters(model),
            "XSPH": parameters(model.getXSPH()),
            "support_radius": round(sim.getSupportRadius(), 9),
            "time_step_method": sim.getTimeStep().getMethodName()
            if hasattr(sim.getTimeStep(), "getMethodName")
            else type(sim.getTimeStep()).__name__,
        }
        check_settings(settings, boundary)
        # runSimulation() builds the boundary data (the volume maps), then steps until stopAt.
        base.runSimulation()
        ended = time.perf_counter()

        count = model.numActiveParticles()
        positions = [model.getPosition(i) for i in range(count)]
        ys = [float(p[1]) for p in positions]
        limits = list(zip(*tank))
        tolerance = 1e-3
        outside = sum(
            1
            for p in positions
            if any(not (lo - tolerance <= float(p[a]) <= hi + tolerance) for a, (lo, hi) in enumerate(limits))
        )
        sim_time = sph.TimeManager.getCurrent().getTime()
        threads = openmp_threads()
        written = sorted(
            os.path.relpath(os.path.join(d, f), output)
            for d, _, files in os.walk(output)
            for f in files
            if not f.endswith(".txt")
        )
        base.cleanup()

    if len(stamps) != total:
        raise SystemExit(f"expected {total} steps, SPlisHSPlasH ran {len(stamps)}")
    if set(iterations[WARMUP:]) != {ITERATIONS}:
        raise SystemExit(f"PBF ran {sorted(set(iterations))} iterations per step, not {ITERATIONS}")
    if written:
        raise SystemExit(f"SPlisHSPlasH exported files: {written[:5]}")
    times = [(stamps[k] - stamps[k - 1]) * 1e3 for k in range(WARMUP, total)]
    first = stamps[0] if stamps else ended
    result = {
        "solver": "splishsplash",
        "version": VERSION,
        "method": "PBF",
        "particles": count,
        "threads": threads,
        "ms_per_step": round(statistics.median(times), 4),
        "steps": steps,
        "requested_particles": particles,
        "boundary": boundary,
        "min_ms": round(min(times), 4),
        "iterations": ITERATIONS,
        "kernel": f"{settings['Simulation']['kernel']} / {settings['Simulation']['gradKernel']}",
        "setup_s": round(first - started, 3),
        "simulated_s": round(sim_time, 6),
        "y_min": round(min(ys), 5),
        "y_max": round(max(ys), 5),
        "outside": outside,
        "exported_files": len(written),
    }
    if verbose:
        result["settings"] = settings
        result["step_ms"] = [round(t, 3) for t in times]
    if count != expected:
        print(f"note: SPlisHSPlasH made {count} particles, the scene asked {expected}", file=sys.stderr)
    print("RESULT " + json.dumps(result), flush=True)


# --------------------------------------------------------------------------------------------
# The parent: one child per size.
# --------------------------------------------------------------------------------------------


def run_size(particles, steps, threads, boundary, verbose):
    env = dict(os.environ, OMP_NUM_THREADS=str(threads))
    cmd = [
        sys.executable,
        os.path.abspath(__file__),
        "--_child",
        str(particles),
        "--steps",
        str(steps),
        "--boundary",
        boundary,
    ]
    if verbose:
        cmd.append("--verbose")
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True)
    lines = [l for l in proc.stdout.splitlines() if l.startswith("RESULT ")]
    if proc.returncode != 0 or not lines:
        sys.stderr.write(proc.stdout[-4000:] + proc.stderr[-4000:])
        raise SystemExit(f"SPlisHSPlasH at {particles} particles failed (exit {proc.returncode})")
    if verbose:
        sys.stderr.write(proc.stdout + proc.stderr)
    return json.loads(lines[-1][len("RESULT ") :])


def cores():
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--particles", default="32000,128000", help="comma-separated counts (default 32000,128000)")
    parser.add_argument("--steps", type=int, default=20, help="timed steps per size after 3 of warm-up (default 20)")
    parser.add_argument("--threads", type=int, default=None, help="OpenMP threads (OMP_NUM_THREADS; default all cores)")
    parser.add_argument("--boundary", choices=sorted(BOUNDARY), default="bender2019", help="boundary handling (default bender2019: volume maps)")
    parser.add_argument("--json", action="store_true", help="one JSON object per size instead of text")
    parser.add_argument("--verbose", action="store_true", help="SPlisHSPlasH's log, every setting it read back, each step's time")
    parser.add_argument("--_child", type=int, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.steps < 1:
        parser.error("--steps must be at least 1")

    if args._child is not None:
        run_child(args._child, args.steps, args.boundary, args.verbose)
        return

    sizes = [int(s) for s in args.particles.split(",") if s.strip()]
    if not sizes or min(sizes) < 1:
        parser.error("--particles needs one or more counts of at least 1")
    threads = args.threads or cores()
    if not args.json:
        print(
            f"SPlisHSPlasH {VERSION} PBF, {threads} OpenMP threads, boundary {args.boundary}; "
            f"median ms per 1/120 s step over {args.steps} steps after {WARMUP} of warm-up"
        )
    for n in sizes:
        r = run_size(n, args.steps, threads, args.boundary, args.verbose)
        if args.json:
            print(json.dumps(r), flush=True)
        else:
            print(
                f"{r['particles']:>7} particles ({n} asked), {r['threads']} threads: "
                f"{r['ms_per_step']:8.2f} ms/step (median; min {r['min_ms']:.2f}), "
                f"iterations {r['iterations']}, setup {r['setup_s']:.1f} s; "
                f"after {r['simulated_s']:.3f} s y in [{r['y_min']:.3f}, {r['y_max']:.3f}] m, "
                f"{r['outside']} outside the tank",
                flush=True,
            )


if __name__ == "__main__":
    main()
