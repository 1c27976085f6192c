"""The rigid-bed study (harness/studies/rigid.py): the power-law fit on hand cases, the
``rigid`` scene's floor and loose grains, and the refusal of a directory that is not a
sweep of u*."""
import json
import math

import numpy as np
import pytest

from harness.errors import SceneError
from harness.grains.pour import floor_grains
from harness.scene import load
from harness.studies.rigid import fits, power_fit, sweep_points, walk_points


def test_power_fit_recovers_an_exact_power_law():
    u = np.array([0.3, 0.4, 0.5, 0.6, 0.8])
    f = power_fit(u, 2.5 * u ** 3)
    assert f["exponent"] == pytest.approx(3.0, abs=1e-12)
    assert f["prefactor"] == pytest.approx(2.5, rel=1e-12)
    assert f["exponent_se"] == pytest.approx(0.0, abs=1e-9)
    assert f["points"] == 5


def test_power_fit_weights_and_error():
    """An outlier with a huge error barely moves the weighted fit; the error of a noisy
    line matches the scatter's (by hand: residuals +-0.05 alternate on 4 points)."""
    u = np.array([0.3, 0.4, 0.5, 0.6, 0.7])
    y = u ** 2
    y_bad = y.copy()
    y_bad[2] *= 3.0
    se = 0.01 * y
    se_bad = se.copy()
    se_bad[2] = 100.0 * y_bad[2]
    assert power_fit(u, y_bad, se_bad)["exponent"] == pytest.approx(2.0, abs=1e-3)
    assert abs(power_fit(u, y_bad)["exponent"] - 2.0) > 0.1   # unweighted, it moves
    x = np.log([1.0, 2.0, 3.0, 4.0])
    ly = 1.5 * x + np.array([0.05, -0.05, 0.05, -0.05])
    f = power_fit(np.exp(x), np.exp(ly))
    n = float(np.polyfit(x, ly, 1)[0])
    resid = ly - np.polyval(np.polyfit(x, ly, 1), x)
    se = math.sqrt(np.sum(resid ** 2) / 2 / np.sum((x - x.mean()) ** 2))
    assert f["exponent"] == pytest.approx(n, rel=1e-12)
    assert f["exponent_se"] == pytest.approx(se, rel=1e-9)


def test_power_fit_needs_three_positive_points():
    f = power_fit([0.3, 0.4, 0.5], [1.0, math.nan, -2.0])
    assert math.isnan(f["exponent"]) and f["points"] == 1


def test_fits_skip_points_below_u_min_and_without_a_flux():
    rows = [{"u_star_m_per_s": u, "flux_kg_per_m_s": 0.1 * u ** 3,
             "flux_std_error_kg_per_m_s": 0.001 * u ** 3, "saltation_speed_m_per_s": 20 * u,
             "saltation_height_m": 0.01, "mass_in_flight_kg_per_m2": 0.03}
            for u in (0.4, 0.5, 0.6, 0.8)]
    rows.append({"u_star_m_per_s": 0.3, "flux_kg_per_m_s": 1.0})       # below u_min
    rows.append({"u_star_m_per_s": 0.9, "status": "failed"})            # no flux
    f = fits(rows, u_min=0.35)
    assert f["u_star_range_m_per_s"] == [0.4, 0.8]
    assert f["flux"]["exponent"] == pytest.approx(3.0, abs=1e-9)
    assert f["speed"]["exponent"] == pytest.approx(1.0, abs=1e-9)
    assert f["height"]["exponent"] == pytest.approx(0.0, abs=1e-9)
    assert "hop_length" not in f


def test_rigid_scene_is_a_floor_of_fixed_grains_with_a_few_loose_ones():
    s = load("rigid")
    nf = floor_grains(s)
    assert s.bed.floor == "grains"
    assert nf == math.floor(s.bed.width / s.sand.diameter)
    loose = s.bed.grains - nf
    assert 0 < loose <= 40            # a few grains, all in flight once carried
    assert s.bed.launch_grains <= loose
    # their mass over the slab is the load quick carries near its threshold (docs)
    m = s.sand.density * math.pi * s.sand.diameter ** 3 / 6
    assert loose * m / (s.bed.width * s.sand.diameter) == pytest.approx(0.027, rel=0.1)


def test_a_directory_that_is_not_a_sweep_of_u_star_is_refused(tmp_path):
    with pytest.raises(SceneError, match="no sweep.json"):
        sweep_points(tmp_path)
    (tmp_path / "sweep.json").write_text(json.dumps({"axes": {"bed.seed": [1, 2]},
                                                     "points": []}))
    with pytest.raises(SceneError, match="not wind.u_star"):
        sweep_points(tmp_path)
    with pytest.raises(SceneError, match="unpacked"):
        walk_points(tmp_path)


def test_slip_speed_extrapolates_the_saltation_layer_to_the_surface(tmp_path):
    """u_p = 0.8 m/s + y / (5 ms) above the surface: the intercept is 0.8 m/s whatever
    the volume fraction, and the dense layer below 4 d (slow grains) is left out."""
    from harness.output.rundir import table_text
    from harness.studies.rigid import slip_speed
    s = load("quick")
    d = s.sand.diameter
    surface = 1e-4
    y = surface + d * np.arange(0.25, 40.0, 0.5)
    h = y - surface
    u = np.where(h > 4 * d, 0.8 + h / 5e-3, 0.05)
    C = 0.3 * np.exp(-h / (6 * d))
    (tmp_path / "grain_profile.csv").write_text(table_text({"y_m": y, "C": C, "u_p": u}))
    summary = {"grains": {"bed_surface_m": surface}}
    assert slip_speed(tmp_path, summary, s) == pytest.approx(0.8, abs=1e-9)
    assert math.isnan(slip_speed(tmp_path, {"grains": {}}, s))
