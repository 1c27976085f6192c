"""``sandflow view``: render a run's grains and wind off-screen to a PNG (pyvista).

The grains of one snapshot are drawn as spheres of their own radius, coloured by speed,
over the whole depth; the wind profile U(y/d) is drawn beside them on the same heights.
"""
from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from ..errors import SandflowError, SceneError
from .rundir import read_table

INSTALL_HINT = 'sandflow view needs pyvista: pip install "sandflow[view]" (or pip install pyvista)'


class MissingExtra(SandflowError):
    exit_code = 1


def _pyvista():
    try:
        import pyvista
    except ImportError:
        raise MissingExtra(INSTALL_HINT) from None
    pyvista.OFF_SCREEN = True
    return pyvista


def snapshots(run_dir: Path) -> list[tuple[float, Path]]:
    pvd = run_dir / "vtk" / "grains.pvd"
    if not pvd.exists():
        raise SceneError(f"{run_dir}: no vtk/grains.pvd (a wind-only run, or not a sandflow "
                         "run directory)", "RUN_DIR", str(run_dir))
    root = ET.parse(pvd).getroot()
    out = [(float(e.get("timestep")), run_dir / "vtk" / e.get("file"))
           for e in root.iter("DataSet")]
    if not out:
        raise SceneError(f"{pvd}: lists no snapshot", "RUN_DIR", str(run_dir))
    return out


def render(run_dir, png=None, time_s: float | None = None,
           size: tuple[int, int] = (1000, 1000)) -> Path:
    run_dir = Path(run_dir)
    if not (run_dir / "summary.json").exists():
        raise SceneError(f"{run_dir}: not a sandflow run directory (no summary.json)",
                         "RUN_DIR", str(run_dir))
    pv = _pyvista()
    snaps = snapshots(run_dir)
    if time_s is None:
        t, path = snaps[-1]
    else:
        t, path = min(snaps, key=lambda e: abs(e[0] - time_s))
    grains = pv.read(str(path))
    import tomllib
    scene = tomllib.loads((run_dir / "scene.toml").read_text())
    d = scene["sand"]["diameter"]
    sphere = pv.Sphere(radius=1.0, theta_resolution=12, phi_resolution=12)
    glyphs = grains.glyph(geom=sphere, scale="radius", orient=False)
    plotter = pv.Plotter(off_screen=True, shape=(1, 2), window_size=list(size),
                         border=False)
    plotter.set_background("white")
    plotter.subplot(0, 0)
    plotter.add_mesh(glyphs, scalars="speed", cmap="viridis", show_scalar_bar=True,
                     scalar_bar_args={"title": "grain speed (m/s)", "color": "black",
                                      "vertical": True, "fmt": "%.2f"})
    plotter.add_text(f"grains at t = {t:.3f} s", font_size=10, color="black")
    plotter.view_xy()
    plotter.enable_parallel_projection()
    plotter.reset_camera(bounds=grains.bounds)
    plotter.subplot(0, 1)
    wind = read_table(run_dir / "wind_profile.csv")
    chart = pv.Chart2D()
    ymin = float(np.min(grains.points[:, 1])) / d
    ymax = float(np.max(grains.points[:, 1])) / d
    sel = (wind["y_over_d"] >= ymin - 5) & (wind["y_over_d"] <= ymax + 5)
    if sel.sum() < 2:
        sel = np.ones_like(wind["y_over_d"], dtype=bool)
    chart.line(wind["U"][sel], wind["y_over_d"][sel], color="black", width=2.0, label="U")
    chart.x_label = "mean wind U (m/s)"
    chart.y_label = "y/d (from the initial bed surface)"
    chart.title = "wind beside the grains (same heights)"
    plotter.add_chart(chart)
    out = Path(png) if png else run_dir / "figures" / "view.png"
    out.parent.mkdir(parents=True, exist_ok=True)
    plotter.screenshot(str(out))
    plotter.close()
    return out
