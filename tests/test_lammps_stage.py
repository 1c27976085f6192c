"""LammpsDEM stages: pour/settle, a frozen-wind stage on the shared statistics, the state
carried over to the next stage (short runs: a few seconds)."""
from __future__ import annotations

import numpy as np
import pytest

from reference import REFERENCE_SCENE
from harness.wind.loglaw import log_law_wind
from harness.scene import load
from harness.wind.grid import column

pytestmark = pytest.mark.lammps
SHORT = ["dem.settle_time=0.02", "dem.check_interval=0.005", "dem.max_time=0.011",
         "dem.min_intervals=2"]


@pytest.mark.parametrize("mode", ["library", "standalone"])
def test_stage_runs_and_state_carries_over(tmp_path, mode):
    from harness.grains.lammps import LammpsDEM
    scene = load(REFERENCE_SCENE, SHORT)
    col = column(scene)
    dem = LammpsDEM(scene, col, mode=mode)
    settled = dem.prepare(workdir=tmp_path)
    assert settled.n == scene.bed.grains
    assert np.all(settled.y_m > 0.0) and np.all(np.isfinite(settled.vx_m_per_s))
    wind = log_law_wind(scene, col)
    r1 = dem.run_stage(wind, workdir=tmp_path / "it1")
    s1 = dem.state
    assert s1.step == settled.step + r1.stats.extra["steps"] > settled.step
    assert len(r1.intervals) == 2 and not r1.converged
    st = r1.stats
    assert np.isfinite(st.flux_kg_per_m_s) and st.flux_kg_per_m_s > 0.0
    assert st.f_B_per_m.sum() * st.bin_height_m == pytest.approx(1.0, rel=1e-12)
    assert np.all(r1.sources.beta_per_s >= 0.0) and r1.sources.beta_per_s.max() > 0.0
    assert (tmp_path / "it1" / "state.restart").exists()
    r2 = dem.run_stage(wind, workdir=tmp_path / "it2")
    assert dem.state.step == s1.step + r2.stats.extra["steps"]
    assert dem.state.time_s == pytest.approx(s1.time_s + r2.simulated_time_s, rel=1e-12)
    dem.close()


def test_library_and_standalone_pour_the_same_bed(tmp_path):
    """Settling has no wind and runs as one LAMMPS run per half in both modes."""
    from harness.grains.lammps import LammpsDEM
    scene = load(REFERENCE_SCENE, SHORT)
    col = column(scene)
    a = LammpsDEM(scene, col, mode="library").prepare(workdir=tmp_path / "a")
    b = LammpsDEM(scene, col, mode="standalone").prepare(workdir=tmp_path / "b")
    assert np.max(np.abs(a.y_m - b.y_m)) < 1e-3 * scene.sand.diameter


def test_a_library_stage_reruns_from_its_own_directory(tmp_path):
    """Issue 38, item 1: `lmp -in input.lammps` of a library-mode stage stopped with "Fix
    external callback function not set". Each stage directory keeps its start restart, its
    wind and its runs; `python replay.py` there reruns the stage in a fresh LAMMPS and ends
    in the same state, bit for bit; an edited record is told apart (exit 1)."""
    import json
    import subprocess
    import sys
    from harness.cli import main
    from harness.grains.lammps import replay
    out = tmp_path / "run"
    sets = ["coupling.mode=alternating", "coupling.max_iterations=2", "bed.grains=60",
            "fluid.cells=20", "dem.settle_time=0.02", "dem.check_interval=0.005",
            "dem.max_time=0.011", "output.figures=false"]
    assert main(["run", "quick", "--dem", "lammps", "--out", str(out), "--quiet",
                 *[a for s in sets for a in ("--set", s)]]) == 4      # capped: no result
    stage = out / "stages" / "iter_02" / "dem"
    for name in (replay.SCRIPT, replay.REPLAY_JSON, replay.START_RESTART, replay.START_STATE,
                 replay.FINAL_STATE):
        assert (stage / name).is_file(), name
    rec = json.loads((stage / replay.REPLAY_JSON).read_text())
    assert len(rec["wind_U_m_per_s"]) >= 20 and max(rec["wind_U_m_per_s"]) > 1.0
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    p = subprocess.run([sys.executable, str(stage / replay.SCRIPT)], cwd=elsewhere,
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0 and "identical" in p.stdout, p.stdout + p.stderr[-2000:]
    a = replay.load_state(stage / "replay" / replay.FINAL_STATE)
    b = replay.load_state(stage / replay.FINAL_STATE)
    assert not replay.differences(a, b) and a.step > replay.load_state(
        stage / replay.START_STATE).step
    # the stage's start is the previous stage's end: the two stages chain
    prev = replay.load_state(out / "stages" / "iter_01" / "dem" / replay.FINAL_STATE)
    assert not replay.differences(prev, replay.load_state(stage / replay.START_STATE))
    # another wind gives another end, and the replay says so
    rec["wind_U_m_per_s"] = [1.5 * u for u in rec["wind_U_m_per_s"]]
    (stage / replay.REPLAY_JSON).write_text(json.dumps(rec))
    p = subprocess.run([sys.executable, str(stage / replay.SCRIPT)], cwd=elsewhere,
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 1 and "differs" in p.stderr, p.stdout + p.stderr[-2000:]
