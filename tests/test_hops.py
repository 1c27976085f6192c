"""harness.analysis.hops (behind scripts/hops.py) counts hops, rebounds and their momentum right (one grain, no wind)."""
from __future__ import annotations


import numpy as np
import pytest

from reference import REFERENCE_SCENE
from harness.analysis import hops
from harness.grains.base import GrainState
from harness.grains.native.engine import Engine
from harness.scene import contact_parameters, load


D = 3.0e-4


def one_grain(y_m, vx, vy):
    f = lambda v: np.array([float(v)])
    s = GrainState(x_m=f(1e-3), y_m=f(y_m), vx_m_per_s=f(vx), vy_m_per_s=f(vy),
                   omega_rad_per_s=f(0.0), diameter_m=f(D))
    scene = load(REFERENCE_SCENE)
    return Engine(scene, contact_parameters(scene), s)


def test_a_ballistic_hop_is_one_ejection_with_no_momentum_gained():
    """No wind: a grain thrown up through the level comes back down through it after
    2 v_y / g (buoyant weight: g (1 - rho/sigma) over the added-mass-loaded mass), at the
    same horizontal speed, so its hop takes nothing from the air."""
    vy0, vx0 = 0.5, 1.0
    e = one_grain(2.0 * D, vx0, vy0)
    level = 2.0 * D + 1e-6
    g_eff = e.weight[0] / e.mass[0]
    T = 2 * vy0 / g_eff
    # until just after the landing (the bounce off the floor below comes ~2 ms later)
    h = hops.follow(e, level, T + 3e-4, 1, 0.003, say=None)
    assert len(h["grain"]) == 1 and not h["rebound"][0]
    assert h["duration"][0] == pytest.approx(T, rel=1e-3)
    assert h["length"][0] == pytest.approx(vx0 * T, rel=1e-3)
    s = hops.summarise(h, e.grain_mass, e.width_m, D, 1.2)
    assert s["all"]["stress_m2_per_s2"] == pytest.approx(0.0, abs=1e-12)
    assert s["ejections"]["flux_kg_per_m_s"] == pytest.approx(
        e.grain_mass[0] * vx0 * T / (e.width_m * D * h["time_s"]), rel=1e-3)


def test_a_bounce_on_the_floor_is_a_rebound_with_its_horizontal_ratio():
    """Thrown up from just above the floor: the first hop is an ejection, the bounce off
    the floor starts a rebound, and e_x is the ratio of the x speeds across that bounce."""
    e = one_grain(0.5 * D + 1e-5, 1.0, 0.4)
    level = 0.5 * D + 2e-5
    h = hops.follow(e, level, 0.2, 1, 0.003, say=None)
    assert len(h["grain"]) >= 2
    assert not h["rebound"][0] and h["rebound"][1]
    ex = h["rebound_e_x"][0]
    assert ex == pytest.approx(h["u_launch"][1] / h["u_impact"][0], rel=1e-9)
    assert 0.0 < ex < 1.0            # floor friction takes some x speed
    s = hops.summarise(h, e.grain_mass, e.width_m, D, 1.2)
    assert s["rebounds"]["hops"] == len(h["grain"]) - 1
    assert s["rebounds"]["flux_kg_per_m_s"] > 0
    assert s["rebounds"]["stress_m2_per_s2"] == pytest.approx(0.0, abs=1e-12)   # no wind


def test_the_last_state_is_an_alternating_runs_last_stage_else_the_final_state(tmp_path):
    """A concurrent run has no stages/iter_*/dem: hops continue its final state/grains.npz;
    an alternating run's last stage wins over it; a run with neither is refused (exit 2)."""
    from harness.errors import SceneError
    from harness.grains.state_io import save_state
    f = lambda v: np.array([float(v)])
    st = lambda y: GrainState(x_m=f(1e-3), y_m=f(y), vx_m_per_s=f(0), vy_m_per_s=f(0),
                              omega_rad_per_s=f(0), diameter_m=f(D))
    with pytest.raises(SceneError) as exc:
        hops.last_state(tmp_path)
    assert exc.value.exit_code == 2 and "state/grains.npz" in str(exc.value)
    save_state(tmp_path / "state" / "grains.npz", st(1e-3))
    s, path = hops.last_state(tmp_path)
    assert path == tmp_path / "state" / "grains.npz" and s.y_m[0] == 1e-3
    for it, y in ((1, 2e-3), (2, 3e-3)):
        save_state(tmp_path / "stages" / f"iter_{it:02d}" / "dem" / "dem_state.npz", st(y))
    s, path = hops.last_state(tmp_path)
    assert path.parent.parent.name == "iter_02" and s.y_m[0] == 3e-3
