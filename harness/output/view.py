"""``sandflow view``: a run's grains and wind, drawn off-screen to a PNG.

One figure, two panels on one shared height axis (y/d from the initial bed surface): the
grains of one snapshot as discs of their own diameter, coloured by speed (x/d across the
periodic bed, equal scales), and beside them the mean wind U(y/d) of the run's result over
the same heights. A wind-only run draws the wind alone, over the whole column. Drawn with
matplotlib (a core dependency), so nothing beyond sandflow itself is needed; the VTK files
in DIR/vtk/ are for ParaView and pyvista (docs/view.md).
"""
from __future__ import annotations

import tomllib
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from ..errors import SceneError
from .rundir import read_table

MARGIN_D = 3.0    # heights shown beyond the lowest and highest grain, in diameters
TOP_SHARE = 0.995  # the view's top: the height below which this share of the grains lie


def snapshots(run_dir: Path) -> list[tuple[float, Path]]:
    """(time, file) of every grain snapshot in vtk/grains.pvd; [] for a wind-only run."""
    pvd = run_dir / "vtk" / "grains.pvd"
    if not pvd.exists():
        return []
    root = ET.parse(pvd).getroot()
    return [(float(e.get("timestep")), run_dir / "vtk" / e.get("file"))
            for e in root.iter("DataSet")]


def _grains(path: Path) -> dict:
    import meshio
    m = meshio.read(path)
    return {"x_m": m.points[:, 0], "y_m": m.points[:, 1],
            "radius_m": np.asarray(m.point_data["radius"]),
            "speed_m_per_s": np.asarray(m.point_data["speed"])}


def figure(run_dir, time_s: float | None = None, size: tuple[int, int] = (1000, 1000)):
    """(figure, grain axes or None, wind axes, grains dict or None, snapshot time or None)."""
    from matplotlib.figure import Figure
    run_dir = Path(run_dir)
    if not (run_dir / "summary.json").exists():
        raise SceneError(f"{run_dir}: not a sandflow run directory (no summary.json)",
                         "RUN_DIR", str(run_dir))
    scene = tomllib.loads((run_dir / "scene.toml").read_text())
    d = float(scene["sand"]["diameter"])
    wind = read_table(run_dir / "wind_profile.csv")
    snaps = snapshots(run_dir)
    dpi = 100
    fig = Figure(figsize=(size[0] / dpi, size[1] / dpi), dpi=dpi, layout="constrained")
    if not snaps:
        # the air above the bed on a log height axis: the log law a wind-only run should
        # give is a straight line there (on a linear axis it is a flat curve at the bottom)
        ax_w = fig.add_subplot(1, 1, 1)
        air = wind["y_over_d"] > 0
        ax_w.plot(wind["U"][air], wind["y_over_d"][air], color="black", lw=2, marker=".",
                  label="U(y), the run")
        w = scene.get("wind", {})
        u_star, kappa = float(w.get("u_star", np.nan)), float(w.get("von_karman", 0.41))
        y0 = float(w.get("roughness_length") or d / 30.0)
        y_m = wind["y_over_d"][air] * d
        ax_w.plot(u_star / kappa * np.log((y_m + y0) / y0), wind["y_over_d"][air],
                  color="tab:blue", lw=1, ls="--",
                  label=f"log law, u* = {u_star:g} m/s, y0 = {y0:.2g} m")
        ax_w.set_yscale("log")
        ax_w.set_xlabel("mean wind U (m/s)")
        ax_w.set_ylabel("y/d above the initial bed surface (log)")
        ax_w.set_title("wind (a wind-only run: no grains)")
        ax_w.grid(alpha=0.3, which="both")
        ax_w.legend(loc="upper left")
        return fig, None, ax_w, None, None
    t, path = snaps[-1] if time_s is None else min(snaps, key=lambda e: abs(e[0] - time_s))
    g = _grains(path)
    y_d, x_d, dia_d = g["y_m"] / d, g["x_m"] / d, 2 * g["radius_m"] / d
    lo = float(np.min(y_d - dia_d)) - MARGIN_D
    # the few highest grains would squeeze the bed to a line: show up to the height below
    # which TOP_SHARE of the grains lie (at least the bed and 20 d of air), say how many
    # fly higher
    hi = max(float(np.quantile(y_d + dia_d, TOP_SHARE)), float(np.max(y_d[y_d < 0.0], initial=0.0)) + 20.0) + MARGIN_D
    above = int(np.sum(y_d - 0.5 * dia_d > hi))
    ax_g, ax_w = fig.subplots(1, 2, sharey=True, width_ratios=[3, 1])
    from matplotlib.collections import EllipseCollection
    # diameters in units of the y axis: round discs of their true size in height, whatever
    # the x scale (the panels keep the layout's boxes, so they stay the same height)
    discs = EllipseCollection(dia_d, dia_d, np.zeros_like(dia_d), units="y",
                              offsets=np.column_stack([x_d, y_d]),
                              offset_transform=ax_g.transData, cmap="viridis")
    discs.set_array(g["speed_m_per_s"])
    ax_g.add_collection(discs)
    width_d = float(scene["bed"]["width"]) / d
    ax_g.set_xlim(0.0, width_d)
    ax_g.set_ylim(lo, hi)
    ax_g.set_xlabel("x/d (periodic bed)")
    ax_g.set_ylabel("y/d (from the initial bed surface)")
    ax_g.set_title(f"grains at t = {t:.3f} s" + (
        f" ({above} higher, up to y/d = {float(np.max(y_d)):.0f})" if above else ""))
    fig.colorbar(discs, ax=ax_g, label="grain speed (m/s)")
    sel = (wind["y_over_d"] >= lo) & (wind["y_over_d"] <= hi)
    ax_w.plot(wind["U"][sel], wind["y_over_d"][sel], color="black", lw=2, marker=".")
    ax_w.set_xlabel("mean wind U (m/s)")
    ax_w.set_title("wind, same heights")
    ax_w.grid(alpha=0.3)
    # one row, shared y, no fixed aspect: both panels get the same box height, so each
    # height is one pixel row in both (tests/test_run_quick.py checks it)
    return fig, ax_g, ax_w, g, t


def render(run_dir, png=None, time_s: float | None = None,
           size: tuple[int, int] = (1000, 1000)) -> Path:
    """Write the view of run_dir to png (default DIR/figures/view.png); returns the path."""
    fig, *_ = figure(run_dir, time_s, size)
    out = Path(png) if png else Path(run_dir) / "figures" / "view.png"
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=fig.dpi)
    return out
