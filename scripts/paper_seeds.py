"""The paper's run over seeds (issue 36): `sandflow run paper` from rest, the defaults, one
pour per seed, one after the other; then a table of what they gave.

    .venv/bin/python scripts/paper_seeds.py run [--seeds 1,2,3,4,5] [--out runs/paper_seeds]
                                                [--set KEY=VALUE ...]
    .venv/bin/python scripts/paper_seeds.py report [--out runs/paper_seeds]
                                                   [--archive docs/data/paper_seeds]

``run`` starts each seed as ``sandflow run paper --out OUT/seed_K --set bed.seed=K`` with
no saturated start (``SANDFLOW_STATE_CACHE=off``: from rest, as the issue asks) and the
machine otherwise as it is; a seed that finished is skipped, one that was stopped
continues with ``--resume`` (the study is resumable: rerun the same command). Each run's
own wall and CPU time are in its summary.json.

``report`` prints one JSON document: per seed the verdict, flux +- standard error, its
relative error, u*, wall and CPU time, grain-steps and the asleep share, and over the seeds
how many converged, the median wall time, the seeds' mean flux with the standard error of
that mean, and its difference from ``quick`` at the same u* (``quick_reference()``: every
archived seed of quick's defaults from its shipped state; and ``quick_walk_reference()``,
the same defaults from four other saturated states) in combined standard errors; and
whether the runs' own
errors hold the seeds' scatter (chi^2 per degree of freedom about their weighted mean). ``--archive DIR`` copies each seed's summary.json, history.csv, scene.toml and the
profiles' figures/*.csv (not the snapshot's, not the PNGs, not the states) into DIR/seed_K
and writes DIR/report.json.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: quick at u* = 0.6 m/s with its defaults, every archived seed run from the shipped saturated
#: state: scripts/bench/bench_cost.py --seeds 4 (docs/data/bench_cost/new) and
#: scripts/studies/seed_fluxes.py (docs/data/threshold_quick/flux_u06.json, "defaults"), the
#: same scene (their scene.toml differ only in keys added since, off by default)
QUICK_SOURCES = (ROOT / "docs/data/bench_cost/new", ROOT / "docs/data/threshold_quick/flux_u06.json")
#: quick's defaults (148 N/m, 7 steps per contact) from the archived walk's four saturated
#: states instead (the knob study's spc7 pours, 0.5 s discarded: docs/tradeoff.md)
QUICK_WALK_STATES = (ROOT / "docs/data/knobs/runs.tar.xz", [f"spc7_s{k}" for k in (1, 2, 3, 4)])


def _reference(q: list, source: str) -> dict:
    return {"flux_kg_per_m_s": statistics.fmean(q),
            "flux_std_error_kg_per_m_s": statistics.stdev(q) / math.sqrt(len(q)),
            "seeds": len(q), "source": source}


def quick_reference() -> dict:
    """quick's flux at u* = 0.6 m/s: the mean of every archived seed (QUICK_SOURCES) and its
    standard error from their scatter (sd / sqrt n), kg/(m s)."""
    q = [json.loads(f.read_text())["flux_kg_per_m_s"]
         for f in sorted(QUICK_SOURCES[0].glob("seed_*/summary.json"))]
    rec = json.loads(QUICK_SOURCES[1].read_text())
    q += [r["flux_kg_per_m_s"] for s in rec["settings"] if s["setting"] == "defaults"
          for r in s["runs"]]
    return _reference(q, "quick at u* = 0.6 m/s, its defaults, from the shipped saturated "
                         "state: docs/data/bench_cost/new (4 seeds) and docs/data/"
                         "threshold_quick/flux_u06.json (defaults, 4 seeds), 2026-12-22")


def quick_walk_reference() -> dict:
    """quick's flux at u* = 0.6 m/s with the same defaults from four other saturated states
    (QUICK_WALK_STATES): runs started from one state may share its slow deviations."""
    import tarfile
    with tarfile.open(QUICK_WALK_STATES[0]) as t:
        q = [json.load(t.extractfile(f"{name}/summary.json"))["flux_kg_per_m_s"]
             for name in QUICK_WALK_STATES[1]]
    return _reference(q, "quick at u* = 0.6 m/s, its defaults, from the archived walk's four "
                         "saturated states: docs/data/knobs/runs.tar.xz spc7_s1..4, 2026-12-22")


def _finished(d: Path) -> bool:
    s = d / "summary.json"
    if not s.is_file():
        return False
    return not json.loads(s.read_text()).get("reason", "").startswith("failed")


def run(args) -> int:
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    env = {**os.environ, "SANDFLOW_STATE_CACHE": "off"}
    for k in args.seeds:
        d = out / f"seed_{k}"
        if _finished(d):
            print(f"seed {k}: finished before, skipped", flush=True)
            continue
        cmd = [sys.executable, "-m", "harness", "run", "paper", "--out", str(d),
               "--set", f"bed.seed={k}"]
        for s in args.sets:
            cmd += ["--set", s]
        cmd.append("--resume" if (d / "stages").is_dir() else "--force")
        print(f"seed {k}: {' '.join(cmd[2:])}", flush=True)
        with open(out / f"seed_{k}.log", "a") as log:
            rc = subprocess.run(cmd, cwd=ROOT, env=env, stdout=log,
                                stderr=subprocess.STDOUT).returncode
        print(f"seed {k}: exit {rc} (log {out / f'seed_{k}.log'})", flush=True)
        if rc not in (0, 4):      # 4: no result (died out, a cap): a finding, not a failure
            return rc
    return 0


def _row(d: Path) -> dict:
    s = json.loads((d / "summary.json").read_text())
    q, se = s.get("flux_kg_per_m_s"), s.get("flux_std_error_kg_per_m_s")
    work = s.get("dem_work") or {}
    return {"seed": int(d.name.split("_")[1]), "converged": s.get("converged"),
            "reason": s.get("reason"), "flux_kg_per_m_s": q,
            "flux_std_error_kg_per_m_s": se,
            "relative_error": se / q if q and se is not None else None,
            # runs made before summarise's fallback: a failed final fit left None here
            "u_star_m_per_s": s.get("u_star_m_per_s") if s.get("u_star_m_per_s") is not None
            else (s.get("uncertainty") or {}).get("u_star_mean_m_per_s"),
            "wall_time_s": s.get("wall_time_s"), "cpu_time_s": s.get("cpu_time_s"),
            "cost_per_answer_cpu_s": s.get("cost_per_answer_cpu_s"),
            "grain_steps": work.get("grain_steps"), "asleep_share": work.get("asleep_share"),
            "copies": (s.get("uncertainty") or {}).get("copies"),
            "window_s": (s.get("uncertainty") or {}).get("window_s"),
            "profile_batches": s.get("profile_batches")}


def report(args) -> int:
    out = Path(args.out)
    dirs = sorted((d for d in out.glob("seed_*") if d.is_dir() and _finished(d)),
                  key=lambda d: int(d.name.split("_")[1]))
    rows = [_row(d) for d in dirs]
    ok = [r for r in rows if r["converged"]]
    res = {"scene": "paper", "seeds": len(rows), "converged": len(ok), "rows": rows,
           "quick_reference": quick_reference(),
           "quick_walk_states_reference": quick_walk_reference()}
    if rows:
        res["median_wall_time_s"] = statistics.median(r["wall_time_s"] for r in rows)
        res["median_cpu_time_s"] = statistics.median(r["cpu_time_s"] for r in rows)
    if ok:
        q = [r["flux_kg_per_m_s"] for r in ok]
        mean = statistics.fmean(q)
        # the error of the seeds' mean: their scatter if there are several, else the one
        # run's own error
        se = (statistics.stdev(q) / math.sqrt(len(q)) if len(q) > 1
              else ok[0]["flux_std_error_kg_per_m_s"])
        def z(ref):
            return (mean - ref["flux_kg_per_m_s"]) / math.hypot(
                se, ref["flux_std_error_kg_per_m_s"])
        res.update(mean_flux_kg_per_m_s=mean, mean_flux_std_error_kg_per_m_s=se,
                   z_vs_quick=z(res["quick_reference"]),
                   z_vs_quick_walk_states=z(res["quick_walk_states_reference"]))
        # do the runs' own errors hold the scatter between seeds? chi^2 per degree of
        # freedom about the inverse-variance mean, and its p (harness.studies.fluxlaw)
        from harness.studies.fluxlaw import seed_statistics
        st = seed_statistics(q, [r["flux_std_error_kg_per_m_s"] for r in ok])
        res.update(seeds_chi2_per_dof=st["seeds_chi2_per_dof"],
                   seeds_consistency_p=st["seeds_consistency_p"])
    text = json.dumps(res, indent=1)
    print(text)
    if args.archive:
        arch = Path(args.archive)
        for d in dirs:
            dest = arch / d.name
            (dest / "figures").mkdir(parents=True, exist_ok=True)
            for name in ("summary.json", "history.csv", "scene.toml"):
                if (d / name).is_file():
                    shutil.copy2(d / name, dest / name)
            for f in (d / "figures").glob("*.csv"):
                if f.name != "fig2_snapshot.csv":   # 20000 grains' positions: 1.4 MB each
                    shutil.copy2(f, dest / "figures" / f.name)
        (arch / "report.json").write_text(text + "\n")
    return 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run")
    r.add_argument("--seeds", type=lambda t: [int(x) for x in t.split(",")],
                   default=[1, 2, 3, 4, 5])
    r.add_argument("--out", default="runs/paper_seeds")
    r.add_argument("--set", dest="sets", action="append", default=[])
    q = sub.add_parser("report")
    q.add_argument("--out", default="runs/paper_seeds")
    q.add_argument("--archive", default=None)
    args = p.parse_args(argv)
    return run(args) if args.command == "run" else report(args)


if __name__ == "__main__":
    sys.exit(main())
