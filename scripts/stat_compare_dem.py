"""Statistical agreement of the DEM backends on a frozen wind (issue 7), full version.

Both backends start from the same bed, the DEM state at the end of a converged coupled
run's last iteration, under the wind that iteration produced (frozen), and run for the
same simulated time (--wind-factor scales that wind: under the run's own wind the
quick bed's transport dies within seconds, an absorbing state, see docs/lammps.md); the
transport rate and the u_p and f_B profiles are compared by
batch means (harness/verification/batchmeans.py: batches of 4 integrated
autocorrelation times of the flux series, 95 % Welch CI of the difference, or 10 %).

  .venv/bin/python scripts/stat_compare_dem.py [--run runs/quick] [--time 8] [--warmup 0.5]
      [--pairs native:lammps-library lammps-library:lammps-standalone-2] [--save DIR]

A pair names two set-ups: native, lammps-library, lammps-standalone-N (N MPI ranks). Each
set-up is run once (one heavy process at a time) and its series saved in --save, where a
later call with --reuse picks it up instead of rerunning. Prints the numbers; exit 1 if
a pair fails.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import pickle
import sys
import time
from pathlib import Path

from harness.verification import statcompare as sc
from harness.scene import load
from harness.wind.grid import column


def setup(name: str) -> dict:
    if name == "native":
        return {"backend": "native"}
    if name == "lammps-library":
        return {"backend": "lammps", "mode": "library", "np_": 1}
    if name.startswith("lammps-standalone"):
        parts = name.split("-")
        return {"backend": "lammps", "mode": "standalone",
                "np_": int(parts[2]) if len(parts) > 2 else 1}
    raise SystemExit(f"unknown set-up {name!r}")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--run", default="runs/quick", help="converged coupled run directory")
    p.add_argument("--scene", default=None, help="scene (default: the run's scene.toml)")
    p.add_argument("--time", type=float, default=8.0, help="simulated s per set-up (after warm-up)")
    p.add_argument("--warmup", type=float, default=0.5, help="simulated s discarded first")
    p.add_argument("--pairs", nargs="+",
                   default=["native:lammps-library", "lammps-library:lammps-standalone-2"])
    p.add_argument("--save", default=None, help="directory for the series (npz) and a json")
    p.add_argument("--reuse", action="store_true", help="reuse series already in --save")
    p.add_argument("--wind-factor", type=float, default=1.0,
                   help="scale the frozen wind (1: the run's; >1 keeps transport alive)")
    p.add_argument("--prerun", type=float, default=0.0, help="simulated s of native DEM "
                   "under the wind first; its final state is every set-up's start")
    a = p.parse_args(argv)
    run = Path(a.run)
    scene = load(a.scene or str(run / "scene.toml"))
    col = column(scene)
    state, wind, it = sc.checkpoint_inputs(run)
    if a.wind_factor != 1.0:
        wind = dataclasses.replace(wind, U_m_per_s=a.wind_factor * wind.U_m_per_s)
    print(f"bed and wind: {run} iteration {it}; {state.n} grains; U_top "
          f"{wind.U_m_per_s[-1]:.4g} m/s (x{a.wind_factor:g}); {a.time:g} s (+{a.warmup:g} s warm-up) per set-up")
    save = Path(a.save) if a.save else None
    if save:
        save.mkdir(parents=True, exist_ok=True)
    if a.prerun > 0:
        start = save / "prerun_state.pkl" if save else None
        if start is not None and a.reuse and start.exists():
            state = pickle.loads(start.read_bytes())
        else:
            t = time.perf_counter()
            state = sc.prerun_state(scene, col, state, wind, a.prerun)
            print(f"pre-run: {a.prerun:g} s of native DEM in {time.perf_counter() - t:.0f} s "
                  "wall; its final state starts every set-up", flush=True)
            if start is not None:
                start.write_bytes(pickle.dumps(state))
    names = []
    for pair in a.pairs:
        names += [n for n in pair.split(":") if n not in names]
    runs = {}
    for name in names:
        f = save / f"{name}.npz" if save else None
        if f is not None and a.reuse and f.exists():
            runs[name] = sc.FrozenWindRun.load(f)
            print(f"{name}: reused {f}")
            continue
        t = time.perf_counter()
        work = save / f"work-{name}" if save and name.startswith("lammps") else None
        runs[name] = sc.frozen_wind_run(scene=scene, column=col, state=state, wind=wind,
                                        time_s=a.time, warmup_s=a.warmup, workdir=work, label=name,
                                        **setup(name))
        r = runs[name]
        print(f"{name}: {r.time_s:.3g} s simulated in {time.perf_counter() - t:.0f} s wall; "
              f"mean q {r.flux_kg_per_m_s.mean():.5g} kg/(m s)", flush=True)
        if f is not None:
            r.save(f)
    out, ok = {}, True
    for pair in a.pairs:
        x, y = pair.split(":")
        c = sc.compare(runs[x], runs[y])
        print(sc.report(c))
        out[pair] = c.summary()
        ok &= c.ok
    if save:
        (save / "stat_compare.json").write_text(json.dumps(out, indent=1, default=float) + "\n")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
