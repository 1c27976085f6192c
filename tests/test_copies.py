"""One answer on every core: copies of a concurrent run pooled into one flux
(harness/coupling/copies.py), and saturated starts (harness/coupling/saturated.py)."""
from __future__ import annotations

import json
import math
import os
import signal
import time
from pathlib import Path

import numpy as np
import pytest

from reference import TINY_CONCURRENT, exit_code_of
from harness.analysis import timeseries as ts
from harness.cli import main
from harness.coupling import saturated
from harness.scene import load
from killing import run_until

TINY = TINY_CONCURRENT + ["coupling.max_time=0.3", "coupling.saturated_spin_up=0.03",
                          "output.figures=false"]


def _sets(items):
    return [a for s in items for a in ("--set", s)]


def _ar1(rng, n, phi=0.8, mean=10.0):
    x, e = np.zeros(n), rng.standard_normal(n)
    for i in range(1, n):
        x[i] = phi * x[i - 1] + e[i]
    return x + mean


# ------------------------------------------------------------------ pooled statistics

def test_pooled_copies_give_the_error_of_one_long_series():
    rng = np.random.default_rng(3)
    a, b = _ar1(rng, 4000), _ar1(rng, 4000)
    p = ts.pooled([a, b])
    whole = ts.mean_error(np.concatenate([a, b]))
    assert p["mean"] == pytest.approx(np.mean(np.concatenate([a, b])))
    # AR(1), phi 0.8: tau_int = (1 + phi) / (2 (1 - phi)) = 4.5 samples
    assert p["tau_int"] == pytest.approx(4.5, rel=0.25)
    assert p["std_error"] == pytest.approx(whole["std_error"], rel=0.2)
    # true error of the mean of 8000 samples: sd sqrt(2 tau / n), sd = 1 / sqrt(1 - phi^2)
    assert p["std_error"] == pytest.approx(math.sqrt(2 * 4.5 / 8000) / 0.6, rel=0.25)
    assert p["chi2_per_dof"] < 5 and p["consistency_p"] > 1e-3


def test_pooled_flags_copies_that_disagree():
    rng = np.random.default_rng(4)
    p = ts.pooled([_ar1(rng, 2000), _ar1(rng, 2000, mean=12.0)])
    assert p["chi2_per_dof"] > 50 and p["consistency_p"] < 1e-6


def test_pooled_short_copies_estimate_tau_less_biased_than_each_alone():
    """A short series alone estimates tau low (its own mean absorbs part of each
    excursion); the pooled estimate, about the pooled mean, is closer to the truth (4.5
    samples for this AR(1) process): over 20 draws of 10 copies of 100 samples."""
    rng = np.random.default_rng(5)
    pooled_tau, alone_tau = [], []
    for _ in range(20):
        copies = [_ar1(rng, 100) for _ in range(10)]
        pooled_tau.append(ts.pooled(copies)["tau_int"])
        alone_tau.append(np.mean([ts.mean_error(x)["tau_int"] for x in copies]))
    assert abs(np.mean(pooled_tau) - 4.5) < abs(np.mean(alone_tau) - 4.5)
    assert np.mean(pooled_tau) > 3.6


# ------------------------------------------------------------------ saturated starts

def _converged_like(run_dir: Path, cache: Path, monkeypatch) -> Path:
    """Keep the final state of the run in run_dir as its scene's saturated entry."""
    monkeypatch.setenv("SANDFLOW_STATE_CACHE", str(cache))
    scene = load(str(run_dir / "scene.toml"))
    entry = saturated.store(scene, run_dir, {"converged": True, "flux_kg_per_m_s": 0.1})
    assert entry is not None and saturated.lookup(scene) == entry
    return entry


@pytest.fixture(scope="module")
def source_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("src") / "run"
    assert main(["run", "quick", "--out", str(out), "--quiet", *_sets(TINY)]) == exit_code_of(out)
    return out


def test_a_saturated_start_is_used_recorded_and_resumable(source_run, tmp_path, monkeypatch):
    cache = tmp_path / "cache"
    entry = _converged_like(source_run, cache, monkeypatch)
    out = tmp_path / "sat"
    assert main(["run", "quick", "--out", str(out), "--quiet", *_sets(TINY)]) == exit_code_of(out)
    rec = json.loads((out / "stages" / "start.json").read_text())
    assert rec["saturated"] == str(entry) and rec["from"] is None
    assert rec["spin_up_s"] == pytest.approx(0.03) and rec["launch_grains"] == 0
    assert (out / "stages" / "start" / "meta.json").is_file()
    log = (out / "logs" / "run.log").read_text()
    assert "starting from the saturated state" in log and "spin-up 0.03 s" in log
    s = json.loads((out / "summary.json").read_text())
    # the window opened after the saturated spin-up, not after coupling.spin_up
    assert s["uncertainty"]["window_s"] == pytest.approx(0.3 - 0.03, abs=0.011)
    # another seed starts from the same state with another kick: a different run
    out2 = tmp_path / "sat2"
    assert main(["run", "quick", "--out", str(out2), "--quiet",
                 *_sets(TINY + ["bed.seed=2"])]) == exit_code_of(out2)
    s2 = json.loads((out2 / "summary.json").read_text())
    assert s2["flux_kg_per_m_s"] != s["flux_kg_per_m_s"]
    # the cache gone, a resume still starts from the run's own copy: bit for bit
    import shutil
    shutil.rmtree(cache)
    (out / "summary.json").unlink()
    ck = out / "stages" / "concurrent"
    shutil.rmtree(ck)
    assert main(["run", "quick", "--out", str(out), "--quiet", "--resume",
                 *_sets(TINY)]) == exit_code_of(out)
    assert json.loads((out / "summary.json").read_text())["flux_kg_per_m_s"] == \
        s["flux_kg_per_m_s"]


def test_saturated_starts_off_and_other_scenes_start_from_rest(source_run, tmp_path,
                                                               monkeypatch):
    _converged_like(source_run, tmp_path / "cache", monkeypatch)
    out = tmp_path / "off"
    assert main(["run", "quick", "--out", str(out), "--quiet",
                 *_sets(TINY + ["coupling.saturated_start=false"])]) == exit_code_of(out)
    assert "saturated" not in json.loads((out / "stages" / "start.json").read_text())
    out = tmp_path / "other"   # another u*: another key
    assert main(["run", "quick", "--out", str(out), "--quiet",
                 *_sets(TINY + ["wind.u_star=0.5"])]) == exit_code_of(out)
    assert "saturated" not in json.loads((out / "stages" / "start.json").read_text())


def test_a_cache_entry_that_does_not_fit_its_scene_is_refused(source_run, tmp_path,
                                                              monkeypatch, capsys):
    entry = _converged_like(source_run, tmp_path / "cache", monkeypatch)
    meta = entry / "state" / "meta.json"
    m = json.loads(meta.read_text())
    m["bed.width"] = 2 * m["bed.width"]
    meta.write_text(json.dumps(m))
    assert main(["run", "quick", "--out", str(tmp_path / "bad"), "--quiet",
                 *_sets(TINY)]) == 2
    err = capsys.readouterr().err
    assert "bed.width" in err and str(entry) in err


# ------------------------------------------------------------------ copies

def test_two_copies_pool_into_one_answer(tmp_path):
    out = tmp_path / "two"
    assert main(["run", "quick", "--out", str(out), "--quiet", "--copies", "2",
                 *_sets(TINY)]) == exit_code_of(out)
    s = json.loads((out / "summary.json").read_text())
    u = s["uncertainty"]
    assert u["copies"] == 2 and len(u["copies_flux_kg_per_m_s"]) == 2
    series = []
    for k in range(2):
        ck = json.loads((out / "stages" / "copies" / f"copy_{k}" / "checkpoint.json")
                        .read_text())
        series.append(np.array([r[1] for r in ck["series"] if r[4] > 0]))
    assert not np.array_equal(series[0], series[1])          # the kicks parted them
    want = ts.pooled(series, 0.01)
    assert s["flux_std_error_kg_per_m_s"] == pytest.approx(want["std_error"], rel=1e-9)
    assert u["copies_chi2_per_dof"] == pytest.approx(want["chi2_per_dof"], rel=1e-9)
    # the counted flux of the pooled window is the mean of the copies' samples
    assert s["flux_kg_per_m_s"] == pytest.approx(want["mean"], rel=0.02)
    # the recovered u* pooled the same way, with its error
    us = [np.array([r[3] for r in json.loads((out / "stages" / "copies" / f"copy_{k}" /
                                              "checkpoint.json").read_text())["series"]
                    if r[4] > 0]) for k in range(2)]
    want_u = ts.pooled(us, 0.01)
    assert u["u_star_mean_m_per_s"] == pytest.approx(want_u["mean"], rel=1e-9)
    assert u["u_star_std_error_m_per_s"] == pytest.approx(want_u["std_error"], rel=1e-9)
    assert u["u_star_std_error_m_per_s"] > 0
    assert s["cpu_time_s"] > 0 and s["dem_work"]["copies"] == 2
    assert json.loads((out / "stages" / "machine.json").read_text())["copies"]["n"] == 2
    assert (out / "state" / "meta.json").is_file() and (out / "vtk" / "grains.pvd").is_file()
    pooled = json.loads((out / "stages" / "copies" / "pooled.json").read_text())
    assert pooled["rounds"] and pooled["copies"] == 2


@pytest.mark.parametrize("value", ["0", "-1", "two", "1.5"])
def test_bad_copies_are_refused(tmp_path, capsys, value):
    assert main(["run", "quick", "--out", str(tmp_path / "x"), "--copies", value,
                 *_sets(TINY)]) == 2
    assert "--copies" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_copies_need_the_concurrent_mode(tmp_path, capsys):
    assert main(["run", "quick", "--out", str(tmp_path / "x"), "--copies", "2",
                 *_sets(TINY + ["coupling.mode=alternating"])]) == 2
    assert "concurrent" in capsys.readouterr().err


def test_a_scheduler_that_does_not_answer_is_refused(tmp_path, capsys):
    assert main(["run", "quick", "--out", str(tmp_path / "x"), "--copies", "2",
                 "--scheduler", "tcp://127.0.0.1:9", *_sets(TINY)]) == 2
    assert "no Dask scheduler answers" in capsys.readouterr().err


def test_a_killed_copy_fails_the_run_and_resume_finishes_it(tmp_path):
    out = tmp_path / "kill"
    args = ["run", "quick", "--out", str(out), "--quiet", "--copies", "2",
            *_sets(TINY[:-3] + ["coupling.max_time=0.6", "coupling.saturated_spin_up=0.03",
                                "output.figures=false"])]
    pid1 = out / "stages" / "copies" / "copy_1" / "pid"
    pooled = out / "stages" / "copies" / "pooled.json"

    def ready():
        if not (pid1.is_file() and pooled.is_file()):
            return False
        os.kill(int(pid1.read_text()), signal.SIGKILL)
        return True
    code, err = run_until(args, ready, 0, timeout_s=300)   # signal 0: only the copy killed
    assert code == 3, err
    s = json.loads((out / "summary.json").read_text())
    assert s["reason"].startswith("failed") and "copy 1" in s["reason"]
    assert (out / "stages" / "copies" / "copy_0" / "checkpoint.npz").is_file()
    assert main(args + ["--resume"]) == exit_code_of(out)
    s = json.loads((out / "summary.json").read_text())
    assert s["uncertainty"]["copies"] == 2 and not s["reason"].startswith("failed")
    assert len(s["segments"]) == 2


def test_copies_on_a_dask_local_cluster(tmp_path):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None, host="127.0.0.1") as cluster:
        out = tmp_path / "dask"
        assert main(["run", "quick", "--out", str(out), "--quiet", "--copies", "2",
                     "--scheduler", cluster.scheduler_address, *_sets(TINY)]) == exit_code_of(out)
        s = json.loads((out / "summary.json").read_text())
        assert s["uncertainty"]["copies"] == 2
        assert "Dask" in s["uncertainty"]["where"]
        pids = {int((out / "stages" / "copies" / f"copy_{k}" / "pid").read_text())
                for k in range(2)}
        assert len(pids) == 2 and os.getpid() not in pids


@pytest.mark.slow
def test_copies_on_a_real_scheduler_with_two_workers_on_loopback(tmp_path):
    pytest.importorskip("distributed")
    import socket
    import subprocess
    import sys
    with socket.socket() as sk:
        sk.bind(("127.0.0.1", 0))
        port = sk.getsockname()[1]
    addr = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    bin_dir = Path(sys.executable).parent
    procs = [subprocess.Popen([str(bin_dir / "dask"), "scheduler", "--host", "127.0.0.1",
                               "--port", str(port), "--no-dashboard"], env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        time.sleep(3)
        for _ in range(2):
            procs.append(subprocess.Popen([str(bin_dir / "dask"), "worker", addr,
                                           "--nthreads", "1", "--no-dashboard",
                                           "--host", "127.0.0.1"], env=env,
                                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        from distributed import Client
        with Client(addr, timeout="30s") as c:
            c.wait_for_workers(2, timeout=60)
        out = tmp_path / "real"
        assert main(["run", "quick", "--out", str(out), "--quiet", "--copies", "2",
                     "--scheduler", addr, *_sets(TINY)]) == exit_code_of(out)
        s = json.loads((out / "summary.json").read_text())
        assert s["uncertainty"]["copies"] == 2 and addr in s["uncertainty"]["where"]
    finally:
        for p in procs[::-1]:
            p.terminate()
            p.wait(timeout=30)


def test_quick_ships_a_saturated_state_that_fits_it():
    """scripts/make_saturated.py made it; a default that changes quick's key (its grains,
    slab, bed, sand, air, domain, u* or fluid column) must make it again."""
    from harness.coupling.start import load_start
    from harness.wind.grid import column
    scene = load("quick")
    entry = saturated.SHIPPED / saturated.key(scene)
    assert (entry / "state" / "meta.json").is_file(), "rerun scripts/make_saturated.py quick"
    start = load_start(entry, scene, column(scene))
    assert start.grains.n == scene.bed.grains
    info = json.loads((entry / saturated.ENTRY_FILE).read_text())
    assert info["key"] == saturated.key(scene) and info["flux_kg_per_m_s"] > 0
