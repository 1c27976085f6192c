"""Two checkouts' native DEM kernels side by side on the same saltating state; one JSON line.

    .venv/bin/python scripts/bench/bench_kernel_ab.py OLD_CHECKOUT NEW_CHECKOUT [--pairs 3]
    .venv/bin/python scripts/bench/bench_kernel_ab.py OLD NEW --interval [--scene quick]
    .venv/bin/python scripts/bench/bench_kernel_ab.py OLD NEW --in-process [--copies 1,10,100]
    (e.g. OLD_CHECKOUT from `git worktree add /tmp/old REV`)

--in-process: both kernels in one process (OLD's harness/ copied in as the package
``harness_old``), on one saltating state (the paper bed after 0.2 s of clear-air wind,
spun up by NEW and saved to --workdir), tiled 1, 10 and 100 times across the width, their
steps interleaved (old, new, new, old, ...) --rounds times; the best CPU time of each
counts. Neither process competes with the other for the cache or the memory bus, which
made the paired processes of the default mode unreliable above 4e4 grains (both
memory-bound on the shared L3), and the machine's drift between rounds hits both alike.

--in-process --sleep: the same with the paper bed's sleeping on (its default), each
engine timed after 3 x dem.sleep_time of wind from the saved state, so that the deep bed
sleeps as in a `paper` run; grain-steps count every grain, asleep or not.

--interval times what the concurrent coupling asks of the DEM instead of the bare steps:
``NativeDEM.run_interval`` over exchanges of 0.005 s with its three accumulators (the
block's, the exchange's, the window's), sampling every dem.sample_every steps, on
--scene's settled bed (default quick) after 0.05 s of clear-air log-law wind.

Each pair starts both checkouts at once (so both see the same machine load), each in its
own process importing its own `harness`: the paper bed of scripts/bench/bench_dem.py (cached in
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


CHILD_INPROC = r"""
import json, os, sys, time
from importlib import import_module
from pathlib import Path
import numpy as np
sys.path.insert(0, sys.argv[1]); sys.path.insert(0, sys.argv[2])
import numba
numba.set_num_threads(1)
from harness.grains.native import threads
threads.use(1)
sys.path.insert(0, sys.argv[2] + "/scripts/bench")
from bench_dem import tile
KEYS = ("pair_i", "pair_j", "shear_x", "shear_y", "wall_touch", "wall_shear_x")
workdir = Path(sys.argv[3])
state_file = workdir / "inproc_state.npz"

def pkg(name, mod):
    return import_module(name + "." + mod)

SLEEP = sys.argv[7] == "sleep"

def scene_of(name, extra=()):
    sc = pkg(name, "scene")
    if SLEEP and extra:     # the paper bed as it runs: sleeping on (its default)
        return sc.load("paper", list(extra))
    try:
        return sc.load("paper", ["dem.sleep=false", *extra])
    except Exception:
        return sc.load("paper", list(extra))

if not state_file.is_file():
    scene = scene_of("harness")
    col = pkg("harness", "wind.grid").column(scene)
    dem = pkg("harness", "grains.native").NativeDEM(scene, col)
    dem.prepare(workdir)
    wind = pkg("harness", "wind.loglaw").log_law_wind(
        scene, col, dem.state.y_m.max() - scene.bed.depth - 0.5 * scene.sand.diameter)
    cp = pkg("harness", "scene").contact_parameters(scene)
    e = pkg("harness", "grains.native.engine").Engine(scene, cp, dem.state)
    e.set_wind(wind)
    e.step(int(round(0.2 / cp.time_step_s)))
    st = e.get_state()
    np.savez(state_file, x=st.x_m, y=st.y_m, vx=st.vx_m_per_s, vy=st.vy_m_per_s,
             om=st.omega_rad_per_s, d=st.diameter_m, t=st.time_s, step=st.step,
             **{"h_" + k: np.asarray(st.history[k]) for k in KEYS})
z = np.load(state_file)
out = {}
for copies in [int(c) for c in sys.argv[4].split(",")]:
    engines = {}
    for tag, name in (("old", "harness_old"), ("new", "harness")):
        base = pkg(name, "grains.base")
        scene = scene_of(name)
        st = base.GrainState(x_m=z["x"], y_m=z["y"], vx_m_per_s=z["vx"], vy_m_per_s=z["vy"],
                             omega_rad_per_s=z["om"], diameter_m=z["d"], time_s=float(z["t"]),
                             step=int(z["step"]), history={k: z["h_" + k] for k in KEYS})
        big = scene_of(name, [f"bed.grains={scene.bed.grains * copies}"])
        col = pkg(name, "wind.grid").column(scene)
        wind = pkg(name, "wind.loglaw").log_law_wind(scene, col, 0.04)
        e = pkg(name, "grains.native.engine").Engine(
            big, pkg(name, "scene").contact_parameters(big), tile(st, copies, scene.bed.width))
        e.set_wind(wind)
        e.step(10)
        if SLEEP:           # the bed falls asleep under the wind (3 x dem.sleep_time)
            e.step(int(round(3 * big.dem.sleep_time
                             / e.par[pkg(name, "grains.native.kernel").P_DT])))
        engines[tag] = e
    n = max(10, int(float(sys.argv[5]) / engines["new"].n))
    best = {"old": 1e9, "new": 1e9}
    for r in range(int(sys.argv[6])):
        for tag in (("old", "new") if r % 2 == 0 else ("new", "old")):
            t = time.process_time()
            engines[tag].step(n)
            best[tag] = min(best[tag], time.process_time() - t)
    out[str(engines["new"].n)] = {
        "old_grain_steps_per_cpu_s": engines["old"].n * n / best["old"],
        "new_grain_steps_per_cpu_s": engines["new"].n * n / best["new"],
        "new_over_old": best["old"] / best["new"],
        "asleep_share": {t: engines[t].sleeping_grains / engines[t].n for t in engines}}
print(json.dumps(out))
"""


def in_process(args) -> int:
    import shutil
    import tempfile
    with tempfile.TemporaryDirectory(prefix="sandflow-ab-") as td:
        shutil.copytree(args.old / "harness", Path(td) / "harness_old")
        Path(args.workdir).mkdir(parents=True, exist_ok=True)
        out = subprocess.run([sys.executable, "-c", CHILD_INPROC, td, str(args.new.resolve()),
                              args.workdir, args.copies, str(args.grain_steps),
                              str(args.rounds), "sleep" if args.sleep else "awake"],
                             capture_output=True, text=True,
                             cwd=args.new)
        if out.returncode != 0:
            print(out.stderr[-3000:], file=sys.stderr)
            return 3
    res = json.loads(out.stdout.strip().splitlines()[-1])
    ns = sorted(res, key=int)
    for tag in ("old", "new"):      # time per grain-step relative to the smallest bed
        r0 = res[ns[0]][f"{tag}_grain_steps_per_cpu_s"]
        for n in ns:
            res[n][f"{tag}_relative_time_per_grain_step"] = \
                r0 / res[n][f"{tag}_grain_steps_per_cpu_s"]
    print(json.dumps({"what": "Engine.step on the saltating paper bed, tiled"
                              + (", sleeping on" if args.sleep else ""), "rates": res,
                      "timing": "CPU seconds, best of --rounds, old and new interleaved in "
                                "one process", "rounds": args.rounds}))
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("old", type=Path)
    ap.add_argument("new", type=Path)
    ap.add_argument("--pairs", type=int, default=3)
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--workdir", default=str(Path(__file__).resolve().parents[2] / "runs"
                                             / "bench_dem"))
    ap.add_argument("--interval", action="store_true",
                    help="time NativeDEM.run_interval as the concurrent coupling calls it")
    ap.add_argument("--scene", default="quick", help="with --interval: the scene's bed")
    ap.add_argument("--in-process", action="store_true",
                    help="both kernels in one process, interleaved (see above)")
    ap.add_argument("--copies", default="1,10,100", help="--in-process: tilings")
    ap.add_argument("--grain-steps", type=float, default=1e7,
                    help="--in-process: grain-steps per timed run")
    ap.add_argument("--rounds", type=int, default=6, help="--in-process: timed runs each")
    ap.add_argument("--sleep", action="store_true",
                    help="--in-process: the paper bed with its sleeping on, timed after "
                         "3 x dem.sleep_time of wind (grain-steps count every grain)")
    args = ap.parse_args()
    if args.in_process:
        return in_process(args)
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
