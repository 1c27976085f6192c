"""The figure of ``sandflow threshold``: every trial of every seed (filled: survived, open:
did not) at its u*, each seed's final bracket, the threshold with its standard error,
and Bagnold's fluid threshold with the impact threshold (PNG, written atomically)."""
from __future__ import annotations

import math
from pathlib import Path

from .figures import plain, save_png, subplots


def threshold_figure(path: Path, rec: dict) -> None:
    """Draw threshold.json's record ``rec`` into ``path``."""
    fig, ax = subplots(figsize=(7.0, 1.6 + 0.45 * max(1, len(rec["seeds"]))))
    rows = {s: i for i, s in enumerate(rec["seeds"])}
    for t in rec["trials"]:
        y = rows.get(t["seed"], 0)
        ok = t["survived"] == 1
        ax.plot([t["u_star_m_per_s"]], [y], "o", ms=7, color="C0",
                mfc="C0" if ok else "none", alpha=1.0 if t["status"] == "ok" else 0.3)
        ax.annotate(str(t["index"]), (t["u_star_m_per_s"], y), textcoords="offset points",
                    xytext=(0, 7), ha="center", fontsize=7)
    for r in rec["seeds_result"]:
        if r["threshold_m_per_s"] is not None:
            y = rows[r["seed"]]
            ax.plot([r["lo_m_per_s"], r["hi_m_per_s"]], [y, y], "-", color="C0", lw=3,
                    alpha=0.4)
    thr = rec["threshold"]
    if thr["u_star_m_per_s"] is not None:
        u, se = thr["u_star_m_per_s"], thr["std_error_m_per_s"]
        ax.axvline(u, color="k", lw=1.2, label=f"threshold {u:.3f} m/s"
                   + (f" $\\pm$ {se:.3f}" if se is not None else ""))
        if se is not None and math.isfinite(se):
            ax.axvspan(u - se, u + se, color="k", alpha=0.12)
    ax.axvline(rec["fluid_threshold_bagnold_m_per_s"], color="C3", ls="--",
               label=f"Bagnold fluid threshold {rec['fluid_threshold_bagnold_m_per_s']:.3f}")
    ax.axvline(rec["impact_threshold_m_per_s"], color="C2", ls=":",
               label=f"impact threshold ~{rec['impact_threshold_m_per_s']:.3f}")
    ax.set_yticks(range(len(rec["seeds"])))
    ax.set_yticklabels([f"seed {s}" for s in rec["seeds"]])
    ax.set_ylim(-0.7, len(rec["seeds"]) - 0.3)
    ax.set_xlabel("u* (m/s)")
    ax.set_title(plain(f"{rec['scene']}: {rec['survive_s']:g} s survival on a "
                       f"{rec['bed_width_d']:.0f} d slab (filled: survived)"), fontsize=9)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    save_png(fig, path)
