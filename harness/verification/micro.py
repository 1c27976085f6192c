"""The native DEM's micro-cases: one or a few grains in a chosen contact, set up and run
to the end of that contact (tests/test_dem_micro.py asserts on them,
scripts/validate_dem.py prints their numbers). Native only: they step
harness.grains.native.engine.Engine directly."""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..grains.base import GrainState
from ..grains.native.engine import INERTIA_FACTOR, Engine
from ..physics import contact as pc
from ..scene import contact_parameters

D = 3.0e-4   # the micro-cases' grain diameter, m


def state(x, y, vx=0.0, vy=0.0, om=0.0, d=D) -> GrainState:
    """Grains at x, y (m, DEM frame) with velocities (m/s), spins (rad/s), diameters (m);
    scalars broadcast."""
    n = len(x)
    f = lambda v: np.broadcast_to(np.asarray(v, dtype=float), (n,)).copy()
    return GrainState(x_m=f(x), y_m=f(y), vx_m_per_s=f(vx), vy_m_per_s=f(vy),
                      omega_rad_per_s=f(om), diameter_m=f(d))


def fine(cp, steps_per_contact=2000.0, **changes):
    """The contact parameters with ``changes`` and a step of contact time /
    steps_per_contact (the undamped half period if there is no damping)."""
    cp = dataclasses.replace(cp, **changes)
    tc = pc.contact_time_s(cp.kn_n_per_m, cp.m_eff_kg, cp.gamma_n_per_s)
    if math.isinf(tc):
        tc = math.pi / math.sqrt(cp.kn_n_per_m / cp.m_eff_kg)
    return dataclasses.replace(cp, time_step_s=tc / steps_per_contact)


def run_contact(e: Engine, touching, max_steps=200000) -> int:
    """Step until a contact has started and ended; return the steps taken."""
    started, n = False, 0
    while n < max_steps:
        e.step(1)
        n += 1
        t = touching(e)
        if t:
            started = True
        elif started:
            return n
    raise RuntimeError(f"the contact did not end within {max_steps} steps")


def oblique(scene, ratio: float) -> tuple[float, object, float]:
    """A disc hitting the floor at vt/vn = ratio: (impulse ratio |dp_t| / dp_n, the
    contact parameters, the relative error of the spin check I dw = r m dvx)."""
    cp = fine(contact_parameters(scene), 1000.0)
    vn = 1.0
    e = Engine(scene, cp, state([1e-3], [0.5 * D + 2 * vn * cp.time_step_s], vx=ratio * vn,
                                vy=-vn))
    while not e.wtouch[0]:
        vx0, vy0 = e.vx[0], e.vy[0]
        e.step(1)
    run_contact(e, lambda e: e.wtouch[0] > 0)
    dvx, dvy = e.vx[0] - vx0, e.vy[0] - vy0
    m, r = e.mass[0], e.rad[0]
    inertia = INERTIA_FACTOR[cp.inertia] * m * r * r
    spin_error = abs(inertia * e.om[0] - r * m * dvx) / abs(r * m * dvx)
    return abs(dvx) / dvy, cp, spin_error


def coulomb_impulse_ratio(cp) -> float:
    """mu int |F_n| dt / int F_n dt over a head-on floor contact of the linear
    spring-dashpot (F_n turns attractive near the end and LAMMPS caps |F_t| by mu |F_n|)."""
    m, kn, gn = cp.mass_kg, cp.kn_n_per_m, cp.gamma_n_per_s
    wd = math.sqrt(kn / m - 0.25 * gn * gn)
    t = np.linspace(0.0, math.pi / wd, 200001)
    delta = np.exp(-0.5 * gn * t) * np.sin(wd * t)
    ddelta = np.exp(-0.5 * gn * t) * (wd * np.cos(wd * t) - 0.5 * gn * np.sin(wd * t))
    fn = kn * delta + m * gn * ddelta
    return cp.friction * np.trapezoid(np.abs(fn), t) / np.trapezoid(fn, t)


def energy(e: Engine) -> float:
    """Kinetic + potential (buoyant weight) + normal spring energy, J (no friction)."""
    kn = e.cp.kn_n_per_m
    pot = float(np.sum(e.weight * e.y))
    el = 0.5 * kn * float(np.sum(np.clip(e.rad - e.y, 0, None) ** 2))
    dx = e.x[:, None] - e.x[None, :]
    dx -= e.width_m * np.round(dx / e.width_m)
    r = np.hypot(dx, e.y[:, None] - e.y[None, :])
    ov = np.triu(np.clip(e.rad[:, None] + e.rad[None, :] - r, 0, None), 1)
    el += 0.5 * kn * float(np.sum(ov ** 2))
    return e.kinetic_energy_j() + pot + el
