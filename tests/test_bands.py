"""The profiles' bands (issue 36, item 3): batch means over the window, kept in 8-16
batches as the window grows, surviving a checkpoint, and a reduced paper run that draws
its five figures with them."""
from __future__ import annotations

import json

import numpy as np
import pytest

from harness.coupling.bands import BATCHES, BatchProfiles, std_errors
from harness.grains.stats import Accumulator
from harness.output.rundir import read_table
from harness.scene import load

D = 3.0e-4


@pytest.fixture(scope="module")
def geom():
    from test_dem_stats import reference_geometry
    return reference_geometry()


def _block(geom, rng, n=40):
    acc = Accumulator(geom)
    for _ in range(3):
        acc.add_sample(rng.uniform(-geom.bed_depth_m, 20 * D, n), rng.normal(1.0, 0.3, n),
                       np.full(n, D), np.full(n, 1e-7))
    acc.add_onset_counts(rng.poisson(0.5, geom.nbins).astype(float))
    acc.add_time(0.05)
    return acc


def test_batches_stay_between_8_and_16_and_sum_to_the_window(geom):
    rng = np.random.default_rng(3)
    nc = geom.column.n
    bp, window = BatchProfiles(geom, nc), Accumulator(geom)
    U_total = np.zeros(nc)
    for k in range(1, 101):
        blk = _block(geom, rng)
        U = rng.normal(5.0, 0.1, nc)
        bp.add_block(blk, 2 * U, 0.1 * U, 2)
        window.add(blk)
        U_total += 2 * U
        if k >= BATCHES:
            assert BATCHES <= len(bp.accs) <= 2 * BATCHES, (k, len(bp.accs))
        full = bp.blocks[:-1]      # every batch but the last holds per_batch blocks
        assert all(b == bp.per_batch for b in full) and bp.blocks[-1] <= bp.per_batch
    assert sum(bp.blocks) == 100
    total = Accumulator(geom)
    for a in bp.accs:
        total.add(a)
    assert np.allclose(total.count, window.count) and np.allclose(total.onsets, window.onsets)
    assert np.allclose(sum(bp.U_sum), U_total) and sum(bp.n_wind) == 200


def test_std_errors_are_the_batch_scatter_over_root_n_and_nan_where_unknown():
    rng = np.random.default_rng(1)
    x = rng.normal(2.0, 0.5, (10, 6))
    x[:9, 5] = np.nan          # one batch has a value in the last bin: no error there
    x[:, 4] = 3.0              # no scatter: zero error
    batches = [{"u_p_m_per_s": row} for row in x]
    se = std_errors(batches)
    assert se["batches"] == 10
    want = np.std(x[:, :4], axis=0, ddof=1) / np.sqrt(10)
    assert np.allclose(se["u_p_m_per_s"][:4], want, rtol=1e-12)
    assert se["u_p_m_per_s"][4] == 0.0 and np.isnan(se["u_p_m_per_s"][5])
    assert std_errors([]) == {"batches": 0}


def test_batches_round_trip_through_checkpoint_arrays(geom, tmp_path):
    rng = np.random.default_rng(5)
    nc = geom.column.n
    bp = BatchProfiles(geom, nc)
    for _ in range(37):
        bp.add_block(_block(geom, rng), rng.normal(size=nc), rng.normal(size=nc), 3)
    np.savez(tmp_path / "c.npz", **bp.arrays())
    with np.load(tmp_path / "c.npz", allow_pickle=False) as data:
        back = BatchProfiles.from_arrays(geom, nc, data)
    assert back.blocks == bp.blocks and back.per_batch == bp.per_batch
    for a, b in zip(bp.profiles(), back.profiles()):
        for k in a:
            assert np.array_equal(a[k], b[k], equal_nan=True), k
    # a checkpoint written before bands existed: no batches, not an error
    assert BatchProfiles.from_arrays(geom, nc, {}).accs == []


#: a reduced paper run: the paper's sand, air and u* on a 2 mm bed of 300 grains, a short
#: window (25 blocks of 0.01 s after a 0.05 s spin-up), no saturated start
REDUCED_PAPER = ["bed.grains=300", "bed.depth=0.002", "coupling.mode=concurrent",
                 "coupling.spin_up=0.05", "coupling.max_time=0.3", "dem.check_interval=0.01",
                 "dem.settle_time=0.05", "coupling.saturated_start=false", "dem.sleep=false"]


def test_the_paper_scene_holds_its_transport_and_a_narrow_override_warns(capsys):
    """Issue 36: `check paper` warned that its slab held about 3 grains in flight; the
    paper's scene now expects at least 15, and an override that leaves fewer than 10
    is warned of (and still runs: the reduced run below)."""
    from harness.cli import main
    from harness.scene import report
    rep = report(load("paper"))
    assert rep["expected_grains_in_flight"] >= 15, rep["expected_grains_in_flight"]
    assert main(["check", "paper"]) == 0
    assert "grains in flight expected at" not in capsys.readouterr().out
    assert main(["check", "paper", "--set", "bed.grains=4000"]) == 0
    assert "fewer than 10, so transport may die out" in capsys.readouterr().out


def test_a_reduced_paper_run_draws_the_five_figures_with_bands(tmp_path, capsys):
    from harness.cli import main
    out = tmp_path / "paper"
    rc = main(["run", "paper", "--out", str(out), "--quiet", "--copies", "1",
               *[a for s in REDUCED_PAPER for a in ("--set", s)]])
    assert rc == 4          # the time cap before a steady flux: a run without a result
    assert "fewer than 10, so transport may die out" in capsys.readouterr().err
    figs = out / "figures"
    for name in ("fig1_wind", "fig2_snapshot", "fig3_grain_velocity", "fig4_existence",
                 "fig5_collisions"):
        assert (figs / f"{name}.png").stat().st_size > 10_000, name
    for name, key in (("fig3_grain_velocity", "u_p"), ("fig4_existence", "f_B"),
                      ("fig5_collisions", "collision_rate")):
        t = read_table(figs / f"{name}.csv")
        err, val = t[f"{key}_std_error"], t[key]
        busy = t["samples"] >= 50 * np.nanmax(t["samples"]) / 1e3
        assert np.isfinite(err[busy]).mean() > 0.9, name     # a band where grains are
        assert np.all(err[np.isfinite(err)] >= 0)
        moving = busy & np.isfinite(err) & (np.abs(val) > 0)
        assert np.any(err[moving] > 0), name                 # and it is not zero
    w = read_table(figs / "fig1_wind.csv")
    assert np.all(np.isfinite(w["U_std_error"])) and np.all(w["U_std_error"] >= 0)
    assert np.any(w["U_std_error"] > 0) and np.any(w["reynolds_stress_std_error"] > 0)
    # the band is the scatter of the run's own batches: 25 blocks -> 8-16 batches
    s = json.loads((out / "summary.json").read_text())
    assert BATCHES <= s["profile_batches"] <= 2 * BATCHES, s.get("profile_batches")


def test_a_failed_final_fit_of_u_star_falls_back_on_the_windows_mean():
    """Seed 2 of the wide paper run converged with u* = NaN in its summary (the final
    wind's linear fit failed) while its blocks' u* averaged 0.594 +- 0.005 m/s, so its
    Kawamura flux and budget were NaN. The window's mean now stands in, and says so."""
    import math
    from types import SimpleNamespace
    from harness.runner import summarise
    scene = load("quick")
    wind = SimpleNamespace(u_star_recovered_m_per_s=math.nan, converged=True, iterations=3,
                           momentum_residual=0.0, wall_shear_m2_per_s2=0.0,
                           U_m_per_s=np.ones(3))
    res = SimpleNamespace(wind=wind, stage=None, converged=True, reason="r", iterations=1,
                          uncertainty={"u_star_mean_m_per_s": 0.594,
                                       "u_star_std_error_m_per_s": 0.005}, sources=None)
    s = summarise(scene, res, 1.0, "native", "native", {})
    assert s["u_star_m_per_s"] == 0.594 and "window's mean" in s["u_star_source"]
    assert math.isfinite(s["kawamura_flux_kg_per_m_s"]) and s["classic_fluxes_kg_per_m_s"]
    wind.u_star_recovered_m_per_s = 0.6                       # a fit that worked is kept
    s = summarise(scene, res, 1.0, "native", "native", {})
    assert s["u_star_m_per_s"] == 0.6 and s["u_star_source"].startswith("final wind")


def test_the_progress_line_says_what_a_run_waits_for_once_its_error_is_met():
    """Seeds of the wide paper run showed 9 % against a 15 % target for minutes, with no
    word that the halves of the window still disagreed (the flux drifting up after the
    burst). The line now says what keeps such a run going."""
    from harness.coupling.concurrent import still_waiting
    cp = load("paper").coupling
    met = {"relative_error": 0.09, "window_s": 13.1}
    assert still_waiting({**met, "halves_z": 2.38}, cp).startswith(
        "; waiting for the window's halves to agree (z = 2.38 > 2")
    assert "top wind" in still_waiting({**met, "halves_z": 1.0,
                                        "wind_halves_change": 0.2}, cp)
    assert "swing" in still_waiting({**met, "halves": {"z": 0.5}, "swing": True}, cp)
    assert still_waiting({**met, "halves_z": 1.0}, cp) == ""            # nothing left
    assert still_waiting({"relative_error": 0.3, "window_s": 13.1, "halves_z": 3.0}, cp) == ""


def test_the_bands_legend_says_how_they_were_made():
    """Batch means of the concurrent mode keep the default legend; the alternating mode's
    bands, made from the window's correlated stages, say so (a lower bound)."""
    from types import SimpleNamespace
    from harness.coupling.coupler import STAGE_BANDS
    from harness.output.figures import _band_label
    assert _band_label(SimpleNamespace(profile_errors={"batches": 24})) is None
    label = _band_label(SimpleNamespace(profile_errors={"batches": 8, "method": STAGE_BANDS}))
    assert label is not None and "lower bound" in label and "stages" in label
