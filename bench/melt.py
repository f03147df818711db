#!/usr/bin/env python3
"""Melting-scene benchmark: the built-in `ice-cube` (a 4 cm ice cube on 10 °C ground in
20 °C air, thermal_time_scale 1000) at a finer particle spacing, run to the end of a short
duration with `thaw run`.

The cube starts at -0.1 °C (the built-in starts at -10 °C) so that its surface melts
within the short runs a benchmark can afford: at 0.4 mm spacing (a million particles) the
heat step is 3.3e-5 s, 150 thermal sub-steps per 5 ms step.

Reported for each run: particles, wall seconds, wall seconds per simulated second, ms per
step, thermal sub-steps, particles melted by the end, the share of each stage, and peak
memory per particle (the process's peak RSS over its particles: everything, the binary and
its threads included).

    python3 bench/melt.py                          # 100k particles (0.86 mm), 0.05 s
    python3 bench/melt.py --edge 100 --duration 0.02   # 1M particles
    python3 bench/melt.py --scaling                # also on 1 thread: the speed-up
"""

import argparse
import subprocess
import tempfile
from pathlib import Path

from thawrun import run_scene, thaw_binary

ROOT = Path(__file__).resolve().parent.parent
SIDE = 0.04  # m, the cube's edge in `ice-cube`


def scene(thaw, edge, duration):
    text = subprocess.run([thaw, "scenes", "ice-cube"], capture_output=True, text=True, check=True).stdout
    d = SIDE / edge
    out = []
    for line in text.splitlines():
        key = line.split("=")[0].strip()
        if key == "particle_spacing":
            line = f"particle_spacing = {d!r}"
        elif key == "duration":
            line = f"duration = {duration!r}"
        elif key == "frame_rate":
            # Two frames after the first: the output is part of what is measured.
            line = f"frame_rate = {2.0 / duration!r}"
        elif key == "temperature" and "-10" in line:
            line = "temperature = 273.05"
        out.append(line)
    return "\n".join(out) + "\n"


def run(thaw, edge, duration, threads, work):
    path = work / f"melt{edge}.toml"
    path.write_text(scene(thaw, edge, duration))
    info = run_scene(thaw, path, work / f"out{edge}-{threads}", threads)
    return {
        "particles": info["particles"],
        "wall": info["wall_seconds"],
        "process_wall": info["process_wall"],
        "steps": info["steps"],
        "substeps": info["thermal_substeps"],
        "water": int(float(info["last"].get("water", "0"))),
        "stages": info["shares"],
        "bytes_per_particle": info["bytes_per_particle"],
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--edge", type=int, default=46, help="particles per edge of the cube (46: 97,336; 100: 1,000,000)")
    ap.add_argument("--duration", type=float, default=0.05, help="simulated seconds")
    ap.add_argument("--threads", type=int, default=0, help="threads (default: all cores)")
    ap.add_argument("--scaling", action="store_true", help="also run on 1 thread")
    ap.add_argument(
        "--thaw",
        help="the thaw binary to run (default: this checkout's release build, rebuilt first if stale)",
    )
    a = ap.parse_args()
    a.thaw = thaw_binary(a.thaw)
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        r = run(a.thaw, a.edge, a.duration, a.threads, work)
        r1 = run(a.thaw, a.edge, a.duration, 1, work) if a.scaling else None
    print(f"melting ice cube, {a.edge}^3 particles, {a.duration} s simulated, threads {a.threads or 'all'}")
    print("| particles | wall s | wall s per simulated s | ms per step | steps | thermal sub-steps | melted | peak memory per particle |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    print(
        f"| {r['particles']} | {r['wall']:.1f} | {r['wall'] / a.duration:.0f} | {1000 * r['wall'] / max(r['steps'], 1):.0f} "
        f"| {r['steps']} | {r['substeps']} | {r['water']} | {r['bytes_per_particle']:.0f} B |"
    )
    print("stage shares: " + ", ".join(f"{k} {100 * v:.0f} %" for k, v in sorted(r["stages"].items(), key=lambda kv: -kv[1])))
    if r1:
        print(f"1 thread: {r1['wall']:.1f} s; speed-up to {a.threads or 'all'} threads {r1['wall'] / r['wall']:.2f}x")


if __name__ == "__main__":
    main()
