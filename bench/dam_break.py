#!/usr/bin/env python3
"""Reference dam break: thaw against SPlisHSPlasH (PyPI `pysplishsplash`), same scene,
same tolerances, measured in one run.

The scene (the water issue's reference): a 4 x 3 x 1.5 m box, a cube of water of n
particles per edge at its left end (n = 31: 29,791 particles at spacing 0.03125 m; n = 47:
103,823 at 1/48 m), DFSPH with a mean density error of 0.05 %, a divergence error of 0.1 %,
at most 100 iterations each, an adaptive step of at most 5 ms.

Both simulate water with its kinematic viscosity (1e-6 m^2/s, SPlisHSPlasH's standard
viscosity, thaw's default with its XSPH 0.1) and no surface tension (the SPlisHSPlasH scene
has none); thaw is also run with its default surface tension (0.05) to show its cost.

SPlisHSPlasH runs at its best for this scene: with the volume maps of Bender et al. 2019
(boundaryHandlingMethod 2), which its documentation recommends for static walls, read back
from the run; `--particle-walls` adds a row with its particle walls (method 0).

Reported for each simulator: wall seconds per simulated second, ms per step, pressure
iterations per step, and (thaw) the mean density error and the share of each stage.

    python3 bench/dam_break.py                      # n = 31, 1 simulated second, both
    python3 bench/dam_break.py --edge 47            # the 100k case
    python3 bench/dam_break.py --skip-splishsplash  # thaw alone
    python3 bench/dam_break.py --skip-splishsplash --gpu --duration 0.2  # and its GPU backend

SPlisHSPlasH is installed into bench/.venv (numpy < 2; its wheel's bundled GL dispatcher
crashes on import next to Debian's libGLX, so the system's libGLdispatch is preloaded).
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

from thawrun import run_scene, thaw_binary

ROOT = Path(__file__).resolve().parent.parent
BOX = (4.0, 3.0, 1.5)
# Water's kinematic viscosity, m^2/s, in both simulators (thaw's default).
VISCOSITY = 1.0e-6


def thaw_scene(edge, duration, surface_tension):
    d = 1.0 / (edge + 1)
    side = edge * d
    return textwrap.dedent(
        f"""\
        # Reference dam break (bench/dam_break.py): {edge}^3 water particles.
        format = 1

        [simulation]
        particle_spacing = {d!r}
        duration = {duration!r}
        frame_rate = 10
        max_time_step = 0.005

        [air]
        temperature = 293.15

        [fluid]
        max_density_error = 0.0005
        max_divergence_error = 0.001
        max_iterations = 100
        viscosity = {VISCOSITY!r}
        surface_tension = {surface_tension!r}
        # SPlisHSPlasH has no contact-line pinning: the same physics.
        contact_line_pinning = 0.0

        [container]
        min = [0.0, 0.0, 0.0]
        max = [{BOX[0]}, {BOX[1]}, {BOX[2]}]

        [[object]]
        name = "water"
        shape = "box"
        min = [0.0, 0.0, 0.0]
        max = [{side!r}, {side!r}, {side!r}]
        material = "water"
        temperature = 293.15
        """
    )


def run_thaw(exe, edge, duration, threads, work, surface_tension=0.0, device="cpu"):
    scene = work / "dam.toml"
    scene.write_text(thaw_scene(edge, duration, surface_tension))
    info = run_scene(exe, scene, work / "thaw-out", threads, device)
    fsteps = max(info.get("fluid_steps", info["steps"]), 1)
    density = info.get("density_iterations", 0)
    divergence = info.get("divergence_iterations", 0)
    return {
        "particles": info["particles"],
        "wall": info["wall_seconds"],
        "process_wall": info["process_wall"],
        "steps": info["steps"],
        "iterations": (density + divergence) / fsteps,
        "density_iterations": density / fsteps,
        "divergence_iterations": divergence / fsteps,
        "density_error": float(info["last"]["density_error"]),
        "stages": info["shares"],
        "bytes_per_particle": info["bytes_per_particle"],
        "device": info.get("device", "cpu"),
    }


SPH_DRIVER = r"""
import json, sys, time
import pysplishsplash as sph
scene, out, duration = sys.argv[1], sys.argv[2], float(sys.argv[3])
base = sph.Exec.SimulatorBase()
base.init(useGui=False, outputDir=out, sceneFile=scene)
base.setValueFloat(base.STOP_AT, duration)
stats = {"steps": 0, "iterations": 0, "iterations_v": 0, "have_iterations": True}
def count():
    stats["steps"] += 1
    if stats["have_iterations"]:
        try:
            ts = sph.Simulation.getCurrent().getTimeStep()
            stats["iterations"] += ts.getValueInt(sph.TimeStepDFSPH.SOLVER_ITERATIONS)
            stats["iterations_v"] += ts.getValueInt(sph.TimeStepDFSPH.SOLVER_ITERATIONS_V)
        except Exception:
            stats["have_iterations"] = False
base.setTimeStepCB(count)
base.initSimulation()
fm = sph.Simulation.getCurrent().getFluidModel(0)
# SPlisHSPlasH 2.19 leaves its viscosity object at its default coefficient (0.01 m^2/s)
# whatever the scene's material says, so water's is set here, and what the run uses is
# read back into the result.
visc = fm.getViscosityBase()
visc.setValueFloat(visc.VISCOSITY_COEFFICIENT, float(sys.argv[4]))
stats["viscosity"] = visc.getValueFloat(visc.VISCOSITY_COEFFICIENT)
stats["viscosity_method"] = int(fm.getViscosityMethod())
stats["surface_tension_method"] = int(fm.getSurfaceTensionMethod())
# The wall model the run uses, read back (0: particles, Akinci et al. 2012; 1: density
# maps, Koschier & Bender 2017; 2: volume maps, Bender et al. 2019).
stats["boundary_handling_method"] = int(sph.Simulation.getCurrent().getBoundaryHandlingMethod())
n = fm.numActiveParticles()
t0 = time.perf_counter()
base.runSimulation()
wall = time.perf_counter() - t0
base.cleanup()
stats.update(particles=n, wall=wall)
print("RESULT " + json.dumps(stats))
"""


# SPlisHSPlasH's wall models: particle walls (Akinci et al. 2012) and the volume maps of
# Bender et al. 2019, which its documentation recommends for static walls.
PARTICLE_WALLS = 0
VOLUME_MAPS = 2


def sph_scene(edge, duration, boundary=VOLUME_MAPS):
    r = 0.5 / (edge + 1)
    return {
        "Configuration": {
            "particleRadius": r,
            "numberOfStepsPerRenderUpdate": 1,
            "density0": 1000,
            "simulationMethod": 4,
            "gravitation": [0, -9.81, 0],
            "timeStepSize": 0.001,
            # SPlisHSPlasH's CFL step is cflFactor * 0.4 * (2 r) / v_max, thaw's
            # cfl_factor * d / v_max with cfl_factor = 0.4 and d = 2 r: a cflFactor of 1 is
            # the same condition (its default, 0.5, takes steps half as long).
            "cflMethod": 1,
            "cflFactor": 1.0,
            "cflMaxTimeStepSize": 0.005,
            "maxIterations": 100,
            "maxError": 0.05,
            "maxIterationsV": 100,
            "maxErrorV": 0.1,
            "enableDivergenceSolver": True,
            "boundaryHandlingMethod": boundary,
            "stopAt": duration,
            "enablePartioExport": False,
            "enableVTKExport": False,
            "enableStateExport": False,
        },
        "Materials": [{"id": "Fluid", "viscosityMethod": 1, "viscosity": VISCOSITY}],
        "RigidBodies": [
            {
                "geometryFile": "UnitBox.obj",
                "translation": [BOX[0] / 2, BOX[1] / 2, BOX[2] / 2],
                "scale": list(BOX),
                "isDynamic": False,
                "isWall": True,
                "mapInvert": True,
                "mapThickness": 0.0,
                "mapResolution": [40, 30, 15],
            }
        ],
        "FluidBlocks": [
            {
                "denseMode": 0,
                "start": [0.0, 0.0, 0.0],
                "end": [1.0, 1.0, 1.0],
                # SPlisHSPlasH's dense mode 0 puts the first particles' centres at the
                # block's start, on the walls; shifted by a radius they sit where thaw's
                # voxel centres do, half a spacing from the walls. Unshifted, its volume
                # maps see particles on the wall and take 3.5 times the steps (0.3 s: 1,044
                # against 99).
                "translation": [r, r, r],
                "scale": [1, 1, 1],
            }
        ],
    }


UNIT_BOX = """\
v -0.5 -0.5 -0.5
v 0.5 -0.5 -0.5
v 0.5 0.5 -0.5
v -0.5 0.5 -0.5
v -0.5 -0.5 0.5
v 0.5 -0.5 0.5
v 0.5 0.5 0.5
v -0.5 0.5 0.5
f 1 3 2
f 1 4 3
f 5 6 7
f 5 7 8
f 1 2 6
f 1 6 5
f 4 7 3
f 4 8 7
f 1 5 8
f 1 8 4
f 2 3 7
f 2 7 6
"""


def sph_python():
    venv = ROOT / "bench" / ".venv"
    py = venv / "bin" / "python"
    if not py.exists():
        subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
        subprocess.run(
            [str(py), "-m", "pip", "install", "--quiet", "numpy<2", "pysplishsplash==2.19.0"],
            check=True,
        )
    return py


def run_sph(edge, duration, threads, work, boundary=VOLUME_MAPS):
    py = sph_python()
    d = work / f"sph-{boundary}"
    d.mkdir(exist_ok=True)
    (d / "UnitBox.obj").write_text(UNIT_BOX)
    scene = d / "dam.json"
    scene.write_text(json.dumps(sph_scene(edge, duration, boundary), indent=1))
    env = dict(os.environ)
    gldispatch = Path("/lib/x86_64-linux-gnu/libGLdispatch.so.0")
    if gldispatch.exists():
        env["LD_PRELOAD"] = str(gldispatch)
    if threads:
        env["OMP_NUM_THREADS"] = str(threads)
    driver = d / "driver.py"
    driver.write_text(SPH_DRIVER)
    p = subprocess.run(
        [str(py), str(driver), str(scene), str(d / "out"), str(duration), str(VISCOSITY)],
        env=env,
        capture_output=True,
        text=True,
    )
    line = [x for x in p.stdout.splitlines() if x.startswith("RESULT ")]
    if p.returncode != 0 or not line:
        sys.exit(f"SPlisHSPlasH failed (exit {p.returncode}):\n{p.stdout[-2000:]}\n{p.stderr[-2000:]}")
    r = json.loads(line[0][len("RESULT "):])
    steps = max(r["steps"], 1)
    r["iterations"] = (r["iterations"] + r["iterations_v"]) / steps if r["have_iterations"] else None
    return r


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--edge", type=int, default=31, help="water particles per edge (31 or 47)")
    ap.add_argument("--duration", type=float, default=1.0, help="simulated seconds")
    ap.add_argument("--threads", type=int, default=0, help="threads (default: all cores)")
    ap.add_argument(
        "--thaw",
        help="the thaw binary to run (default: this checkout's release build, rebuilt first if stale)",
    )
    ap.add_argument("--skip-splishsplash", action="store_true")
    ap.add_argument(
        "--gpu",
        action="store_true",
        help="also run thaw's GPU backend (--device gpu, any adapter; docs/gpu.md) on the same scene",
    )
    ap.add_argument(
        "--particle-walls",
        action="store_true",
        help="also run SPlisHSPlasH with particle walls (boundaryHandlingMethod 0), as a second row",
    )
    ap.add_argument(
        "--skip-surface-tension",
        action="store_true",
        help="skip the extra thaw run with its default surface tension",
    )
    ap.add_argument(
        "--scaling", action="store_true", help="also run thaw on 1 thread for the speed-up"
    )
    ap.add_argument(
        "--native",
        action="store_true",
        help="also build thaw for this machine's CPU (RUSTFLAGS=-C target-cpu=native, into "
        "target/native; the default build stays portable) and run it",
    )
    a = ap.parse_args()
    native = None
    if a.native:
        env = dict(os.environ, RUSTFLAGS="-C target-cpu=native", CARGO_TARGET_DIR=str(ROOT / "target" / "native"))
        subprocess.run(["cargo", "build", "--release", "-p", "thaw-cli"], cwd=ROOT, env=env, check=True)
        native = ROOT / "target" / "native" / "release" / "thaw"
    a.thaw = thaw_binary(a.thaw)
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        rows = []
        t = run_thaw(a.thaw, a.edge, a.duration, a.threads, work)
        rows.append(("thaw", t["particles"], t["wall"], t["steps"], t["iterations"], t["density_error"]))
        if a.gpu:
            g = run_thaw(a.thaw, a.edge, a.duration, a.threads, work, device="gpu")
            dev = g["device"]
            name = f"thaw GPU ({dev['name']}, {dev['backend']})" if isinstance(dev, dict) else "thaw GPU"
            rows.append((name, g["particles"], g["wall"], g["steps"], g["iterations"], g["density_error"]))
        # thaw's default surface tension (Akinci et al. 2013, 0.05), which the reference
        # scene does not have: what it costs.
        ts = None
        if not a.skip_surface_tension:
            ts = run_thaw(a.thaw, a.edge, a.duration, a.threads, work, surface_tension=0.05)
            rows.append(("thaw, surface tension 0.05", ts["particles"], ts["wall"], ts["steps"], ts["iterations"], ts["density_error"]))
        t1 = run_thaw(a.thaw, a.edge, a.duration, 1, work) if a.scaling else None
        tn = None
        if native:
            tn = run_thaw(native, a.edge, a.duration, a.threads, work)
            rows.append(("thaw, target-cpu=native", tn["particles"], tn["wall"], tn["steps"], tn["iterations"], tn["density_error"]))
        s = None
        sp = None
        if not a.skip_splishsplash:
            s = run_sph(a.edge, a.duration, a.threads, work)
            rows.append(("SPlisHSPlasH 2.19, volume maps", s["particles"], s["wall"], s["steps"], s["iterations"], None))
            if a.particle_walls:
                sp = run_sph(a.edge, a.duration, a.threads, work, PARTICLE_WALLS)
                rows.append(("SPlisHSPlasH 2.19, particle walls", sp["particles"], sp["wall"], sp["steps"], sp["iterations"], None))
    print(f"reference dam break, {a.edge}^3 water particles, {a.duration} s simulated, threads {a.threads or 'all'}")
    print("| simulator | particles | wall s per simulated s | ms per step | steps | pressure iterations per step | density error |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for name, n, wall, steps, it, err in rows:
        its = "n/a" if it is None else f"{it:.1f}"
        errs = "n/a" if err is None else f"{100 * err:.3f} %"
        print(f"| {name} | {n} | {wall / a.duration:.1f} | {1000 * wall / max(steps, 1):.1f} | {steps} | {its} | {errs} |")
    if s:
        print(
            f"SPlisHSPlasH ran with boundary handling method {s.get('boundary_handling_method')} "
            f"(2: volume maps), viscosity method {s.get('viscosity_method')} (1: standard), "
            f"viscosity {s.get('viscosity'):.3g} m^2/s, surface tension method "
            f"{s.get('surface_tension_method')} (0: none); thaw with viscosity {VISCOSITY:g} m^2/s, "
            "no surface tension, XSPH 0.1"
        )
        if s.get("boundary_handling_method") != VOLUME_MAPS:
            sys.exit("SPlisHSPlasH did not run with volume maps: the comparison would not be at its best")
        print(f"thaw / SPlisHSPlasH (volume maps) wall time: {t['wall'] / s['wall']:.2f}")
        if sp:
            print(
                f"thaw / SPlisHSPlasH (particle walls, boundary method {sp.get('boundary_handling_method')}) "
                f"wall time: {t['wall'] / sp['wall']:.2f}"
            )
        if ts:
            print(f"thaw with surface tension 0.05 / SPlisHSPlasH wall time: {ts['wall'] / s['wall']:.2f}")
        if tn:
            print(f"thaw (target-cpu=native) / SPlisHSPlasH (volume maps) wall time: {tn['wall'] / s['wall']:.2f}")
    if t1:
        print(f"thaw on 1 thread: {t1['wall'] / a.duration:.1f} s per simulated s; speed-up per step to {a.threads or 'all'} threads {(t1['wall'] / t1['steps']) / (t['wall'] / t['steps']):.2f}x")
    print(f"thaw peak memory: {t['bytes_per_particle']:.0f} bytes per particle (peak RSS over particles)")
    print("thaw stage shares: " + ", ".join(f"{k} {100 * v:.0f} %" for k, v in sorted(t["stages"].items(), key=lambda kv: -kv[1])))
    print(f"thaw iterations per step: density {t['density_iterations']:.1f}, divergence {t['divergence_iterations']:.1f}")


if __name__ == "__main__":
    main()
