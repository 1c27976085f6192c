"""The figure of ``sandflow fluxlaw``: the flux law by continuation against the classic and
(when harness.physics.flux provides them) modern formulas, with the cessation threshold,
and the quantities that explain it (PNG, written atomically; no global matplotlib backend)."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..physics import flux as pf
from .figures import plain, save_png

CLASSIC = {"kawamura_1951": ("Kawamura (1951)", "r-"), "owen_1964": ("Owen (1964)", "m-."),
           "bagnold_1941": ("Bagnold (1941)", "b:"), "lettau_1978": ("Lettau (1978)", "g--")}
MODERN_STYLES = ("c-", "y--", "k:", "C5-.")   # the modern laws (harness.physics.flux.modern_fluxes)
BRANCH_STYLE = {"down": ("o-", "descending u*"), "up": ("s--", "ascending u*")}
PANELS = (("mass_in_flight_kg_per_m2", "mass in flight (kg/m$^2$)", 1.0),
          ("saltation_speed_m_per_s", "mean grain speed in flight (m/s)", 1.0),
          ("saltation_height_m", "mean height in flight (mm)", 1e3),
          ("surface_fluid_u_star_m_per_s", "fluid u* at the bed surface (m/s)", 1.0))


def _formula_curves(grid, scene) -> dict:
    """name -> (label, style, q(u*) on grid) for the classic and the modern formulas."""
    d, sigma, rho = scene.sand.diameter, scene.sand.density, scene.air.density
    nu = scene.air.kinematic_viscosity
    ut = pf.bagnold_threshold_u_star(d, sigma, rho)
    out = {}
    classic = [pf.classic_fluxes(u, d, sigma, rho, nu) for u in grid]
    for key, (label, style) in CLASSIC.items():
        out[key] = (label, style, np.array([c[key] for c in classic], dtype=float))
    modern = getattr(pf, "modern_fluxes", None)
    if modern is not None:
        try:
            rows = [modern(u, ut, d, sigma, rho) for u in grid]
            for i, key in enumerate(rows[0]):
                vals = np.array([float(r.get(key, math.nan)) for r in rows], dtype=float)
                if np.any(np.isfinite(vals)):
                    label = key.replace("_", " ").title()
                    out[f"modern:{key}"] = (label, MODERN_STYLES[i % len(MODERN_STYLES)], vals)
        except Exception:  # noqa: BLE001 - an optional comparison never breaks the figure
            pass
    return out


def fluxlaw_figure(path: Path, scene, record: dict, dpi: int = 110) -> Path:
    """Left: mean flux +- std over seeds against u* per branch, the formulas, the
    cessation threshold (band: its uncertainty) and Bagnold's fluid threshold. Right,
    2 x 2: mass in flight, mean grain speed and height in flight, surface fluid u*."""
    from matplotlib.figure import Figure
    rows = record.get("table", [])
    thr = record.get("cessation_threshold", {}) or {}
    ut = record.get("fluid_threshold_bagnold_m_per_s")
    fig = Figure(figsize=(13.0, 5.6))
    gs = fig.add_gridspec(2, 4, width_ratios=[1.6, 0.05, 1, 1])
    ax = fig.add_subplot(gs[:, 0])
    u_all = np.array([r["u_star_m_per_s"] for r in rows], dtype=float)
    hi = 1.08 * float(np.nanmax(u_all)) if u_all.size else 1.0
    lo = 0.0
    grid = np.linspace(max(lo, 1e-3), hi, 160)
    for key, (label, style, q) in _formula_curves(grid, scene).items():
        ax.plot(grid, q, style, lw=1.0, alpha=0.8, label=label)
    for branch, (style, label) in BRANCH_STYLE.items():
        sel = [r for r in rows if r["branch"] == branch]
        if not sel:
            continue
        u = np.array([r["u_star_m_per_s"] for r in sel], dtype=float)
        q = np.array([r["flux_mean_kg_per_m_s"] for r in sel], dtype=float)
        e = np.array([r["flux_std_kg_per_m_s"] for r in sel], dtype=float)
        ax.errorbar(u, q, yerr=np.nan_to_num(e), fmt=style, ms=5, capsize=3,
                    color="k" if branch == "down" else "tab:orange",
                    label=f"sandflow, {label} (mean +- std over seeds)")
    t, dt = thr.get("u_star_m_per_s"), thr.get("uncertainty_m_per_s")
    if t is not None:
        ax.axvspan(t - (dt or 0.0), t + (dt or 0.0), color="tab:blue", alpha=0.15)
        ax.axvline(t, color="tab:blue", lw=1.2,
                   label=f"cessation threshold {t:.3g} +- {dt or 0.0:.2g} m/s"
                   + (" (upper bound: points not run)" if thr.get("upper_bound") else ""))
    if ut is not None:
        ax.axvline(ut, color="0.4", lw=0.8, ls="-.", label=f"Bagnold fluid threshold {ut:.3g} m/s")
    ax.set_xlim(lo, hi)
    ax.set_ylim(bottom=0.0)
    ax.set_xlabel("friction velocity u* (m/s)")
    ax.set_ylabel("transport rate q (kg/(m s))")
    ax.set_title(f"Flux law by continuation: scene '{plain(scene.name)}', d = "
                 f"{scene.sand.diameter * 1e3:.3g} mm, {len(record.get('seeds', []))} seeds",
                 fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", fontsize=7)
    for i, (key, label, scale) in enumerate(PANELS):
        a = fig.add_subplot(gs[i // 2, 2 + i % 2])
        for branch, (style, _) in BRANCH_STYLE.items():
            sel = [r for r in rows if r["branch"] == branch]
            if sel:
                a.plot([r["u_star_m_per_s"] for r in sel],
                       [scale * r[key] if r.get(key) is not None else math.nan for r in sel],
                       style, ms=4, color="k" if branch == "down" else "tab:orange")
        if t is not None:
            a.axvline(t, color="tab:blue", lw=0.8)
        a.set_xlim(lo, hi)
        a.set_ylim(bottom=0.0)
        a.set_xlabel("u* (m/s)", fontsize=8)
        a.set_ylabel(label, fontsize=8)
        a.tick_params(labelsize=7)
        a.grid(alpha=0.3)
    fig.tight_layout()
    save_png(fig, Path(path), dpi=dpi)
    return Path(path)
