"""The tradeoff's table (tradeoff.csv) and its recommendation in words (recommendation.md)."""
from __future__ import annotations

import math

import numpy as np

from ..scene.modes import MODES
from .rundir import table_text

CSV_COLUMNS = ("pair", "knob", "multiplier", "value", "role", "mode", "point", "status",
               "converged", "transport_died", "coupling_iterations", "wall_s", "cpu_s", "cost_s",
               "flux_kg_per_m_s", "flux_std_error_kg_per_m_s", "cost_at_target_s",
               "u_star_m_per_s",
               "err_flux", "err_u_star", "err_wind", "err_grain", "err_max", "grain_bins",
               "error", "dir")
UNITS = {"multiplier": "1 (times the scene's value)", "wall_s": "s", "cpu_s": "s",
         "cost_s": "s (cpu_s or wall_s, --cost)", "flux_kg_per_m_s": "kg/(m s)",
         "flux_std_error_kg_per_m_s": "kg/(m s)",
         "cost_at_target_s": "s (cost_s scaled to a flux standard error of --target-error)",
         "u_star_m_per_s": "m/s", "err_flux": "1", "err_u_star": "1", "err_wind": "1",
         "err_grain": "1", "err_max": "1", "grain_bins": "1", "coupling_iterations": "1"}
TEXT_COLUMNS = ("pair", "knob", "value", "role", "mode", "point", "status", "converged",
                "transport_died", "error", "dir")


def csv_text(table: list[dict]) -> str:
    cols = {}
    for c in CSV_COLUMNS:
        vals = [r.get(c) for r in table]
        if c in TEXT_COLUMNS:
            cols[c] = np.array(["" if v is None else str(v).lower() if isinstance(v, bool)
                                else str(v) for v in vals], dtype=object)
        else:
            cols[c] = np.array([np.nan if v is None else float(v) for v in vals])
    return table_text(cols)


def _fmt(v, spec=".3g") -> str:
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, spec)


def cost_by_scatter(costs, fluxes, target: float) -> float:
    """The cost of averaging pours to a standard error of ``target`` times the flux when a
    pour's flux wanders by the sd of ``fluxes``: mean cost x (sd / (target x mean))^2
    (NaN with fewer than two pours or no positive mean)."""
    q = np.asarray(list(fluxes), dtype=float)
    if q.size < 2 or not np.mean(q) > 0:
        return math.nan
    return float(np.mean(list(costs))) * (float(np.std(q, ddof=1))
                                          / (target * float(np.mean(q)))) ** 2


def mode_lines(modes: dict, cost_label: str) -> list[str]:
    """The mode comparison's section of recommendation.md."""
    if not modes:
        return []
    t = next(iter(modes.values()))["target_error"]
    lines = ["## Coupling modes: the cost to one accuracy of the flux", "",
             f"Each mode's pours (bed.seed + k); cost at the target: the cost scaled to a "
             f"standard error of {100 * t:g} % of the flux, cost x (SE / ({t:g} q))^2 "
             f"({cost_label}). A pour whose transport died out has no such cost.", ""]
    for pair, d in modes.items():
        lines += [f"### {pair}", "", "| mode | pours (converged, died) | flux mean +- sd "
                  "kg/(m s) | own SE / flux | cost s | cost at the target s (median) | "
                  "cost at the target by the pours' scatter s |",
                  "| --- | --- | --- | --- | --- | --- | --- |"]
        for mode in MODES:
            m = d[mode]
            lines.append(
                f"| {mode} | {m['pours']} ({m['converged']}, {m['transport_died']}) | "
                f"{_fmt(m['flux_mean_kg_per_m_s'], '.4f')} +- {_fmt(m['flux_sd_kg_per_m_s'], '.4f')}"
                f" | {', '.join(_fmt(v, '.2f') for v in m['relative_std_errors']) or '-'} | "
                f"{', '.join(_fmt(v, '.0f') for v in m['cost_s']) or '-'} | "
                f"{', '.join(_fmt(v, '.3g') for v in m['cost_at_target_s']) or '-'} "
                f"({_fmt(m['median_cost_at_target_s'], '.3g')}) | "
                f"{_fmt(m['cost_at_target_by_scatter_s'], '.3g')} |")
        lines += ["", f"Concurrent / alternating, median cost at the target: "
                  f"{_fmt(d['ratio_concurrent_to_alternating'], '.3g')} by the runs' own "
                  f"errors, {_fmt(d['ratio_by_scatter_concurrent_to_alternating'], '.3g')} by "
                  "the scatter of the pours. A run's own error is only as good as its window: "
                  "an alternating mean of a few correlated stages can understate how far a "
                  "pour wanders, which the scatter of the pours shows (with few pours, "
                  "roughly: two pours give an sd uncertain by a factor of several).", ""]
    return lines


def settings_lines(sett: list[dict], target: float) -> list[str]:
    """The settings table: each setting's flux over its pours and its cost per answer."""
    if not sett or max(s["pours"] for s in sett) < 2:
        return []
    lines = ["## Each setting over its pours", "",
             f"Cost per answer: the setting's summed cost x (pooled error / ({target:g} x "
             "mean))^2, the cost of one flux at that relative error; z: the mean's difference "
             "from the reference setting's in combined standard errors of the means.", "",
             "| pair | knob | x | pours | flux mean +- sem (kg/(m s)) | sd | pooled run error | "
             "cost per answer (s) | / reference | z |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for s in sett:
        lines.append(
            f"| {s['pair']} | {s['knob']} | {s['multiplier']:g}{' (ref)' if s['reference'] else ''}"
            f" | {s['pours']} | {_fmt(s['flux_mean_kg_per_m_s'], '.4g')} +- "
            f"{_fmt(s['flux_sem_kg_per_m_s'], '.2g')} | {_fmt(s['flux_sd_kg_per_m_s'], '.2g')} | "
            f"{_fmt(s['flux_pooled_std_error_kg_per_m_s'], '.2g')} | "
            f"{_fmt(s['cost_per_answer_s'], '.3g')} | "
            f"{_fmt(s['cost_per_answer_over_reference'], '.2f')} | "
            f"{_fmt(s['z_vs_reference'], '.2f')} |")
    return lines + [""]


def markdown(meta: dict, table: list[dict], floors: dict, rec: dict, modes=None,
             sett=None) -> str:
    tol, metrics = meta["tolerance"], meta["metrics"]
    lines = [f"# Tradeoff recommendation: scene `{meta['scene']}`", "",
             f"Tolerance {tol:g} on the largest of the errors {', '.join(metrics)} against the "
             "most resolved point of each ladder (see tradeoff.csv for each error).",
             f"Cost: {meta['cost_label']}.",
             f"Every point ran with {meta['fixed_note']}."
             if meta["fixed_note"] else "Every point ran with the scene's own settings.", ""]
    for pair, r in rec.items():
        if not r["knobs"]:          # only the mode comparison ran for this pair
            continue
        lines += [f"## {pair}", "",
                  "| knob | cheapest within tolerance | cost s | reference (cost s) | saving "
                  "| error | noise floor |", "| --- | --- | --- | --- | --- | --- | --- |"]
        for knob, e in r["knobs"].items():
            ref = f"x{e['reference_multiplier']:g} ({_fmt(e['reference_cost_s'], '.0f')})"
            if "none" in e:
                lines.append(f"| {knob} | none: {e['none']} | - | {ref} | - | - | "
                             f"{_fmt(e['noise_floor'])} |")
            else:
                what = "the scene's value" if e["sets"] == "scene" else f"`{e['sets']}`"
                lines.append(f"| {knob} | x{e['multiplier']:g}: {what} | {_fmt(e['cost_s'], '.0f')}"
                             f" | {ref} | {_fmt(100 * e['saving'], '.0f')} % | "
                             f"{_fmt(e['err_max'])} | {_fmt(e['noise_floor'])} |")
        warns = [f"- {k}: {e['warning']}" for k, e in r["knobs"].items() if "warning" in e]
        if warns:
            lines += ["", "Noise:"] + warns
        lines += [""]
        if r["combined_sets"]:
            lines += ["All the cheap choices together (not run together here: each was measured "
                      "with the other knobs at the scene's values, and errors of different knobs "
                      "can add; check with one run):", "",
                      "    sandflow run " + meta["scene"] + " --out runs/cheap "
                      + " ".join(f"--set {s}" for s in meta["user_sets"] + r["combined_sets"]), ""]
        else:
            lines += ["No knob can be made cheaper than the scene's value within the tolerance.",
                      ""]
    lines += settings_lines(sett or [], meta["target_error"])
    lines += mode_lines(modes or {}, meta["cost_label"])
    dead = {(r["pair"], r["point"]): r for r in table if r.get("transport_died")}
    if dead:
        lines += ["## Points where transport died out", "",
                  "Saltation stopped in these runs (the coupler's 'transport died out'): their "
                  "flux is ~0, so their errors, or the errors against them, say that the "
                  "setting can lose the transport, not how accurate it is.", ""] + [
            f"- {p} {n} (flux {_fmt(r['flux_kg_per_m_s'])} kg/(m s))"
            for (p, n), r in dead.items()] + [""]
    bad = [r for r in table if r["status"] != "ok"]
    if bad:
        lines += ["## Failed points", ""] + [
            f"- {r['pair']} {r['point']} ({r['knob']} "
            f"{r['mode'] if r['knob'] == 'mode' else 'x' + format(r['multiplier'], 'g')}): "
            f"{r['error']}"
            for r in {(r["pair"], r["point"]): r for r in bad}.values()] + [""]
    lines += ["The noise floor is the same error between the reference and the reference rerun "
              "with another pour (bed.seed + k): an error at or below it is scatter of the "
              "chaotic DEM, not an effect of the knob.", ""]
    return "\n".join(lines) + "\n"
