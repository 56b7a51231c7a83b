#!/usr/bin/env python3
"""A parameter sweep over HTTP: every (viscosity, iterations) pair runs as its own session,
recorded to MCAP, and one CSV row per run gives its largest compression and how far it spread.

    python examples/sweep.py http://127.0.0.1:8080 --viscosity 0 1 10 --iterations 2 4 8

Each run is stepped by hand (paused, then one step at a time), so the largest compression is
the largest of every step's ``max_compression`` (max(rho / rho0 - 1, 0) over the particles),
not of a sample. The spread radius is, at the last step, the largest horizontal distance of a
particle from the fluid's centre of mass (m). Recordings keep the server's names,
``sweep-v<viscosity>-i<iterations>-<time>.mcap``; download them with ``Client.download_recording``.
"""

from __future__ import annotations

import argparse
import csv
import sys
import time

import numpy as np

from pbf_client import ApiError, Client, Frame


def run(client: Client, scene: str, particles: int, steps: int, viscosity: float, iterations: int) -> dict[str, object]:
    """One run of the sweep: its CSV row."""
    name = f"sweep-v{viscosity:g}-i{iterations}-{int(time.time() * 1000)}"
    session = client.create_session(
        scene,
        {"viscosity": viscosity, "iterations": iterations},
        particles=particles,
        pace="realtime",
        max_steps=steps,
        record={"name": name},
    )
    try:
        if session.snapshot["state"] == "running":
            session.pause()
        worst = float(session.snapshot["stats"].get("max_compression") or 0.0)
        while session.snapshot["step"] < steps and session.snapshot["state"] == "paused":
            snapshot = session.step(1)
            worst = max(worst, float(snapshot["stats"].get("max_compression") or 0.0))
        # The last frame, as the stream shows a paused or finished session.
        frame = next(item for item in session.frames() if isinstance(item, Frame))
        horizontal = frame.positions[:, [0, 2]].astype(np.float64)
        radius = float(np.max(np.linalg.norm(horizontal - horizontal.mean(axis=0), axis=1)))
        recording = session.refresh()["recording"]
        return {
            "viscosity": viscosity,
            "iterations": iterations,
            "steps": session.snapshot["step"],
            "particles": frame.count,
            "max_compression": f"{worst:.6f}",
            "spread_radius_m": f"{radius:.6f}",
            "recording": recording["name"] if recording else "",
        }
    finally:
        # Deleting a session finishes its recording.
        session.delete()


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("url", help="the server, as http://HOST:PORT")
    parser.add_argument("--token", help="the server's --token, if it has one")
    parser.add_argument("--scene", default="honey_drop", help="a preset (default honey_drop)")
    parser.add_argument("--particles", type=int, default=2000, help="particles per run (default 2000)")
    parser.add_argument("--steps", type=int, default=120, help="steps per run (default 120, 2 s)")
    parser.add_argument("--viscosity", type=float, nargs="+", default=[0.0, 1.0, 10.0], help="Pa·s values")
    parser.add_argument("--iterations", type=int, nargs="+", default=[2, 4, 8], help="constraint iterations")
    parser.add_argument("--out", default="sweep.csv", help="the CSV to write (default sweep.csv)")
    args = parser.parse_args(argv)
    columns = ["viscosity", "iterations", "steps", "particles", "max_compression", "spread_radius_m", "recording"]
    with Client(args.url, token=args.token) as client, open(args.out, "w", newline="") as out:
        writer = csv.DictWriter(out, fieldnames=columns)
        writer.writeheader()
        for viscosity in args.viscosity:
            for iterations in args.iterations:
                try:
                    row = run(client, args.scene, args.particles, args.steps, viscosity, iterations)
                except ApiError as error:
                    print(f"viscosity {viscosity:g}, iterations {iterations}: {error}", file=sys.stderr)
                    return 1
                writer.writerow(row)
                out.flush()
                print(f"viscosity {viscosity:g} Pa·s, {iterations} iterations: max compression "
                      f"{float(row['max_compression']):.4f}, spread {float(row['spread_radius_m']):.3f} m")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
