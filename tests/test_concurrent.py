"""coupling.mode = "concurrent": the wind column integrated in time beside the DEM.

- the time-stepped column relaxes to the steady solver's answer under frozen sources;
- each exchange hands the wind the drag averaged over that exchange interval;
- a run killed after a block and resumed ends bit-identical to an uninterrupted one, also
  when the kill left checkpoint.json a block behind checkpoint.npz;
- the combinations that cannot run concurrently are refused with exit 2 and the reason;
- a concurrent run writes what an alternating run writes, and the flux's standard error.
"""
from __future__ import annotations

import json
import math
import signal
from pathlib import Path

import numpy as np
import pytest

from reference import TINY_CONCURRENT, exit_code_of
from harness.cli import main
from harness.coupling.concurrent import (CHECKPOINT_DIR, CHECKPOINT_JSON, CHECKPOINT_NPZ,
                                        META_KEY, ConcurrentCoupler, died_out)
from harness.grains.native import NativeDEM
from harness.grains.state_io import DIGEST_KEY
from harness.scene import load
from harness.wind.base import GrainSources
from harness.wind.grid import column
from harness.wind.native import NativeWind
from killing import run_until

DATA = Path(__file__).parent / "data"
TINY = TINY_CONCURRENT + ["coupling.max_time=0.08", "output.figures=false"]


def _sets(items):
    return [a for s in items for a in ("--set", s)]


def _quick_drag() -> GrainSources:
    """The drag sources a converged quick run applied (tests/data)."""
    d = np.load(DATA / "quick_sources.npz")
    return GrainSources(d["applied_beta_per_s"], d["applied_u_p_m_per_s"],
                        d["applied_concentration"])


def test_time_stepped_column_relaxes_to_the_steady_solution():
    """Under the quick run's frozen drag sources, 10 s of backward-Euler steps of 0.05 s
    (inertia scaled above 2 cm) end on the steady Newton solution."""
    scene = load("quick", ["fluid.buoyancy=live"])
    w = NativeWind(scene)
    clear = w.solve(None)
    src = _quick_drag()
    steady = w.solve(src, initial=clear)
    state, scale = clear, w.inertia_scale(0.02)
    first = w.advance(src, state, 0.05, inertia_scale=scale)
    # one step moves it part of the way only (a time step, not a steady solve)
    assert np.max(np.abs(first.U_m_per_s - steady.U_m_per_s)) / steady.U_m_per_s[-1] > 0.1
    for _ in range(200):
        state = w.advance(src, state, 0.05, inertia_scale=scale)
    err = np.max(np.abs(state.U_m_per_s - steady.U_m_per_s)) / steady.U_m_per_s[-1]
    assert err < 1e-4, err
    assert np.max(np.abs(state.k_m2_per_s2 / steady.k_m2_per_s2 - 1.0)) < 1e-3
    assert abs(state.u_star_recovered_m_per_s - steady.u_star_recovered_m_per_s) < 1e-4


def test_unscaled_column_keeps_its_physical_inertia():
    """Without the inertia scaling the top of a 1 m column has barely moved after 1 s:
    the scaling is what makes the spin-up affordable, and it is a choice (a scene key)."""
    scene = load("quick", ["fluid.buoyancy=live"])
    w = NativeWind(scene)
    clear = w.solve(None)
    src = _quick_drag()
    a = b = clear
    for _ in range(20):
        a = w.advance(src, a, 0.05, inertia_scale=w.inertia_scale(None))
        b = w.advance(src, b, 0.05, inertia_scale=w.inertia_scale(0.02))
    drop_a = clear.U_m_per_s[-1] - a.U_m_per_s[-1]
    drop_b = clear.U_m_per_s[-1] - b.U_m_per_s[-1]
    assert drop_a < 0.05 * drop_b, (drop_a, drop_b)


class _SpyDEM(NativeDEM):
    def __init__(self, *a, **k):
        super().__init__(*a, **k)
        self.exchanges = []

    def run_interval(self, wind, duration_s, accumulators):
        info = super().run_interval(wind, duration_s, accumulators)
        ex = accumulators[1]
        self.exchanges.append((ex.sources(), ex.samples, info))
        return info


class _SpyWind(NativeWind):
    def __init__(self, *a, **k):
        super().__init__(*a, **k)
        self.given = []

    def advance(self, sources, state, dt_s, **kw):
        self.given.append((sources, dt_s))
        return super().advance(sources, state, dt_s, **kw)


def test_each_exchange_passes_the_interval_averaged_drag():
    scene = load("quick", TINY)
    col = column(scene)
    wind, grains = _SpyWind(scene), _SpyDEM(scene, col)
    res = ConcurrentCoupler(scene, wind, grains).run()
    n = len(grains.exchanges)
    assert n > 4 and len(wind.given) > n     # the last calls relax the window's mean drag
    every = scene.dem.sample_every * grains.cp.time_step_s
    for (src, samples, info), (given, dt) in zip(grains.exchanges, wind.given[:n]):
        assert given is not None and np.array_equal(given.beta_per_s, src.beta_per_s)
        assert np.array_equal(given.u_p_m_per_s, src.u_p_m_per_s)
        assert dt == info["time_s"]
        # the exchange's accumulator holds that interval's samples and only those
        assert samples == round(info["time_s"] / every) >= 1
    assert any(np.any(s.beta_per_s > 0) for s, _ in wind.given)
    assert res.stage is not None and math.isfinite(res.stage.stats.flux_kg_per_m_s)
    # blocks of 4 exchanges (0.01 s / 0.0025 s) until 0.08 s
    span = grains.exchanges[0][2]["time_s"]
    assert n == 4 * res.iterations == 4 * math.ceil(0.08 / (4 * span) - 1e-9)


def _numbers(summary: dict) -> dict:
    return {k: summary[k] for k in ("flux_kg_per_m_s", "u_star_m_per_s", "coupling_iterations",
                                    "converged", "reason", "wind", "grains",
                                    "flux_std_error_kg_per_m_s")}


@pytest.mark.parametrize("damage", ["stale json", "record only in json"])
def test_concurrent_run_resumed_after_a_kill_is_bit_identical(tmp_path, damage):
    """Killed and resumed, a run ends as an uninterrupted one, bit for bit: when the kill
    left checkpoint.json a block behind checkpoint.npz (the resume goes by the record in
    the .npz), and from a checkpoint of the format before that record was kept there (the
    walks carried in docs/data hold such checkpoints)."""
    sets = _sets(TINY + ["coupling.max_time=0.12"])
    straight = tmp_path / "straight"
    assert main(["run", "quick", "--out", str(straight), "--quiet", *sets]) == exit_code_of(straight)
    out = tmp_path / "killed"
    marker = out / CHECKPOINT_DIR / CHECKPOINT_JSON
    rc, _ = run_until(["run", "quick", "--out", str(out), "--quiet", *sets],
                      lambda: marker.exists() and json.loads(marker.read_text())["block"] >= 4,
                      signal.SIGKILL)
    assert rc == -signal.SIGKILL
    assert not (out / "summary.json").exists()
    meta = json.loads(marker.read_text())
    if damage == "stale json":
        stale = dict(meta, block=meta["block"] - 1, t_s=meta["t_s"] - 0.01,
                     series=meta["series"][:-1], steps=meta["steps"] // 2)
        marker.write_text(json.dumps(stale))
    else:
        npz = marker.with_name(CHECKPOINT_NPZ)
        with np.load(npz, allow_pickle=False) as z:   # the format before records and
            arrays = {k: z[k] for k in z.files if k not in (META_KEY, DIGEST_KEY)}  # digests
        assert len(arrays) == len(z.files) - 2
        with open(npz, "wb") as fh:
            np.savez(fh, **arrays)
    assert main(["run", "quick", "--out", str(out), "--quiet", "--resume", *sets]) == exit_code_of(out)
    a = json.loads((straight / "summary.json").read_text())
    b = json.loads((out / "summary.json").read_text())
    assert _numbers(a) == _numbers(b)
    for name in ("grain_profile.csv", "wind_profile.csv"):
        assert (straight / name).read_text() == (out / name).read_text()


def test_concurrent_run_writes_a_full_run_directory(tmp_path):
    out = tmp_path / "run"
    sets = _sets([s for s in TINY if not s.startswith("output.")] + ["output.figures=true",
                                                                    "output.snapshot_interval=0.01"])
    assert main(["run", "quick", "--out", str(out), "--quiet", *sets]) == exit_code_of(out)
    s = json.loads((out / "summary.json").read_text())
    assert s["coupling_mode"] == "concurrent"
    assert s["flux_std_error_kg_per_m_s"] is not None and s["flux_std_error_kg_per_m_s"] >= 0
    blocks = s["coupling_iterations"]
    hist = (out / "history.csv").read_text().splitlines()
    assert len(hist) == 1 + 1 + blocks     # header, the clear wind, the blocks
    assert "time_s" in hist[0]
    assert blocks >= 8
    block_s = s["uncertainty"]["series_step_s"]
    rows = [dict(zip(hist[0].split(","), r.split(",")))
            for r in (out / "history.csv").read_text().splitlines()[1:]]
    in_window = sum(float(r["dem_converged"]) for r in rows)
    assert 4 <= in_window < blocks
    assert s["uncertainty"]["window_s"] == pytest.approx(block_s * in_window, rel=1e-9)
    for name in ("wind_profile.csv", "grain_profile.csv", "history.csv", "figures/convergence.png",
                 "vtk/grains.pvd", "vtk/wind.pvd"):
        assert (out / name).exists(), name



@pytest.mark.openfoam
def test_a_burst_decaying_to_a_steady_flux_is_not_an_extinction():
    """The stability map's 0.2 s exchange: a burst of 8 kg/(m s), then decay towards the
    steady ~0.04 kg/(m s) (u* = 0.6 m/s, Owen 0.046). Its last second, 0.06 kg/(m s), is
    below 1 % of the peak, but not of Owen's flux: running. The same burst falling to
    1e-5 kg/(m s) (no grain in flight) is an extinction, and so is any flux falling to
    1e-4 of its peak below the threshold u*, where Owen's law gives 0."""
    block = 0.2
    burst = np.array([4.7, 8.2, 7.3, 6.3, 5.0, 3.9, 2.8, 1.9, 1.1, 0.63, 0.38, 0.22, 0.13])
    alive = np.concatenate([burst, [0.08, 0.06, 0.05, 0.05, 0.04]])
    assert died_out(alive, alive[8:], block, 0.046, 0.6) is None
    dead = np.concatenate([burst, [1e-5] * 5])
    why = died_out(dead, dead[8:], block, 0.046, 0.6)
    assert why is not None and "Owen" in why
    low = np.array([0.01, 0.004, 1e-6, 1e-6, 1e-6, 1e-6, 1e-6, 1e-6])
    why = died_out(low, low[2:], block, 0.0, 0.2)
    assert why is not None and "peak" in why
    assert died_out(low[:3], low[2:3], block, 0.0, 0.2) is None     # under a second


def test_concurrent_with_openfoam_is_refused(tmp_path, capsys):
    code = main(["run", "quick", "--out", str(tmp_path / "r"), "--fluid", "openfoam",
                 *_sets(TINY)])
    assert code == 2
    err = capsys.readouterr().err
    assert "coupling.mode = 'concurrent'" in err and "transient OpenFOAM case" in err
    assert not (tmp_path / "r").exists()


@pytest.mark.openfoam
def test_a_wind_only_run_never_refuses_a_mode(tmp_path):
    """No grains, nothing to couple: quick (concurrent) without its bed is one steady
    OpenFOAM solve, not a refusal."""
    out = tmp_path / "w"
    assert main(["run", "quick", "--out", str(out), "--fluid", "openfoam", "--quiet",
                 "--set", "bed.grains=0", "--set", "fluid.cells=20"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["converged"] and summary["backends"]["fluid"] == "openfoam"


@pytest.mark.lammps
def test_concurrent_with_lammps_library_runs(tmp_path):
    """LAMMPS in library mode exchanges through fix external every interval."""
    out = tmp_path / "r"
    assert main(["run", "quick", "--out", str(out), "--quiet", "--dem", "lammps",
                 *_sets(TINY)]) == exit_code_of(out)
    s = json.loads((out / "summary.json").read_text())
    assert s["coupling_mode"] == "concurrent" and s["backends"]["dem"] == "lammps"
    assert s["coupling_iterations"] >= 8 and math.isfinite(s["flux_kg_per_m_s"])
    assert s["flux_std_error_kg_per_m_s"] is not None


@pytest.mark.lammps
def test_concurrent_with_lammps_standalone_is_refused(tmp_path, capsys):
    code = main(["run", "quick", "--out", str(tmp_path / "r"), "--dem", "lammps", "--np", "2",
                 *_sets(TINY)])
    assert code == 2
    err = capsys.readouterr().err
    assert "coupling.mode = 'concurrent'" in err and "--dem lammps" in err
    assert "standalone" in err
    assert not (tmp_path / "r").exists()


def test_concurrent_scene_rules_are_checked(capsys):
    """Nothing left to average, or an exchange longer than a block: exit 2 before a run."""
    assert main(["check", "quick", "--set", "coupling.mode=concurrent",
                 "--set", "coupling.max_time=1.0"]) == 2
    assert "coupling.max_time = 1.0 s: must exceed coupling.spin_up" in capsys.readouterr().err
    assert main(["check", "quick", "--set", "coupling.mode=concurrent",
                 "--set", "coupling.exchange_interval=0.1"]) == 2
    assert "coupling.exchange_interval = 0.1 s" in capsys.readouterr().err
    # the same values are fine for the alternating mode, which does not use them
    assert main(["check", "quick", "--set", "coupling.mode=alternating",
                 "--set", "coupling.max_time=1.0", "--json"]) == 0


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP])
def test_sigterm_leaves_a_failed_summary_and_a_resumable_run(tmp_path, sig):
    """SIGTERM, and SIGHUP (the terminal went away; issue 39): exit 128 + the signal, a
    failed summary that says so, and --resume finishes the run bit-identical to an
    uninterrupted one."""
    sets = _sets(TINY + ["coupling.max_time=0.12"])
    out = tmp_path / "run"
    marker = out / CHECKPOINT_DIR / CHECKPOINT_JSON
    rc, err = run_until(["run", "quick", "--out", str(out), "--quiet", *sets],
                        lambda: marker.exists() and json.loads(marker.read_text())["block"] >= 3,
                        sig)
    name = signal.Signals(sig).name
    assert rc == 128 + sig
    assert f"interrupted ({name})" in err

    s = json.loads((out / "summary.json").read_text())
    assert s["converged"] is False and f"interrupted ({name})" in s["reason"]
    assert (out / "logs" / "traceback.txt").is_file()
    assert main(["run", "quick", "--out", str(out), "--quiet", "--resume", *sets]) == exit_code_of(out)
    straight = tmp_path / "straight"
    assert main(["run", "quick", "--out", str(straight), "--quiet", *sets]) == exit_code_of(straight)
    a = json.loads((straight / "summary.json").read_text())
    b = json.loads((out / "summary.json").read_text())
    assert _numbers(a) == _numbers(b)


def test_an_internal_error_is_a_failed_summary_and_exit_3(tmp_path, monkeypatch, capsys):
    """An exception outside sandflow's own error types (here a ZeroDivisionError planted in
    the wind step) still leaves a failed summary, the traceback in logs/, one line, exit 3."""
    def boom(*a, **k):
        raise ZeroDivisionError("planted")
    monkeypatch.setattr(NativeWind, "advance", boom)
    out = tmp_path / "run"
    assert main(["run", "quick", "--out", str(out), "--quiet", *_sets(TINY)]) == 3
    err = capsys.readouterr().err
    assert "internal error: ZeroDivisionError: planted" in err and "Traceback" not in err
    s = json.loads((out / "summary.json").read_text())
    assert s["converged"] is False and "ZeroDivisionError" in s["reason"]
    assert "planted" in (out / "logs" / "traceback.txt").read_text()


def test_the_progress_line_gives_the_error_against_its_target_and_an_eta():
    """Issue 38, item 5: the error so far, the target, and the wall time still needed at
    the rate the window grew (an error falls as one over the square root of the window)."""
    from harness.coupling.concurrent import error_progress
    # 20 % after 2 s of window in 10 s of wall: 10 % needs 8 s of window, 6 more, 30 s
    assert error_progress(0.2, 0.1, 2.0, 5.0, 10.0) == "20.0%; target 10%, ETA ~30 s"
    # below the target, but the window is shorter than coupling.min_window: 3 s more, 15 s
    assert error_progress(0.05, 0.1, 2.0, 5.0, 10.0) == "5.0%; target 10%, ETA ~15 s"
    assert error_progress(0.05, 0.1, 6.0, 5.0, 10.0) == "5.0%; target 10%"
    assert "not yet known" in error_progress(float("inf"), 0.1, 0.0, 5.0, 0.0)
