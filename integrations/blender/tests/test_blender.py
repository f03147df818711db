"""The Blender add-on in a real headless Blender: import a small run, compare the object's
mesh at two frames with the PLY files (read by thaw.read_frame), render one frame with
Cycles and check the picture is not blank. Needs `blender` on PATH (CI installs Debian's
3.4); without it the test is skipped, unless THAW_REQUIRE_BLENDER=1 (as in CI)."""

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

import thaw

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[2]


def blender():
    exe = shutil.which("blender")
    if exe is None:
        if os.environ.get("THAW_REQUIRE_BLENDER") == "1":
            pytest.fail("THAW_REQUIRE_BLENDER=1 but no blender on PATH")
        pytest.skip("no blender on PATH")
    return exe


def test_addon_imports_plays_and_renders(tmp_path):
    exe = blender()
    d = thaw.builtin_scene("ice-cube").to_dict()
    d["simulation"]["particle_spacing"] = 0.005  # 512 particles
    d["simulation"]["duration"] = 0.3  # 4 frames
    d["air"]["temperature"] = 330.0  # some melting, so phases differ
    run = tmp_path / "run"
    thaw.run(thaw.Scene.from_dict(d), run, preview=False, threads=2)
    thaw_bin = Path(os.environ.get("THAW_BIN", ROOT / "target" / "release" / "thaw"))
    r = subprocess.run([str(thaw_bin), "surface", str(run), "-q"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr

    checks = []
    for k in (0, 3):
        f = thaw.read_frame(thaw.frame_path(run, k))
        checks.append({
            "thaw_frame": k,
            "count": len(f["x"]),
            "positions": f["positions"].tolist(),
            "temperature": f["temperature"].tolist(),
            "phase": f["phase"].astype(float).tolist(),
            "beta": f["beta"].tolist(),
            "velocity": f["velocities"].tolist(),
        })
    surfaces = []
    for k in (0, 3):
        nv = nf = 0
        for kind in ("water", "ice"):
            p = run / "surfaces" / f"{kind}_{k:05d}.ply"
            if p.exists():
                s = thaw.read_frame(p)
                nv += len(s["x"])
                header = p.read_bytes().split(b"end_header\n")[0].decode()
                nf += int(header.split("element face ")[1].split()[0])
        surfaces.append({"thaw_frame": k, "vertices": nv, "faces": nf})
    assert surfaces[0]["vertices"] > 0
    centre = checks[-1]["positions"]
    c = np.mean(centre, axis=0)
    png = tmp_path / "render.png"
    spec = {
        "addon_parent": str(ROOT / "integrations" / "blender"),
        "run": str(run),
        "frame_rate": 10.0,
        "frames": 4,
        "checks": checks,
        "surfaces": surfaces,
        "render_frame": 3,
        "look_at": [float(c[0]), float(-c[2]), float(c[1])],  # thaw (x, y, z) -> Blender (x, -z, y)
        "png": str(png),
    }
    spec_path = tmp_path / "spec.json"
    spec_path.write_text(json.dumps(spec))
    # Debian's Blender runs the system's Python 3; an interpreter of its own first on PATH
    # (pyenv's, running this test) would become its home instead, without numpy.
    env = dict(os.environ)
    env["PATH"] = os.pathsep.join(
        p for p in env.get("PATH", "").split(os.pathsep) if not Path(p, "python3").exists() or p.startswith("/usr")
    )
    r = subprocess.run(
        [exe, "-b", "--factory-startup", "--python-exit-code", "1", "--python",
         str(HERE / "blender_check.py"), "--", str(spec_path)],
        capture_output=True, text=True, timeout=600, env=env,
    )
    out = r.stdout + r.stderr
    assert r.returncode == 0, out[-4000:]
    assert out.count("ok: thaw frame") == 2 and "ok: surfaces of thaw frame 3" in out, out[-4000:]
    keep = os.environ.get("THAW_BLENDER_PNG")
    if keep:
        shutil.copy(png, keep)
    import matplotlib.image

    img = matplotlib.image.imread(str(png))[..., :3]
    assert img.shape == (240, 320, 3)
    background = np.median(img.reshape(-1, 3), axis=0)
    lit = np.abs(img - background).sum(axis=2) > 0.1
    # The cube's points cover a fair part of the picture, and not all of it.
    assert 0.02 < lit.mean() < 0.9, lit.mean()
