"""The creep layer of a finished run: how deep below the bed surface the grains move and
collide (docs/creep.md).

Everything is read from the run's ``grain_profile.csv`` (bins of dem.bin_height diameters,
heights y from the initial bed surface, m; u_p m/s; collision_rate 1/(m^3 s); f_B 1/m) and
``scene.toml``. Depths z are in grain diameters below the *settled* surface y_s, the
height where the concentration C falls to half its bulk value (the bulk: the median C of
the bins more than 3 d below the surface and 2 d above the floor).

- ``u_surface``: u_p interpolated at y_s (m/s).
- ``e_fold_d``: the e-folding length of u_p below the surface (in d), from a least-squares
  line through ln u_p against z over the bins from z = 0.5 down to the first bin where u_p
  falls below ``CREEP_FRACTION`` of u_surface (or turns negative).
- ``creep_depth_d``: where u_p first falls below CREEP_FRACTION x u_surface (in d below
  the surface; the depth of the floor's bin when it never does: the creep reaches the floor).
- ``motion_depth_d``: the deepest bin where |u_p| is still at least CREEP_FRACTION of
  u_surface, either way, and never less than the creep depth (a bed that sways or
  recoils as a whole moves backwards in the mean; the creep depth stops at its first
  negative bin, this does not).
- ``floor_ratio``: u_p of the lowest bin above the floor over u_surface (a bed that slides
  as a plug has a ratio near that of its surface layer, a pinned one a ratio near 0).
- ``u_p_3d_m_per_s``, ``u_p_10d_m_per_s``: u_p at 3 and 10 d below the surface (m/s,
  signed, interpolated; NaN below the floor): absolute, for beds whose surface barely
  moves or moves backwards.
- ``collision_peak_d``: the depth of the largest collision rate among the bins below
  y_s + 5 d (negative: above y_s); ``collision_depth_d``: where the rate below the surface
  first falls below a tenth of that peak (the floor's depth when it never does).
- ``f_B_max_d``: the depth of the largest f_B (the densest bin).
"""
from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np

from ..output.rundir import read_table
from ..physics.contact import buoyant_weight_n
from ..physics.drag import drag_linear_coefficient

CREEP_FRACTION = 0.01
#: bins whose centre lies this close (in d) to the floor are left out of the bulk
FLOOR_MARGIN_D = 2.0


def _scene(run: Path) -> dict:
    return tomllib.loads((run / "scene.toml").read_text())


def _first_below(z: np.ndarray, v: np.ndarray, level: float) -> float:
    """The first depth (z increasing) at which v falls below level, interpolated between
    bins; NaN if it never does."""
    for k in range(1, len(z)):
        if not v[k] >= level:
            a, b = v[k - 1], v[k]
            if not (np.isfinite(b) and a > b):
                return float(z[k])
            return float(z[k - 1] + (a - level) / (a - b) * (z[k] - z[k - 1]))
    return math.nan


def surface_height(y_over_d: np.ndarray, C: np.ndarray, bed_depth_d: float) -> tuple[float, float]:
    """(y_s / d, bulk C): the highest height where C is half its bulk value."""
    inner = (y_over_d < -3.0) & (y_over_d > -bed_depth_d + FLOOR_MARGIN_D)
    if not inner.any():
        inner = y_over_d < 0.0
    bulk = float(np.median(C[inner]))
    half = 0.5 * bulk
    above = np.flatnonzero(C >= half)
    k = int(above.max())
    if k + 1 >= len(C):
        return float(y_over_d[k]), bulk
    a, b = C[k], C[k + 1]
    return float(y_over_d[k] + (a - half) / (a - b) * (y_over_d[k + 1] - y_over_d[k])), bulk


def creep_profile(run: Path) -> dict:
    """The creep-layer numbers of one run directory (see the module docstring)."""
    run = Path(run)
    sc = _scene(run)
    d = float(sc["sand"]["diameter"])
    depth_d = float(sc["bed"]["depth"]) / d
    t = read_table(run / "grain_profile.csv")
    y = np.asarray(t["y_over_d"], float)
    C, u = np.asarray(t["C"], float), np.asarray(t["u_p"], float)
    coll = np.asarray(t["collision_rate"], float)
    fB = np.asarray(t["f_B"], float)
    ys, bulk = surface_height(y, C, depth_d)
    us = float(np.interp(ys, y, u))
    below = y <= ys
    zb = (ys - y[below])[::-1]           # depth below the surface, increasing
    ub = u[below][::-1]
    cb = coll[below][::-1]
    creep = _first_below(zb, ub, CREEP_FRACTION * us)
    reach = float(zb[-1])
    creep_depth = reach if math.isnan(creep) else creep
    moving = np.flatnonzero(np.abs(ub) >= CREEP_FRACTION * us)
    motion = max(float(zb[moving.max()]) if moving.size else 0.0, creep_depth)
    fit = (zb >= 0.5) & (zb <= creep_depth)
    e_fold = math.nan
    if fit.sum() >= 2 and np.all(ub[fit] > 0):
        slope = np.polyfit(zb[fit], np.log(ub[fit]), 1)[0]
        e_fold = float(-1.0 / slope) if slope < 0 else math.inf
    # collisions: the peak over every bin up to 5 d above the surface
    near = (y <= ys + 5.0)
    kpk = int(np.nanargmax(np.where(near, coll, -np.inf)))
    peak = float(coll[kpk])
    cdepth = _first_below(zb, cb, 0.1 * peak)
    return {
        "run": str(run),
        "surface_y_over_d": ys, "bulk_C": bulk, "bed_depth_d": depth_d,
        "u_surface_m_per_s": us,
        "e_fold_d": e_fold,
        "creep_depth_d": creep_depth, "creep_reaches_floor": bool(math.isnan(creep)),
        "motion_depth_d": motion,
        "u_p_3d_m_per_s": float(np.interp(3.0, zb, ub, right=np.nan)),
        "u_p_10d_m_per_s": float(np.interp(10.0, zb, ub, right=np.nan)),
        "floor_ratio": float(ub[-1] / us) if us > 0 else math.nan,
        "collision_peak_d": float(ys - y[kpk]),
        "collision_depth_d": reach if math.isnan(cdepth) else cdepth,
        "f_B_max_d": float(ys - y[int(np.nanargmax(fB))]),
        "profile": {"depth_d": [float(v) for v in zb], "u_p_m_per_s": [float(v) for v in ub],
                    "collision_rate_per_m3_s": [float(v) for v in cb]},
    }


def pore_drag(run: Path) -> list[dict]:
    """The wind's pull on a resting grain in each wind cell below the initial surface:
    the cell's height (y/d), U (m/s), the drag c U (N, eqs 11-14 for a grain of diameter
    d at rest) and its ratio to the friction mu W_b that holds a grain on its neighbours
    (W_b the buoyant weight, mu contact.friction)."""
    run = Path(run)
    sc = _scene(run)
    d, sigma = float(sc["sand"]["diameter"]), float(sc["sand"]["density"])
    rho, nu = float(sc["air"]["density"]), float(sc["air"]["kinematic_viscosity"])
    hold = float(sc["contact"]["friction"]) * buoyant_weight_n(d, sigma, rho)
    w = read_table(run / "wind_profile.csv")
    out = []
    for y, U in zip(w["y_over_d"], w["U"]):
        if y < 0.0:
            f = float(drag_linear_coefficient(abs(U), d, rho, nu) * U)
            out.append({"y_over_d": float(y), "U_m_per_s": float(U), "drag_n": f,
                        "drag_over_friction": f / hold})
    return out
