"""The splash of the native DEM: one grain shot into a scene's settled bed, no wind.

Measures what a saltating grain keeps when it hits the bed: the rebound speed ratio
e = |v_out| / |v_in|, the vertical ratio e_z = v_out,y / |v_in,y|, the rebound angle, the
fraction of impacts with no rebound, and the number of bed grains ejected (risen more than
one diameter above their starting height), and the horizontal ratio e_x = v_out,x / v_in,x
(the air must give back 1 - e_x of the impact's x velocity on the next hop). Impacts are
spread over the slab width and averaged. These numbers set how much flux a given grain-borne
stress carries (a grain that keeps its speed travels further per unit of momentum it takes
from the air).

The grain-bed impact experiments of Beladjine et al. (2007, Phys. Rev. E 75, 061305;
3-D packings of beads) are commonly fitted as e = 0.87 - 0.72 sin(theta) and
e_z = 0.30 / sin(theta) - 0.15; they are printed beside the measured values as a
reference, not as a target.

    python scripts/splash.py [SCENE] [--set KEY=VALUE ...] [--speeds 1,2,3,4]
                             [--angles 10,15,30] [--impacts 40]
"""
from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np

from harness.grains.base import GrainState
from harness.grains.native.engine import Engine
from harness.grains.native.solver import NativeDEM
from harness.physics.constants import GRAVITY_M_PER_S2
from harness.scene import load
from harness.wind.grid import column

REBOUND_CLEARANCE_D = 1.0   # the impactor counts as rebounded 1 d above the local bed top
WATCH_TIME_S = 0.02         # longest an impact is followed


def with_impactor(bed: GrainState, x_m: float, y_m: float, vx: float, vy: float,
                  d_m: float) -> GrainState:
    """The settled bed plus one grain (the last) at (x, y) moving at (vx, vy)."""
    h = dict(bed.history)
    for key in ("wall_touch", "wall_shear_x"):
        h[key] = np.append(h[key], False if key == "wall_touch" else 0.0)
    h.pop("internal_order", None)
    for key in ("fx", "fy", "torque"):
        h.pop(key, None)
    cat = lambda a, v: np.append(np.asarray(a, dtype=float), v)
    return GrainState(x_m=cat(bed.x_m, x_m), y_m=cat(bed.y_m, y_m),
                      vx_m_per_s=cat(bed.vx_m_per_s, vx), vy_m_per_s=cat(bed.vy_m_per_s, vy),
                      omega_rad_per_s=cat(bed.omega_rad_per_s, 0.0),
                      diameter_m=cat(bed.diameter_m, d_m), time_s=bed.time_s, step=bed.step,
                      history=h)


def local_top_m(bed: GrainState, x_m: float, width_m: float, d_m: float) -> float:
    """Highest grain top within 1.5 d of x (periodic)."""
    dx = (bed.x_m - x_m + 0.5 * width_m) % width_m - 0.5 * width_m
    near = np.abs(dx) < 1.5 * d_m
    return float(np.max(bed.y_m[near] + 0.5 * bed.diameter_m[near]))


def one_impact(scene, cp, bed: GrainState, x_m: float, speed: float, angle_deg: float,
               d_m: float) -> dict:
    """Shoot one grain at the bed and follow it until it has risen clear of the bed (or
    WATCH_TIME_S has passed)."""
    width = scene.bed.width
    top = local_top_m(bed, x_m, width, d_m)
    th = math.radians(angle_deg)
    vx, vy = speed * math.cos(th), -speed * math.sin(th)
    # start clear of every grain (1 d above the highest top), moved back along the path
    # so that it would reach the local top at x
    y0 = float(np.max(bed.y_m + 0.5 * bed.diameter_m)) + d_m
    back = (y0 - top) / math.tan(th)
    e = Engine(scene, cp, with_impactor(bed, (x_m - back) % width, y0, vx, vy, d_m))
    k = e.n - 1                                   # internal row == id (no resort below 4096)
    y_start = e.y[:k].copy()
    risen = np.zeros(k, dtype=bool)
    every = 5
    touched, out = False, None
    steps = int(WATCH_TIME_S / cp.time_step_s)
    for _ in range(0, steps, every):
        e.step(every)
        below = e.y[k] < top + 0.5 * d_m + 0.05 * d_m
        touched |= bool(below)
        risen |= (e.y[:k] - y_start) > d_m
        if touched and e.vy[k] > 0 and e.y[k] > top + 0.5 * d_m + REBOUND_CLEARANCE_D * d_m:
            out = (float(e.vx[k]), float(e.vy[k]))
            break
    # ejecta: keep watching the bed grains a little after the rebound
    for _ in range(0, int(0.3 * steps), every):
        e.step(every)
        risen |= (e.y[:k] - y_start) > d_m
    res = {"rebound": out is not None, "ejected": int(risen.sum())}
    if out is not None:
        # speed when clear of the bed, corrected back to the bed top for gravity
        vy_top = math.sqrt(out[1] ** 2 + 2 * GRAVITY_M_PER_S2 * REBOUND_CLEARANCE_D * d_m)
        res.update(e=math.hypot(out[0], vy_top) / speed, e_z=vy_top / (speed * math.sin(th)),
                   e_x=out[0] / vx,
                   angle_deg=math.degrees(math.atan2(vy_top, out[0])))
    return res


def beladjine(angle_deg: float) -> dict:
    """The fits of Beladjine et al. (2007) at an impact angle: e, e_z, and the horizontal
    ratio e_x = v_out,x / v_in,x that follows from them."""
    th = math.radians(angle_deg)
    e, ez = 0.87 - 0.72 * math.sin(th), 0.30 / math.sin(th) - 0.15
    vz = ez * math.sin(th)                      # out, in units of |v_in|
    ex = math.sqrt(max(e * e - vz * vz, 0.0)) / math.cos(th)
    return {"beladjine_e": e, "beladjine_e_z": ez, "beladjine_e_x": ex}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("scene", nargs="?", default="quick")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--speeds", default="1,2,3,4", help="impact speeds, m/s")
    ap.add_argument("--angles", default="10,15,30", help="impact angles from the horizontal, deg")
    ap.add_argument("--impacts", type=int, default=40, help="impact points per setting")
    a = ap.parse_args()
    scene = load(a.scene, a.set)
    dem = NativeDEM(scene, column(scene))
    t0 = time.perf_counter()
    bed = dem.prepare()
    d = scene.sand.diameter
    rng = np.random.default_rng(7)
    xs = rng.uniform(0.0, scene.bed.width, a.impacts)
    print(f"# {a.scene}: {bed.n} grains settled in {time.perf_counter() - t0:.1f} s; "
          f"k_n {dem.cp.kn_n_per_m:g} N/m, restitution {scene.contact.restitution:g}, "
          f"friction {scene.contact.friction:g}; {a.impacts} impacts per setting")
    print("speed_m_per_s angle_deg rebound_fraction e e_sd e_z e_z_sd e_x rebound_angle_deg "
          "ejected_per_impact beladjine_e beladjine_e_z beladjine_e_x")
    rows = []
    for v in [float(s) for s in a.speeds.split(",")]:
        for ang in [float(s) for s in a.angles.split(",")]:
            res = [one_impact(scene, dem.cp, bed, x, v, ang, d) for x in xs]
            reb = [r for r in res if r["rebound"]]
            row = {"speed_m_per_s": v, "angle_deg": ang,
                   "rebound_fraction": len(reb) / len(res),
                   "e": float(np.mean([r["e"] for r in reb])) if reb else math.nan,
                   "e_sd": float(np.std([r["e"] for r in reb])) if reb else math.nan,
                   "e_z": float(np.mean([r["e_z"] for r in reb])) if reb else math.nan,
                   "e_z_sd": float(np.std([r["e_z"] for r in reb])) if reb else math.nan,
                   "e_x": float(np.mean([r["e_x"] for r in reb])) if reb else math.nan,
                   "rebound_angle_deg": float(np.median([r["angle_deg"] for r in reb]))
                   if reb else math.nan,
                   "ejected_per_impact": float(np.mean([r["ejected"] for r in res])),
                   **beladjine(ang)}
            rows.append(row)
            print(" ".join(f"{row[k]:.3g}" for k in row), flush=True)
    print(json.dumps({"scene": a.scene, "set": a.set, "rows": rows}))


if __name__ == "__main__":
    main()
