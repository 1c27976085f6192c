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

from harness.analysis.splash import beladjine, one_impact
from harness.grains.native.solver import NativeDEM
from harness.scene import load
from harness.wind.grid import column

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
