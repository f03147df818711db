"""Two small studies with the thaw Python module (python3 -m pip install ./crates/thaw-py):

1. melted mass against thermal time for the built-in ice-cube at three air temperatures
   (coarsened from 0.0025 m to particle_spacing 0.005 m, 512 particles instead of 4,096,
   over the scene's 10 s of simulated time = 10,000 s of thermal time, so that the three
   runs take seconds);
2. the lumped Newton cooling of one rigid particle in air, against its analytic curve
   T = T_air + (T0 - T_air) exp(-S_f t / tau), tau = m c / (h 6 d^2).

Writes melt_vs_air.png and newton_cooling.png into OUT (default: out/python-study).
Usage: python3 examples/python/melt_study.py [OUT]
"""

import math
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import thaw  # noqa: E402

out = Path(sys.argv[1] if len(sys.argv) > 1 else "out/python-study")
out.mkdir(parents=True, exist_ok=True)

# 1. Melt curves: one run per air temperature, read back with read_stats.
fig, ax = plt.subplots(figsize=(6.4, 4.2))
for air_c in (10.0, 20.0, 30.0):
    d = thaw.builtin_scene("ice-cube").to_dict()
    d["simulation"]["particle_spacing"] = 0.005
    d["simulation"]["duration"] = 10.0
    d["air"]["temperature"] = 273.15 + air_c
    run_dir = out / f"ice-cube-air-{air_c:.0f}C"
    info = thaw.run(thaw.Scene.from_dict(d), run_dir, preview=False, force=True)
    st = thaw.read_stats(run_dir)
    ax.plot(st["thermal_time"] / 60.0, st["melted_mass"] * 1e3, label=f"air {air_c:.0f} °C")
    print(f"air {air_c:.0f} °C: {info['particles']} particles, melted {st['melted_mass'][-1] * 1e3:.2f} g "
          f"after {st['thermal_time'][-1]:.0f} s thermal time ({info['wall_seconds']:.1f} s wall)")
ax.set_xlabel("thermal time (min)")
ax.set_ylabel("melted mass (g)")
ax.set_title("ice-cube (4 cm, -10 °C, 10 °C ground), 0.005 m spacing")
ax.legend()
ax.grid(alpha=0.3)
fig.tight_layout()
fig.savefig(out / "melt_vs_air.png", dpi=120)

# 2. Newton cooling of a lone particle, stepped from Python.
d, sf, t0, tair, h = 0.01, 50.0, 350.0, 293.15, 12.0
scene = thaw.Scene.from_dict({
    "format": 1,
    "fluid": {"flow": False},
    "simulation": {"particle_spacing": d, "duration": 15.0, "frame_rate": 4.0, "gravity": [0.0, 0.0, 0.0], "thermal_time_scale": sf},
    "air": {"temperature": tair, "heat_transfer_coefficient": h},
    "object": [{"shape": "box", "min": [0.0, 0.0, 0.0], "max": [d, d, d], "material": "rigid", "temperature": t0}],
})
sim = thaw.Simulation(scene)
assert len(sim) == 1
m = sim.mass[0]
# Compared at frame times (the heat stage may run less often than every mechanical step,
# catching up by each frame time, as in thaw run's frames).
times, temps = [0.0], [sim.temperature[0]]
for k in range(1, 61):  # 15 s: 2.6 time constants of thermal time
    sim.advance_to(k / 4.0)
    times.append(sim.time)
    temps.append(sim.temperature[0])
times, temps = np.array(times), np.array(temps)
# The rigid material's specific heat: its energy is m c (T - T_m) (relative to ice at the
# melting point), so c follows from the stats row, whatever the preset.
c = sim.stats()["energy"] / (m * (temps[-1] - 273.15))
tau = m * c / (h * 6 * d * d)
exact = tair + (t0 - tair) * np.exp(-sf * times / tau)
worst = np.max(np.abs(temps - exact) / (exact - tair))
print(f"Newton cooling: tau = {tau:.1f} s, {sim.steps} steps, {len(times) - 1} frames, worst relative error of T - T_air {worst:.1e}")
fig, ax = plt.subplots(figsize=(6.4, 4.2))
tt = np.linspace(0, times[-1], 200)
ax.plot(sf * tt, tair + (t0 - tair) * np.exp(-sf * tt / tau) - 273.15, "k-", lw=1, label="analytic")
ax.plot(sf * times[::2], temps[::2] - 273.15, "o", ms=4, label="thaw (every 2nd frame)")
ax.set_xlabel("thermal time (s)")
ax.set_ylabel("temperature (°C)")
ax.set_title(f"lumped Newton cooling of one particle (worst rel. error {worst:.1e})")
ax.legend()
ax.grid(alpha=0.3)
fig.tight_layout()
fig.savefig(out / "newton_cooling.png", dpi=120)
print(f"wrote {out / 'melt_vs_air.png'} and {out / 'newton_cooling.png'}")
