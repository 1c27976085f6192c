"""``sandflow tradeoff``: what each knob that costs time buys in accuracy, measured.

For each backend pair and each knob, a ladder of runs: the knob's scene value times each
multiplier of the ladder, every other key as the scene (and ``--set``) gives it. Each point
is an ordinary run directory DIR/points/<fluid>-<dem>/<name> (run with ``sweep.run_point``,
so a rerun into DIR skips finished points). The error of a point is measured against the
most resolved point of its ladder (largest multiplier; for the relaxation the scene's own
value, since no relaxation is more resolved than another):

  flux      |q - q_ref| / q_ref                         (counted flux, kg/(m s))
  u_star    |u* - u*_ref| / u*_ref                      (recovered friction velocity)
  wind      max_y |U(y) - U_ref(y)| / U_ref(top)        (reference interpolated onto y)
  grain     max_y |u_p(y) - u_p,ref(y)| / max_y |u_p,ref|  over bins where both runs have
            at least ``min_samples`` grain samples (mean grain velocity profile)

The DEM is chaotic, so two equally resolved runs differ: the noise floor of a ladder is the
same errors between its reference and the reference rerun with another pour (bed.seed + k),
averaged over ``noise_seeds`` reruns. An error at or below the noise floor is scatter, not
a resolution effect.

Ladder points run with ``coupling.max_iterations`` capped (``cap_iterations``; the result
is still the mean of the last coupling.window iterations) and without figures, to keep the
whole tradeoff affordable; every output says so. A failed point is a row with its error;
it never stops the others.

The knob ``mode`` is not a ladder but a comparison: the scene in each coupling mode
(``MODES``), 1 + ``noise_seeds`` pours each, the scene's own mode being the baseline and its
noise reruns. What it measures is the cost of each mode to one accuracy of the flux: every
row carries the run's own standard error of the flux and ``cost_at_target_s``, its cost
scaled to a standard error of ``target_error`` times the flux, cost x (SE / (target x q))^2
(an error falling as one over the square root of the averaging time, which the batch means
and the stage means both assume).
"""
from __future__ import annotations

import json
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..backends import DEM, FLUID
from ..analysis.cost import cost_at_target
from ..errors import SceneError
from ..output.rundir import atomic_write_json, atomic_write_text, read_table
from ..output.tradeoff_report import CSV_COLUMNS, UNITS, cost_by_scatter, csv_text, markdown
from ..scene import dumps, load
from ..scene.loader import BUILTIN
from ..scene.modes import MODES as COUPLING_MODES
from .sweep import check_batch_out, executor, finished, run_all, run_point

METRICS = ("flux", "u_star", "wind", "grain")
MODES = tuple(COUPLING_MODES)   # the coupling modes the knob ``mode`` compares (all of them)
MODE_KNOB = "mode"
COST_LABEL = {"cpu": "CPU time of the point (s)", "wall": "wall time of the point (s)"}


@dataclass(frozen=True)
class Knob:
    keys: tuple[str, ...]          # scene keys scaled together by the multiplier
    ladder: tuple[float, ...]      # default multipliers of the scene's values
    doc: str
    reference: str = "largest"     # largest | smallest | scene (multiplier 1)
    modes: tuple[str, ...] = tuple(COUPLING_MODES)   # the coupling modes it acts in


KNOBS: dict[str, Knob] = {
    "stiffness": Knob(("contact.stiffness",), (0.25, 0.5, 1.0, 2.0),
                      "DEM normal stiffness k_n; the step follows (contact time / "
                      "dem.steps_per_contact), so the DEM cost grows as sqrt(k_n)"),
    "steps_per_contact": Knob(("dem.steps_per_contact",), (0.5, 1.0, 2.0),
                              "DEM steps per contact time of the smallest pair"),
    "cells": Knob(("fluid.cells",), (0.5, 1.0, 2.0), "fluid cells above the bed"),
    "averaging": Knob(("dem.max_time",), (0.5, 1.0, 2.0),
                      "alternating mode: simulated time of each DEM stage; the result "
                      "averages the last coupling.window stages", modes=("alternating",)),
    "bed": Knob(("bed.grains", "bed.depth"), (0.5, 1.0, 2.0),
                "bed depth at the same slab width: grain count and depth scaled together"),
    "relaxation": Knob(("coupling.relaxation",), (0.5, 1.0, 2.0),
                       "alternating mode: under-relaxation of the drag sources between "
                       "coupling iterations", reference="scene", modes=("alternating",)),
    "exchange": Knob(("coupling.exchange_interval",), (0.5, 1.0, 2.0, 4.0),
                     "concurrent mode: simulated time between exchanges of wind and drag",
                     reference="smallest", modes=("concurrent",)),
    "sleep": Knob(("dem.sleep_speed", "dem.sleep_distance", "dem.wake_speed"),
                  (0.01, 0.1, 1.0, 3.0),
                  "native DEM: the speeds and distance under which grains count as at rest "
                  "(fall asleep, are not woken), scaled together; smaller is closer to "
                  "integrating every grain (x0.01: a wake speed of 1e-4 m/s saves almost "
                  "nothing, docs/dem.md)", reference="smallest"),
}


def mode_point_name(mode: str, scene_mode: str, k: int) -> str:
    """The run directory name of the mode comparison's pour k (bed.seed + k) in ``mode``:
    in the scene's own mode the baseline and its noise reruns (shared with the ladders)."""
    base = "baseline" if mode == scene_mode else f"mode_{mode}"
    return base if k == 0 else f"{base}_seed+{k}"


def default_knobs(mode: str) -> tuple[str, ...]:
    """The knobs a ladder runs by default: every one that acts in the scene's coupling
    mode (the alternating mode's stage time and relaxation mean nothing to a concurrent
    run, the exchange interval nothing to an alternating one)."""
    return tuple(k for k, kn in KNOBS.items() if mode in kn.modes)


def check_knobs(knobs, mode: str) -> None:
    for k in knobs:
        if k != MODE_KNOB and k in KNOBS and mode not in KNOBS[k].modes:
            raise SceneError(f"--knobs {k}: acts in the {' and '.join(KNOBS[k].modes)} mode, "
                             f"and this scene runs coupling.mode = {mode!r} (the knobs of "
                             f"that mode: {', '.join(default_knobs(mode))})", "--knobs", k)


@dataclass
class TPoint:
    pair: str                      # 'fluid/dem'
    name: str                      # run directory name inside the pair's folder
    overrides: tuple[str, ...]
    sets: tuple[str, ...] = ()     # the knob's own --set texts (empty: the scene's values)
    knobs: dict = field(default_factory=dict)   # knob -> multiplier (a shared point has many)
    role: str = "ladder"           # ladder | noise
    seed_offset: int = 0
    status: str = "pending"
    resumed: bool = False
    error: str = ""
    summary: dict = field(default_factory=dict)
    cpu_s: float | None = None     # CPU time of the point's process (cost.json in its dir)
    from_run: str | None = None    # the saturated state it starts from (--from), or None


COST_FILE = "cost.json"


def run_point_timed(scene_ref: str, out: str, overrides, fluid: str, dem: str,
                    from_run: str | None = None) -> dict:
    """``sweep.run_point`` and the CPU time it took, its external programs included (a
    worker's entry; never raises). The CPU time is what a point costs whatever else shares
    the machine; kept in cost.json."""
    def cpu() -> float:   # this process and its finished children (simpleFoam, mpirun)
        t = os.times()
        return t.user + t.system + t.children_user + t.children_system
    c0 = cpu()
    # never resumed: a point continued from a checkpoint would cost only its last part
    rec = run_point(scene_ref, out, overrides, fluid, dem, from_run=from_run, resume=False)
    rec["cpu_s"] = cpu() - c0
    if rec["status"] == "ok":
        atomic_write_json(Path(out) / COST_FILE, {"cpu_s": rec["cpu_s"]})
    return rec


def _stored_cpu(run_dir: Path) -> float | None:
    try:
        return float(json.loads((run_dir / COST_FILE).read_text())["cpu_s"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


# ------------------------------------------------------------------ parsing -------------

def parse_pairs(text: str) -> list[tuple[str, str]]:
    pairs = []
    for item in (s.strip() for s in text.split(",") if s.strip()):
        if item.count("/") != 1:
            raise SceneError(f"--pairs {item!r}: expected FLUID/DEM, e.g. native/native",
                             "--pairs", text)
        fluid, dem = item.split("/")
        if fluid not in FLUID or dem not in DEM:
            raise SceneError(f"--pairs {item!r}: fluid one of {', '.join(FLUID)}, dem one of "
                             f"{', '.join(DEM)}", "--pairs", text)
        if (fluid, dem) not in pairs:
            pairs.append((fluid, dem))
    if not pairs:
        raise SceneError("--pairs: no pair given", "--pairs", text)
    return pairs


def parse_ladders(knobs, ladder_texts) -> dict[str, tuple[float, ...]]:
    """The multipliers of each chosen knob: its default ladder unless ``KNOB=M1,M2,...``
    (the mode comparison, ``mode``, has no multipliers and is not among them)."""
    for k in knobs:
        if k not in KNOBS and k != MODE_KNOB:
            raise SceneError(f"--knobs {k}: unknown knob; choose from {', '.join(KNOBS)} or "
                             f"{MODE_KNOB} (the coupling modes compared)", "--knobs", k)
    out = {k: KNOBS[k].ladder for k in knobs if k != MODE_KNOB}
    for text in ladder_texts:
        name, _, vals = text.partition("=")
        name = name.strip()
        if name not in out:
            raise SceneError(f"--ladder {text!r}: {name!r} is not among the chosen knobs "
                             f"({', '.join(out)})", "--ladder", text)
        try:
            mult = tuple(sorted({float(v) for v in vals.split(",")}))
        except ValueError:
            raise SceneError(f"--ladder {text!r}: expected KNOB=M1,M2,... (multipliers)",
                             "--ladder", text) from None
        if len(mult) < 2 or not all(math.isfinite(m) and m > 0 for m in mult):
            raise SceneError(f"--ladder {text!r}: at least two positive multipliers",
                             "--ladder", text)
        out[name] = mult
    return out


def reference_multiplier(knob: str, ladder) -> float:
    if KNOBS[knob].reference == "scene" and 1.0 in ladder:
        return 1.0
    return max(ladder) if KNOBS[knob].reference == "largest" else min(ladder)


def _base_value(scene, key: str):
    sec, name = key.split(".")
    v = getattr(getattr(scene, sec), name)
    if v is None:
        raise SceneError(f"tradeoff: {key} has no value in this scene to scale", key, None)
    return v


def knob_sets(scene, knob: str, mult: float) -> list[str]:
    """The ``--set`` texts that put ``knob`` at ``mult`` times the scene's value."""
    out = []
    for key in KNOBS[knob].keys:
        v = _base_value(scene, key)
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise SceneError(f"tradeoff: {key} = {v!r} is not a number", key, v)
        nv = max(1, int(round(v * mult))) if isinstance(v, int) else float(v) * mult
        out.append(f"{key}={nv!r}" if isinstance(nv, float) else f"{key}={nv}")
    return out


def _mult_tag(m: float) -> str:
    return f"x{m:g}"


# ------------------------------------------------------------------ plan ----------------

def plan(scene, pairs, ladders, base_sets, noise_seeds: int,
         modes: bool = False, seeds: int = 1, from_runs=()) -> list[TPoint]:
    """Every point: one per pair and distinct settings (the scene as given is 'baseline',
    shared by the ladders), then the noise reruns of each ladder's reference; with
    ``modes`` the pours of the mode comparison (1 + noise_seeds per coupling mode).
    ``seeds`` > 1: every setting of a ladder runs that many pours (bed.seed + k, role
    'seed'; the reference's are its noise reruns). ``from_runs``: pour k of every setting
    starts from from_runs[k] (saturated states, the same for every setting)."""
    points: dict[tuple[str, str], TPoint] = {}
    noise_seeds = max(int(noise_seeds), int(seeds) - 1)
    for fluid, dem in pairs:
        pair = f"{fluid}/{dem}"
        for mode in MODES if modes else ():
            for k in range(noise_seeds + 1):
                name = mode_point_name(mode, scene.coupling.mode, k)
                sets = ((() if mode == scene.coupling.mode else (f"coupling.mode={mode}",))
                        + ((f"bed.seed={scene.bed.seed + k}",) if k else ()))
                pt = points.setdefault((pair, name), TPoint(
                    pair, name, tuple(base_sets) + sets, sets,
                    role="ladder" if k == 0 else "noise", seed_offset=k))
                pt.knobs[MODE_KNOB] = mode
        for knob, ladder in ladders.items():
            ref = reference_multiplier(knob, ladder)
            for m in ladder:
                name = "baseline" if m == 1.0 else f"{knob}_{_mult_tag(m)}"
                sets = () if m == 1.0 else tuple(knob_sets(scene, knob, m))
                pt = points.setdefault((pair, name), TPoint(pair, name, tuple(base_sets) + sets,
                                                               sets))
                pt.knobs[knob] = m
                for k in range(1, int(seeds)) if m != ref else ():
                    seed = f"bed.seed={scene.bed.seed + k}"
                    sp = points.setdefault((pair, f"{name}_seed+{k}"), TPoint(
                        pair, f"{name}_seed+{k}", tuple(base_sets) + sets + (seed,),
                        sets + (seed,), role="seed", seed_offset=k))
                    sp.knobs[knob] = m
            for k in range(1, noise_seeds + 1):
                base = "baseline" if ref == 1.0 else f"{knob}_{_mult_tag(ref)}"
                name = f"{base}_seed+{k}"
                sets = () if ref == 1.0 else tuple(knob_sets(scene, knob, ref))
                seed = f"bed.seed={scene.bed.seed + k}"
                pt = points.setdefault((pair, name), TPoint(
                    pair, name, tuple(base_sets) + sets + (seed,), sets + (seed,),
                    role="noise", seed_offset=k))
                pt.knobs[knob] = ref
    out = list(points.values())
    for pt in out:
        if from_runs:
            pt.from_run = str(from_runs[pt.seed_offset % len(from_runs)])
    return out


def point_dir(out: Path, pt: TPoint) -> Path:
    return out / "points" / pt.pair.replace("/", "-") / pt.name


# ------------------------------------------------------------------ errors --------------

def _rel(a, b) -> float:
    if a is None or b is None:
        return math.nan
    if b == 0:
        return 0.0 if a == 0 else math.inf
    return abs(a - b) / abs(b)


def profile_errors(ref_dir: Path, pt_dir: Path, min_samples: float) -> dict:
    """Wind and grain-profile errors of the run in ``pt_dir`` against ``ref_dir``."""
    out = {}
    wr, wp = read_table(ref_dir / "wind_profile.csv"), read_table(pt_dir / "wind_profile.csv")
    lo, hi = max(wr["y_m"][0], wp["y_m"][0]), min(wr["y_m"][-1], wp["y_m"][-1])
    sel = (wp["y_m"] >= lo) & (wp["y_m"] <= hi)
    u_ref = np.interp(wp["y_m"][sel], wr["y_m"], wr["U"])
    out["wind"] = float(np.max(np.abs(wp["U"][sel] - u_ref)) / abs(wr["U"][-1]))
    gr_path, gp_path = ref_dir / "grain_profile.csv", pt_dir / "grain_profile.csv"
    if gr_path.is_file() and gp_path.is_file():
        gr, gp = read_table(gr_path), read_table(gp_path)
        dy = np.median(np.diff(gr["y_m"])) if len(gr["y_m"]) > 1 else math.inf
        j = np.clip(np.searchsorted(gr["y_m"], gp["y_m"]), 0, len(gr["y_m"]) - 1)
        j_lo = np.clip(j - 1, 0, len(gr["y_m"]) - 1)
        j = np.where(np.abs(gr["y_m"][j_lo] - gp["y_m"]) < np.abs(gr["y_m"][j] - gp["y_m"]),
                     j_lo, j)
        ok = ((np.abs(gr["y_m"][j] - gp["y_m"]) <= 0.25 * dy) & (gp["samples"] >= min_samples)
              & (gr["samples"][j] >= min_samples))
        out["grain_bins"] = int(ok.sum())
        if ok.any():
            scale = np.max(np.abs(gr["u_p"][j[ok]]))
            out["grain"] = (float(np.max(np.abs(gp["u_p"][ok] - gr["u_p"][j[ok]])) / scale)
                            if scale > 0 else math.nan)
        else:
            out["grain"] = math.nan
    else:
        out["grain"], out["grain_bins"] = math.nan, 0
    return out


def errors(ref: TPoint, pt: TPoint, out: Path, min_samples: float) -> dict:
    """Every error of ``pt`` against ``ref`` (NaN where either failed)."""
    if ref.status != "ok" or pt.status != "ok":
        return {m: math.nan for m in METRICS}
    e = {"flux": _rel(pt.summary.get("flux_kg_per_m_s"), ref.summary.get("flux_kg_per_m_s")),
         "u_star": _rel(pt.summary.get("u_star_m_per_s"), ref.summary.get("u_star_m_per_s"))}
    try:
        e.update(profile_errors(point_dir(out, ref), point_dir(out, pt), min_samples))
    except (OSError, KeyError, ValueError, IndexError) as exc:
        e.update(wind=math.nan, grain=math.nan, profile_error=f"{type(exc).__name__}: {exc}")
    return e


def combined(e: dict, metrics) -> float:
    vals = [e.get(m, math.nan) for m in metrics]
    return math.nan if any(not math.isfinite(v) for v in vals) else max(vals)


# ------------------------------------------------------------------ analysis ------------

def _row(pair: str, knob: str, m, role: str, p: TPoint, e: dict, out: Path, metrics) -> dict:
    s = p.summary or {}
    return {
        "pair": pair, "knob": knob, "multiplier": m,
        "value": ";".join(p.sets) or "scene", "role": role,
        "mode": p.knobs.get(MODE_KNOB, s.get("coupling_mode")),
        "point": p.name, "status": p.status, "resumed": p.resumed,
        "converged": s.get("converged"),
        "transport_died": str(s.get("reason", "")).startswith("transport died"),
        "coupling_iterations": s.get("coupling_iterations"),
        "wall_s": s.get("wall_time_s") if p.status == "ok" else None,
        "cpu_s": p.cpu_s if p.status == "ok" else None,
        "flux_kg_per_m_s": s.get("flux_kg_per_m_s"),
        "flux_std_error_kg_per_m_s": s.get("flux_std_error_kg_per_m_s"),
        "u_star_m_per_s": s.get("u_star_m_per_s"),
        **{f"err_{k}": e.get(k, math.nan) for k in METRICS},
        "err_max": combined(e, metrics), "grain_bins": e.get("grain_bins"),
        "error": p.error.splitlines()[0] if p.error else e.get("profile_error", ""),
        "dir": str(point_dir(out, p).relative_to(out)),
    }


def rows(points: list[TPoint], ladders, out: Path, min_samples: float, metrics,
         cost: str = "cpu", target_error: float = 0.1) -> list[dict]:
    """One row per (pair, knob, multiplier), with its errors against the ladder's reference,
    and the noise rows (role 'noise') with the reference-vs-rerun errors; then the mode
    comparison's pours (knob 'mode', role 'mode'), with their errors against the baseline."""
    res = []
    for pair in dict.fromkeys(p.pair for p in points):
        base = next((p for p in points if p.pair == pair and p.name == "baseline"), None)
        for p in (q for q in points if q.pair == pair and MODE_KNOB in q.knobs):
            e = (errors(base, p, out, min_samples) if base is not None
                 else {m: math.nan for m in METRICS})
            res.append(_row(pair, MODE_KNOB, math.nan, "mode", p, e, out, metrics))
        for knob, ladder in ladders.items():
            ref_m = reference_multiplier(knob, ladder)
            ladder_pts = {m: next(p for p in points if p.pair == pair and p.role == "ladder"
                                  and p.knobs.get(knob) == m) for m in ladder}
            ref = ladder_pts[ref_m]
            noise = [p for p in points if p.pair == pair and p.role == "noise" and knob in p.knobs]
            extra = [(p.knobs[knob], p) for p in points if p.pair == pair and p.role == "seed"
                     and knob in p.knobs]
            for m, p in list(ladder_pts.items()) + [(ref_m, q) for q in noise] + extra:
                role = p.role if p.role in ("noise", "seed") else (
                    "reference" if m == ref_m else "ladder")
                res.append(_row(pair, knob, m, role, p, errors(ref, p, out, min_samples), out,
                                metrics))
    for r in res:   # the cost the recommendation and the chart use
        c = r["cpu_s"] if cost == "cpu" else r["wall_s"]
        r["cost_s"] = c if c is not None or r["status"] != "ok" else r["wall_s"]
        r["cost_at_target_s"] = cost_at_target(r["cost_s"], r["flux_kg_per_m_s"],
                                               r["flux_std_error_kg_per_m_s"], target_error)
    return res


def mode_comparison(table: list[dict], target_error: float) -> dict:
    """Per pair and coupling mode, over its pours: the flux (mean, sd), the run's own relative
    standard errors, the costs, and the median cost at the target error; the same cost
    judged by the scatter of the pours instead of their own errors (mean cost x (sd /
    (target x mean))^2: what averaging pours to the target costs if a pour's flux wanders
    by sd; two pours give a rough sd); and, per pair, the ratios of the modes' costs
    (concurrent / alternating) both ways."""
    out = {}
    for pair in dict.fromkeys(r["pair"] for r in table if r["knob"] == MODE_KNOB):
        d = {}
        for mode in MODES:
            rs = [r for r in table if r["pair"] == pair and r["knob"] == MODE_KNOB
                  and r["mode"] == mode]
            ok = [r for r in rs if r["status"] == "ok"]
            q = [r["flux_kg_per_m_s"] for r in ok if r["flux_kg_per_m_s"] is not None]
            cat = [r["cost_at_target_s"] for r in ok if not r["transport_died"]
                   and math.isfinite(r["cost_at_target_s"])]
            live = [r for r in ok if not r["transport_died"] and r["cost_s"] is not None
                    and r["flux_kg_per_m_s"] is not None]
            by_scatter = cost_by_scatter([r["cost_s"] for r in live],
                                         [r["flux_kg_per_m_s"] for r in live], target_error)
            d[mode] = {
                "pours": len(rs), "ok": len(ok),
                "cost_at_target_by_scatter_s": by_scatter,
                "converged": sum(bool(r["converged"]) for r in ok),
                "transport_died": sum(bool(r["transport_died"]) for r in ok),
                "flux_mean_kg_per_m_s": float(np.mean(q)) if q else math.nan,
                "flux_sd_kg_per_m_s": float(np.std(q, ddof=1)) if len(q) > 1 else math.nan,
                "relative_std_errors": [
                    (r["flux_std_error_kg_per_m_s"] / r["flux_kg_per_m_s"])
                    if r["flux_std_error_kg_per_m_s"] is not None and r["flux_kg_per_m_s"]
                    else math.nan for r in ok],
                "cost_s": [r["cost_s"] for r in ok],
                "cost_at_target_s": cat,
                "median_cost_at_target_s": float(np.median(cat)) if cat else math.nan,
            }
        a, c = (d[m]["median_cost_at_target_s"] for m in MODES)
        d["ratio_concurrent_to_alternating"] = c / a if a > 0 else math.nan
        a, c = (d[m]["cost_at_target_by_scatter_s"] for m in MODES)
        d["ratio_by_scatter_concurrent_to_alternating"] = c / a if a > 0 else math.nan
        d["target_error"] = target_error
        out[pair] = d
    return out


def settings(table: list[dict], target_error: float = 0.1) -> list[dict]:
    """Per pair, knob and multiplier, over its pours (the ladder point, its seeds and, for
    the reference, its noise reruns): the flux's mean, sd and standard error of the mean
    (the pours' scatter), the pours' own errors pooled (sqrt(sum SE^2) / n), the cost per
    answer of the setting (its pours' summed cost x (pooled SE / (target x mean))^2) and
    the median of its pours' own, and the mean's difference from the reference setting's
    in combined standard errors of the means (z; NaN with fewer than 2 pours a side)."""
    groups: dict = {}
    for r in table:
        if r["knob"] == MODE_KNOB or r["status"] != "ok" or r["flux_kg_per_m_s"] is None:
            continue
        groups.setdefault((r["pair"], r["knob"], r["multiplier"]), []).append(r)
    out = []
    for (pair, knob, m), rs in groups.items():
        q = np.array([r["flux_kg_per_m_s"] for r in rs], dtype=float)
        se = np.array([r["flux_std_error_kg_per_m_s"] or math.nan for r in rs], dtype=float)
        cost = [r["cost_s"] for r in rs if r["cost_s"] is not None]
        n = len(q)
        sd = float(np.std(q, ddof=1)) if n > 1 else math.nan
        pooled = float(math.sqrt(np.nansum(se ** 2)) / n) if np.isfinite(se).any() else math.nan
        cat = [r["cost_at_target_s"] for r in rs if math.isfinite(r["cost_at_target_s"])]
        out.append({
            "pair": pair, "knob": knob, "multiplier": m, "pours": n,
            "reference": any(r["role"] == "reference" for r in rs),
            "value": next((r["value"] for r in rs if r["role"] in ("reference", "ladder")),
                          rs[0]["value"]),
            "flux_mean_kg_per_m_s": float(np.mean(q)), "flux_sd_kg_per_m_s": sd,
            "flux_sem_kg_per_m_s": sd / math.sqrt(n) if n > 1 else math.nan,
            "flux_pooled_std_error_kg_per_m_s": pooled,
            "transport_died": sum(bool(r["transport_died"]) for r in rs),
            "cost_s": float(sum(cost)) if cost else math.nan,
            "cost_per_answer_s": cost_at_target(sum(cost) if cost else None,
                                                float(np.mean(q)), pooled, target_error),
            "median_cost_at_target_s": float(np.median(cat)) if cat else math.nan})
    for s in out:
        ref = next((r for r in out if r["pair"] == s["pair"] and r["knob"] == s["knob"]
                    and r["reference"]), None)
        comb = (math.hypot(s["flux_sem_kg_per_m_s"], ref["flux_sem_kg_per_m_s"])
                if ref is not None else math.nan)
        s["z_vs_reference"] = ((s["flux_mean_kg_per_m_s"] - ref["flux_mean_kg_per_m_s"]) / comb
                               if ref is not None and math.isfinite(comb) and comb > 0
                               else math.nan)
        s["cost_per_answer_over_reference"] = (
            s["cost_per_answer_s"] / ref["cost_per_answer_s"] if ref is not None
            and ref["cost_per_answer_s"] > 0 else math.nan)
    return sorted(out, key=lambda s: (s["pair"], s["knob"], s["multiplier"]))


def noise_floors(table: list[dict], metrics) -> dict:
    """(pair, knob) -> mean error of the reference's reruns, per metric and combined."""
    out = {}
    for r in table:
        if r["role"] != "noise":
            continue
        d = out.setdefault(f"{r['pair']}|{r['knob']}", {"n": 0, **{m: [] for m in
                                                                   METRICS + ("max",)}})
        d["n"] += 1
        for m in METRICS + ("max",):
            d[m].append(r[f"err_{m}"])
    for d in out.values():
        for m in METRICS + ("max",):
            v = [x for x in d[m] if x is not None and math.isfinite(x)]
            d[m] = float(np.mean(v)) if v else math.nan
    return out


def recommend(table: list[dict], floors: dict, tolerance: float) -> dict:
    """Per pair: for each knob the cheapest ok point whose combined error <= tolerance,
    with its saving against the ladder's reference; and the combined --set list."""
    out = {}
    for pair in dict.fromkeys(r["pair"] for r in table):
        knobs = {}
        for knob in dict.fromkeys(r["knob"] for r in table if r["pair"] == pair
                                  and r["knob"] != MODE_KNOB):
            lad = [r for r in table if r["pair"] == pair and r["knob"] == knob
                   and r["role"] != "noise"]
            ref = next(r for r in lad if r["role"] == "reference")
            floor = floors.get(f"{pair}|{knob}", {}).get("max", math.nan)
            entry = {"reference_multiplier": ref["multiplier"], "reference_cost_s": ref["cost_s"],
                     "noise_floor": floor}
            ok = [r for r in lad if r["status"] == "ok" and r["cost_s"] is not None
                  and math.isfinite(r["err_max"]) and r["err_max"] <= tolerance]
            if ref["status"] != "ok":
                entry["none"] = f"the reference point failed ({ref['error']})"
            elif ref["transport_died"]:
                entry["none"] = ("the reference's transport died out (no saltation left to "
                                 "compare against)")
            elif not ok:
                entry["none"] = "no point within the tolerance"
            else:
                best = min(ok, key=lambda r: (r["cost_s"], -r["multiplier"]))
                entry.update(multiplier=best["multiplier"], point=best["point"],
                             sets=best["value"], cost_s=best["cost_s"], err_max=best["err_max"],
                             saving=1.0 - best["cost_s"] / ref["cost_s"] if ref["cost_s"]
                             else math.nan)
            if math.isfinite(floor) and floor > tolerance:
                entry["warning"] = (f"the noise floor {floor:.3g} exceeds the tolerance "
                                    f"{tolerance:g}: within or outside it is chance here")
            knobs[knob] = entry
        sets = [s for e in knobs.values() if e.get("sets") not in (None, "scene")
                for s in e["sets"].split(";")]
        out[pair] = {"knobs": knobs, "combined_sets": sets}
    return out


# ------------------------------------------------------------------ outputs -------------

def write_outputs(out: Path, meta: dict, points, ladders, final: bool = False) -> dict:
    table = rows(points, ladders, out, meta["min_samples"], meta["metrics"], meta["cost"],
                 meta["target_error"])
    floors = noise_floors(table, meta["metrics"])
    rec = recommend(table, floors, meta["tolerance"])
    modes = mode_comparison(table, meta["target_error"])
    sett = settings(table, meta["target_error"])
    record = {**meta, "rows": table, "noise_floors": floors, "recommendation": rec,
              "modes": modes, "settings": sett}
    atomic_write_text(out / "tradeoff.csv", csv_text(table))
    if sett:
        from ..output.rundir import table_text
        cols = list(sett[0])
        atomic_write_text(out / "settings.csv", table_text(
            {c: np.array([s[c] for s in sett], dtype=object if isinstance(sett[0][c], str)
                         else float) for c in cols}))
    atomic_write_json(out / "columns.json", {"tradeoff.csv": {c: UNITS.get(c, "")
                                                              for c in CSV_COLUMNS}})
    atomic_write_json(out / "tradeoff.json", record)
    if final:
        atomic_write_text(out / "recommendation.md", markdown(meta, table, floors, rec, modes,
                                                              sett))
        if any(r["status"] == "ok" for r in table):
            from ..output.figures import plain
            from ..output.tradeoff_figure import pareto_chart
            pareto_chart(out / "tradeoff.png", table, floors, meta["tolerance"],
                         meta["metrics"], title=f"sandflow tradeoff {plain(meta['scene'])}",
                         cost_label=COST_LABEL[meta["cost"]],
                         target_error=meta["target_error"], modes=modes)
    return record


# ------------------------------------------------------------------ run -----------------

def _estimated_cost(scene) -> float:
    """Grain-steps of one DEM stage (to start the longest points first)."""
    from ..scene.derived import contact_parameters
    if not scene.has_grains:
        return 0.0
    return scene.bed.grains * scene.dem.max_time / contact_parameters(scene).time_step_s



def tradeoff(scene_ref, out, sets=(), *, pairs: str = "native/native",
             knobs=None, ladders=(), tolerance: float = 0.1, metrics=METRICS,
             noise_seeds: int = 1, workers: int = 2, cap_iterations: int = 20,
             min_samples: float = 1000.0, cost: str = "cpu", target_error: float = 0.1,
             quiet: bool = False, seeds: int = 1, from_runs=()) -> dict:
    """Run the ladders into ``out`` and write its tables, chart and recommendation; return
    the record written to tradeoff.json. SceneError only if the tradeoff cannot start.
    ``knobs`` None: every knob of the scene's coupling mode (default_knobs)."""
    t0 = time.monotonic()
    say = (lambda *_: None) if quiet else (lambda msg: print(msg, flush=True))
    if not (math.isfinite(tolerance) and tolerance > 0):
        raise SceneError(f"--tolerance {tolerance}: must be > 0", "--tolerance", tolerance)
    if not (math.isfinite(target_error) and target_error > 0):
        raise SceneError(f"--target-error {target_error}: must be > 0 (a fraction of the "
                         "flux, e.g. 0.1)", "--target-error", target_error)
    for name, v, lo in (("--workers", workers, 1), ("--noise-seeds", noise_seeds, 0),
                        ("--cap-iterations", cap_iterations, 0), ("--seeds", seeds, 1)):
        if int(v) != v or v < lo:
            raise SceneError(f"{name} {v}: a whole number >= {lo}", name, v)
    from_runs = [str(Path(r).expanduser().resolve()) for r in from_runs]
    if from_runs and len(from_runs) < max(int(seeds), int(noise_seeds) + 1):
        raise SceneError(f"--from: {len(from_runs)} states for {max(seeds, noise_seeds + 1)} "
                         "pours of each setting; give one per pour (two pours from one "
                         "state would be the same run)", "--from", ",".join(from_runs))
    for r in from_runs:
        if not (Path(r) / "state" / "meta.json").is_file():
            raise SceneError(f"--from {r}: no saved final state (state/meta.json): not a "
                             "finished run", "--from", r)
    if cost not in COST_LABEL:
        raise SceneError(f"--cost {cost}: cpu or wall", "--cost", cost)
    metrics = tuple(metrics)
    if not metrics or any(m not in METRICS for m in metrics):
        raise SceneError(f"--metrics {','.join(metrics)}: choose from {', '.join(METRICS)}",
                         "--metrics", ",".join(metrics))
    pair_list = parse_pairs(pairs)
    ref = str(scene_ref)
    if ref not in BUILTIN:
        ref = str(Path(ref).expanduser().resolve())
    out = Path(out).expanduser().resolve()
    fixed = ["output.figures=false"] + ([f"coupling.max_iterations={cap_iterations}"]
                                        if cap_iterations else [])
    base_sets = fixed + list(sets)       # the user's --set come later and win
    scene = load(ref, base_sets)
    mode = scene.coupling.mode
    knobs = default_knobs(mode) if knobs is None else tuple(knobs)
    lad = parse_ladders(list(knobs), list(ladders))
    check_knobs(knobs, mode)
    if not scene.has_grains:
        raise SceneError("tradeoff: the scene has no grains (bed.grains = 0); the ladders "
                         "measure a coupled run", "bed.grains", 0)
    check_batch_out(out, "tradeoff")
    points = plan(scene, pair_list, lad, base_sets, noise_seeds, modes=MODE_KNOB in knobs,
                  seeds=seeds, from_runs=from_runs)
    todo, estimate = [], {}
    for pt in points:
        fluid, dem = pt.pair.split("/")
        try:
            sc = load(ref, list(pt.overrides))
        except SceneError as exc:
            pt.status, pt.error = "failed", f"SceneError: {exc}"
            continue
        done = finished(point_dir(out, pt), dumps(sc), fluid, dem)
        if done is not None:
            pt.status, pt.resumed, pt.summary = "ok", True, done
            pt.cpu_s = _stored_cpu(point_dir(out, pt))
        else:
            todo.append(pt)
            estimate[id(pt)] = _estimated_cost(sc)
    todo.sort(key=lambda p: -estimate[id(p)])   # longest first: the pool finishes together
    capped = load(ref, list(sets)).coupling.max_iterations
    note = ", ".join(
        (["no figures (output.figures = false)"]
         + ([f"coupling.max_iterations = {scene.coupling.max_iterations} (the scene has "
             f"{capped}; the result is the mean of the last coupling.window = "
             f"{scene.coupling.window} iterations either way)"]
            if scene.coupling.max_iterations != capped else [])))
    meta = {"scene": str(scene_ref), "user_sets": list(sets), "fixed_sets": fixed,
            "fixed_note": note, "pairs": [f"{f}/{d}" for f, d in pair_list],
            "ladders": {k: list(v) for k, v in lad.items()},
            "modes_compared": MODE_KNOB in knobs, "target_error": target_error,
            "knob_keys": {k: list(KNOBS[k].keys) for k in lad},
            "reference_multipliers": {k: reference_multiplier(k, v) for k, v in lad.items()},
            "tolerance": tolerance, "metrics": list(metrics), "noise_seeds": noise_seeds,
            "seeds": seeds, "from_runs": from_runs,
            "min_samples": min_samples, "workers": workers,
            "cost": cost, "cost_label": COST_LABEL[cost]}
    out.mkdir(parents=True, exist_ok=True)
    write_outputs(out, meta, points, lad)
    n_bad = sum(p.status == "failed" for p in points)
    say(f"sandflow tradeoff '{scene_ref}' -> {out}: {len(points)} points, {len(todo)} to run, "
        f"{len(points) - len(todo) - n_bad} already done, {n_bad} invalid; {note}")

    def finish(pt: TPoint, rec: dict, i: int) -> None:
        pt.status, pt.error, pt.summary = rec["status"], rec["error"], rec["summary"]
        pt.cpu_s = rec.get("cpu_s")
        s = pt.summary
        tail = (f"flux {s.get('flux_kg_per_m_s', math.nan):.4g} kg/(m s), "
                f"{s.get('wall_time_s', math.nan):.0f} s wall, {pt.cpu_s:.0f} s CPU"
                if pt.status == "ok" else pt.error.splitlines()[0] if pt.error else "")
        say(f"  [{i}/{len(todo)}] {pt.pair} {pt.name}: {pt.status} {tail}")
        write_outputs(out, meta, points, lad)

    def args(pt):
        fluid, dem = pt.pair.split("/")
        return ref, str(point_dir(out, pt)), pt.overrides, fluid, dem, pt.from_run

    engine = executor(int(workers), None) if todo and workers > 1 else None
    run_all(engine, todo, run_point_timed, args, finish)
    meta["wall_time_s"] = time.monotonic() - t0
    return write_outputs(out, meta, points, lad, final=True)


# ------------------------------------------------------------------ command line --------

def add_arguments(p) -> None:
    """The ``sandflow tradeoff`` options (after SCENE and --set)."""
    p.add_argument("--out", required=True, help="tradeoff directory (rerun into it to resume)")
    p.add_argument("--pairs", default="native/native", metavar="FLUID/DEM[,...]",
                   help="backend pairs, e.g. native/native,openfoam/lammps (default native/native)")
    p.add_argument("--knobs", default=None, metavar="KNOB[,...]",
                   help="knobs to ladder (default: every knob of the scene's coupling mode; "
                   f"alternating: {', '.join(default_knobs('alternating'))}; concurrent: "
                   f"{', '.join(default_knobs('concurrent'))}); '{MODE_KNOB}' adds the "
                   "comparison of both coupling modes, 1 + --noise-seeds pours each")
    p.add_argument("--ladder", action="append", default=[], metavar="KNOB=M1,M2[,...]",
                   help="multipliers of the scene's value for one knob (repeatable)")
    p.add_argument("--tolerance", type=float, default=0.1, metavar="REL",
                   help="largest acceptable error for the recommendation (default 0.1)")
    p.add_argument("--metrics", default=",".join(METRICS), metavar="M[,...]",
                   help=f"errors the tolerance applies to (default {','.join(METRICS)})")
    p.add_argument("--noise-seeds", type=int, default=1, metavar="N",
                   help="reruns of each ladder's reference with another pour (default 1; "
                   "0: no noise floor)")
    p.add_argument("--seeds", type=int, default=1, metavar="N",
                   help="pours of every setting (bed.seed + k; default 1): each setting's "
                   "flux as a mean with its error, and its cost per answer (settings.csv)")
    p.add_argument("--from", dest="from_runs", default="", metavar="RUN_DIR[,RUN_DIR...]",
                   help="pour k of every setting starts from the final state of the k-th "
                   "run directory (saturated states: the same starts for every setting; one "
                   "per pour)")
    p.add_argument("--cap-iterations", type=int, default=20, metavar="N",
                   help="coupling.max_iterations of every point (default 20; 0: the scene's)")
    p.add_argument("--min-samples", type=float, default=1000.0, metavar="N",
                   help="grain samples a bin needs in both runs to count in the grain-profile "
                   "error (default 1000)")
    p.add_argument("--target-error", type=float, default=0.1, metavar="REL",
                   help="the standard error, as a fraction of the flux, every point's cost is "
                   "scaled to (cost_at_target_s; default 0.1)")
    p.add_argument("--cost", default="cpu", choices=("cpu", "wall"),
                   help="what a point costs: its process's CPU time (default; the same "
                   "whatever else runs on the machine) or its wall time")
    p.add_argument("--workers", type=int, default=2, help="local worker processes (default 2)")
    p.add_argument("--quiet", action="store_true", help="no progress lines")


def main(args) -> int:
    """``sandflow tradeoff``: exit 0, or 3 if any point failed (the outputs are written)."""
    import sys
    split = lambda s: [x.strip() for x in s.split(",") if x.strip()]  # noqa: E731
    rec = tradeoff(args.scene, args.out, args.overrides, pairs=args.pairs,
                   knobs=None if args.knobs is None else split(args.knobs),
                   ladders=args.ladder, tolerance=args.tolerance,
                   metrics=split(args.metrics), noise_seeds=args.noise_seeds,
                   workers=args.workers, cap_iterations=args.cap_iterations,
                   min_samples=args.min_samples, cost=args.cost,
                   target_error=args.target_error, quiet=args.quiet, seeds=args.seeds,
                   from_runs=split(args.from_runs))
    failed = {(r["pair"], r["point"]): r for r in rec["rows"] if r["status"] != "ok"}
    if not args.quiet:
        print(f"tradeoff: {len(rec['rows'])} rows in {rec['wall_time_s']:.0f} s; see "
              f"{args.out}/recommendation.md")
    for r in failed.values():
        print(f"sandflow: point {r['pair']} {r['point']} failed: {r['error']}", file=sys.stderr)
    return 3 if failed else 0
