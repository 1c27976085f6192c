"""Two checkouts' native DEM kernels side by side on the same saltating state; one JSON line.

    .venv/bin/python scripts/bench_kernel_ab.py OLD_CHECKOUT NEW_CHECKOUT [--pairs 3]
    .venv/bin/python scripts/bench_kernel_ab.py OLD NEW --interval [--scene quick]
    (e.g. OLD_CHECKOUT from `git worktree add /tmp/old REV`)

--interval times what the concurrent coupling asks of the DEM instead of the bare steps:
``NativeDEM.run_interval`` over exchanges of 0.005 s with its three accumulators (the
block's, the exchange's, the window's), sampling every dem.sample_every steps, on
--scene's settled bed (default quick) after 0.05 s of clear-air log-law wind.

Each pair starts both checkouts at once (so both see the same machine load), each in its
own process importing its own `harness`: the paper bed of scripts/bench_dem.py (cached in
--workdir), 0.02 s of clear-air log-law wind, then --steps steps three times, one thread,
sleeping off; the best CPU rate counts. It prints every pair's new/old ratio of grain-steps
per CPU second, and whether the final states are bit for bit the same (sha256 of positions,
velocities and spins).
"""
from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
from pathlib import Path

CHILD = r"""
import hashlib, json, sys, time
from pathlib import Path
sys.path.insert(0, sys.argv[1])
import numpy as np
from harness.grains.native import NativeDEM, threads
from harness.grains.native.engine import Engine
from harness.scene import contact_parameters, load
from harness.wind.grid import column
from harness.wind.loglaw import log_law_wind
threads.use(1)
scene = load("paper", ["dem.sleep=false"])
col = column(scene)
dem = NativeDEM(scene, col)
dem.prepare(Path(sys.argv[3]))
wind = log_law_wind(scene, col, dem.state.y_m.max() - scene.bed.depth - 0.5 * scene.sand.diameter)
e = Engine(scene, contact_parameters(scene), dem.state)
e.set_wind(wind)
e.step(int(round(0.02 / contact_parameters(scene).time_step_s)))
n = int(sys.argv[2])
best = 1e9
for _ in range(3):
    t = time.process_time(); e.step(n); best = min(best, time.process_time() - t)
st = e.get_state()
h = hashlib.sha256(np.concatenate([st.x_m, st.y_m, st.vx_m_per_s,
                                   st.omega_rad_per_s]).tobytes()).hexdigest()[:16]
print(json.dumps({"grain_steps_per_cpu_s": e.n * n / best, "hash": h}))
"""

CHILD_INTERVAL = r"""
import hashlib, json, sys, time
from pathlib import Path
sys.path.insert(0, sys.argv[1])
import numpy as np
from harness.grains.native import NativeDEM, threads
from harness.grains.stats import Accumulator, Geometry
from harness.scene import load
from harness.wind.grid import column
from harness.wind.loglaw import log_law_wind
threads.use(1)
scene = load(sys.argv[4], ["dem.sleep=false"])
col = column(scene)
dem = NativeDEM(scene, col)
dem.prepare(Path(sys.argv[3]))
wind = log_law_wind(scene, col, dem.state.y_m.max() - scene.bed.depth - 0.5 * scene.sand.diameter)
geom = Geometry.for_scene(scene, col)
accs = [Accumulator(geom) for _ in range(3)]
for _ in range(10):
    dem.run_interval(wind, 0.005, accs)
n = max(1, int(sys.argv[2]) // 2000)
best, steps = 1e9, 0
for _ in range(3):
    t = time.process_time()
    for _ in range(n):
        steps = dem.run_interval(wind, 0.005, accs)["steps"]
    best = min(best, time.process_time() - t)
st = dem.state
h = hashlib.sha256(np.concatenate([st.x_m, st.y_m, st.vx_m_per_s,
                                   st.omega_rad_per_s]).tobytes()).hexdigest()[:16]
print(json.dumps({"grain_steps_per_cpu_s": len(st.x_m) * n * steps / best, "hash": h,
                  "flux": accs[0].flux_kg_per_m_s}))
"""


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("old", type=Path)
    ap.add_argument("new", type=Path)
    ap.add_argument("--pairs", type=int, default=3)
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--workdir", default=str(Path(__file__).resolve().parents[1] / "runs"
                                             / "bench_dem"))
    ap.add_argument("--interval", action="store_true",
                    help="time NativeDEM.run_interval as the concurrent coupling calls it")
    ap.add_argument("--scene", default="quick", help="with --interval: the scene's bed")
    args = ap.parse_args()
    ratios, same = [], True
    child = [CHILD_INTERVAL if args.interval else CHILD]
    extra = [args.scene] if args.interval else []
    for _ in range(args.pairs):
        procs = [subprocess.Popen([sys.executable, "-c", *child, str(root.resolve()),
                                   str(args.steps), args.workdir, *extra],
                                  stdout=subprocess.PIPE, text=True, cwd=root)
                 for root in (args.old, args.new)]
        old, new = (json.loads(p.communicate()[0].strip().splitlines()[-1]) for p in procs)
        ratios.append(new["grain_steps_per_cpu_s"] / old["grain_steps_per_cpu_s"])
        same = same and old["hash"] == new["hash"]
    print(json.dumps({"new_over_old": ratios, "median": statistics.median(ratios),
                      "same_state_bit_for_bit": same, "steps": args.steps,
                      "what": (f"NativeDEM.run_interval on {args.scene}" if args.interval
                               else "Engine.step on paper"),
                      "timing": "CPU seconds, best of 3, both checkouts started together"}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
