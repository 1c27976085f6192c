"""Grain-steps per second of the LAMMPS backend and of the native DEM on the same
saltating bed (scripts/bench_dem.py did not exist when this was written; fold it in there).

The bed: the quick scene poured and settled by the native DEM, then driven by the clear
log-law wind (starting at the settled surface) for --warmup s (native) so grains saltate; from that one state each solver
advances --steps steps with the same frozen wind (``advance``: one LAMMPS run or one
native kernel call, set-up included).

    .venv/bin/python scripts/bench_lammps.py [--steps 20000] [--warmup 0.3] [--json out]
"""
from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np

from harness.grains.native import NativeDEM
from harness.wind.loglaw import log_law_wind
from harness.scene import load
from harness.scene.derived import contact_parameters
from harness.wind.grid import column


def saltating_bed(scene, col, warmup_s: float):
    nat = NativeDEM(scene, col)
    settled = nat.prepare()
    wind = log_law_wind(scene, col, surface_m=nat.settled_surface_m())
    steps = int(math.ceil(warmup_s / contact_parameters(scene).time_step_s))
    return nat, wind, nat.advance(settled, wind, steps)


def rate(fn, n_grains: int, steps: int) -> float:
    t = time.perf_counter()
    fn()
    return n_grains * steps / (time.perf_counter() - t)


def lammps_grain_steps_per_s(scene, col, state, wind, steps: int, mode: str = "library",
                             np_: int = 1) -> float:
    from harness.grains.lammps import LammpsDEM
    dem = LammpsDEM(scene, col, mode=mode, ranks=np_)
    return rate(lambda: dem.advance(state, wind, steps), state.n, steps)


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="quick")
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--warmup", type=float, default=0.3)
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    scene = load(a.scene)
    col = column(scene)
    nat, wind, state = saltating_bed(scene, col, a.warmup)
    surface = nat.settled_surface_m()
    airborne = int(np.sum(state.y_m - scene.bed.depth > surface + 2 * scene.sand.diameter))
    nat.advance(state, wind, 10)   # compile outside the timing
    out = {"scene": a.scene, "grains": state.n, "steps": a.steps,
           "airborne_grains": airborne,
           "native_grain_steps_per_s": rate(lambda: nat.advance(state, wind, a.steps),
                                            state.n, a.steps)}
    try:
        out["lammps_grain_steps_per_s"] = lammps_grain_steps_per_s(scene, col, state, wind,
                                                                   a.steps)
        out["lammps_standalone_grain_steps_per_s"] = lammps_grain_steps_per_s(
            scene, col, state, wind, a.steps, mode="standalone")
        out["lammps_standalone_np2_grain_steps_per_s"] = lammps_grain_steps_per_s(
            scene, col, state, wind, a.steps, mode="standalone", np_=2)
        out["ratio"] = out["native_grain_steps_per_s"] / out["lammps_grain_steps_per_s"]
    except ImportError as exc:
        out["lammps"] = f"not available: {exc}"
    print(json.dumps(out, indent=2))
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(out, fh, indent=2)
    return out


if __name__ == "__main__":
    main()
