"""The transport rate of a u* sweep against the classical flux laws (PNG, written atomically)."""
from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from ..physics import flux as pf
from .rundir import atomic_write_bytes


def flux_vs_u_star(path: Path, scene, summaries: list[dict]) -> Path:
    """Counted flux (kg/(m s)) at each point's recovered u* (m/s), with the Kawamura, Lettau,
    Bagnold and Owen laws for the scene's sand and air, and the Bagnold threshold u*t."""
    from .figures import plain, subplots

    d, sigma, rho = scene.sand.diameter, scene.sand.density, scene.air.density
    ut = pf.bagnold_threshold_u_star(d, sigma, rho)
    u = np.array([s["u_star_m_per_s"] for s in summaries], dtype=float)
    q = np.array([s["flux_kg_per_m_s"] for s in summaries], dtype=float)
    hi = 1.1 * max(float(np.nanmax(u)) if u.size else 0.0, 1.5 * ut)
    grid = np.linspace(0.0, hi, 200)
    fig, ax = subplots(figsize=(6.4, 4.8))
    ax.plot(grid, [pf.kawamura_flux(v, ut, rho) for v in grid], "r-", label="Kawamura (1951)")
    ax.plot(grid, [pf.lettau_flux(v, ut, rho, d) for v in grid], "g--",
            label="Lettau & Lettau (1978)")
    ax.plot(grid, [pf.bagnold_flux(v, rho, d) for v in grid], "b:", label="Bagnold (1941)")
    from ..physics.drag import terminal_velocity_m_per_s
    ws = terminal_velocity_m_per_s(d, sigma, rho, scene.air.kinematic_viscosity)
    ax.plot(grid, [pf.owen_flux(v, ut, rho, ws) for v in grid], "m-.",
            label=f"Owen (1964), w_s = {ws:.2f} m/s")
    order = np.argsort(u)
    ax.plot(u[order], q[order], "ko-", ms=6, label="sandflow (counted from the grains)")
    ax.axvline(ut, color="0.5", lw=0.8, ls="-.", label=f"threshold u*t = {ut:.3g} m/s")
    ax.set_xlabel("friction velocity u* (m/s)")
    ax.set_ylabel("transport rate q (kg/(m s))")
    ax.set_title(f"Transport rate against u*: scene '{plain(scene.name)}', d = {d * 1e3:.3g} mm")
    ax.set_xlim(0.0, hi)
    ax.set_ylim(bottom=0.0)
    ax.legend(loc="upper left", fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    atomic_write_bytes(Path(path), buf.getvalue())
    return Path(path)
