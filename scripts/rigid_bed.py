"""The rigid bed against the erodible one: flux, grain speed, height and hop length
against u* (harness/studies/rigid.py; docs/threshold.md, "The rigid bed").

    sandflow sweep rigid --out RUNS/rigid --set wind.u_star=0.8,0.7,0.6,0.5,0.4,0.3
    .venv/bin/python scripts/walk_archive.py unpack docs/data/walk_quick RUNS/walk_quick
    .venv/bin/python scripts/rigid_bed.py RUNS/rigid [--walk RUNS/walk_quick] [--seeds 1]
                                          [--hops 1.0] [--walk-hops S] [--out DIR]
                                          [--u-min 0.35]

Prints one Markdown table per bed and the power-law exponents (flux weighted by its
errors; speed, height and hop length unweighted) over u* >= --u-min, and writes
DIR/rigid_bed.json and DIR/rigid_bed.png (default: the sweep directory).
"""
from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from harness.errors import SceneError
from harness.studies.rigid import figure, fits, sweep_points, walk_points


def fmt(x, spec=".3g") -> str:
    return "-" if x is None or not math.isfinite(x) else format(x, spec)


def table(rows: list[dict], hop: bool) -> str:
    head = ["u* (m/s)", "flux (kg/(m s))", "mass in flight (kg/m^2)", "speed (m/s)",
            "u_0 (m/s)", "height (mm)"] + (["hop length (mm)", "impact speed (m/s)", "hops"] if hop else [])
    out = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    for r in rows:
        if not math.isfinite(r.get("flux_kg_per_m_s", math.nan)):
            out.append(f"| {r['u_star_m_per_s']:g} | {r.get('status')}"
                       f"{'' if r.get('converged', True) else ', not converged'} |"
                       + " |" * (len(head) - 2))
            continue
        cells = [f"{r['u_star_m_per_s']:g}",
                 f"{fmt(r['flux_kg_per_m_s'], '.4f')} +- "
                 f"{fmt(r.get('flux_std_error_kg_per_m_s'), '.4f')}",
                 fmt(r["mass_in_flight_kg_per_m2"], ".4f"),
                 fmt(r["saltation_speed_m_per_s"]), fmt(r.get("slip_speed_m_per_s", math.nan)),
                 fmt(1e3 * r["saltation_height_m"])]
        if hop:
            cells += [fmt(1e3 * r.get("hop_length_m", math.nan)),
                      fmt(r.get("impact_speed_m_per_s", math.nan)), str(r.get("hops", "-"))]
        out.append("| " + " | ".join(cells) + " |")
    return "\n".join(out)


def exponents(f: dict) -> str:
    return ", ".join(f"{k} u*^{fmt(v['exponent'], '.2f')} +- {fmt(v['exponent_se'], '.2f')}"
                     for k, v in f.items() if isinstance(v, dict) and "exponent" in v)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sweep", type=Path, help="a `sandflow sweep rigid` directory")
    ap.add_argument("--walk", type=Path, default=Path("runs/walk_quick"),
                    help="the erodible bed: an unpacked fluxlaw walk of quick")
    ap.add_argument("--seeds", default="*", help="the walk's seeds to read (a glob: 1, [12])")
    ap.add_argument("--hops", type=float, default=0.0, metavar="SECONDS",
                    help="follow each point's hops for this long (0: no hop lengths)")
    ap.add_argument("--walk-hops", type=float, default=None, metavar="SECONDS",
                    help="the same for the walk's points (default: --hops; 1 s of a point "
                    "on 8 times quick's slab is minutes)")
    ap.add_argument("--u-min", type=float, default=0.35, help="fits over u* >= this, m/s")
    ap.add_argument("--out", type=Path, default=None)
    a = ap.parse_args(argv)
    out = a.out or a.sweep
    try:
        rigid = sweep_points(a.sweep, a.hops)
        erodible = walk_points(a.walk, a.hops if a.walk_hops is None else a.walk_hops,
                               a.seeds)
    except SceneError as exc:
        raise SystemExit(f"rigid_bed: {exc}") from None
    fr, fe = fits(rigid, a.u_min), fits(erodible, a.u_min)
    print("## rigid\n" + table(rigid, a.hops > 0))
    print(f"\nfits over u* >= {a.u_min:g} m/s: {exponents(fr)}")
    print("\n## erodible\n" + table(erodible, any("hops" in r for r in erodible)))
    print(f"\nfits over u* >= {a.u_min:g} m/s: {exponents(fe)}")
    out.mkdir(parents=True, exist_ok=True)
    (out / "rigid_bed.json").write_text(json.dumps(
        {"rigid": rigid, "erodible": erodible, "fits": {"rigid": fr, "erodible": fe},
         "u_min_m_per_s": a.u_min, "hops_s": a.hops}, indent=1, default=str))
    print(f"\nwrote {figure(rigid, erodible, out / 'rigid_bed.png')} and "
          f"{out / 'rigid_bed.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
