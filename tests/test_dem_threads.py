"""The native DEM's force loop on several threads gives the same state bit for bit."""
import numpy as np
import pytest

from reference import REFERENCE_SCENE
from harness.grains.native import NativeDEM, threads
from harness.grains.native.engine import Engine
from harness.scene import contact_parameters, load
from harness.wind.grid import column
from harness.wind.loglaw import log_law_wind


@pytest.mark.skipif(threads.max_threads() < 2, reason="numba's pool has one thread here")
def test_thread_count_does_not_change_the_state():
    """A saltating, partly sleeping bed 64 d wide (8 column chunks) advanced 0.03 s on 1
    and on 2 threads, with the pool used for any grain count."""
    scene = load(REFERENCE_SCENE, ["sand.polydispersity=0.2", "bed.grains=1200",
                                   "bed.depth=0.006"])
    cp = contact_parameters(scene)
    st = NativeDEM(scene, column(scene)).prepare()
    wind = log_law_wind(scene, column(scene), -2 * scene.sand.diameter)
    out = []
    before = threads.current()
    try:
        for n in (1, 2):
            threads.use(n)
            e = Engine(scene, cp, st)
            e.parallel_min_grains = 0
            e.set_wind(wind)
            e.step(int(0.03 / cp.time_step_s), count=True)
            out.append((e.get_state(), e.coll.copy(), e.sleeping_grains, e.sleep_events))
    finally:
        threads.use(before)
    (a, ca, sa, ea), (b, cb, sb, eb) = out
    assert sa > 0 and ea[1] > 0                     # sleepers, and wakes, on both
    for f in ("x_m", "y_m", "vx_m_per_s", "vy_m_per_s", "omega_rad_per_s"):
        assert np.array_equal(getattr(a, f), getattr(b, f))
    for k in ("pair_i", "shear_x", "awake"):
        assert np.array_equal(a.history[k], b.history[k])
    assert np.array_equal(ca, cb) and ca.sum() > 0  # the contact onsets too
    assert (sa, ea) == (sb, eb)


def test_bad_thread_counts_are_refused():
    for n in (0, -1, threads.max_threads() + 1):
        with pytest.raises(ValueError, match="threads"):
            threads.use(n)


def test_run_refuses_a_bad_thread_count(tmp_path, capsys):
    from harness.cli import main
    out = tmp_path / "run"
    assert main(["run", "quick", "--threads", "0", "--out", str(out)]) == 2
    assert "--threads 0" in capsys.readouterr().err
    assert not out.exists()                       # refused before anything was written
