"""The creep study's pieces (docs/creep.md): the creep-layer numbers read from a run's
profile, and the springs: the paper's cannot hold a bed, the softest stable ones are
refused above their stable step as every contact is."""
import math

import numpy as np
import pytest

from reference import REFERENCE_SCENE
from harness.analysis.creep import creep_profile, pore_drag
from harness.errors import SceneError, SolverError
from harness.grains.native import NativeDEM
from harness.output.rundir import table_text
from harness.scene import contact_parameters, dumps, load

from harness.wind.grid import column


def _fake_run(tmp_path, e_fold_d=1.7, depth_d=20, slip=0.0):
    """A run directory whose profile has a bed of C = 0.6 up to y = 0, u_p = u_s
    exp(y / e_fold) below the surface (plus a floor slip), collisions peaking at the
    surface."""
    scene = load(REFERENCE_SCENE, ["bed.depth=0.006"])
    (tmp_path / "scene.toml").write_text(dumps(scene))
    y = np.arange(-depth_d + 0.5, 30.0, 1.0)
    C = np.where(y < 0, 0.6, 0.6 * np.exp(-3.0 * y))
    u = np.where(y < 1, 0.01 * np.exp(y / e_fold_d), 0.1 * y) + np.where(y < 0, slip, 0.0)
    coll = 1e14 * np.exp(-np.abs(y + 0.5) / 2.0)
    fB = C / C.sum()
    cols = {"y_m": y * scene.sand.diameter, "y_over_d": y, "C": C, "u_p": u, "f_B": fB,
            "collision_rate": coll, "samples": np.full(y.size, 1e6)}
    (tmp_path / "grain_profile.csv").write_text(table_text(cols))
    yw = np.array([-15.0, -5.0, -1.5, 2.0])
    (tmp_path / "wind_profile.csv").write_text(table_text(
        {"y_over_d": yw, "U": np.array([2e-4, 3e-4, 7e-3, 1.0])}))
    return tmp_path


def test_the_e_folding_length_and_depths_come_back(tmp_path):
    r = creep_profile(_fake_run(tmp_path, e_fold_d=1.7))
    # half the bulk C (0.3) between the bins at y/d = -0.5 (0.6) and 0.5 (0.6 e^-1.5)
    ys = -0.5 + 0.3 / (0.6 - 0.6 * math.exp(-1.5))
    assert r["surface_y_over_d"] == pytest.approx(ys, abs=1e-9)
    assert r["e_fold_d"] == pytest.approx(1.7, rel=0.01)
    # u_p at the surface, linear between the bins; 1 % of it is reached at this depth
    us = np.interp(ys, [-0.5, 0.5], 0.01 * np.exp(np.array([-0.5, 0.5]) / 1.7))
    assert r["u_surface_m_per_s"] == pytest.approx(us, rel=1e-9)
    assert r["creep_depth_d"] == pytest.approx(ys - 1.7 * math.log(us / 100 / 0.01), abs=0.3)
    assert not r["creep_reaches_floor"]
    # the deepest bin still at 1 % (y/d = -7.5), or the interpolated creep depth below it
    assert r["motion_depth_d"] == pytest.approx(max(ys + 7.5, r["creep_depth_d"]), abs=1e-9)
    # 3 d below the surface, between the bins at y/d = -2.5 and -3.5
    y3 = ys - 3.0
    assert r["u_p_3d_m_per_s"] == pytest.approx(
        np.interp(y3, [-3.5, -2.5], 0.01 * np.exp(np.array([-3.5, -2.5]) / 1.7)), rel=1e-9)
    assert r["floor_ratio"] < 1e-3
    assert r["collision_peak_d"] == pytest.approx(r["surface_y_over_d"] + 0.5, abs=1e-9)


def test_a_sliding_bed_reaches_the_floor(tmp_path):
    r = creep_profile(_fake_run(tmp_path, e_fold_d=1.0, slip=2e-3))
    assert r["creep_reaches_floor"] and r["floor_ratio"] > 0.1
    assert r["motion_depth_d"] == pytest.approx(r["surface_y_over_d"] + 19.5, abs=1e-9)


def test_a_bed_moving_backwards_moves_as_deep_as_it_does(tmp_path):
    """A bed recoiling as a whole (u_p < 0 below the top bins): the creep depth stops at
    the sign change, the motion depth goes on to the floor."""
    r = creep_profile(_fake_run(tmp_path, e_fold_d=1.0, slip=-2e-3))
    assert r["creep_depth_d"] < 3.0
    assert r["motion_depth_d"] == pytest.approx(r["surface_y_over_d"] + 19.5, abs=1e-9)


def test_the_paper_s_springs_let_a_bed_sink_through_the_floor():
    """k_n = 0.09 N/m, what the paper's 2e-4 s step implies, at that step (within its
    stable limit): a 20 d bed of 300 grains does not survive its own settling."""
    scene = load(REFERENCE_SCENE, ["bed.grains=300", "bed.depth=0.006",
                                   "contact.stiffness=0.09", "dem.time_step=2e-4"])
    assert contact_parameters(scene).critical_time_step_s > 2e-4
    with pytest.raises(SolverError, match="lost through the floor|overlap beyond half"):
        NativeDEM(scene, column(scene)).prepare()


def test_soft_springs_are_refused_above_their_stable_step():
    soft = load(REFERENCE_SCENE, ["contact.stiffness=60"])
    limit = contact_parameters(soft).critical_time_step_s
    stiff = contact_parameters(load(REFERENCE_SCENE)).critical_time_step_s
    assert limit > 1.5 * stiff                 # softer springs, a longer stable step
    load(REFERENCE_SCENE, ["contact.stiffness=60", f"dem.time_step={0.99 * limit!r}"])
    with pytest.raises(SceneError, match="exceeds the stable limit"):
        load(REFERENCE_SCENE, ["contact.stiffness=60", f"dem.time_step={1.01 * limit!r}"])


def test_the_pore_drag_bound(tmp_path):
    """The drag on a resting grain per wind cell below the surface, against mu W_b."""
    rows = pore_drag(_fake_run(tmp_path))
    assert [r["y_over_d"] for r in rows] == [-15.0, -5.0, -1.5]      # the bed's cells only
    d, rho, nu, sigma, g = 3e-4, 1.2, 1.5e-5, 2650.0, 9.81
    U = 7e-3
    drag = 0.5 * rho * (math.pi / 4) * d ** 2 * (0.4 * U + 24 * nu / d) * U
    hold = 0.5 * (sigma - rho) * (math.pi / 6) * d ** 3 * g
    assert rows[2]["drag_n"] == pytest.approx(drag, rel=1e-3)
    assert rows[2]["drag_over_friction"] == pytest.approx(drag / hold, rel=1e-3)
