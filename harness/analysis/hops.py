"""Grain hops through a level: where the flux and the grain-borne stress come from, hop by
hop (scripts/hops.py runs it on a finished run; tests/test_hops.py checks it on one grain).

A crossing of the level upward is a launch, the next crossing downward an impact; the pair
is a hop. A launch within ``window_s`` of the same grain's impact is a rebound (its e_x =
u_launch / u_impact), any other launch an ejection (from the bed). Per unit width (the
slab is one diameter thick, as the flux convention): the flux of the hops above the level,
kg/(m s) = sum m L / (W d T); the stress they take from the air, m^2/s^2 = sum m
(u_impact - u_launch) / (rho W d T); their flux per unit of that stress, s.
"""
from __future__ import annotations

import json
import math
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from ..errors import SceneError
from ..grains.native.engine import Engine
from ..grains.state_io import GRAINS_FILE, STATE_DIR, load_state
from ..output.rundir import read_table
from ..scene import contact_parameters, load


def last_state(run: Path):
    """The last DEM state a native run saved, and its path: an alternating run's last
    stage (stages/iter_*/dem/dem_state.npz), else the run's final state (state/grains.npz,
    what either mode leaves for run --from)."""
    states = sorted(run.glob("stages/iter_*/dem/dem_state.npz"))
    final = run / STATE_DIR / GRAINS_FILE
    if not states and not final.is_file():
        raise SceneError(f"{run}: neither stages/iter_*/dem/dem_state.npz nor state/grains.npz "
                         "(a finished native DEM run?)", "RUN_DIR", str(run))
    path = states[-1] if states else final
    return load_state(path)[0], path


def follow(e: Engine, level_m: float, duration_s: float, every: int, window_s: float,
           say=print) -> dict:
    """Step the engine and record every hop through height level_m (DEM frame)."""
    n, W, dt = e.n, e.width_m, e.cp.time_step_s * every
    above = e.y > level_m
    x_un = e.x.copy()                      # x unwrapped across the periodic boundary
    x_prev = e.x.copy()
    t = 0.0
    launch_t = np.full(n, np.nan)
    launch_x = np.zeros(n)
    launch_u = np.zeros(n)
    launch_rebound = np.zeros(n, dtype=bool)
    last_impact_t = np.full(n, -np.inf)
    last_impact_u = np.zeros(n)
    hops = {k: [] for k in ("grain", "u_launch", "u_impact", "length", "duration",
                            "rebound")}
    rebounds_ex = []
    steps = int(duration_s / dt)
    t0 = time.perf_counter()
    for k in range(steps):
        e.step(every)
        t += dt
        dx = e.x - x_prev
        dx -= W * np.round(dx / W)
        x_un += dx
        x_prev = e.x.copy()
        now = e.y > level_m
        up = now & ~above
        down = above & ~now
        for i in np.nonzero(up)[0]:
            launch_t[i], launch_x[i], launch_u[i] = t, x_un[i], e.vx[i]
            reb = t - last_impact_t[i] <= window_s and last_impact_u[i] > 0
            launch_rebound[i] = reb
            if reb:
                rebounds_ex.append(e.vx[i] / last_impact_u[i])
        for i in np.nonzero(down)[0]:
            if not math.isnan(launch_t[i]):
                hops["grain"].append(i)
                hops["u_launch"].append(launch_u[i])
                hops["u_impact"].append(e.vx[i])
                hops["length"].append(x_un[i] - launch_x[i])
                hops["duration"].append(t - launch_t[i])
                hops["rebound"].append(launch_rebound[i])
            launch_t[i] = np.nan
            last_impact_t[i], last_impact_u[i] = t, e.vx[i]
        above = now
        if say is not None and (k + 1) % max(1, steps // 10) == 0:
            say(f"  {t:.2f}/{duration_s:.2f} s simulated, {len(hops['grain'])} hops "
                f"({time.perf_counter() - t0:.0f} s)")
    out = {k: np.asarray(v) for k, v in hops.items()}
    out["rebound_e_x"] = np.asarray(rebounds_ex)
    out["time_s"] = t
    return out


def summarise(h: dict, mass: np.ndarray, W: float, d: float, rho: float) -> dict:
    T = h["time_s"]
    m = mass[h["grain"]] if len(h["grain"]) else np.zeros(0)
    du = h["u_impact"] - h["u_launch"]

    def part(sel):
        mm = m[sel]
        flux = float(np.sum(mm * h["length"][sel]) / (W * d * T))
        tau = float(np.sum(mm * du[sel]) / (rho * W * d * T))
        return {"hops": int(sel.sum()), "flux_kg_per_m_s": flux,
                "stress_m2_per_s2": tau,
                "flux_per_stress_s": flux / (rho * tau) if tau > 0 else math.nan,
                "mean_u_launch_m_per_s": float(np.mean(h["u_launch"][sel])) if sel.any()
                else math.nan,
                "mean_u_impact_m_per_s": float(np.mean(h["u_impact"][sel])) if sel.any()
                else math.nan,
                "mean_length_d": float(np.mean(h["length"][sel]) / d) if sel.any() else math.nan,
                "mean_duration_s": float(np.mean(h["duration"][sel])) if sel.any() else math.nan}

    allh = np.ones(len(m), dtype=bool)
    reb = h["rebound"].astype(bool) if len(m) else allh
    ex = h["rebound_e_x"]
    return {"all": part(allh), "rebounds": part(reb), "ejections": part(~reb),
            # the median and quartiles: a rebound after an impact at almost no x speed
            # gives an e_x of any size, which would dominate a mean
            "rebound_e_x_quartiles": [float(v) for v in np.percentile(ex, [25, 50, 75])]
            if ex.size else [math.nan] * 3}


def from_run(run: Path, seconds: float, clearance_d: float = 1.0, every: int = 5,
             window_s: float = 0.003, say=print) -> dict:
    """Continue a finished run's last state under its final wind (wind_profile.csv,
    frozen) for ``seconds`` and follow every grain through the level ``clearance_d``
    diameters above the run's settled surface. Returns the scene, the summary, the level
    (m above the initial surface), the hops (``follow``), their ``summarise`` and the
    state's path (scripts/hops.py, harness/studies/rigid.py)."""
    run = Path(run)
    scene = load(str(run / "scene.toml"))
    summary = json.loads((run / "summary.json").read_text())
    state, path = last_state(run)
    w = read_table(run / "wind_profile.csv")
    e = Engine(scene, contact_parameters(scene), state)
    e.set_wind(SimpleNamespace(column=SimpleNamespace(centers_m=w["y_m"]), U_m_per_s=w["U"]))
    d = scene.sand.diameter
    level = summary["grains"]["bed_surface_m"] + clearance_d * d
    h = follow(e, scene.bed.depth + level, seconds, every, window_s, say=say)
    return {"scene": scene, "summary": summary, "level_m": level, "hops": h,
            "stats": summarise(h, e.grain_mass, e.width_m, d, scene.air.density),
            "state_path": path, "wind": w, "mass_kg": np.asarray(e.grain_mass)}
