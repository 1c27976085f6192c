"""The Python interface, for notebooks and scripts: run a scene, open what a run, a sweep
or a flux-law walk wrote. The command line is a thin layer over the same functions, so a
run made here is the run `sandflow run` makes (same directory, same files).

    import harness
    r = harness.run("quick", out="runs/q", **{"wind.u_star": 0.5})
    r.summary["flux_kg_per_m_s"], r.wind["U"], r.grains["u_p"], r.figures["fig1"]
    harness.open_run("runs/q")           # the same, for a run made earlier

Profiles and histories are dicts of NumPy arrays, one per CSV column (SI units; the unit
of every column is in ``r.units``). docs/api.md shows a session.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import SceneError


def _literal(key: str, value) -> str:
    """A Python value as the TOML literal `--set key=value` takes."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        if not math.isfinite(value):
            raise SceneError(f"{key} = {value!r}: must be finite", key, value)
        return repr(float(value))
    if isinstance(value, str):
        return json.dumps(value)   # a TOML basic string
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_literal(key, v) for v in value) + "]"
    raise SceneError(f"{key} = {value!r}: give a number, a string, a boolean or a list",
                     key, value)


def overrides_of(sets: dict) -> list[str]:
    """``{"wind.u_star": 0.5}`` -> ``["wind.u_star=0.5"]`` (the command line's --set)."""
    return [f"{k}={_literal(k, v)}" for k, v in sets.items()]


def _table(path: Path) -> dict[str, np.ndarray] | None:
    from .output.rundir import read_table
    return read_table(path) if path.is_file() else None


@dataclass
class Run:
    """What a run directory holds, read back. ``wind``, ``grains`` and ``history`` are the
    CSVs as dicts of arrays (None when the run has none: a wind-only run has no grain
    profile, a failed one may have neither)."""
    path: Path
    summary: dict
    scene_toml: str
    wind: dict[str, np.ndarray] | None
    grains: dict[str, np.ndarray] | None
    history: dict[str, np.ndarray] | None
    units: dict
    figures: dict[str, Path] = field(default_factory=dict)

    @property
    def converged(self) -> bool:
        return bool(self.summary.get("converged"))

    @property
    def flux_kg_per_m_s(self) -> float:
        return float(self.summary.get("flux_kg_per_m_s", math.nan))

    @property
    def flux_std_error_kg_per_m_s(self) -> float:
        v = self.summary.get("flux_std_error_kg_per_m_s")
        return math.nan if v is None else float(v)

    def figure(self, name: str):
        """The figure ``name`` (a key of ``figures``, e.g. "fig1_wind") as a matplotlib
        Figure, to show in a notebook or save again (the PNG the run drew, on axes
        without ticks; the data of each figure is the CSV beside it in figures/)."""
        if name not in self.figures:
            raise SceneError(f"{self.path}: no figure {name!r}; the run drew "
                             f"{', '.join(sorted(self.figures)) or 'none'}", "name", name)
        from matplotlib.figure import Figure
        from matplotlib.image import imread
        img = imread(self.figures[name])
        dpi = 100
        fig = Figure(figsize=(img.shape[1] / dpi, img.shape[0] / dpi), dpi=dpi)
        ax = fig.add_axes((0, 0, 1, 1))
        ax.imshow(img)
        ax.set_axis_off()
        return fig

    def __repr__(self) -> str:
        s = self.summary
        return (f"Run({str(self.path)!r}: {s.get('scene')}, "
                f"{'converged' if self.converged else 'not converged'}, "
                f"flux {self.flux_kg_per_m_s:.4g} +- {self.flux_std_error_kg_per_m_s:.2g} "
                "kg/(m s))")


def open_run(path) -> Run:
    """Read the run directory `path` (a finished or failed run; SceneError if it holds no
    summary.json)."""
    p = Path(path)
    summary_file = p / "summary.json"
    if not summary_file.is_file():
        raise SceneError(f"{p}: not a finished run directory (no summary.json)", "path", str(p))
    units_file = p / "columns.json"
    figures = {f.stem: f for f in sorted((p / "figures").glob("*.png"))}
    return Run(path=p, summary=json.loads(summary_file.read_text()),
               scene_toml=(p / "scene.toml").read_text() if (p / "scene.toml").is_file() else "",
               wind=_table(p / "wind_profile.csv"), grains=_table(p / "grain_profile.csv"),
               history=_table(p / "history.csv"),
               units=json.loads(units_file.read_text()) if units_file.is_file() else {},
               figures=figures)


def in_notebook() -> bool:
    """Whether this Python runs under IPython (a Jupyter kernel or the IPython shell)."""
    import sys
    ip = sys.modules.get("IPython")
    try:
        return ip is not None and ip.get_ipython() is not None
    except Exception:     # an IPython too old or half imported: not a notebook we know
        return False


def run(scene, out, *, fluid: str = "native", dem: str = "native", force: bool = False,
        resume: bool = False, from_run=None, quiet: bool | None = None,
        threads: int | None = None, np: int | None = None, machine=None, **sets) -> Run:
    """Run `scene` (a built-in name or a TOML path) into `out`, as `sandflow run` does, and
    open it. Scene keys go as keyword arguments with their dotted names:
    ``run("quick", "runs/q", **{"wind.u_star": 0.5, "bed.seed": 2})``. Bad input raises
    SceneError (the command line's exit 2), a failed solver SolverError (exit 3); a run
    that ends unconverged returns normally (``r.converged`` is False). ``quiet``: None (the
    default) shows the progress lines in a notebook (under IPython) and nothing in a plain
    script; True or False says so for both. The lines are in ``out/logs/run.log`` either way."""
    from .runner import run_scene
    if quiet is None:
        quiet = not in_notebook()
    run_scene(scene, out, overrides=overrides_of(sets), force=force, fluid=fluid, dem=dem,
              quiet=quiet, resume=resume, ranks=np, machine=machine, from_run=from_run,
              threads=threads)
    return open_run(out)


@dataclass
class Batch:
    """A sweep or flux-law directory: its table (sweep.csv or fluxlaw.csv) as arrays, its
    JSON record and every point that finished, opened (name -> Run)."""
    path: Path
    kind: str                       # "sweep" | "fluxlaw"
    table: dict[str, np.ndarray] | None
    record: dict
    points: dict[str, Run]


def open_batch(path) -> Batch:
    """Read a `sandflow sweep` or `sandflow fluxlaw` directory."""
    p = Path(path)
    for kind in ("fluxlaw", "sweep"):
        if (p / f"{kind}.json").is_file():
            break
    else:
        raise SceneError(f"{p}: neither a sweep nor a fluxlaw directory (no sweep.json or "
                         "fluxlaw.json)", "path", str(p))
    points = {}
    for summary in sorted((p / "points").rglob("summary.json")):
        points[str(summary.parent.relative_to(p / "points"))] = open_run(summary.parent)
    return Batch(path=p, kind=kind, table=_table(p / f"{kind}.csv"),
                 record=json.loads((p / f"{kind}.json").read_text()), points=points)
