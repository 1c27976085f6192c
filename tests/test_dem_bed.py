"""The native DEM on a whole bed: rest, saltation statistics, determinism, restart."""
import numpy as np
import pytest

from reference import REFERENCE_SCENE
from harness.grains.native import NativeDEM
from harness.grains.native.engine import Engine
from harness.wind.loglaw import log_law_wind
from harness.scene import contact_parameters, load, report
from harness.wind.grid import column

SHORT = ["dem.check_interval=0.02", "dem.max_time=0.06", "dem.sample_every=10",
         "output.snapshot_interval=0.01"]


@pytest.fixture(scope="module")
def settled():
    scene = load(REFERENCE_SCENE)
    dem = NativeDEM(scene, column(scene))
    return scene, dem, dem.prepare()


def max_overlap(e):
    dx = e.x[:, None] - e.x[None, :]
    dx -= e.width_m * np.round(dx / e.width_m)
    r = np.hypot(dx, e.y[:, None] - e.y[None, :])
    ov = e.rad[:, None] + e.rad[None, :] - r
    np.fill_diagonal(ov, -1.0)
    return max(float(ov.max()), float(np.max(e.rad - e.y)))


def test_settled_bed_stays_at_rest(settled):
    scene, dem, st0 = settled
    d = scene.sand.diameter
    st1 = dem.advance(st0, None, 20000)            # 0.07 s more, no wind
    dx = (st1.x_m - st0.x_m + 0.5 * scene.bed.width) % scene.bed.width - 0.5 * scene.bed.width
    drift = np.hypot(dx, st1.y_m - st0.y_m)
    assert drift.max() < 1e-3 * d                  # no grain creeps
    assert abs(dx.mean()) < 1e-4 * d               # the bed does not slide
    assert np.hypot(st1.vx_m_per_s, st1.vy_m_per_s).max() < 1e-4
    e = Engine(scene, contact_parameters(scene), st1)
    # the check report's estimate spreads a column's weight evenly; force chains in a
    # crystalline packing concentrate it (measured about 3.3 times the estimate)
    bound = 5.0 * report(scene)["overlap_under_bed_weight_over_d"] * d
    assert 0.0 < max_overlap(e) < min(bound, 0.01 * d)
    assert st1.y_m.max() < scene.bed.depth + 0.5 * d   # the poured bed fills the depth


def test_saltation_statistics(settled):
    scene, dem, st0 = settled
    scene = load(REFERENCE_SCENE, ["dem.max_time=0.3", "dem.check_interval=0.1"])
    col = column(scene)
    dem = NativeDEM(scene, col)
    dem.load(st0)
    surface = dem.settled_surface_m()
    d = scene.sand.diameter
    assert -3 * d < surface < 0.0
    res = dem.run_stage(log_law_wind(scene, col, surface))
    s = res.stats
    assert res.simulated_time_s == pytest.approx(0.3, rel=1e-3)
    assert len(res.intervals) == 3 and not res.converged and "max_time" in res.reason
    assert s.flux_kg_per_m_s > 0.01
    assert np.sum(s.f_B_per_m) * s.bin_height_m == pytest.approx(1.0, rel=1e-12)
    air = s.y_m > surface + 5 * d
    assert s.samples[air].sum() > 0                              # grains are airborne
    assert s.collision_rate_per_m3_s.sum() > 0 and s.floor_collisions_per_m2_s >= 0
    up = air & (s.samples > 50)
    u = s.u_p_m_per_s[up]
    assert u[-1] > u[0] > 0.1                                    # faster higher up
    assert np.all(np.isnan(s.u_p_m_per_s[s.samples == 0]))
    bulk = s.C[(s.y_m < -0.5 * scene.bed.depth) & (s.y_m > -scene.bed.depth + d)]
    assert 0.4 < np.median(bulk) < 0.7                            # sphere volume / (d^3 cell)
    assert np.isfinite(s.bed_surface_m) and s.bed_surface_m < 5 * d
    src = res.sources
    assert src.beta_per_s.shape == (col.n,) and np.all(np.isfinite(src.beta_per_s))
    assert np.all(src.beta_per_s >= 0) and src.beta_per_s[0] > 0
    assert np.all((src.concentration >= 0) & (src.concentration < 1))
    assert 1 <= len(res.snapshots) <= 12
    assert res.stats.extra["top_wall_hits"] >= 0


def test_bit_identical_repeat_and_restart(tmp_path):
    scene = load(REFERENCE_SCENE, ["bed.grains=120", "bed.depth=0.004", "dem.settle_time=0.03"]
                 + SHORT)
    col = column(scene)
    wind = log_law_wind(scene, col, -2 * scene.sand.diameter)

    def run(workdir):
        dem = NativeDEM(scene, col)
        dem.prepare(workdir)
        a = dem.run_stage(wind, workdir=workdir)
        b = dem.run_stage(wind)
        return dem, a, b

    d1, a1, b1 = run(tmp_path / "one")
    d2, a2, b2 = run(tmp_path / "two")
    for f in ("x_m", "y_m", "vx_m_per_s", "omega_rad_per_s"):
        assert np.array_equal(getattr(d1.state, f), getattr(d2.state, f))
    assert np.array_equal(b1.stats.u_p_m_per_s, b2.stats.u_p_m_per_s, equal_nan=True)
    assert b1.stats.flux_kg_per_m_s == b2.stats.flux_kg_per_m_s
    # restart: the settled bed is reloaded, the stage continues from the saved state
    d3 = NativeDEM(scene, col)
    st = d3.prepare(tmp_path / "one")                  # loads dem_settled.npz
    assert np.array_equal(st.x_m, NativeDEM(scene, col).prepare(tmp_path / "two").x_m)
    from harness.grains.state_io import load_state
    saved, _ = load_state(tmp_path / "one" / "dem_state.npz")
    d3.load(saved)
    b3 = d3.run_stage(wind)
    assert np.array_equal(d3.state.x_m, d1.state.x_m)
    assert b3.stats.flux_kg_per_m_s == b1.stats.flux_kg_per_m_s


def test_resort_keeps_the_state(settled):
    """Internal renumbering (used on large beds) changes nothing but summation order."""
    scene, dem, st0 = settled
    cp = contact_parameters(scene)
    col = column(scene)
    wind = log_law_wind(scene, col, -2 * scene.sand.diameter)
    a, b = Engine(scene, cp, st0), Engine(scene, cp, st0)
    a.set_wind(wind)
    b.set_wind(wind)
    a.step(500)
    b.step(500)
    before = b.get_state()
    b.resort()
    assert not np.array_equal(b.perm, np.arange(b.n))
    after = b.get_state()
    for f in ("x_m", "y_m", "vx_m_per_s", "omega_rad_per_s"):
        assert np.array_equal(getattr(before, f), getattr(after, f))
    for k in ("pair_i", "pair_j", "shear_x", "shear_y", "wall_shear_x", "fx"):
        assert np.array_equal(before.history[k], after.history[k])
    a.step(300)
    b.step(300)
    sa, sb = a.get_state(), b.get_state()
    np.testing.assert_allclose(sb.x_m, sa.x_m, rtol=0, atol=1e-12)
    np.testing.assert_allclose(sb.vx_m_per_s, sa.vx_m_per_s, rtol=0, atol=1e-9)
    # a reload keeps the internal order, so it continues bit for bit
    c = Engine(scene, cp, sb)
    c.set_wind(wind)
    b.set_wind(wind)
    b.step(100)
    c.step(100)
    assert np.array_equal(b.get_state().x_m, c.get_state().x_m)


def test_snapshots_span_the_whole_stage(settled):
    """A stage of three check intervals keeps a snapshot every output.snapshot_interval
    over all of it (its last MAX_SNAPSHOTS), not only the last interval's."""
    from harness.grains.native.solver import MAX_SNAPSHOTS
    scene, _, st0 = settled
    scene = load(REFERENCE_SCENE, SHORT)        # 3 intervals of 0.02 s, a snapshot per 0.01 s
    col = column(scene)
    dem = NativeDEM(scene, col)
    dem.load(st0)
    res = dem.run_stage(log_law_wind(scene, col, dem.settled_surface_m()))
    t = np.array([g.time_s for g in res.snapshots]) - st0.time_s
    assert len(res.intervals) == 3 and len(t) == min(6, MAX_SNAPSHOTS)
    assert t[0] < 0.02 and t[-1] > 0.04                 # from the first interval to the last
    np.testing.assert_allclose(np.diff(t), 0.01, rtol=0.05)
