"""Grain hops in a finished run's steady state: where the flux and the grain-borne stress
come from, hop by hop.

Continues the native DEM from the run's last state under its final wind (wind_profile.csv,
frozen) for --time seconds and follows every grain through a level --clearance diameters
above the settled bed surface. A crossing upward is a launch, the next crossing downward an
impact; the pair is a hop. A launch within --rebound-window of the same grain's impact is a
rebound (its e_x = u_launch / u_impact), any other launch an ejection (from the bed).

Per unit width (the slab is one diameter thick, as the flux convention):
- flux of the hops above the level, kg/(m s) = sum m L / (W d T);
- stress they take from the air, m^2/s^2 = sum m (u_impact - u_launch) / (rho W d T);
- their flux per unit of that stress, s = sum m L / (T rho x stress): the transport
  efficiency's numerator (Kawamura's value is K (u* + u*t) / g).
Both totals are printed beside what the run's profiles give above the same level, as a
check that the hops account for the budget.

    python scripts/hops.py RUN_DIR [--time 1.0] [--clearance 1.0] [--rebound-window 0.003]
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from harness.analysis.hops import from_run
from harness.errors import SceneError
from harness.output.rundir import read_table
from harness.output.tables import wind_faces_m
from harness.physics import flux as pf


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("run", type=Path)
    ap.add_argument("--time", type=float, default=1.0, help="simulated time, s")
    ap.add_argument("--clearance", type=float, default=1.0,
                    help="level of the hop count above the settled surface, diameters")
    ap.add_argument("--rebound-window", type=float, default=0.003,
                    help="a launch this soon after an impact is a rebound, s")
    ap.add_argument("--every", type=int, default=5, help="DEM steps between checks")
    a = ap.parse_args()
    run = a.run
    try:
        r = from_run(run, a.time, a.clearance, a.every, a.rebound_window)
    except SceneError as exc:          # the script's message and exit, not a traceback
        raise SystemExit(str(exc)) from None
    scene, summary, level, h, s, w = (r["scene"], r["summary"], r["level_m"], r["hops"],
                                      r["stats"], r["wind"])
    d = scene.sand.diameter
    print(f"# {run}: from {r['state_path'].relative_to(run)}, final wind frozen, {a.time} s, "
          f"level {level / d:.2f} d above the initial surface ({a.clearance} d above the "
          "settled one)")
    # the run's own profiles above the same level, for comparison
    tau_run = pf.grain_borne_stress(wind_faces_m(w), w["drag_source"], level)
    g = read_table(run / "grain_profile.csv")
    q_prof = np.nan_to_num(scene.sand.density * g["C"] * g["u_p"])
    q_run = float(np.sum(q_prof[g["y_m"] > level]) * np.diff(g["y_m"])[0])
    ut = summary["threshold_u_star_m_per_s"]
    kaw_s = 2.78 * (summary["u_star_m_per_s"] + ut) / 9.81
    print("class hops flux_kg_per_m_s stress_m2_per_s2 flux_per_stress_s u_launch u_impact "
          "length_d duration_s")
    for k in ("all", "rebounds", "ejections"):
        p = s[k]
        print(f"{k} {p['hops']} {p['flux_kg_per_m_s']:.4g} {p['stress_m2_per_s2']:.4g} "
              f"{p['flux_per_stress_s']:.3g} {p['mean_u_launch_m_per_s']:.3g} "
              f"{p['mean_u_impact_m_per_s']:.3g} {p['mean_length_d']:.3g} "
              f"{p['mean_duration_s']:.3g}")
    q1, med, q3 = s["rebound_e_x_quartiles"]
    print(f"# in-situ rebound e_x: median {med:.3f} (quartiles {q1:.3f}, {q3:.3f})")
    print(f"# the run's profiles above the level: flux {q_run:.4g} kg/(m s), grain-borne "
          f"stress {tau_run:.4g} m^2/s^2; Kawamura's flux per stress {kaw_s:.3g} s")
    print(json.dumps({"run": str(run), "level_m": level, "time_s": h["time_s"], **s,
                      "profile_flux_above_kg_per_m_s": q_run,
                      "profile_stress_above_m2_per_s2": tau_run,
                      "kawamura_flux_per_stress_s": kaw_s}))


if __name__ == "__main__":
    main()
