"""The Python module against the library and the CLI (`thaw run`): small, coarse scenes."""

import os
import signal
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import thaw

ROOT = Path(__file__).resolve().parents[3]


def thaw_bin():
    path = Path(os.environ.get("THAW_BIN", ROOT / "target" / "release" / "thaw"))
    if not path.is_file():
        pytest.fail(f"no thaw binary at {path}: build it with cargo build --release -p thaw-cli")
    return str(path)


def small(duration=0.3, spacing=0.01, **air):
    """ice-cube, coarse (64 particles) and short (duration * 10 + 1 frames)."""
    d = thaw.builtin_scene("ice-cube").to_dict()
    d["simulation"]["particle_spacing"] = spacing
    d["simulation"]["duration"] = duration
    d["air"].update(air)
    return d


def write_scene(tmp_path, d, name="small.toml"):
    path = tmp_path / name
    path.write_text(thaw.Scene.from_dict(d).to_toml())
    return path


def cli(*args):
    return subprocess.run([thaw_bin(), *map(str, args)], capture_output=True, text=True)


# --- scenes -----------------------------------------------------------------------------


def test_builtin_scenes_and_round_trip():
    names = [n for n, _ in thaw.builtin_scenes()]
    assert "ice-cube" in names and "dam-break" in names
    s = thaw.builtin_scene("ice-cube")
    assert s.origin == "builtin:ice-cube"
    again = thaw.Scene.from_toml(s.to_toml())
    assert again.to_toml() == s.to_toml()
    assert thaw.Scene.from_dict(s.to_dict()).to_toml() == s.to_toml()


def test_load_scene_file(tmp_path):
    path = write_scene(tmp_path, small())
    s = thaw.load_scene(path)
    assert s.origin == str(path)
    assert s.to_dict()["simulation"]["particle_spacing"] == 0.01
    assert thaw.Scene.load(str(path)).to_toml() == s.to_toml()


@pytest.mark.parametrize(
    "text",
    [
        "format = 1\n[air]\ntemperature = -5.0\n",  # out of range
        "format = 1\n[simulation]\nparticle_spacng = 0.01\n",  # unknown key
        "format = 2\n",  # version
        "format = 1\n[air\n",  # TOML syntax
    ],
)
def test_bad_scene_raises_the_cli_message(tmp_path, text):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(thaw.SceneError) as e:
        thaw.load_scene(path)
    assert isinstance(e.value, ValueError)
    r = cli("run", path, "-o", tmp_path / "out", "-q", "--no-preview")
    assert r.returncode == 2
    assert r.stderr.strip() == f"error: {e.value}"
    # The same text parsed from a string names its origin instead of the file.
    with pytest.raises(thaw.SceneError) as s:
        thaw.Scene.from_toml(text, origin=str(path))
    assert str(s.value) == str(e.value)


def test_from_dict_errors_name_the_key():
    with pytest.raises(thaw.SceneError, match=r"air.temperature: -5 is out of range; expected 1 to 10000 K"):
        thaw.Scene.from_dict({"format": 1, "air": {"temperature": -5}})
    with pytest.raises(thaw.SceneError, match=r"key `air.temperature`: None is not a scene value"):
        thaw.Scene.from_dict({"format": 1, "air": {"temperature": None}})
    with pytest.raises(thaw.SceneError, match="unknown builtin|no built-in scene named 'nope'"):
        thaw.builtin_scene("nope")
    # numpy values are accepted as their Python equivalents.
    d = small()
    d["air"]["temperature"] = np.float64(300.0)
    d["simulation"]["gravity"] = np.array([0.0, -9.81, 0.0])
    assert thaw.Scene.from_dict(d).to_dict()["air"]["temperature"] == 300.0


# --- the simulation ---------------------------------------------------------------------


def test_arrays_shapes_and_dtypes():
    sim = thaw.Simulation(thaw.Scene.from_dict(small()), threads=1)
    n = sim.particle_count
    assert n == len(sim) == 64
    expect = {
        "positions": ((n, 3), np.float64),
        "velocities": ((n, 3), np.float64),
        "temperature": ((n,), np.float64),
        "beta": ((n,), np.float64),
        "phase": ((n,), np.uint8),
        "body": ((n,), np.int32),
        "mass": ((n,), np.float64),
        "density": ((n,), np.float64),
        "id": ((n,), np.uint32),
        "object": ((n,), np.uint32),
    }
    for name, (shape, dtype) in expect.items():
        a = getattr(sim, name)
        assert isinstance(a, np.ndarray), name
        assert a.shape == shape and a.dtype == dtype, (name, a.shape, a.dtype)
    assert np.all(sim.phase == 0) and np.allclose(sim.temperature, 263.15)
    st = sim.stats()
    assert list(st) == thaw.STATS_COLUMNS
    assert st["frame"] == 0 and st["particles"] == 64 and st["ice"] == 64
    assert isinstance(st["steps"], int) and isinstance(st["time"], float)


def test_step_and_advance_to():
    sim = thaw.Simulation(thaw.Scene.from_dict(small()), threads=1)
    t = sim.step()
    assert 0 < t <= 0.1 and sim.time == t and sim.steps == 1
    assert sim.thermal_time == pytest.approx(1000.0 * t)
    assert sim.advance_to(0.2) == 0.2 and sim.time == 0.2
    assert sim.stats()["frame"] == 2
    with pytest.raises(ValueError, match="cannot advance to t = 0.1 s"):
        sim.advance_to(0.1)


def test_python_stepping_equals_cli_frames(tmp_path):
    """Advanced in Python to each frame time, the state is the CLI's frame (PLY floats are
    float32) and its statistics are the CLI's stats.csv row, value for value."""
    path = write_scene(tmp_path, small())
    out = tmp_path / "cli"
    r = cli("run", path, "-o", out, "-q", "--no-preview", "--threads", "2")
    assert r.returncode == 0, r.stderr
    stats = thaw.read_stats(out)
    sim = thaw.Simulation(thaw.load_scene(path), threads=2)
    frames = len(stats["frame"])
    assert frames == 4
    for k in range(frames):
        sim.advance_to(k / 10.0)
        f = thaw.read_frame(out / "frames" / f"particles_{k:05d}.ply")
        assert np.array_equal(f["id"], sim.id)
        assert np.array_equal(f["positions"], sim.positions.astype(np.float32))
        assert np.array_equal(f["velocities"], sim.velocities.astype(np.float32))
        assert np.array_equal(f["temperature"], sim.temperature.astype(np.float32))
        assert np.array_equal(f["phase"], sim.phase)
        row = sim.stats(k)
        for col in thaw.STATS_COLUMNS:
            assert row[col] == stats[col][k], (k, col)


def test_run_equals_cli_byte_for_byte(tmp_path):
    path = write_scene(tmp_path, small())
    out_cli, out_py = tmp_path / "cli", tmp_path / "py"
    r = cli("run", path, "-o", out_cli, "-q", "--threads", "2")
    assert r.returncode == 0, r.stderr
    seen = []
    info = thaw.run(
        thaw.load_scene(path), out_py, threads=2, progress=lambda k, n, st: seen.append((k, n, st["frame"]))
    )
    assert seen == [(k, 4, k) for k in range(4)]
    names = sorted(p.name for p in (out_cli / "frames").iterdir())
    assert names == sorted(p.name for p in (out_py / "frames").iterdir()) and len(names) == 4
    for name in names:
        assert (out_cli / "frames" / name).read_bytes() == (out_py / "frames" / name).read_bytes(), name
    for name in ["stats.csv", "scene.toml"]:
        assert (out_cli / name).read_bytes() == (out_py / name).read_bytes(), name
    assert (out_py / "preview.png").is_file() and (out_py / "preview.gif").is_file()
    ref = thaw.read_run_info(out_cli)
    assert info == thaw.read_run_info(out_py)
    assert set(info) == set(ref)
    for key in ["frames", "steps", "particles", "simulated_seconds", "threads", "complete"]:
        assert info[key] == ref[key], key
    assert info["frames"] == 4 and info["threads"] == 2
    # read_stats: counts as int64, the rest float64
    st = thaw.read_stats(out_py)
    assert list(st) == thaw.STATS_COLUMNS
    assert st["frame"].dtype == np.int64 and st["time"].dtype == np.float64
    assert np.array_equal(st["frame"], np.arange(4))


def test_run_refuses_another_scenes_directory(tmp_path):
    thaw.run(thaw.Scene.from_dict(small(duration=0.1)), tmp_path / "o", preview=False)
    with pytest.raises(thaw.OutputError, match="holds the output of another run"):
        thaw.run(thaw.Scene.from_dict(small(duration=0.1, temperature=290.0)), tmp_path / "o", preview=False)


def test_run_releases_the_gil(tmp_path):
    """A Python thread keeps counting while run() computes."""

    def count_while(busy):
        stop = threading.Event()
        counts = []

        def count():
            n = 0
            while not stop.is_set():
                n += 1
            counts.append(n)

        t = threading.Thread(target=count)
        start = time.perf_counter()
        t.start()
        busy()
        elapsed = time.perf_counter() - start
        stop.set()
        t.join()
        return counts[0] / elapsed

    alone = count_while(lambda: time.sleep(0.3))
    scene = thaw.Scene.from_dict(small(duration=2.0, spacing=0.004))
    during = count_while(lambda: thaw.run(scene, tmp_path / "o", preview=False, threads=1))
    # Holding the GIL in Rust for the whole run, run() would leave the thread a few
    # thousandths of the time (switch requests are only served between Python bytecodes).
    assert during > 0.25 * alone, (during, alone)


def test_keyboard_interrupt_writes_a_checkpoint_and_resumes(tmp_path):
    d = small(duration=0.8)
    scene = thaw.Scene.from_dict(d)
    whole = tmp_path / "whole"
    thaw.run(scene, whole, preview=False, threads=1)

    def interrupt(k, n, st):
        if k == 2:
            os.kill(os.getpid(), signal.SIGINT)
            # Python handles the signal on the main thread, which polls for it every
            # 20 ms while the run computes: wait here (without the GIL) until it has,
            # or a small scene on a fast machine finishes before the poll comes.
            time.sleep(0.5)

    out = tmp_path / "cut"
    with pytest.raises(KeyboardInterrupt, match="the state is saved in"):
        thaw.run(scene, out, preview=False, threads=1, progress=interrupt)
    assert (out / "checkpoint.bin").is_file()
    assert not (out / "run.json").exists()
    written = len(list((out / "frames").iterdir()))
    assert 3 <= written < 9
    info = thaw.run(scene, out, preview=False, threads=1, resume=True)
    assert info["frames"] == 9
    assert (out / "stats.csv").read_bytes() == (whole / "stats.csv").read_bytes()


def test_progress_error_stops_the_run(tmp_path):
    def boom(k, n, st):
        if k == 1:
            raise RuntimeError("callback says stop")

    out = tmp_path / "o"
    with pytest.raises(RuntimeError, match="callback says stop"):
        thaw.run(thaw.Scene.from_dict(small(duration=0.5)), out, preview=False, progress=boom)
    assert (out / "checkpoint.bin").is_file()


def test_set_temperature_and_velocity():
    sim = thaw.Simulation(thaw.Scene.from_dict(small()), threads=1)
    sim.set_temperature([0, 5], [250.0, 260.0])
    assert sim.temperature[0] == pytest.approx(250.0, abs=1e-9)
    assert sim.temperature[5] == pytest.approx(260.0, abs=1e-9)
    sim.set_temperature(np.arange(3), 255.0)
    assert np.allclose(sim.temperature[:3], 255.0)
    with pytest.raises(thaw.SceneError, match=r"temperature of particle 1: 300 K is above the melting point 273.15 K; ice must be at or below it"):
        sim.set_temperature([0, 1], [250.0, 300.0])
    assert sim.temperature[0] == pytest.approx(255.0, abs=1e-9)  # all or none
    with pytest.raises(thaw.SceneError, match=r"-5 is out of range; expected 1 to 10000 K"):
        sim.set_temperature([0], [-5.0])
    with pytest.raises(thaw.SceneError, match="no such particle; the simulation has 64"):
        sim.set_temperature([64], [250.0])
    # The ice cube is one rigid body: its velocities are the body's.
    with pytest.raises(thaw.SceneError, match="belongs to rigid body 0"):
        sim.set_velocity([0], [0.0, 1.0, 0.0])
    # Water particles take velocities, checked as the scene file checks them.
    d = thaw.builtin_scene("dam-break").to_dict()
    d["simulation"]["particle_spacing"] = 0.0125
    d["simulation"]["duration"] = 0.1
    w = thaw.Simulation(thaw.Scene.from_dict(d), threads=1)
    w.set_velocity([0, 1], [[0.5, 0.0, 0.0], [0.0, 0.0, 0.25]])
    assert np.array_equal(w.velocities[:2], [[0.5, 0.0, 0.0], [0.0, 0.0, 0.25]])
    w.set_velocity([2, 3, 4], [0.0, 0.1, 0.0])
    assert np.array_equal(w.velocities[2:5, 1], [0.1] * 3)
    with pytest.raises(thaw.SceneError, match=r"velocity of particle 0: .*1000 m/s"):
        w.set_velocity([0], [2000.0, 0.0, 0.0])
    w.advance_to(0.05)
    # A warmer water particle stays in the run's bookkeeping.
    w.set_temperature([0], [300.0])
    w.advance_to(0.1)
    assert w.time == 0.1 and w.stats()["frame"] == round(0.1 * w.frame_rate)


def test_read_frame_of_a_run(tmp_path):
    out = tmp_path / "o"
    thaw.run(thaw.Scene.from_dict(small(duration=0.1)), out, preview=False)
    f = thaw.read_frame(thaw.frame_path(out, 1))
    assert f["positions"].shape == (64, 3) and f["positions"].dtype == np.float64
    assert f["phase"].dtype == np.uint8 and f["id"].dtype == np.uint32
    assert f["body"].dtype == np.int32
    for k in ["temperature", "beta", "mass", "density", "velocities"]:
        assert len(f[k]) == 64
    with pytest.raises(thaw.OutputError, match="cannot read"):
        thaw.read_frame(out / "frames" / "particles_00099.ply")
