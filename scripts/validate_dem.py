"""Measured numbers of the native DEM's micro-checks (the tests assert them; this prints
them as one JSON line): restitution errors, the Coulomb impulse ratio, the terminal
velocity error and the energy drift of undamped collisions."""
from __future__ import annotations

import dataclasses
import json

import numpy as np

from harness.grains.native import kernel as K
from harness.grains.native.engine import Engine
from harness.physics import contact as pc
from harness.physics.drag import terminal_velocity_m_per_s
from harness.scene import contact_parameters, load
from harness.verification import micro as T   # the micro-cases the tests assert on
from harness.wind.grid import column
from harness.wind.loglaw import log_law_wind


def main() -> None:
    q = load("quick")
    D, out = T.D, {}
    cp = T.fine(contact_parameters(q))
    w = q.bed.width
    gap = 0.5 * cp.time_step_s
    e = Engine(q, cp, T.state([0.5 * w - 0.5 * D - gap, 0.5 * w + 0.5 * D + gap], 0.1,
                              vx=[0.5, -0.5]))
    T.run_contact(e, lambda e: e.cnt[K.C_CONTACTS] > 0)
    et = pc.restitution(cp.kn_n_per_m, cp.m_eff_kg, cp.gamma_n_per_s)
    out["grain_grain_restitution"] = {"measured": -(e.vx[0] - e.vx[1]), "theory": et}
    e = Engine(q, cp, T.state([1e-3], [0.5 * D + 6 * cp.time_step_s], vy=-3.0))
    vin = []
    while not e.wtouch[0]:
        vin.append(e.vy[0])
        e.step(1)
    T.run_contact(e, lambda e: e.wtouch[0] > 0)
    out["grain_floor_restitution"] = {"measured": -e.vy[0] / vin[-1],
                                      "theory": cp.wall_restitution}
    c0 = contact_parameters(q)
    thr = c0.friction * (1 + c0.wall_restitution) * 3.0
    out["oblique_impulse_ratio_over_coulomb_limit"] = {
        f"{f}x_threshold": T.oblique(q, f * thr)[0] / T.coulomb_impulse_ratio(c0)
        for f in (0.3, 0.6, 1.0, 1.5, 3.0)}
    s6 = load("quick", ["domain.height=6.0"])
    cpt = dataclasses.replace(contact_parameters(s6), time_step_s=1.0e-4)
    col = column(s6)
    still = dataclasses.replace(log_law_wind(s6, col), U_m_per_s=np.zeros(col.n))
    e = Engine(s6, cpt, T.state([1e-3], s6.bed.depth + 5.9))
    e.set_wind(still)
    e.step(20000)
    wt = terminal_velocity_m_per_s(D, s6.sand.density, s6.air.density,
                                   s6.air.kinematic_viscosity)
    out["terminal_velocity"] = {"measured": -e.vy[0], "theory": wt,
                                "relative_error": abs(-e.vy[0] - wt) / wt}
    cpe = T.fine(contact_parameters(q), 2000.0, gamma_n_per_s=0.0, gamma_t_per_s=0.0,
                 friction=0.0)
    n = 8
    x = (np.arange(n) + 0.5) * q.bed.width / n
    y = 0.5 * D + 0.02 * D + 0.3 * D * (np.arange(n) % 2)
    e = Engine(q, cpe, T.state(x, y, vx=0.8 * (-1.0) ** np.arange(n), vy=-0.3))
    e0 = T.energy(e)
    e.step(10000)
    out["undamped_energy_drift_1e4_steps"] = abs(T.energy(e) - e0) / e0
    print(json.dumps(out))


if __name__ == "__main__":
    main()
