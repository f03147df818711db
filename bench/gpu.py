#!/usr/bin/env python3
"""GPU benchmark: thaw's GPU backend against its CPU backend on the same scenes, one run of
each on the same machine, on whatever wgpu adapter is present (`--device gpu`; a software
adapter such as lavapipe too, though it measures a CPU, not a GPU).

The scenes:
- the reference dam break of `bench/dam_break.py` (29,791 and 103,823 water particles, no
  bodies, no heat), and the same at 1,000,000 particles (100 per edge);
- a melting ice sculpture: the Stanford-bunny mesh of `examples/bunny.obj` scaled to
  `--height` (20 cm) and voxelised at the spacing that gives it about `--particles`
  (1,000,000) particles, at -0.1 C, standing free (a rigid body) on a plate of rigid
  material held at 40 C, in 20 C air, with the built-in scenes' thermal_time_scale of
  1000, so that its bottom and surface melt within a short run and the meltwater runs off
  the plate.

Each scene runs for `--duration` and for twice it on each backend, and the figures are of
the difference (the second half's steps): the setup (voxelising, opening the adapter,
compiling the shaders, the first frame) is left out, as is most of what a short run
would otherwise measure. Reported for each scene and backend: particles, the steps of
the second half, ms per step, wall seconds per simulated second and the GPU's speed-up
over the CPU backend; the adapter the GPU runs read back from `run.json`. The CPU runs use
every core (`--threads`).

    python3 bench/gpu.py                                   # every scene, both backends
    python3 bench/gpu.py --scenes dam30k sculpture --particles 30000 --duration 0.02
    python3 bench/gpu.py --skip-cpu                        # the GPU alone (1M on the CPU is slow)
"""

import argparse
import tempfile
from pathlib import Path

from dam_break import thaw_scene as dam_scene
from thawrun import run_scene, thaw_binary

ROOT = Path(__file__).resolve().parent.parent
BUNNY = ROOT / "examples" / "bunny.obj"
SCENES = ["dam30k", "dam100k", "dam1m", "sculpture"]
DAM_EDGE = {"dam30k": 31, "dam100k": 47, "dam1m": 100}


def mesh_volume(path: Path) -> float:
    """The volume of the closed triangle mesh of an OBJ file, m^3 at scale 1 (the
    divergence theorem: the sum of the signed tetrahedra from the origin)."""
    v, vol = [], 0.0
    for line in path.read_text().splitlines():
        t = line.split()
        if not t:
            continue
        if t[0] == "v":
            v.append(tuple(float(x) for x in t[1:4]))
        elif t[0] == "f":
            idx = [int(x.split("/")[0]) - 1 for x in t[1:]]
            a = v[idx[0]]
            for b, c in zip((v[k] for k in idx[1:-1]), (v[k] for k in idx[2:])):
                vol += (
                    a[0] * (b[1] * c[2] - b[2] * c[1])
                    - a[1] * (b[0] * c[2] - b[2] * c[0])
                    + a[2] * (b[0] * c[1] - b[1] * c[0])
                ) / 6.0
    return abs(vol)


def sculpture_scene(particles: int, height: float, duration: float, frame_rate: float) -> str:
    """The melting bunny on a warm plate at the spacing that gives it about `particles`
    particles (the bunny of examples/bunny.obj is 1 high at scale 1; the volume of its
    overlapping shells, `mesh_volume`, is more than the voxels fill, so it gets fewer)."""
    d = (mesh_volume(BUNNY) * height**3 / particles) ** (1.0 / 3.0)
    plate = 3 * d
    half_x, half_z = 0.6 * height, 0.4 * height
    return f"""# Melting ice sculpture (bench/gpu.py): about {particles} particles of ice.
format = 1

[simulation]
particle_spacing = {d!r}
duration = {duration!r}
frame_rate = {frame_rate!r}
thermal_time_scale = 1000.0

[air]
temperature = 293.15

[ground]
height = 0.0
temperature = 293.15

[[object]]
name = "plate"
shape = "box"
min = [{-half_x!r}, 0.0, {-half_z!r}]
max = [{half_x!r}, {plate!r}, {half_z!r}]
material = "rigid"
temperature = 313.15
fixed = true
fixed_temperature = true

[[object]]
name = "sculpture"
shape = "mesh"
path = "{BUNNY}"
scale = {height!r}
translation = [0.0, {plate!r}, 0.0]
material = "ice"
temperature = 273.05
"""


def scene_text(name, a, duration):
    # Two frames per `--duration`: the output is part of what is measured.
    rate = 2.0 / a.duration
    if name in DAM_EDGE:
        return dam_scene(DAM_EDGE[name], duration, 0.0).replace("frame_rate = 10", f"frame_rate = {rate!r}")
    return sculpture_scene(a.particles, a.height, duration, rate)


def run(exe, name, a, work, device):
    """The scene `name` for `--duration` and for twice it on `device`: the second half's
    steps and wall time."""
    infos = []
    for k in (1, 2):
        path = work / f"{name}-{k}.toml"
        path.write_text(scene_text(name, a, k * a.duration))
        infos.append(run_scene(exe, path, work / f"{name}-{k}-{device}", a.threads, device))
    first, both = infos
    steps = both["steps"] - first["steps"]
    wall = both["wall_seconds"] - first["wall_seconds"]
    return {
        "particles": both["particles"],
        "steps": steps,
        "wall": wall,
        "ms_per_step": 1000.0 * wall / max(steps, 1),
        "per_simulated_second": wall / a.duration,
        "water": int(float(both["last"].get("water", "0"))),
        "device": both.get("device", "cpu"),
    }


def adapter(device) -> str:
    if isinstance(device, dict):
        return f"{device['name']} ({device['backend']}, {device['driver']}, {device['type']})"
    return str(device)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenes", nargs="+", choices=SCENES, default=SCENES)
    ap.add_argument("--duration", type=float, default=0.05, help="simulated seconds of each run")
    ap.add_argument("--particles", type=int, default=1_000_000, help="the sculpture's particles (about)")
    ap.add_argument("--height", type=float, default=0.2, help="the sculpture's height, m")
    ap.add_argument("--threads", type=int, default=0, help="CPU threads (default: all cores)")
    ap.add_argument("--skip-cpu", action="store_true", help="run the GPU backend alone")
    ap.add_argument(
        "--thaw",
        help="the thaw binary to run (default: this checkout's release build, rebuilt first if stale)",
    )
    a = ap.parse_args()
    a.thaw = thaw_binary(a.thaw)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        for name in a.scenes:
            g = run(a.thaw, name, a, work, "gpu")
            c = None if a.skip_cpu else run(a.thaw, name, a, work, "cpu")
            rows.append((name, g, c))
    print(
        f"GPU backend on {adapter(rows[0][1]['device'])}; the second {a.duration} s of {2 * a.duration} s "
        f"simulated; CPU threads {a.threads or 'all'}"
    )
    print("| scene | particles | backend | steps | ms per step | wall s per simulated s | water at the end | GPU speed-up |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for name, g, c in rows:
        speed = f"{c['wall'] / g['wall']:.2f}x" if c else "n/a"
        print(
            f"| {name} | {g['particles']} | GPU | {g['steps']} | {g['ms_per_step']:.1f} "
            f"| {g['per_simulated_second']:.1f} | {g['water']} | {speed} |"
        )
        if c:
            print(
                f"| {name} | {c['particles']} | CPU | {c['steps']} | {c['ms_per_step']:.1f} "
                f"| {c['per_simulated_second']:.1f} | {c['water']} | |"
            )


if __name__ == "__main__":
    main()
