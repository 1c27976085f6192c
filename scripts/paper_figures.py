"""The paper's five figures in numbers, over the seeds of scripts/paper_seeds.py.

    .venv/bin/python scripts/paper_figures.py [--seeds-dir docs/data/paper_seeds]
                                              [--copy-figures runs/paper_seeds/seed_K]

For each seed (its figures/*.csv, archived by ``paper_seeds.py report --archive``) the
features the paper's text names (harness/output/data/paper_features.json) are measured
on sandflow's profiles; the script prints one markdown table, each feature's mean over
the seeds with the standard error of that mean and the paper's value. ``--copy-figures
RUN`` copies that run's PNGs to docs/img/paper_*.png (docs/figures.md shows them).

The measures (y/d from the initial bed surface, d = 0.3 mm):
- fig 1: the lowest height above which the Reynolds stress stays within 5 % of the
  linear fit u*^2 (1 - y/h) (the paper: linear above ~300); the height of its maximum
  (the paper: a peak just above 0); the inflection of U, the height above y/d = 1 where
  d2U/dy2 changes sign from positive to negative (the paper: near 50);
- fig 3: u_p at y/d = 50, 200 and 300 (m/s), and the ratio of the mean slopes du_p/dy
  above and below y/d = 200 (the paper: a marked change of slope there);
- fig 4: the height of the maximum of f_B (the paper: near -100) and f_B's relative
  spread over -50 < y/d < -5 (the bed: flat);
- fig 5: the height of the collision peak (the paper: slightly below 0), the height
  below which collisions are under 1 % of the peak (the paper: they rise from ~-50),
  the height up to which they are over 1 % of it, and the highest collision counted
  (the paper: they persist to ~150);
- fig 1's inflection: the first height above the surface where d2U/dy2 changes sign.
"""
from __future__ import annotations

import argparse
import json
import math
import shutil
import statistics
import sys
import tomllib
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from harness.output.rundir import read_table  # noqa: E402

NAMES = ("fig1_wind", "fig2_snapshot", "fig3_grain_velocity", "fig4_existence",
         "fig5_collisions", "convergence")


def _interp(y, v, at):
    ok = np.isfinite(v)
    return float(np.interp(at, y[ok], v[ok]))


def _u_star(run: Path) -> float:
    """The run's u* (m/s): its summary's, or the window's mean where a run made before
    the summary's fallback left the final fit's NaN."""
    s = json.loads((run / "summary.json").read_text())
    u = s.get("u_star_m_per_s")
    if u is None or not math.isfinite(u):
        u = (s.get("uncertainty") or {}).get("u_star_mean_m_per_s", math.nan)
    return float(u)


def features(run: Path) -> dict:
    """The measures of the module docstring on the run directory (or its archive) ``run``."""
    figs, out = run / "figures", {}
    scene = tomllib.loads((run / "scene.toml").read_text())
    h, d = scene["domain"]["height"], scene["sand"]["diameter"]
    w = read_table(figs / "fig1_wind.csv")
    y, tau, U = w["y_over_d"], w["reynolds_stress"], w["U"]
    lin = _u_star(run) ** 2 * (1.0 - y * d / h)
    off = np.abs(tau - lin) > 0.05 * np.abs(lin)
    bad = np.nonzero(off & (y > 0))[0]
    out["fig1: stress linear (5 %) above y/d"] = float(y[bad[-1] + 1]) if bad.size else 0.0
    out["fig1: stress maximum at y/d"] = float(y[np.argmax(tau)])
    d2 = np.gradient(np.gradient(U, y), y)
    change = np.nonzero((np.sign(d2[:-1]) * np.sign(d2[1:]) < 0) & (y[1:] > 0))[0]
    out["fig1: inflection of U at y/d"] = (float(0.5 * (y[change[0]] + y[change[0] + 1]))
                                          if change.size else math.nan)
    g = read_table(figs / "fig3_grain_velocity.csv")
    y, u = g["y_over_d"], g["u_p"]
    for at in (50, 200, 300):
        out[f"fig3: u_p at y/d = {at} (m/s)"] = _interp(y, u, at)
    lo = (_interp(y, u, 200) - _interp(y, u, 100)) / 100
    hi = (_interp(y, u, 300) - _interp(y, u, 200)) / 100
    out["fig3: slope above / below y/d = 200"] = hi / lo if lo else math.nan
    f = read_table(figs / "fig4_existence.csv")
    y, fb = f["y_over_d"], f["f_B"]
    inner = y > y.min() + 3          # the floor's own layer of grains aside
    out["fig4: f_B maximum at y/d"] = float(y[inner][np.argmax(fb[inner])])
    bed = (y > -50) & (y < -5)
    out["fig4: f_B spread in -50 < y/d < -5"] = float(np.std(fb[bed]) / np.mean(fb[bed]))
    c = read_table(figs / "fig5_collisions.csv")
    y, r = c["y_over_d"], c["collision_rate"]
    k = int(np.argmax(r))
    out["fig5: collision peak at y/d"] = float(y[k])
    above = np.nonzero(r[:k] < 0.01 * r[k])[0]
    out["fig5: under 1 % of the peak below y/d"] = float(y[above[-1]]) if above.size else math.nan
    high = np.nonzero(r[k:] >= 0.01 * r[k])[0]
    out["fig5: over 1 % of the peak up to y/d"] = float(y[k + high[-1]])
    out["fig5: highest collision counted at y/d"] = float(y[np.nonzero(r > 0)[0][-1]])
    return out


PAPER = {"fig1: stress linear (5 %) above y/d": "~300",
         "fig1: stress maximum at y/d": "just above 0",
         "fig1: inflection of U at y/d": "~50",
         "fig3: slope above / below y/d = 200": "marked change",
         "fig4: f_B maximum at y/d": "~-100",
         "fig4: f_B spread in -50 < y/d < -5": "-",
         "fig5: collision peak at y/d": "slightly below 0",
         "fig5: under 1 % of the peak below y/d": "rise from ~-50",
         "fig5: over 1 % of the peak up to y/d": "-",
         "fig5: highest collision counted at y/d": "persist to ~150"}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds-dir", default=str(ROOT / "docs" / "data" / "paper_seeds"))
    ap.add_argument("--copy-figures", default=None, metavar="RUN")
    args = ap.parse_args(argv)
    seeds = sorted(p for p in Path(args.seeds_dir).glob("seed_*")
                   if (p / "figures" / "fig1_wind.csv").is_file())
    rows = [features(p) for p in seeds]
    print(f"| feature | sandflow, mean +- s.e. over {len(rows)} seeds | each seed | paper |")
    print("| --- | --- | --- | --- |")
    for key in rows[0] if rows else []:
        v = [r[key] for r in rows if math.isfinite(r[key])]
        mean = statistics.fmean(v) if v else math.nan
        se = statistics.stdev(v) / math.sqrt(len(v)) if len(v) > 1 else math.nan
        each = ", ".join(f"{r[key]:.3g}" for r in rows)
        print(f"| {key} | {mean:.3g} +- {se:.2g} | {each} | {PAPER.get(key, '')} |")
    if args.copy_figures:
        run = Path(args.copy_figures)
        for name in NAMES:
            src = run / "figures" / f"{name}.png"
            if src.is_file():
                short = name if name != "convergence" else "convergence"
                shutil.copy2(src, ROOT / "docs" / "img" / f"paper_{short}.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
