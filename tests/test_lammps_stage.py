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
