"""The product scripts behind the documented numbers (issue 40, item 4), run on the runs
archived in docs/data and held to what those runs' own files say, computed here a second
way: the threshold table, the paper study's report and figures, and the fingerprints that
show a refactoring changed no number."""
from __future__ import annotations

import csv
import json
import math
import shutil
import statistics
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "docs" / "data"


def _script(name: str, *args, cwd=None) -> str:
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / name), *map(str, args)],
                       capture_output=True, text=True, cwd=cwd or ROOT, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    return r.stdout


def test_threshold_table_gives_each_threshold_and_its_shift_with_the_combined_error():
    dirs = [DATA / "threshold_quick" / n for n in ("width4_T4", "width4_T4_e07", "width4_T4_roll01")]
    rows = [line for line in _script("threshold_table.py", *dirs, "--markdown").splitlines()
            if line.startswith("| ") and not line.startswith("| setting") and "---" not in line]
    assert len(rows) == 3
    recs = [json.loads((d / "threshold.json").read_text())["threshold"] for d in dirs]
    base = recs[0]
    for line, rec in zip(rows, recs):
        cells = [c.strip() for c in line.strip("|").split("|")]
        assert cells[4] == f"{rec['u_star_m_per_s']:.3f} +- {rec['std_error_m_per_s']:.3f}", cells
        if rec is base:
            assert cells[5] == "-" and cells[6] == "-"
            continue
        shift = rec["u_star_m_per_s"] - base["u_star_m_per_s"]
        err = math.hypot(rec["std_error_m_per_s"], base["std_error_m_per_s"])
        assert cells[5] == f"{shift:+.3f} +- {err:.3f}".lstrip("+"), cells
        assert float(cells[6]) == pytest.approx(shift / err, abs=0.051)


def test_paper_seeds_report_pools_the_archived_seeds(tmp_path):
    runs = tmp_path / "paper_seeds"
    shutil.copytree(DATA / "paper_seeds", runs)
    rep = json.loads(_script("paper_seeds.py", "report", "--out", runs))
    summaries = [json.loads((d / "summary.json").read_text())
                 for d in sorted(runs.glob("seed_*"))]
    q = [s["flux_kg_per_m_s"] for s in summaries]
    assert rep["seeds"] == len(summaries) == 5
    assert rep["converged"] == sum(bool(s["converged"]) for s in summaries)
    assert rep["mean_flux_kg_per_m_s"] == pytest.approx(statistics.fmean(q), rel=1e-12)
    assert rep["mean_flux_std_error_kg_per_m_s"] == pytest.approx(
        statistics.stdev(q) / math.sqrt(len(q)), rel=1e-9)
    assert rep["median_wall_time_s"] == pytest.approx(
        statistics.median(s["wall_time_s"] for s in summaries), rel=1e-12)
    ref = rep["quick_reference"]
    # quick's reference: every archived seed of its defaults at 0.6 m/s, pooled
    quick = [json.loads(f.read_text())["flux_kg_per_m_s"]
             for f in (DATA / "bench_cost" / "new").glob("seed_*/summary.json")]
    quick += [r["flux_kg_per_m_s"] for s in json.loads(
        (DATA / "threshold_quick" / "flux_u06.json").read_text())["settings"]
        if s["setting"] == "defaults" for r in s["runs"]]
    assert ref["seeds"] == len(quick) == 8
    assert ref["flux_kg_per_m_s"] == pytest.approx(statistics.fmean(quick), rel=1e-12)
    assert ref["flux_std_error_kg_per_m_s"] == pytest.approx(
        statistics.stdev(quick) / math.sqrt(8), rel=1e-12)
    # and from four other saturated states (the knob study's pours at quick's defaults)
    import tarfile
    with tarfile.open(DATA / "knobs" / "runs.tar.xz") as t:
        walk = [json.load(t.extractfile(f"spc7_s{k}/summary.json"))["flux_kg_per_m_s"]
                for k in (1, 2, 3, 4)]
    wref = rep["quick_walk_states_reference"]
    assert wref["flux_kg_per_m_s"] == pytest.approx(statistics.fmean(walk), rel=1e-12)
    assert rep["z_vs_quick_walk_states"] == pytest.approx(
        (rep["mean_flux_kg_per_m_s"] - wref["flux_kg_per_m_s"])
        / math.hypot(rep["mean_flux_std_error_kg_per_m_s"], wref["flux_std_error_kg_per_m_s"]))
    # the seeds against their own errors
    mu = sum(qi / s["flux_std_error_kg_per_m_s"] ** 2 for qi, s in zip(q, summaries)) \
        / sum(1 / s["flux_std_error_kg_per_m_s"] ** 2 for s in summaries)
    chi2 = sum((qi - mu) ** 2 / s["flux_std_error_kg_per_m_s"] ** 2 for qi, s in zip(q, summaries))
    assert rep["seeds_chi2_per_dof"] == pytest.approx(chi2 / 4, rel=1e-9)
    assert rep["z_vs_quick"] == pytest.approx(
        (rep["mean_flux_kg_per_m_s"] - ref["flux_kg_per_m_s"])
        / math.hypot(rep["mean_flux_std_error_kg_per_m_s"], ref["flux_std_error_kg_per_m_s"]))


def _column(path: Path, name: str) -> list[float]:
    with open(path) as f:
        return [float(r[name]) for r in csv.DictReader(f)]


def test_paper_figures_finds_each_seed_s_collision_peak_and_stress_maximum():
    table = _script("paper_figures.py", "--seeds-dir", DATA / "paper_seeds")
    cells = {line.split("|")[1].strip(): [c.strip() for c in line.strip("|").split("|")]
             for line in table.splitlines() if line.startswith("| fig")}
    seeds = sorted((DATA / "paper_seeds").glob("seed_*"))
    for feature, csv_name, column in (("fig5: collision peak at y/d", "fig5_collisions.csv",
                                       "collision_rate"),
                                      ("fig1: stress maximum at y/d", "fig1_wind.csv",
                                       "reynolds_stress")):
        each = [float(v) for v in cells[feature][2].split(",")]
        want = []
        for d in seeds:
            f = d / "figures" / csv_name
            y, v = _column(f, "y_over_d"), _column(f, column)
            want.append(y[max(range(len(v)), key=v.__getitem__)])
        # (printed to 3 significant digits)
        assert each == pytest.approx(want, rel=5e-3, abs=0.01), (feature, each, want)
        mean, se = (float(x) for x in cells[feature][1].split("+-"))
        assert mean == pytest.approx(statistics.fmean(want), rel=0.01, abs=0.01)
        # (the error printed to 2 significant digits)
        assert se == pytest.approx(statistics.stdev(want) / math.sqrt(len(want)), rel=0.05)


def test_run_fingerprint_ignores_times_and_sees_a_changed_number(tmp_path):
    a, b, c = (tmp_path / n for n in "abc")
    for d in (a, b, c):
        shutil.copytree(DATA / "paper_seeds" / "seed_3", d)
    # b: only what is not a result differs (times)
    s = json.loads((b / "summary.json").read_text())
    s["wall_time_s"], s["cpu_time_s"] = 1.0, 2.0
    (b / "summary.json").write_text(json.dumps(s))
    # c: one digit of one flux in the history
    lines = (c / "history.csv").read_text().splitlines()
    head = lines[0].split(",")
    col = next(i for i, h in enumerate(head) if h.startswith("flux"))
    row = lines[-1].split(",")
    row[col] = repr(float(row[col]) * (1 + 1e-12))
    lines[-1] = ",".join(row)
    (c / "history.csv").write_text("\n".join(lines) + "\n")

    def prints(d: Path) -> dict:
        rec = json.loads(_script("run_fingerprint.py", d))
        assert rec.pop("run") == str(d) and rec["history.csv"] and rec["summary.json"]
        return rec

    fa, fb, fc = prints(a), prints(b), prints(c)
    assert fa == fb
    assert fa != fc
