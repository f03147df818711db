"""Run the thaw CLI on a scene file and read back what it wrote: shared by the scene
benchmarks (`dam_break.py`, `melt.py`)."""

import json
import os
import subprocess
import sys
import time
from pathlib import Path


ROOT = Path(__file__).resolve().parent.parent


def thaw_binary(given) -> Path:
    """The thaw binary to benchmark: `given` if the user named one, else this checkout's
    release build, brought up to date first (`cargo build --release -p thaw-cli`, a no-op
    when nothing changed), so that a benchmark never measures a stale binary."""
    if given:
        return Path(given)
    subprocess.run(["cargo", "build", "--release", "-p", "thaw-cli"], cwd=ROOT, check=True)
    return ROOT / "target" / "release" / "thaw"


def run_scene(exe, scene: Path, out: Path, threads: int, device: str = "cpu") -> dict:
    """Run `thaw run scene -o out --device device` (on `threads` threads, 0 for all; the
    CPU backend unless `device` says otherwise) and return `run.json`
    with the last `stats.csv` row (`last`), the process's wall time (`process_wall`), the
    stage shares (`shares`) and the peak memory per particle (`bytes_per_particle`, peak
    RSS over particles)."""
    cmd = [str(exe), "run", str(scene), "-o", str(out), "-q", "--no-preview", "--force", "--device", device]
    if threads:
        cmd += ["--threads", str(threads)]
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    if os.waitstatus_to_exitcode(status) != 0:
        sys.exit(f"thaw failed: {' '.join(cmd)}")
    info = json.loads((out / "run.json").read_text())
    rows = (out / "stats.csv").read_text().strip().splitlines()
    info["last"] = dict(zip(rows[0].split(","), rows[-1].split(",")))
    info["process_wall"] = wall
    stages = info["stage_seconds"]
    total = sum(stages.values()) or 1.0
    info["shares"] = {k: v / total for k, v in stages.items()}
    # ru_maxrss is in KiB on Linux.
    info["bytes_per_particle"] = usage.ru_maxrss * 1024 / max(info["particles"], 1)
    return info
