"""Speed of the native DEM on a saltating bed; prints one JSON line.

The paper scene's bed (about 1000 grains) is poured and settled (cached in --workdir),
then driven by the clear-air log-law wind (U = u*/kappa ln((y - s + y0)/y0) above
s = the highest grain centre minus d/2, so the top grains' centres feel the wind) until
it saltates; the hot loop is then timed on that state
(``native_grain_steps_per_s``), and again through ``run_stage`` with statistics
sampling (``stage_grain_steps_per_s``). Scaling: the saltating state is tiled 10x and
100x across the periodic width (an exact periodic replica, contact histories included)
and timed for a short run each; ``scaling`` gives the time per grain-step relative to
1e3 grains (the goal: no more than 1.2 at 1e5).

  .venv/bin/python scripts/bench_dem.py [--spinup 0.2] [--workdir runs/bench_dem]
  [--wind native]   (use harness.wind.native.NativeWind(scene).solve(None) instead)
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from harness.grains.base import GrainState
from harness.grains.native import NativeDEM
from harness.grains.native.engine import Engine
from harness.wind.loglaw import log_law_wind
from harness.scene import contact_parameters, load
from harness.wind.grid import column


def tile(state: GrainState, copies: int, width_m: float) -> GrainState:
    """``copies`` side-by-side replicas of a periodic state (histories remapped)."""
    n = state.n
    rep = lambda a: np.tile(np.asarray(a), copies)
    x = np.concatenate([state.x_m + c * width_m for c in range(copies)])
    h = state.history
    pi, pj = np.asarray(h["pair_i"]), np.asarray(h["pair_j"])
    # a pair touching across the periodic seam joins neighbouring copies
    dx = state.x_m[pi] - state.x_m[pj]
    shift = np.where(dx > 0.5 * width_m, 1, np.where(dx < -0.5 * width_m, -1, 0))
    ii, jj = [], []
    for c in range(copies):
        ii.append(pi + c * n)
        jj.append(pj + ((c + shift) % copies) * n)
    hist = {"pair_i": np.concatenate(ii), "pair_j": np.concatenate(jj),
            "shear_x": rep(h["shear_x"]), "shear_y": rep(h["shear_y"]),
            "wall_touch": rep(h["wall_touch"]), "wall_shear_x": rep(h["wall_shear_x"])}
    return GrainState(x_m=x, y_m=rep(state.y_m), vx_m_per_s=rep(state.vx_m_per_s),
                      vy_m_per_s=rep(state.vy_m_per_s),
                      omega_rad_per_s=rep(state.omega_rad_per_s),
                      diameter_m=rep(state.diameter_m), time_s=state.time_s,
                      step=state.step, history=hist)


def rate(engine: Engine, steps: int, repeats: int = 2) -> float:
    """Best grain-steps per CPU second over ``repeats`` runs of ``steps`` steps (CPU
    time of this process, so other jobs on a shared machine do not count)."""
    engine.step(min(steps, 20))                     # setup, warm caches
    best = float("inf")
    for _ in range(repeats):
        t = time.process_time()
        engine.step(steps)
        best = min(best, time.process_time() - t)
    return engine.n * steps / best


def advance_rate(solver, state, wind, steps: int) -> float:
    """Grain-steps per wall second of ``solver.advance`` (after a short warm-up)."""
    solver.advance(state, wind, 10)
    t = time.perf_counter()
    solver.advance(state, wind, steps)
    return state.n * steps / (time.perf_counter() - t)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="paper")
    ap.add_argument("--spinup", type=float, default=0.2, help="s of wind before timing")
    ap.add_argument("--workdir", default="runs/bench_dem")
    ap.add_argument("--wind", choices=("loglaw", "native"), default="loglaw")
    ap.add_argument("--grain-steps", type=float, default=2.0e7,
                    help="grain-steps per timed run")
    args = ap.parse_args()
    t_all = time.perf_counter()
    scene = load(args.scene)
    col = column(scene)
    dem = NativeDEM(scene, col)
    dem.prepare(Path(args.workdir))
    if args.wind == "native":
        from harness.wind.native import NativeWind
        wind = NativeWind(scene).solve(None)
    else:
        wind = log_law_wind(scene, col, dem.state.y_m.max() - scene.bed.depth
                            - 0.5 * scene.sand.diameter)
    surface = dem.settled_surface_m()
    cp = contact_parameters(scene)
    e = Engine(scene, cp, dem.state)
    e.set_wind(wind)
    e.step(int(round(args.spinup / cp.time_step_s)))
    salt = e.get_state()
    airborne = int(np.sum(salt.y_m - scene.bed.depth > surface + 5 * scene.sand.diameter))
    steps1 = int(args.grain_steps / e.n)
    native = rate(e, steps1)
    # the same through run_stage (statistics every dem.sample_every steps)
    stage_scene = load(args.scene, [f"dem.check_interval={steps1 * cp.time_step_s / 2}",
                                    f"dem.max_time={steps1 * cp.time_step_s}"])
    sdem = NativeDEM(stage_scene, col)
    sdem.load(salt)
    cpu0 = time.process_time()
    res = sdem.run_stage(wind)
    stage = e.n * res.stats.extra["steps"] / (time.process_time() - cpu0)
    scaling = {}
    per_step = {}
    for copies in (1, 10, 100):
        big = load(args.scene, [f"bed.grains={scene.bed.grains * copies}"])
        eb = Engine(big, contact_parameters(big), tile(salt, copies, scene.bed.width))
        eb.set_wind(wind)
        r = rate(eb, max(20, int(args.grain_steps / eb.n)))
        per_step[eb.n] = 1.0 / r
        scaling[str(eb.n)] = {"grain_steps_per_s": r}
    base = per_step[min(per_step)]
    for n, v in per_step.items():
        scaling[str(n)]["relative_time_per_grain_step"] = v / base
    # native against LAMMPS (library mode, fix external drag), side by side in this run,
    # both through their solver's advance() on the same saltating state and wind
    lammps = {}
    try:
        from harness.grains.lammps import LammpsDEM
        steps_l = int(args.grain_steps / e.n)
        nat_adv = advance_rate(NativeDEM(scene, col), salt, wind, steps_l)
        lam_adv = advance_rate(LammpsDEM(scene, col, mode="library"), salt, wind, steps_l)
        lammps = {"native_advance_grain_steps_per_s": nat_adv,
                  "lammps_grain_steps_per_s": lam_adv, "ratio": nat_adv / lam_adv,
                  "ratio_timing": "wall seconds of advance(), same state, same run"}
    except ImportError as exc:
        lammps = {"lammps": f"not available: {exc}"}
    out = {"timing": "CPU seconds of this process", "scene": args.scene, "grains": e.n,
           "wind": args.wind, "settled_surface_m": surface, "airborne_grains": airborne, "time_step_s": cp.time_step_s,
           "native_grain_steps_per_s": native, "stage_grain_steps_per_s": stage,
           "scaling": scaling, **lammps, "wall_s": time.perf_counter() - t_all}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
