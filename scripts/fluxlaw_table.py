"""A flux-law walk's points as the Markdown table docs/fluxlaw.md shows.

    .venv/bin/python scripts/fluxlaw_table.py FLUXLAW_DIR

Reads FLUXLAW_DIR/fluxlaw.json (run `sandflow fluxlaw ... --report` first to bring it up
to date) and prints one row per u* and branch: each seed's flux with its run's own
standard error (kg/(m s)), or what became of it, the mean over the sustained seeds with
their standard deviation, the chi^2 per degree of freedom of the seeds against their runs'
own errors (about 1 when those errors are honest), the grains in flight (range over
seeds), the slab's width (in the scene's) and the wall time of the points (range over
seeds; on a shared machine).
"""
from __future__ import annotations

import json
import math
import sys
from pathlib import Path


def _cell(p: dict | None) -> str:
    if p is None or p.get("status") == "pending":
        return "not run yet"
    if p.get("status") == "skipped":
        return "skipped (chain ended)"
    if p.get("status") != "ok":
        return "failed"
    q, e = p.get("flux_kg_per_m_s"), p.get("flux_std_error_kg_per_m_s")
    text = f"{q:.4f} +- {e:.4f}" if q is not None and e is not None else "?"
    if str(p.get("reason", "")).startswith("transport died out"):
        return "died out"
    if not p.get("converged"):
        return text + " (not converged)"
    return text if p.get("sustained") else text + " (not sustained)"


def _chi(v) -> str:
    return f"{v:.2g}" if isinstance(v, (int, float)) and math.isfinite(v) else ""


def table(rec: dict) -> str:
    seeds = rec["seeds"]
    by = {}
    for p in rec["points"]:
        by.setdefault((p["branch"], p["u_star_m_per_s"]), {})[p["seed"]] = p
    head = (["u* (m/s)"] + [f"seed {s}" for s in seeds]
            + ["mean +- sd", "chi^2/dof", "grains in flight", "slab", "wall time (s)"])
    lines = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    rows = {(r["branch"], r["u_star_m_per_s"]): r for r in rec.get("table", [])}
    for (branch, u), pts in by.items():
        ok = [p for p in pts.values() if p.get("status") == "ok" and p.get("sustained")]
        row = rows.get((branch, u), {})   # its mean and sd are over the sustained seeds
        q, sd = row.get("flux_mean_kg_per_m_s"), row.get("flux_std_kg_per_m_s")
        mean = (f"{q:.4f} +- {sd:.4f}" if q is not None and sd is not None
                else f"{q:.4f} (1 seed)" if q is not None else "")
        n = [p["grains_in_flight"] for p in ok if math.isfinite(p.get("grains_in_flight",
                                                                         math.nan))]
        flight = f"{min(n):.0f}-{max(n):.0f}" if n else ""
        widths = sorted({p.get("width_multiple", 1) for p in pts.values()
                         if p.get("status") == "ok"})
        walls = [p["wall_time_s"] for p in pts.values() if p.get("status") == "ok"
                 and p.get("wall_time_s") is not None]
        label = f"{u:g}" + (" (up)" if branch == "up" else "")
        lines.append("| " + " | ".join(
            [label] + [_cell(pts.get(s)) for s in seeds]
            + [mean, _chi(row.get("seeds_chi2_per_dof")), flight, ", ".join(f"{w} x" for w in widths),
               f"{min(walls):.0f}-{max(walls):.0f}" if walls else ""]) + " |")
    return "\n".join(lines)


def _g(v, digits: int) -> str:
    return "?" if v is None else f"{v:.{digits}g}"


def main() -> int:
    if len(sys.argv) != 2:
        print(__doc__, file=sys.stderr)
        return 2
    path = Path(sys.argv[1]) / "fluxlaw.json"
    try:
        rec = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        print(f"fluxlaw_table: {path}: {exc}", file=sys.stderr)
        return 2
    print(table(rec))
    thr = rec.get("cessation_threshold") or {}
    print(f"\ncessation threshold: {_g(thr.get('u_star_m_per_s'), 3)} +- "
          f"{_g(thr.get('uncertainty_m_per_s'), 2)} m/s ({thr.get('note') or 'no note'})")
    for branch, m in ((rec.get("monotonicity") or {}).get("branches") or {}).items():
        print(f"monotonic ({branch}): {m['monotonic']}, strict: {m['strict']}, smallest gap "
              f"{_g(m['smallest_z'], 2)} combined standard errors")
    sc = rec.get("seed_consistency") or {}
    if sc.get("rows"):
        print(f"seeds against their runs' errors: mean chi^2/dof {_g(sc['mean_chi2_per_dof'], 2)}"
              f" over {sc['rows']} u*; beyond them (p < 0.01) at "
              + (", ".join(f"{r['u_star_m_per_s']:g} (chi^2/dof {r['chi2_per_dof']:.2g})"
                           for r in sc["inconsistent"]) or "none"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
