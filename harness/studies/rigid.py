"""The rigid bed against the erodible one (Ho et al. 2011, PRL 106, 094501): how the flux,
the grains' speed and their hops grow with u* over each.

Over an erodible bed the grain speed and hop length hardly change with u* and the flux
grows with the excess stress (u*^2 - u*t^2); over a non-erodible bed they grow with u*
and the flux goes as u*^3. The ``rigid`` scene (harness/scene/scenes/rigid.toml) is the
second case on this model: a floor of fixed grains and a fixed number of loose grains,
all in flight once the wind carries them. Its points come from a ``sandflow sweep`` of
wind.u_star; the erodible bed's from the archived walk of ``quick`` (docs/data/walk_quick,
unpacked by scripts/walk_archive.py: each point's profiles and final state).
``scripts/rigid_bed.py`` runs this module on both and writes docs/threshold.md's table
and chart.

Per point (SI): the flux with its standard error, the mass in flight per unit area, the
mass-weighted mean speed and height of the grains in flight (their profiles above the
surface + FLIGHT_OFFSET_D d: harness/analysis/flight.point_quantities), and optionally the
hops through a level one diameter above the surface (harness/analysis/hops, the run's
last state continued under its frozen final wind): their length and horizontal speed at
impact, weighted by the flux each carries; and u_0, the grain speed of the saltation
layer extrapolated to the bed (``slip_speed``: Ho et al.'s measure). Fits: log q and log speed against
log u*, each a straight line with its standard error.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ..analysis import hops
from ..analysis.flight import point_quantities
from ..errors import SceneError
from ..output.rundir import read_table
from ..scene import load


def power_fit(u, y, y_se=None) -> dict:
    """The exponent n of y = a u^n: a (weighted) least-squares line through (log u,
    log y), weights 1 / (y_se / y)^2 where standard errors are given. Returns n, its
    standard error (from the residuals' scatter, scaled by sqrt(chi^2/dof) when it
    exceeds 1, so a poor fit widens it), the prefactor a and the points used."""
    u, y = np.asarray(u, dtype=float), np.asarray(y, dtype=float)
    ok = np.isfinite(u) & np.isfinite(y) & (u > 0) & (y > 0)
    if y_se is not None:
        s = np.asarray(y_se, dtype=float)
        ok &= np.isfinite(s) & (s > 0)
    if ok.sum() < 3:
        return {"exponent": math.nan, "exponent_se": math.nan, "prefactor": math.nan,
                "points": int(ok.sum())}
    x, ly = np.log(u[ok]), np.log(y[ok])
    w = np.ones_like(x) if y_se is None else (y[ok] / s[ok]) ** 2
    W = w.sum()
    xm, ym = np.sum(w * x) / W, np.sum(w * ly) / W
    sxx = np.sum(w * (x - xm) ** 2)
    n = float(np.sum(w * (x - xm) * (ly - ym)) / sxx)
    c = ym - n * xm
    resid = ly - (c + n * x)
    dof = x.size - 2
    chi2 = float(np.sum(w * resid ** 2) / dof)
    if y_se is None:          # unweighted: the scatter itself sets the error
        se = math.sqrt(chi2 / sxx)
    else:
        se = math.sqrt(max(chi2, 1.0) / sxx)
    return {"exponent": n, "exponent_se": float(se), "prefactor": float(math.exp(c)),
            "chi2_per_dof": chi2 if y_se is not None else None, "points": int(x.size)}


SLIP_BAND_D = (4.0, 20.0)   # the band of the grain-speed profile fitted for u_0, d


def slip_speed(run: Path, summary: dict, scene) -> float:
    """u_0 (m/s): the grain speed of the saltation layer extrapolated to the bed surface,
    the intercept of a straight line through the grain-speed profile u_p(y) between
    SLIP_BAND_D diameters above the surface (weighted by the grains' volume fraction
    there), as Creyssels et al. (2009) and Ho et al. (2011) read their profiles: over an
    erodible bed it hardly changes with u*, over a rigid one it grows. NaN with fewer
    than 3 bins holding grains."""
    surface = (summary.get("grains") or {}).get("bed_surface_m")
    path = Path(run) / "grain_profile.csv"
    if surface is None or not path.is_file():
        return math.nan
    g = read_table(path)
    d = scene.sand.diameter
    y, C, u = g["y_m"] - float(surface), np.nan_to_num(g["C"]), g["u_p"]
    band = ((y > SLIP_BAND_D[0] * d) & (y <= SLIP_BAND_D[1] * d) & (C > 0)
            & np.isfinite(u))
    if band.sum() < 3:
        return math.nan
    w = C[band]
    slope, intercept = np.polyfit(y[band], u[band], 1, w=np.sqrt(w))
    return float(intercept)


def hop_length(run: Path, seconds: float) -> dict:
    """The hops through one diameter above the surface in ``seconds`` of the run's last
    state under its frozen final wind: their count, and their length (m) and horizontal
    speed at impact (m/s) averaged with the flux each hop carries (m L) as the weight,
    so the many tiny hops of the bed's surface grains do not stand for the hops that
    carry the flux (hops of L <= 0 carry none and are left out)."""
    r = hops.from_run(run, seconds, 1.0, say=None)
    h = r["hops"]
    L = np.asarray(h["length"], dtype=float)
    keep = L > 0
    mass = r["mass_kg"][np.asarray(h["grain"], dtype=int)[keep]] \
        if keep.any() else np.zeros(0)
    w = mass * L[keep]
    if not keep.any() or w.sum() <= 0:
        return {"hops": int(L.size), "hop_length_m": math.nan,
                "impact_speed_m_per_s": math.nan, "hop_seconds_s": seconds}
    return {"hops": int(L.size), "hop_length_m": float(np.sum(w * L[keep]) / w.sum()),
            "impact_speed_m_per_s": float(np.sum(w * np.asarray(h["u_impact"])[keep])
                                          / w.sum()),
            "hop_seconds_s": seconds}


def point_row(run: Path, hops_s: float = 0.0) -> dict:
    """One finished run's flux and flight quantities and, for hops_s > 0, its hops (SI;
    see the module's docstring)."""
    run = Path(run)
    summary = json.loads((run / "summary.json").read_text())
    scene = load(str(run / "scene.toml"))
    row = {"u_star_m_per_s": float(scene.wind.u_star),
           "converged": bool(summary.get("converged")),
           "reason": summary.get("reason", ""),
           **point_quantities(run, summary, scene),
           "slip_speed_m_per_s": slip_speed(run, summary, scene),
           "cpu_time_s": float(summary.get("cpu_time_s") or math.nan)}
    if hops_s > 0:     # a run that ended unconverged still leaves a valid state
        row.update(hop_length(run, hops_s))
    return row


def sweep_points(sweep_dir: Path, hops_s: float = 0.0, say=print) -> list[dict]:
    """The points of a sweep of wind.u_star (the sweep's sweep.json): point_row of each
    finished one, the status of the others."""
    sweep_dir = Path(sweep_dir)
    path = sweep_dir / "sweep.json"
    if not path.is_file():
        raise SceneError(f"{sweep_dir}: no sweep.json (a `sandflow sweep` directory?)",
                         "SWEEP_DIR", str(sweep_dir))
    rec = json.loads(path.read_text())
    if "wind.u_star" not in rec.get("axes", {}):
        raise SceneError(f"{sweep_dir}: the sweep's axes are {list(rec.get('axes', {}))}, "
                         "not wind.u_star", "SWEEP_DIR", str(sweep_dir))
    rows = []
    for p in rec["points"]:
        run = sweep_dir / "points" / p["point"]
        row = {"u_star_m_per_s": float(p["wind.u_star"]), "status": p["status"],
               "converged": bool(p.get("converged")), "reason": p.get("reason", "")}
        if p["status"] == "ok" and (run / "summary.json").is_file():
            row.update(point_row(run, hops_s))
            if "hops" in row:
                say(f"  u* {row['u_star_m_per_s']:g} m/s: {row['hops']} hops, mean "
                    f"length {row['hop_length_m']:.3g} m")
        rows.append(row)
    return sorted(rows, key=lambda r: r["u_star_m_per_s"])


MEANED = ("flux_kg_per_m_s", "mass_in_flight_kg_per_m2", "saltation_speed_m_per_s",
          "saltation_height_m", "slip_speed_m_per_s", "hop_length_m",
          "impact_speed_m_per_s")


def walk_points(walk_dir: Path, hops_s: float = 0.0, seeds: str = "*",
                say=print) -> list[dict]:
    """The converged points of an unpacked fluxlaw walk (WALK/points/seed_S/ustar_U/,
    scripts/walk_archive.py unpack), one row per u*: each quantity's mean over the seeds
    and, for the flux, the standard error of that mean (seeds' sd / sqrt(n)). ``seeds``:
    a glob of the seeds to read (e.g. "1")."""
    runs = sorted(Path(walk_dir).glob(f"points/seed_{seeds}/ustar_*/summary.json"))
    if not runs:
        raise SceneError(f"{walk_dir}: no points/seed_*/ustar_*/summary.json (an unpacked "
                         "walk: scripts/walk_archive.py unpack)", "WALK_DIR", str(walk_dir))
    by_u: dict[float, list[dict]] = {}
    for s in runs:
        row = point_row(s.parent, hops_s)
        if row["converged"]:
            by_u.setdefault(round(row["u_star_m_per_s"], 4), []).append(row)
            if "hops" in row:
                say(f"  {s.parent.parent.name} u* {row['u_star_m_per_s']:g} m/s: "
                    f"{row['hops']} hops, mean length {row['hop_length_m']:.3g} m")
    out = []
    for u, rows in sorted(by_u.items()):
        r = {"u_star_m_per_s": u, "seeds": len(rows), "converged": True}
        for k in MEANED:
            v = np.array([x.get(k, math.nan) for x in rows], dtype=float)
            r[k] = float(np.nanmean(v)) if np.isfinite(v).any() else math.nan
        if any("hops" in x for x in rows):
            r["hops"] = int(sum(x.get("hops", 0) for x in rows))
        q = np.array([x["flux_kg_per_m_s"] for x in rows])
        r["flux_std_error_kg_per_m_s"] = (float(np.std(q, ddof=1) / math.sqrt(q.size))
                                          if q.size > 1 else
                                          float(rows[0]["flux_std_error_kg_per_m_s"]))
        out.append(r)
    return out


def fits(rows: list[dict], u_min: float = 0.0) -> dict:
    """Power-law exponents against u* (points with u* >= u_min): flux (weighted by its
    errors), speed, height and, where measured, hop length (unweighted)."""
    sel = [r for r in rows if r["u_star_m_per_s"] >= u_min
           and math.isfinite(r.get("flux_kg_per_m_s", math.nan))]
    u = [r["u_star_m_per_s"] for r in sel]

    def col(k):
        return [r.get(k, math.nan) for r in sel]

    out = {"u_star_range_m_per_s": [min(u), max(u)] if u else None,
           "flux": power_fit(u, col("flux_kg_per_m_s"), col("flux_std_error_kg_per_m_s")),
           "speed": power_fit(u, col("saltation_speed_m_per_s")),
           "slip_speed": power_fit(u, col("slip_speed_m_per_s")),
           "impact_speed": power_fit(u, col("impact_speed_m_per_s")),
           "height": power_fit(u, col("saltation_height_m")),
           "mass_in_flight": power_fit(u, col("mass_in_flight_kg_per_m2"))}
    if any(math.isfinite(v) for v in col("hop_length_m")):
        out["hop_length"] = power_fit(u, col("hop_length_m"))
    return out


def figure(rigid: list[dict], erodible: list[dict], path: Path) -> Path:
    """Flux, grain speed (mean in flight, filled; u_0 at the bed, open), height of the grains
    in flight and hop length against u*, both beds."""
    from ..output.figures import save_png, subplots
    fig, ax = subplots(1, 4, figsize=(15, 3.8))
    for rows, label, mk, c in ((rigid, "rigid bed (rigid)", "s", "C3"),
                               (erodible, "erodible bed (quick, walk)", "o", "C0")):
        ok = [r for r in rows if math.isfinite(r.get("flux_kg_per_m_s", math.nan))]
        u = np.array([r["u_star_m_per_s"] for r in ok])

        def col(k):
            return np.array([r.get(k, math.nan) for r in ok], dtype=float)
        ax[0].errorbar(u, col("flux_kg_per_m_s"), yerr=np.nan_to_num(
            col("flux_std_error_kg_per_m_s")), fmt=mk, color=c, label=label, capsize=2)
        ax[1].plot(u, col("saltation_speed_m_per_s"), mk, color=c, label=f"{label}, in flight")
        ax[1].plot(u, col("slip_speed_m_per_s"), mk, color=c, mfc="none",
                   label=f"{label}, u_0 at the bed")
        ax[2].plot(u, 1e3 * col("saltation_height_m"), mk, color=c, label=label)
        ax[3].plot(u, 1e3 * col("hop_length_m"), mk, color=c, label=label)
    ax[0].set(xscale="log", yscale="log", xlabel="u* (m/s)", ylabel="flux q (kg/(m s))")
    ax[1].set(yscale="log", xlabel="u* (m/s)", ylabel="grain speed (m/s)")
    ax[2].set(yscale="log", xlabel="u* (m/s)", ylabel="mean height in flight (mm)")
    ax[3].set(yscale="log", xlabel="u* (m/s)", ylabel="mean hop length (mm)")
    for a in ax:
        a.grid(alpha=0.3)
    ax[0].legend(fontsize=7)
    ax[1].legend(fontsize=6)
    fig.tight_layout()
    save_png(fig, path)
    return path
