"""Shared grain statistics and the DEM convergence rule on synthetic samples."""
import math

import numpy as np
import pytest

from reference import REFERENCE_SCENE
from harness.grains.convergence import IntervalSummary, flux_change, judge, profile_change
from harness.grains.stats import Accumulator, Geometry, bed_surface_m
from harness.scene import load
from harness.wind.grid import column

D = 3.0e-4


@pytest.fixture(scope="module")
def geom():
    return reference_geometry()


def reference_geometry() -> Geometry:
    """The statistics' geometry of the pinned reference scene, bins of one diameter
    (tests/test_bands.py uses it too)."""
    s = load(REFERENCE_SCENE)
    return Geometry(width_m=s.bed.width, thickness_m=D, bed_depth_m=s.bed.depth,
                    top_m=s.domain.height, bin_height_m=D, grain_density_kg_m3=2650.0,
                    air_density_kg_m3=1.2, column=column(s))


def test_bins_cover_floor_to_top(geom):
    e = geom.edges_m
    assert e[0] == -geom.bed_depth_m and e[-1] >= geom.top_m - 1e-12
    assert np.allclose(np.diff(e), D)
    assert geom.bin_of([-geom.bed_depth_m, 0.5 * D, 10.0]).tolist() == [
        0, int(round(geom.bed_depth_m / D)), geom.nbins - 1]


def test_profiles_flux_and_sources(geom):
    acc = Accumulator(geom)
    y = np.array([0.5 * D, 0.5 * D, 10.5 * D])       # two grains in one bin, one higher
    u = np.array([1.0, 3.0, 5.0])
    c = np.array([1e-7, 3e-7, 2e-7])
    for _ in range(4):
        acc.add_sample(y, u, np.full(3, D), c)
    lo_edge = geom.edges_m[geom.bin_of(0.5 * D)]
    acc.add_onsets([lo_edge + 0.1 * D, lo_edge + 0.9 * D, 10.5 * D], floor=3)
    acc.add_time(0.5)
    s = acc.statistics()
    b0, b1 = geom.bin_of([0.5 * D, 10.5 * D])
    vol = math.pi / 6 * D ** 3
    bin_vol = D * geom.width_m * D
    assert s.C[b0] == pytest.approx(2 * vol / bin_vol)
    assert s.u_p_m_per_s[b0] == pytest.approx(2.0) and s.u_p_m_per_s[b1] == pytest.approx(5.0)
    assert np.isnan(s.u_p_m_per_s[b0 + 1])
    assert np.sum(s.f_B_per_m) * D == pytest.approx(1.0)
    assert s.f_B_per_m[b0] == pytest.approx(2 / 3 / D)
    assert s.collision_rate_per_m3_s[b0] == pytest.approx(2 / (bin_vol * 0.5))
    assert s.floor_collisions_per_m2_s == pytest.approx(3 / (geom.width_m * D * 0.5))
    q = 2650.0 * vol * u.sum() / (geom.width_m * D)
    assert s.flux_kg_per_m_s == pytest.approx(q)
    src = acc.sources()
    faces = geom.column.faces_m
    j = int(np.searchsorted(faces, 0.5 * D, side="right") - 1)
    V = (faces[j + 1] - faces[j]) * geom.width_m * D
    cj = np.sum(np.where(np.searchsorted(faces, y, side="right") - 1 == j, c, 0))
    cu = np.sum(np.where(np.searchsorted(faces, y, side="right") - 1 == j, c * u, 0))
    Cj = src.concentration[j]
    assert src.beta_per_s[j] == pytest.approx(cj / (1.2 * (1 - Cj) * V))
    assert src.u_p_m_per_s[j] == pytest.approx(cu / cj)
    # adding two accumulators averages over both
    both = acc + acc
    assert both.statistics().C[b0] == pytest.approx(s.C[b0])
    assert both.time_s == 1.0


def test_bed_surface_half_bulk():
    y = np.arange(-20, 20) + 0.5
    C = np.where(y < 0, 0.6, 0.0)
    C[y == 0.5] = 0.2
    # half bulk = 0.3, crossed between y = -0.5 (0.6) and 0.5 (0.2): at -0.5 + 0.3/0.4
    assert bed_surface_m(y, C, 20.0, 1.0) == pytest.approx(-0.5 + 0.75)


def summary(u, n, q, ns=10):
    return IntervalSummary(time_s=0.0, flux_kg_per_m_s=q, u_p_m_per_s=np.asarray(u, float),
                           samples=np.asarray(n, float), n_samples=ns)


def test_convergence_rule():
    a = summary([0.0, 1.0, 2.0, np.nan], [100, 50, 10, 0], 0.10)
    b = summary([0.0, 1.02, 2.04, 3.0], [100, 50, 10, 1], 0.102)
    assert profile_change(b, a) == pytest.approx(
        math.sqrt((50 * 0.02 ** 2 + 10 * 0.04 ** 2)
                  / (100 * 1e-6 + 50 * 1.01 ** 2 + 10 * 2.02 ** 2)) , rel=1e-9)
    assert flux_change(b, a) == pytest.approx(0.002 / 0.102)
    assert judge([a, b], 0.05, 2)[0]
    assert not judge([a, b], 0.05, 3)[0]           # too few intervals
    assert not judge([b], 0.05, 1)[0]              # nothing to compare with
    c = summary([0.0, 1.5, 2.0, 3.0], [100, 50, 10, 1], 0.102)
    assert not judge([a, c], 0.05, 2)[0]           # the profile moved
    d = summary([0.0, 1.0, 2.0, np.nan], [100, 50, 10, 0], 0.2)
    assert not judge([a, d], 0.05, 2)[0]           # the flux moved
    rest = summary([1e-6, 2e-6], [100, 100], 1e-9)
    rest2 = summary([-1e-6, 3e-6], [100, 100], -2e-9)
    assert judge([rest, rest2], 0.05, 2)[0]        # a bed at rest has converged


@pytest.mark.parametrize("with_drag", [True, False])
def test_compiled_sample_matches_numpy(geom, with_drag):
    """The native DEM's compiled sampler gives the NumPy Accumulator's sums: counts
    exactly, the rest to round-off; grains below the floor and above the top included."""
    from harness.grains.native import sampling
    rng = np.random.default_rng(7)
    n = 500
    y_floor = rng.uniform(-0.2 * geom.bed_depth_m, geom.top_m + 2 * geom.bed_depth_m, n)
    y_floor[:50] = rng.uniform(0.0, 3 * D, 50)                     # a dense bed
    y_floor[50] = geom.column.faces_m[3] + geom.bed_depth_m        # exactly on a face
    u = rng.normal(1.0, 2.0, n)
    rad = rng.uniform(0.4 * D, 0.6 * D, n)
    c = rng.uniform(1e-8, 1e-6, n) if with_drag else None
    ref, got = Accumulator(geom), Accumulator(geom)
    for k in range(3):
        ref.add_sample(y_floor - geom.bed_depth_m, u + k, 2.0 * rad, c)
        sampling.add_sample(got, y_floor, u + k, rad, c)
    assert got.samples == ref.samples == 3
    assert (got.near_top, got.below_floor) == (ref.near_top, ref.below_floor)
    assert ref.near_top > 0 and ref.below_floor > 0
    assert np.array_equal(got.count, ref.count)
    for name in ("volume", "u_sum", "cell_vol", "cell_c", "cell_cu"):
        assert np.allclose(getattr(got, name), getattr(ref, name), rtol=1e-12, atol=0), name
    assert got.flux_sum == pytest.approx(ref.flux_sum, rel=1e-12)
    if not with_drag:
        assert not got.cell_c.any()


def test_accumulator_add_in_place(geom):
    a, b = Accumulator(geom), Accumulator(geom)
    a.add_sample([0.5 * D], [1.0], [D], [1e-7])
    b.add_sample([10.5 * D], [2.0], [D], [2e-7])
    b.add_onsets([0.5 * D], floor=2)
    b.add_time(0.25)
    both = a + b
    assert a.samples == 1 and b.samples == 1        # + leaves its operands alone
    a.add(b)
    for name in ("count", "volume", "u_sum", "onsets", "cell_c", "cell_cu", "cell_vol"):
        assert np.array_equal(getattr(a, name), getattr(both, name)), name
    assert (a.samples, a.time_s, a.floor_onsets, a.flux_sum) == (
        2, 0.25, 2, both.flux_sum)
