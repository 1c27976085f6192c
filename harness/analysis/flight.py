"""Grains in flight: what a finished run's grain profile says of the sand above the bed
(fluxlaw's "sustained", threshold's "survived"), and whether its transport died out.

A grain is *in flight* when its centre is more than FLIGHT_OFFSET_D diameters above the
bed surface: the grain mass there is the integral of C sigma dy of the run's
grain_profile.csv (averaged over the run's window) above bed_surface + d; times the slab's
footprint (bed.width x d) over one grain's mass sigma pi d^3 / 6 it is the number of
grains in flight. Fewer than FLIGHT_FLOOR_GRAINS on average is no saltation, whatever
the creep of the bed counts as flux.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..output.rundir import read_table
from ..scene.derived import SALTATION_SPEED_M_PER_S

FLIGHT_FLOOR_GRAINS = 1.0   # grains in flight on average for "sustained" transport
FLIGHT_OFFSET_D = 1.0       # "in flight": the grain's centre above bed surface + this many d


def died(summary: dict) -> bool:
    """The run's transport died out (both couplers' reason starts so)."""
    return str(summary.get("reason", "")).startswith("transport died out")


def _num(v) -> float:
    """A summary value as a float (JSON null, i.e. undefined, and non-numbers -> NaN)."""
    try:
        return float(v) if v is not None else math.nan
    except (TypeError, ValueError):
        return math.nan


def point_quantities(run_dir: Path, summary: dict, scene, width_multiple: int = 1) -> dict:
    """What explains a point's flux, from its grain profile and summary (SI): mass in
    flight per unit bed area (kg/m^2) and grains in flight, the mass-weighted mean grain
    speed (m/s) and height above the surface (m) of the grains in flight, the surface
    fluid u* (m/s) and the recovered u*. ``width_multiple``: the point's slab is that many
    times the scene's (--flight)."""
    d, sigma = scene.sand.diameter, scene.sand.density
    out = {"mass_in_flight_kg_per_m2": math.nan, "grains_in_flight": math.nan,
           "saltation_speed_m_per_s": math.nan, "saltation_height_m": math.nan,
           "surface_fluid_u_star_m_per_s": _num((summary.get("kawamura_budget") or {}).get(
               "surface_fluid_u_star_m_per_s")),
           "u_star_recovered_m_per_s": _num(summary.get("u_star_m_per_s")),
           "flux_kg_per_m_s": _num(summary.get("flux_kg_per_m_s")),
           "flux_std_error_kg_per_m_s": _num(summary.get("flux_std_error_kg_per_m_s"))}
    surface = (summary.get("grains") or {}).get("bed_surface_m")
    path = Path(run_dir) / "grain_profile.csv"
    if surface is None or not path.is_file():
        return out
    g = read_table(path)
    y, C = g["y_m"], np.nan_to_num(g["C"])
    u_p = np.nan_to_num(g["u_p"])
    dy = float(np.median(np.diff(y))) if len(y) > 1 else scene.dem.bin_height * d
    above = y > float(surface) + FLIGHT_OFFSET_D * d
    mass = float(np.sum(C[above]) * sigma * dy)
    out["mass_in_flight_kg_per_m2"] = mass
    grain_kg = sigma * math.pi * d ** 3 / 6.0
    out["grains_in_flight"] = mass * width_multiple * float(scene.bed.width) * d / grain_kg
    w = C[above]
    if w.sum() > 0:
        out["saltation_speed_m_per_s"] = float(np.sum(w * u_p[above]) / w.sum())
        out["saltation_height_m"] = float(np.sum(w * (y[above] - float(surface))) / w.sum())
    return out


def tail_flux(run_dir: Path, seconds: float) -> float:
    """The mean block flux (kg/(m s)) of a concurrent run's last ``seconds`` of simulated
    time, from its history.csv (one row per block; NaN if it has none)."""
    path = Path(run_dir) / "history.csv"
    if not path.is_file():
        return math.nan
    h = read_table(path)
    t, q = np.asarray(h["time_s"], dtype=float), np.asarray(h["flux_kg_per_m_s"], dtype=float)
    ok = np.isfinite(q) & (t > 0)
    if not ok.any():
        return math.nan
    t, q = t[ok], q[ok]
    return float(np.mean(q[t > t[-1] - seconds * (1 + 1e-9)]))


def flux_grains(flux_kg_per_m_s: float, scene) -> float:
    """A flux as grains in flight on the scene's slab at SALTATION_SPEED_M_PER_S (the
    convention of ``sandflow check``'s expectation): q d W / (m v), W the slab's width,
    d its thickness (one grain diameter), m a grain's mass."""
    d, sigma = scene.sand.diameter, scene.sand.density
    m = sigma * math.pi * d ** 3 / 6.0
    return float(flux_kg_per_m_s) * d * float(scene.bed.width) / (m * SALTATION_SPEED_M_PER_S)
