"""The threshold of each `sandflow threshold` directory, and its shift from the first.

    .venv/bin/python scripts/threshold_table.py BASE_DIR [OTHER_DIR ...] [--markdown]

One row per directory: its --set, slab, survival time, each seed's final bracket, the
threshold with its standard error (seeds' scatter and resolution combined), its shift
from the first directory's with the combined error (the two standard errors in
quadrature) and z = shift / error, and the CPU it cost. docs/threshold.md's tables.
"""
from __future__ import annotations

import argparse
import json
import math
from pathlib import Path


def row(d: Path) -> dict:
    rec = json.loads((d / "threshold.json").read_text())
    thr = rec["threshold"]
    return {"dir": d.name, "sets": " ".join(rec["overrides"]) or "(defaults)",
            "width_d": rec["bed_width_d"], "survive_s": rec["survive_s"],
            "brackets": ", ".join(
                f"{r['seed']}: [{r['lo_m_per_s']:g}, {r['hi_m_per_s']:g}]"
                + ("" if r["threshold_m_per_s"] is not None else
                   f" ({'refused' if r['refused'] else r['ended'] or 'open'})")
                for r in rec["seeds_result"]),
            "u": thr["u_star_m_per_s"], "se": thr["std_error_m_per_s"],
            "seeds": thr["seeds"], "cpu_s": rec["cost"]["cpu_time_s"],
            "hi": rec["bracket_m_per_s"][1], "hi_flux": hi_flux(rec),
            "trials": rec["cost"]["trials"], "refused": rec["refused"],
            "fluid": rec["fluid_threshold_bagnold_m_per_s"],
            "impact": rec["impact_threshold_m_per_s"]}


def hi_flux(rec: dict) -> tuple:
    """(mean, its standard error) of the upper trials' fluxes, kg/(m s)."""
    q = [t["flux_kg_per_m_s"] for t in rec["trials"]
         if t["role"] == "upper" and t["status"] == "ok" and t["flux_kg_per_m_s"] is not None
         and math.isfinite(t["flux_kg_per_m_s"])]
    if not q:
        return None, None
    m = sum(q) / len(q)
    sd = math.sqrt(sum((x - m) ** 2 for x in q) / (len(q) - 1)) if len(q) > 1 else math.nan
    return m, sd / math.sqrt(len(q))


def fmt(x, spec=".3f") -> str:
    return "-" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, spec)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dirs", nargs="+", type=Path)
    ap.add_argument("--markdown", action="store_true", help="a Markdown table")
    a = ap.parse_args(argv)
    rows = [row(d) for d in a.dirs]
    base = rows[0]
    head = ["setting", "slab (d)", "T (s)", "seeds' brackets (m/s)", "threshold (m/s)",
            "shift (m/s)", "z", "flux at HI (kg/(m s))", "trials", "CPU-s"]
    lines = []
    for r in rows:
        shift = err = z = None
        if r is not base and r["u"] is not None and base["u"] is not None:
            shift = r["u"] - base["u"]
            if r["se"] is not None and base["se"] is not None:
                err = math.hypot(r["se"], base["se"])
                z = shift / err if err > 0 else None
        lines.append([r["sets"], fmt(r["width_d"], ".0f"), fmt(r["survive_s"], "g"),
                      r["brackets"],
                      (f"{fmt(r['u'])} +- {fmt(r['se'])}"
                       + (f" ({r['seeds']} seeds; the bracket was refused)" if r["refused"]
                          else "") if r["u"] is not None else
                       "refused" if r["refused"] else "-"),
                      "-" if shift is None else f"{shift:+.3f} +- {fmt(err)}",
                      fmt(z, "+.1f"),
                      f"{fmt(r['hi_flux'][0], '.4f')} +- {fmt(r['hi_flux'][1], '.4f')} "
                      f"({r['hi']:g} m/s)",
                      str(r["trials"]), f"{r['cpu_s']:.0f}"])
    if a.markdown:
        print("| " + " | ".join(head) + " |")
        print("|" + " --- |" * len(head))
        for ln in lines:
            print("| " + " | ".join(ln) + " |")
    else:
        for ln in [head] + lines:
            print("  ".join(ln))
    print(f"Bagnold's fluid threshold {base['fluid']:.3f} m/s, impact threshold "
          f"~{base['impact']:.3f} m/s (0.8 of it)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
