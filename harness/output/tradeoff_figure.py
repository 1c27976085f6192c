"""The tradeoff's Pareto chart: error against cost (CPU or wall time), one series per
backend pair and knob."""
from __future__ import annotations

import math
from pathlib import Path

from ..scene.modes import MODES


def pareto_front(costs, errs) -> list[int]:
    """Indices of the points no other point beats in both cost and error, by cost."""
    idx = sorted((i for i in range(len(costs))
                  if math.isfinite(costs[i]) and math.isfinite(errs[i])),
                 key=lambda i: (costs[i], errs[i]))
    front, best = [], math.inf
    for i in idx:
        if errs[i] < best:
            front.append(i)
            best = errs[i]
    return front


def mode_panel(ax, table: list[dict], modes: dict, target_error: float,
               cost_label: str) -> None:
    """The mode comparison (``modes``: tradeoff.mode_comparison): each pour's cost scaled
    to a flux standard error of ``target_error`` (dots; a died-out pour a cross at its raw
    cost), the median of each mode a bar, the cost by the scatter of the pours a diamond,
    per backend pair."""
    rows = [r for r in table if r["knob"] == "mode" and r["status"] == "ok"]
    pairs = list(modes)
    ticks, labels = [], []
    for i, pair in enumerate(pairs):
        for j, mode in enumerate(MODES):
            x = 3 * i + j
            ticks.append(x)
            labels.append(f"{mode}\n{pair}" if len(pairs) > 1 else mode)
            m = modes[pair][mode]
            live = m["cost_at_target_s"]
            ax.plot([x] * len(live), live, "o", color=f"C{j}", ms=7, alpha=0.8)
            dead = [r["cost_s"] for r in rows if r["pair"] == pair and r["mode"] == mode
                    and r["transport_died"] and r["cost_s"]]
            ax.plot([x] * len(dead), dead, "kx", ms=9, mew=1.5)
            scat = m["cost_at_target_by_scatter_s"]
            if math.isfinite(scat):
                ax.plot([x + 0.15], [scat], "D", mfc="none", color=f"C{j}", ms=9, mew=1.5)
                ax.annotate(f"{scat:.3g} s", (x + 0.32, scat), fontsize=8, va="center",
                            color="0.4")
            med = m["median_cost_at_target_s"]
            if math.isfinite(med):
                ax.hlines(med, x - 0.3, x + 0.3, color=f"C{j}", lw=2.5)
                ax.annotate(f"{med:.3g} s", (x + 0.32, med), fontsize=8, va="center")
    ax.set_xticks(ticks, labels, fontsize=8)
    ax.set_xlim(-0.7, 3 * len(pairs) - 0.8)
    ax.set_yscale("log")
    ax.set_ylabel(f"{cost_label.split(' of ')[0]} for a flux standard error of "
                  f"{100 * target_error:g} % (s)")
    ax.set_title("coupling modes: cost to one accuracy\n(dots: pours by their own error, "
                 "bar: median;\ndiamond: by the scatter of the pours; x: transport died, raw "
                 "cost)", fontsize=9)
    ax.grid(True, which="both", axis="y", alpha=0.25)


def pareto_chart(path: Path, table: list[dict], floors: dict, tolerance: float, metrics,
                 title: str = "", cost_label: str = "CPU time of the point (s)",
                 target_error: float = 0.1, modes: dict | None = None) -> Path:
    """Two panels (flux error; largest of ``metrics``) against the cost, log axes, and a
    third for the mode comparison if it ran (``modes``, drawn by ``mode_panel``). A
    reference point (error 0) is drawn on the bottom edge as a hollow marker; each knob's
    noise floor is a dashed line in its colour; the Pareto front of each pair a grey step; a
    run whose transport died out has a black cross; a ladder whose reference died out is
    left out (its errors measure nothing) and named in the title."""
    import matplotlib
    from .figures import subplots

    dead_refs = {(r["pair"], r["knob"]) for r in table
                 if r["role"] == "reference" and r.get("transport_died")}
    has_modes = bool(modes) and any(r["knob"] == "mode" and r["status"] == "ok"
                                    for r in table)
    lad = [r for r in table if r["role"] not in ("noise", "mode") and r["status"] == "ok"
           and r.get("cost_s") is not None and (r["pair"], r["knob"]) not in dead_refs]
    panels = (("err_flux", "flux", "relative flux error"),
              ("err_max", "max", f"largest error ({', '.join(metrics)})"))
    pairs = list(dict.fromkeys(r["pair"] for r in table))
    knobs = list(dict.fromkeys(r["knob"] for r in table if r["knob"] != "mode"))
    colours = {k: matplotlib.colormaps["tab10"](i % 10) for i, k in enumerate(knobs)}
    markers = dict(zip(pairs, "osD^v<>"))
    if has_modes and not knobs:     # the mode comparison alone
        fig, ax = subplots(1, 1, figsize=(7, 6))
        mode_panel(ax, table, modes, target_error, cost_label)
        fig.suptitle(title, fontsize=10)
        fig.tight_layout()
        fig.savefig(path, dpi=110)
        return path
    fig, axes = subplots(1, 3 if has_modes else 2, figsize=(19 if has_modes else 13, 6.5))
    if has_modes:
        mode_panel(axes[2], table, modes, target_error, cost_label)
    for ax, (col, fkey, label) in zip(axes, panels):
        pos = [r[col] for r in lad if math.isfinite(r[col]) and r[col] > 0]
        fl = [v[fkey] for k, v in floors.items() if v.get(fkey) is not None
              and math.isfinite(v[fkey]) and v[fkey] > 0
              and tuple(k.split("|")) not in dead_refs]
        bottom = min(pos + fl + [tolerance]) / 4
        if not lad:
            ax.text(0.5, 0.5, "no ladder with a live reference" if knobs else "no ladder ran",
                    transform=ax.transAxes,
                    ha="center")
        for pair in pairs:
            for knob in knobs:
                rs = sorted((r for r in lad if r["pair"] == pair and r["knob"] == knob
                             and math.isfinite(r[col])), key=lambda r: r["cost_s"])
                if not rs:
                    continue
                x = [r["cost_s"] for r in rs]
                y = [max(r[col], bottom) for r in rs]
                ax.plot(x, y, "-", color=colours[knob], marker=markers[pair], ms=6,
                        label=f"{pair} {knob}" if col == "err_flux" else None)
                for r in rs:
                    ax.annotate(f"x{r['multiplier']:g}", (r["cost_s"], max(r[col], bottom)),
                                textcoords="offset points", xytext=(4, 3), fontsize=7,
                                color=colours[knob])
                    if r.get("transport_died"):
                        ax.plot([r["cost_s"]], [max(r[col], bottom)], "kx", ms=9, mew=1.5)
                    if r["role"] == "reference":
                        ax.plot([r["cost_s"]], [bottom], marker=markers[pair], ms=10,
                                mfc="none", color=colours[knob])
                fv = floors.get(f"{pair}|{knob}", {}).get(fkey, math.nan)
                fv = math.nan if fv is None else fv
                if math.isfinite(fv) and fv > 0:
                    ax.axhline(fv, color=colours[knob], ls="--", lw=0.9, alpha=0.7)
            prs = [r for r in lad if r["pair"] == pair and math.isfinite(r[col])]
            front = pareto_front([r["cost_s"] for r in prs], [max(r[col], bottom) for r in prs])
            if front:
                fx = [prs[i]["cost_s"] for i in front]
                fy = [max(prs[i][col], bottom) for i in front]
                ax.step(fx, fy, where="post", color="0.3", lw=2.5, alpha=0.35, zorder=0,
                        label="Pareto front" if col == "err_flux" and pair == pairs[0] else None)
        ax.axhline(tolerance, color="k", lw=1.2, ls=":")
        ax.text(0.01, tolerance, f" tolerance {tolerance:g}", transform=ax.get_yaxis_transform(),
                va="bottom", fontsize=8)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_ylim(bottom / 1.5, None)
        ax.set_xlabel(cost_label)
        ax.set_ylabel(label)
        ax.grid(True, which="both", alpha=0.25)
    axes[0].plot([], [], "k--", lw=0.9, label="noise floor (reference rerun, other seed)")
    axes[0].plot([], [], "ko", mfc="none", ms=10, label="reference (error 0, on the edge)")
    axes[0].plot([], [], "kx", ms=9, mew=1.5, label="transport died out in this run")
    fig.legend(*axes[0].get_legend_handles_labels(), fontsize=8, loc="lower center",
               ncol=4, frameon=False)
    if dead_refs:
        title += ("\nnot drawn (the reference's transport died out): "
                  + ", ".join(f"{p} {k}" for p, k in sorted(dead_refs)))
    fig.suptitle(title, fontsize=10)
    fig.tight_layout(rect=(0, 0.12, 1, 1))
    fig.savefig(path, dpi=110)
    return path
