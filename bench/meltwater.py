#!/usr/bin/env python3
"""Meltwater that oozes: the built-in scenes in which nothing starts moving, written out at
50 frames a second, with the scene's contact-line pinning and without it. For every frame:

- the fastest water particle against sqrt(2 g H), H the height from the scene's lowest
  solid or water particle to its highest at the start (nothing can go faster by falling);
- the water's kinetic energy against the potential energy the system has released,
  sum m g (y_0 - y) over every particle still in the scene (by id), or a millionth of the
  scene's potential energy M g H until that much has been released.

At the end (checked with the scene's own pinning; without it the beads glide on): the
share of the water within twice the radius a puddle 3.5 mm deep of that
volume would cover around the objects' footprint (footprint radius: that of a disc of the
area the solids covered at the start).

    python3 bench/meltwater.py                     # the five scenes, both pinnings
    python3 bench/meltwater.py --scenes ice-cube   # one
    python3 bench/meltwater.py --exe target/release/thaw --keep /tmp/mw

Prints one row per run; exits 1 if a bound is broken.
"""

import argparse
import math
import re
import sys
import tempfile
from pathlib import Path

import numpy as np

from thawrun import ROOT, run_scene, thaw_binary

SCENES = ["ice-cube", "hot-plate", "snowman", "dumbbell", "ice-in-glass"]
G = 9.81
PUDDLE_DEPTH = 0.0035  # m
RHO_WATER = 1000.0  # kg/m^3
TYPES = {"float": "<f4", "uchar": "u1", "int": "<i4", "uint": "<u4", "double": "<f8"}


def read_ply(path: Path) -> np.ndarray:
    """A binary PLY frame of thaw as a structured array."""
    with open(path, "rb") as f:
        n, props = 0, []
        while True:
            line = f.readline().decode().split()
            if not line:
                continue
            if line[0] == "end_header":
                break
            if line[0] == "element" and line[1] == "vertex":
                n = int(line[2])
            if line[0] == "property":
                props.append((line[2], TYPES[line[1]]))
        dtype = np.dtype(props)
        return np.frombuffer(f.read(n * dtype.itemsize), dtype=dtype, count=n)


def scene_text(name: str, pinning) -> str:
    """The built-in scene at 50 frames a second, with `pinning` (N/m) if not None."""
    text = (ROOT / "crates" / "thaw" / "scenes" / f"{name}.toml").read_text()
    text = re.sub(r"(?m)^frame_rate\s*=\s*[0-9.]+", "frame_rate = 50", text)
    if pinning is None:
        return text
    text = re.sub(r"(?m)^contact_line_pinning\s*=.*$", "", text)
    if re.search(r"(?m)^\[fluid\]", text):
        return re.sub(r"(?m)^\[fluid\].*$", f"[fluid]\ncontact_line_pinning = {pinning}", text)
    return text + f"\n[fluid]\ncontact_line_pinning = {pinning}\n"


def check(out: Path) -> dict:
    frames = sorted((out / "frames").glob("*.ply"))
    a0 = read_ply(frames[0])
    y0 = dict(zip(a0["id"].tolist(), a0["y"].astype(float).tolist()))
    height = float(a0["y"].max() - a0["y"].min())
    total_mass = float(a0["mass"].sum())
    bound = math.sqrt(2 * G * height)
    solids = a0["phase"] != 2
    # Footprint: the area of the solids' lattice columns at the start.
    d = float(np.median(np.abs(np.diff(np.unique(np.round(a0["x"][solids], 6))))))
    cols = {(round(x / d), round(z / d)) for x, z in zip(a0["x"][solids], a0["z"][solids])}
    cx, cz = float(a0["x"][solids].mean()), float(a0["z"][solids].mean())
    r_foot = math.sqrt(len(cols) * d * d / math.pi)
    worst_speed, worst_frame, over, worst_ratio = 0.0, 0, 0, 0.0
    for k, path in enumerate(frames):
        a = read_ply(path)
        w = a["phase"] == 2
        if not w.any():
            continue
        v2 = a["vx"][w].astype(float) ** 2 + a["vy"][w] ** 2 + a["vz"][w] ** 2
        vmax = math.sqrt(float(v2.max()))
        if vmax > worst_speed:
            worst_speed, worst_frame = vmax, k
        over += vmax > bound
        ke = 0.5 * float((a["mass"][w] * v2).sum())
        released = G * sum(
            m * (y0[i] - y) for i, m, y in zip(a["id"].tolist(), a["mass"].tolist(), a["y"].tolist())
        )
        # Until a millionth of the scene's potential energy has been released, against that.
        floor = 1e-6 * total_mass * G * height
        if ke > 0:
            worst_ratio = max(worst_ratio, ke / max(released, floor))
    a = read_ply(frames[-1])
    w = a["phase"] == 2
    volume = float(a["mass"][w].sum()) / RHO_WATER
    r_puddle = math.sqrt(r_foot**2 + volume / (math.pi * PUDDLE_DEPTH))
    dist = np.hypot(a["x"][w] - cx, a["z"][w] - cz)
    within = float((dist <= 2 * r_puddle).mean()) if w.any() else 1.0
    return {
        "frames": len(frames),
        "height": height,
        "bound": bound,
        "max_speed": worst_speed,
        "at": worst_frame / 50.0,
        "frames_over": over,
        "ke_over_released": worst_ratio,
        "within": within,
        "r_puddle": r_puddle,
        "p90": float(np.percentile(dist, 90)) if w.any() else 0.0,
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenes", nargs="*", default=SCENES)
    ap.add_argument("--exe", help="thaw binary (default: this checkout's release build)")
    ap.add_argument("--threads", type=int, default=0)
    ap.add_argument("--keep", help="write the runs here instead of a temporary directory")
    args = ap.parse_args()
    exe = thaw_binary(args.exe)
    base = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="thaw-meltwater-"))
    failed = False
    print(
        f"{'scene':14} {'pinning':>8} {'H m':>6} {'bound':>6} {'max m/s':>8} {'at s':>5} "
        f"{'over':>4} {'KE/PE':>6} {'in 2R':>6} {'2R m':>6} {'p90 m':>6}"
    )
    for name in args.scenes:
        for pinning in (None, 0.0):
            label = "scene" if pinning is None else f"{pinning:g}"
            run = base / f"{name}-{label}"
            run.mkdir(parents=True, exist_ok=True)
            scene = run / "scene-50fps.toml"
            scene.write_text(scene_text(name, pinning))
            run_scene(exe, scene, run / "out", args.threads)
            r = check(run / "out")
            # The speed and energy bounds hold with and without pinning; the puddle, which
            # the contact line's pinning holds, with the scene's own.
            spread = pinning is None and r["within"] < 0.9
            bad = r["frames_over"] > 0 or r["ke_over_released"] > 1.0 or spread
            failed |= bad
            print(
                f"{name:14} {label:>8} {r['height']:6.3f} {r['bound']:6.3f} "
                f"{r['max_speed']:8.3f} {r['at']:5.2f} {r['frames_over']:4d} "
                f"{r['ke_over_released']:6.3f} {r['within']:6.3f} {2 * r['r_puddle']:6.3f} "
                f"{r['p90']:6.3f}{'  FAIL' if bad else ''}",
                flush=True,
            )
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()
