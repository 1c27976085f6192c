"""The paper's five figures (plus a convergence figure), PNG with the data as CSV.

Vertical axes are y/d from the initial bed surface, as the paper draws them.
"""
from __future__ import annotations


import numpy as np

from .rundir import RunDir
from ..physics import flux as pf
from ..wind.loglaw import log_law_U


def plain(text: str) -> str:
    """``text`` as matplotlib draws it literally: a user's scene name with a '$' must not
    reach mathtext (a name like '$\\frac{a}$' made every figure of a sweep fail)."""
    return str(text).replace("$", r"\$")


def subplots(nrows: int = 1, ncols: int = 1, *, figsize=None, constrained_layout=False, **kw):
    """``pyplot.subplots`` without pyplot: a bare Figure needs no backend, so sandflow
    never switches the caller's (a notebook's) matplotlib backend and keeps no figure
    alive in pyplot's registry."""
    from matplotlib.figure import Figure
    fig = Figure(figsize=figsize, constrained_layout=constrained_layout)
    return fig, fig.subplots(nrows, ncols, **kw)


def save_png(fig, path, dpi: int = 110) -> None:
    """Write the figure as a PNG at path, atomically (a reader never sees half a file)."""
    import io
    from .rundir import atomic_write_bytes
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    atomic_write_bytes(path, buf.getvalue())


#: the band drawn about each profile: this many standard errors (batch means, bands.py)
BAND_ERRORS = 2.0


def paper_features(figure: str) -> list[dict]:
    """What the paper's text states for ``figure`` (heights y/d and what is there), from
    harness/output/data/paper_features.json (docs/data/paper_features.json)."""
    import json
    from importlib import resources
    text = resources.files(__package__).joinpath("data/paper_features.json").read_text()
    return [f for f in json.loads(text)["features"] if f["figure"] == figure]


def _draw_paper(ax, figure: str, panel: str | None = None) -> None:
    """The paper's stated heights as dotted orange lines, labelled, on ``ax``."""
    for f in paper_features(figure):
        if panel is not None and f["panel"] != panel:
            continue
        lo, hi = ax.get_ylim()
        if not lo <= f["y_over_d"] <= hi:
            continue
        ax.axhline(f["y_over_d"], color="tab:orange", ls=(0, (1, 2)), lw=1.0)
        ax.annotate(f"paper: {f['label']}", (0.99, f["y_over_d"]),
                    xycoords=("axes fraction", "data"), ha="right", va="bottom",
                    fontsize=6, color="tab:orange")


def _band(ax, values, err, yd, color="0.4", label=None) -> None:
    """values +- BAND_ERRORS standard errors, shaded, where the error is known."""
    if err is None:
        return
    err = np.asarray(err, dtype=float)
    ok = np.isfinite(err) & np.isfinite(values)
    if not ok.any():
        return
    lo = np.where(ok, values - BAND_ERRORS * err, np.nan)
    hi = np.where(ok, values + BAND_ERRORS * err, np.nan)
    ax.fill_betweenx(yd, lo, hi, color=color, alpha=0.3, lw=0,
                     label=label or f"+- {BAND_ERRORS:g} standard errors (batch means)")


def _band_label(result) -> str | None:
    """The bands' legend when the run made them another way than batch means (the
    alternating mode's stages), else None (the default label)."""
    method = (getattr(result, "profile_errors", None) or {}).get("method")
    return f"+- {BAND_ERRORS:g} standard errors ({method})" if method else None


def _errors(result, key):
    """The per-bin standard error of profile ``key`` (None if the run has none)."""
    errs = getattr(result, "profile_errors", None) or {}
    return errs.get(key)


def _save(fig, rd: RunDir, name: str) -> None:
    save_png(fig, rd.file(f"figures/{name}.png"))
    fig.clf()


def fig1_wind(rd, scene, result):
    d = scene.sand.diameter
    w, clear = result.wind, result.wind_clear
    y = w.column.centers_m
    yd = y / d
    ulog = log_law_U(y, scene.wind.u_star, scene.wind.von_karman, scene.wind.roughness_length)
    h = scene.domain.height
    lin = w.u_star_recovered_m_per_s ** 2 * (1.0 - y / h)
    nan = np.full_like(y, np.nan)
    eU = _errors(result, "U_m_per_s")
    etau = _errors(result, "reynolds_stress_m2_per_s2")
    rd.write_table("figures/fig1_wind.csv", {
        "y_over_d": yd, "U": w.U_m_per_s, "U_std_error": nan if eU is None else eU,
        "U_clear_air": clear.U_m_per_s, "U_log_law": ulog,
        "reynolds_stress": w.reynolds_stress_m2_per_s2,
        "reynolds_stress_std_error": nan if etau is None else etau,
        "reynolds_stress_clear_air": clear.reynolds_stress_m2_per_s2,
        "linear_fit": lin},
        {"y_over_d": "1", "U": "m/s", "U_std_error": "m/s", "U_clear_air": "m/s",
         "U_log_law": "m/s", "reynolds_stress": "m^2/s^2",
         "reynolds_stress_std_error": "m^2/s^2", "reynolds_stress_clear_air": "m^2/s^2",
         "linear_fit": "m^2/s^2"})
    fig, ax = subplots(1, 3, figsize=(13, 5.2))
    zoom = (y.min() / d, min(400.0, yd.max()))
    for a, lim, title in ((ax[0], (yd.min(), yd.max()), "whole column"),
                          (ax[1], zoom, "near the bed")):
        a.plot(w.U_m_per_s, yd, "k-", lw=1.8, label="coupled (with grains)")
        _band(a, w.U_m_per_s, eU, yd, label=_band_label(result))
        if not np.allclose(clear.U_m_per_s, ulog):
            a.plot(clear.U_m_per_s, yd, "b--", lw=1.2, label="clear air (no grains)")
        a.plot(ulog, yd, "r:", lw=1.2, label="initial log law")
        m = (yd >= lim[0]) & (yd <= lim[1])
        a.set_ylim(*lim)
        a.set_xlim(0, 1.05 * max(np.max(w.U_m_per_s[m]), np.max(ulog[m]), 1e-6))
        a.set_xlabel("mean wind U (m/s)")
        a.set_ylabel("y/d (from the initial bed surface)")
        a.set_title(f"Mean wind, {title}")
        a.axhline(0, color="0.6", lw=0.8)
        _draw_paper(a, "fig1_wind", "mean wind")
        a.legend(loc="upper left", fontsize=8)
    a = ax[2]
    a.plot(w.reynolds_stress_m2_per_s2, yd, "k-", lw=1.8, label="coupled")
    _band(a, w.reynolds_stress_m2_per_s2, etau, yd, label=_band_label(result))
    a.plot(clear.reynolds_stress_m2_per_s2, yd, "b--", lw=1.2,
           label="clear air" if not np.allclose(clear.U_m_per_s, ulog) else "initial log law")
    a.plot(lin, yd, "g:", lw=1.2, label=f"linear fit, u* = {w.u_star_recovered_m_per_s:.3f} m/s")
    a.set_ylim(y.min() / d, min(1000.0, yd.max()))
    a.axhline(0, color="0.6", lw=0.8)
    a.set_xlabel("Reynolds stress nu_t dU/dy (m^2/s^2)")
    a.set_ylabel("y/d")
    a.set_title("Reynolds stress")
    _draw_paper(a, "fig1_wind", "Reynolds stress")
    a.legend(loc="center left", fontsize=8)   # the stress curve runs up the right half
    fig.tight_layout()
    _save(fig, rd, "fig1_wind")


def _zones(scene, y_m):
    """Windows (bottom, top) in m for the zones A-D of the paper's Fig. 2."""
    d, w = scene.sand.diameter, scene.bed.width
    hwin = max(8.0 * d, min(2.0 * w, 0.5 * scene.bed.depth))
    floor = -scene.bed.depth
    above = np.sort(y_m[y_m > 5 * d])
    c_mid = above[len(above) // 2] if len(above) else 20 * d
    d_mid = above[int(0.9 * (len(above) - 1))] if len(above) else 60 * d
    if d_mid - c_mid < hwin:
        d_mid = c_mid + 1.2 * hwin
    return {"A (bed bottom)": (floor, floor + hwin),
            "B (near y/d = 0)": (-0.5 * hwin, 0.5 * hwin),
            "C (saltation)": (c_mid - 0.5 * hwin, c_mid + 0.5 * hwin),
            "D (higher)": (d_mid - 0.5 * hwin, d_mid + 0.5 * hwin)}


SPEED_FLOOR_M_PER_S = 1e-5    # slower grains get the lowest colour of fig. 2


def fig2_snapshot(rd, scene, result):
    import matplotlib
    from matplotlib.collections import PatchCollection
    from matplotlib.colors import LogNorm
    from matplotlib.patches import Circle
    stage = result.stage
    if not stage.snapshots:
        return
    s = stage.snapshots[-1]
    d = scene.sand.diameter
    y = s.y_m - scene.bed.depth
    speed = np.hypot(s.vx_m_per_s, s.vy_m_per_s)
    rd.write_table("figures/fig2_snapshot.csv", {
        "x_m": s.x_m, "y_m": y, "diameter_m": s.diameter_m, "speed": speed},
        {"x_m": "m", "y_m": "m", "diameter_m": "m", "speed": "m/s"})
    zones = _zones(scene, y)
    fig, axes = subplots(1, 5, figsize=(15, 5.5), constrained_layout=True,
                         gridspec_kw=dict(width_ratios=[1.3, 1, 1, 1, 1]))
    # log colours: the packed bed rattles at ~1e-3 m/s, saltating grains fly at ~1 m/s
    vmax = max(float(np.max(speed)), 1e-3)
    vmin = min(max(float(np.percentile(speed, 5)), SPEED_FLOOR_M_PER_S), 0.1 * vmax)
    norm = LogNorm(vmin, vmax, clip=True)
    cmap = matplotlib.colormaps["viridis"]
    a0 = axes[0]
    a0.scatter(s.x_m / d, y / d, s=2, c=speed, cmap=cmap, norm=norm)
    ylim = (-scene.bed.depth / d, max(np.max(y) / d * 1.05, 50))
    gap, last = 0.05 * (ylim[1] - ylim[0]), -np.inf    # letters at least 5 % apart
    for name, (lo, hi) in zones.items():
        a0.axhspan(lo / d, hi / d, color="r", alpha=0.12)
        last = max(0.5 * (lo + hi) / d, last + gap)
        a0.text(scene.bed.width / d * 1.02, last, name[0], color="r", va="center", fontsize=9)
    a0.set_xlim(0, scene.bed.width / d)
    a0.set_ylim(*ylim)
    a0.set_xlabel("x/d")
    a0.set_ylabel("y/d (from the initial bed surface)")
    a0.set_title("whole depth (vertically compressed)", fontsize=10)
    w = scene.bed.width
    for a, (name, (lo, hi)) in zip(axes[1:], zones.items()):
        # undistorted: a slab much wider than the window is shown over 2 window heights,
        # centred on the grain nearest the window's middle (periodic in x)
        half = min(0.5 * w, hi - lo)
        inside = (y > lo) & (y < hi)
        xc = (float(s.x_m[inside][np.argmin(np.abs(y[inside] - 0.5 * (lo + hi)))])
              if half < 0.5 * w and inside.any() else 0.5 * w)
        x = xc + (s.x_m - xc + 0.5 * w) % w - 0.5 * w
        sel = ((y + s.diameter_m / 2 > lo) & (y - s.diameter_m / 2 < hi)
               & (x + s.diameter_m / 2 > xc - half) & (x - s.diameter_m / 2 < xc + half))
        circles = [Circle((xi / d, yi / d), di / d / 2) for xi, yi, di in
                   zip(x[sel], y[sel], s.diameter_m[sel])]
        pc = PatchCollection(circles, cmap=cmap, norm=norm, edgecolor="k", linewidth=0.3)
        pc.set_array(speed[sel])
        a.add_collection(pc)
        a.set_xlim((xc - half) / d, (xc + half) / d)
        a.set_ylim(lo / d, hi / d)
        a.set_aspect("equal", adjustable="box")
        a.set_xlabel("x/d")
        a.set_ylabel("y/d")
        a.set_title(f"zone {name}, undistorted", fontsize=10)
    sm = matplotlib.cm.ScalarMappable(norm=norm, cmap=cmap)
    fig.colorbar(sm, ax=axes, shrink=0.8, label="grain speed (m/s, log scale)")
    fig.suptitle(f"Grains at t = {s.time_s:.3f} s (final DEM stage)")
    _save(fig, rd, "fig2_snapshot")


def _profile_fig(rd, scene, stats, key, values, xlabel, title, name, unit, zoom10=False,
                 log_panel=False, err=None, band_label=None):
    """One of figures 3-5: the profile with its band (err: per-bin standard errors, None
    if the run has none) and the paper's stated features; the data as CSV beside it."""
    d = scene.sand.diameter
    yd = stats.y_m / d
    table = {"y_over_d": yd, key: values,
             f"{key}_std_error": np.full_like(yd, np.nan) if err is None else err,
             "samples": stats.samples}
    rd.write_table(f"figures/{name}.csv", table, {"y_over_d": "1", key: unit,
                                                   f"{key}_std_error": unit, "samples": "1"})
    fig, axes = subplots(1, 2 if log_panel else 1, figsize=(11 if log_panel else 6, 6),
                         squeeze=False)
    occupied = stats.samples > 0
    top = yd[occupied].max() if occupied.any() else yd.max()
    for k, a in enumerate(axes[0]):
        shown = values if k == 0 else np.where(values > 0, values, np.nan)
        a.plot(shown, yd, "k.-", lw=1.2, ms=3, label=key)
        _band(a, shown, err, yd, label=band_label)
        if zoom10 and k == 0:
            near = yd <= 50.0
            a.plot(10.0 * values[near], yd[near], "r--", lw=1.2,
                   label=f"{key} x 10 (y/d <= 50)")
        a.set_ylim(yd.min(), top + 10)
        _draw_paper(a, name)
        a.legend(loc="lower right", fontsize=7)
        a.axhline(0, color="0.6", lw=0.8)
        a.set_xlabel(xlabel + (" (log scale)" if k == 1 else ""))
        a.set_ylabel("y/d (from the initial bed surface)")
        a.set_title(title if k == 0 else "the same, logarithmic")
        if k == 1:
            positive = values[np.isfinite(values) & (values > 0)]
            if positive.size:
                a.set_xscale("log")
                a.set_xlim(positive.min() / 2, positive.max() * 2)
    fig.tight_layout()
    _save(fig, rd, name)


def fig_convergence(rd, scene, result):
    h = result.history
    it = np.array([r["iteration"] for r in h])
    q = np.array([r["flux_kg_per_m_s"] for r in h])
    us = np.array([r["u_star_recovered_m_per_s"] for r in h])
    ut = np.array([r["U_top_m_per_s"] for r in h])
    fig, ax = subplots(1, 3, figsize=(12, 4))
    ax[0].plot(it[1:], q[1:], "ko-", label="counted from the grains")
    u_fin = result.wind.u_star_recovered_m_per_s
    if len(it) > 1 and np.isfinite(u_fin):
        sand, air = scene.sand, scene.air
        ref = pf.classic_fluxes(u_fin, sand.diameter, sand.density, air.density,
                                air.kinematic_viscosity)
        ax[0].axhline(ref["kawamura_1951"], color="r", ls="--", lw=1,
                      label="Kawamura (1951) at the final u*")
        ax[0].axhline(ref["owen_1964"], color="m", ls="-.", lw=1,
                      label="Owen (1964) at the final u*")
        top = max(float(np.nanmax(q[1:])), ref["kawamura_1951"], ref["owen_1964"])
        ax[0].set_ylim(0.0, 1.45 * top)        # headroom: the legend sits above the data
        ax[0].legend(loc="upper left", fontsize=7)
    ax[0].set_xlabel("coupling iteration")
    ax[0].set_ylabel("flux q (kg/(m s))")
    ax[0].set_title("grain flux per DEM stage")
    ax[1].plot(it, us, "bo-")
    ax[1].set_xlabel("coupling iteration")
    ax[1].set_ylabel("recovered u* (m/s)")
    ax[1].set_title("friction velocity")
    ax[2].plot(it, ut, "ro-")
    ax[2].set_xlabel("coupling iteration")
    ax[2].set_ylabel("U at the top (m/s)")
    ax[2].set_title("wind at the domain top")
    for a in ax:
        a.grid(alpha=0.3)
    fig.tight_layout()
    _save(fig, rd, "convergence")


def write_all(rd: RunDir, scene, result) -> None:
    fig1_wind(rd, scene, result)
    fig_convergence(rd, scene, result)
    if result.stage is None:
        return
    st = result.stage.stats
    fig2_snapshot(rd, scene, result)
    _profile_fig(rd, scene, st, "u_p", st.u_p_m_per_s, "mean grain velocity u_p (m/s)",
                 "Fig. 3: mean grain velocity", "fig3_grain_velocity", "m/s", zoom10=True,
                 err=_errors(result, "u_p_m_per_s"), band_label=_band_label(result))
    _profile_fig(rd, scene, st, "f_B", st.f_B_per_m, "grain existence probability "
                 "density f_B (1/m)", "Fig. 4: grain existence probability density",
                 "fig4_existence", "1/m", log_panel=True, err=_errors(result, "f_B_per_m"),
                 band_label=_band_label(result))
    _profile_fig(rd, scene, st, "collision_rate", st.collision_rate_per_m3_s,
                 "collision frequency (1/(m^3 s))", "Fig. 5: grain-grain collision frequency",
                 "fig5_collisions", "1/(m^3 s)", log_panel=True,
                 err=_errors(result, "collision_rate_per_m3_s"), band_label=_band_label(result))
