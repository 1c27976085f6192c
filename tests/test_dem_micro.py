"""Micro-checks of the native DEM against analytic results (contacts, drag, energy)."""
import dataclasses

import numpy as np
import pytest

from reference import REFERENCE_SCENE
from harness.errors import SolverError
from harness.grains.native import NativeDEM
from harness.grains.native import kernel as K
from harness.grains.native.engine import INERTIA_FACTOR, Engine
from harness.wind.loglaw import log_law_wind
from harness.physics import contact as pc
from harness.physics.drag import terminal_velocity_m_per_s
from harness.scene import contact_parameters, load
from harness.wind.grid import column
from harness.verification import micro
from harness.verification.micro import D, coulomb_impulse_ratio, energy, fine, run_contact, state

@pytest.fixture(scope="module")
def quick():
    return load(REFERENCE_SCENE)


def test_head_on_grain_grain_restitution(quick):
    cp = fine(contact_parameters(quick))
    w = quick.bed.width
    v0 = 1.0
    gap = 0.5 * v0 * cp.time_step_s
    e = Engine(quick, cp, state([0.5 * w - 0.5 * D - gap, 0.5 * w + 0.5 * D + gap], 0.1,
                                vx=[0.5 * v0, -0.5 * v0]))
    run_contact(e, lambda e: e.cnt[K.C_CONTACTS] > 0)
    e_meas = -(e.vx[0] - e.vx[1]) / v0
    e_theory = pc.restitution(cp.kn_n_per_m, cp.m_eff_kg, cp.gamma_n_per_s)
    assert abs(e_meas - e_theory) < 1e-3
    assert abs(e.vy[0] - e.vy[1]) < 1e-12          # uniform gravity, no relative motion


def test_head_on_floor_restitution(quick):
    cp = fine(contact_parameters(quick))
    v0 = 3.0
    e = Engine(quick, cp, state([1e-3], [0.5 * D + 2 * v0 * cp.time_step_s], vy=-v0))
    vin = []
    while not e.wtouch[0]:
        vin.append(e.vy[0])
        e.step(1)
    run_contact(e, lambda e: e.wtouch[0] > 0)
    e_meas = -e.vy[0] / vin[-1]
    assert abs(e_meas - cp.wall_restitution) < 1e-3
    assert cp.wall_restitution == pytest.approx(
        pc.restitution(cp.kn_n_per_m, cp.mass_kg, cp.gamma_n_per_s))


def oblique(quick, ratio):
    """The impulse ratio and contact parameters of micro.oblique, its spin check held."""
    r, cp, spin_error = micro.oblique(quick, ratio)
    assert spin_error < 1e-9                       # I dw = r m dvx
    return r, cp


def test_oblique_impact_stick_slip(quick):
    cp = contact_parameters(quick)
    mu, e_w = cp.friction, cp.wall_restitution
    # rigid-disc theory: sliding lasts the whole contact iff vt/vn > mu (1+e)(1 + m r^2/I)
    threshold = mu * (1.0 + e_w) * (1.0 + 1.0 / INERTIA_FACTOR[quick.contact.inertia])
    slide = coulomb_impulse_ratio(cp)
    assert mu < slide < 1.1 * mu
    r_slide, _ = oblique(quick, 3.0 * threshold)
    r_stick, _ = oblique(quick, 0.3 * threshold)
    assert abs(r_slide - slide) / slide < 1e-3   # Coulomb limit throughout the contact
    assert r_stick < 0.8 * mu                    # the contact sticks: below the limit
    ratios = [oblique(quick, f * threshold)[0] / slide for f in (0.3, 0.6, 1.5, 3.0)]
    assert all(b >= a - 1e-3 for a, b in zip(ratios, ratios[1:]))
    assert ratios[-2] > 0.99                     # beyond the threshold: sliding


def test_terminal_velocity_in_still_air():
    scene = load(REFERENCE_SCENE, ["domain.height=6.0"])
    cp = dataclasses.replace(contact_parameters(scene), time_step_s=1.0e-4)
    col = column(scene)
    wind = log_law_wind(scene, col)
    still = dataclasses.replace(wind, U_m_per_s=np.zeros(col.n))
    e = Engine(scene, cp, state([1e-3], scene.bed.depth + 5.9))
    e.set_wind(still)
    e.step(20000)                              # 2 s, about 9 settling time constants
    w = terminal_velocity_m_per_s(D, scene.sand.density, scene.air.density,
                                  scene.air.kinematic_viscosity)
    assert e.y[0] > 0.01
    assert abs(-e.vy[0] - w) / w < 1e-3
    assert abs(e.vx[0]) < 1e-12


def test_undamped_collisions_conserve_energy(quick):
    # velocity Verlet's energy error per collision is first order in dt here (the
    # contact force switches on between steps): 2000 steps per contact time
    cp = fine(contact_parameters(quick), 2000.0, gamma_n_per_s=0.0, gamma_t_per_s=0.0,
              friction=0.0)
    n = 8
    x = (np.arange(n) + 0.5) * quick.bed.width / n        # 1.08 d apart, periodic
    y = 0.5 * D + 0.02 * D + 0.3 * D * (np.arange(n) % 2)
    vx = 0.8 * (-1.0) ** np.arange(n)
    e = Engine(quick, cp, state(x, y, vx=vx, vy=-0.3))
    e0 = energy(e)
    pair_steps = floor_steps = 0
    for _ in range(1000):
        e.step(10)
        pair_steps += int(e.cnt[K.C_CONTACTS])
        floor_steps += int(e.wtouch.sum())
    assert pair_steps > 100 and floor_steps > 100            # collisions happened
    assert abs(energy(e) - e0) / e0 < 1e-6


def test_blow_up_raises_solver_error():
    scene = load(REFERENCE_SCENE, ["dem.allow_unstable=true", "dem.time_step=2e-4",
                           "dem.settle_time=0.05"])
    dem = NativeDEM(scene, column(scene))
    with pytest.raises(SolverError) as err:
        dem.prepare()
    assert "step" in str(err.value) and "grain" in str(err.value)


def test_drag_uses_interpolated_wind_at_each_grain(quick):
    """F = c(|U_rel|) (U(y) - u, -v) with U(y) = WindProfile.U_at(y - depth), c of eq. 14."""
    from harness.physics.drag import drag_linear_coefficient
    col = column(quick)
    wind = log_law_wind(quick, col, -1e-3)
    n = 400
    rng = np.random.default_rng(5)
    y_dem = np.sort(rng.uniform(0.6 * D, quick.bed.depth + quick.domain.height - D, n))
    x = rng.uniform(0, quick.bed.width, n)
    keep = np.ones(n, bool)                    # drop grains that touch another one
    for i in range(n):
        dx = np.abs(x - x[i])
        dx = np.minimum(dx, quick.bed.width - dx)
        near = np.hypot(dx, y_dem - y_dem[i]) < 1.01 * D
        near[i] = False
        if keep[i] and near[keep].any():
            keep[i] = False
    x, y_dem = x[keep], y_dem[keep]
    vx, vy = rng.uniform(-1, 5, x.size), rng.uniform(-1, 1, x.size)
    e = Engine(quick, contact_parameters(quick), state(x, y_dem, vx=vx, vy=vy))
    e.set_wind(wind)
    e.setup()
    st = e.get_state()
    U = wind.U_at(y_dem - quick.bed.depth)
    ur, vr = U - vx, -vy
    c = drag_linear_coefficient(np.hypot(ur, vr), D, quick.air.density,
                                quick.air.kinematic_viscosity)
    floor = y_dem < 0.5 * D
    assert not floor.any()
    fx, fy = st.history["fx"], st.history["fy"]
    w = pc.buoyant_weight_n(D, quick.sand.density, quick.air.density)
    np.testing.assert_allclose(fx, c * ur, rtol=1e-12, atol=1e-22)
    np.testing.assert_allclose(fy, c * vr - w, rtol=1e-12, atol=1e-22)


def test_reflecting_top_counts_hits(quick):
    cp = contact_parameters(quick)
    top = quick.bed.depth + quick.domain.height
    e = Engine(quick, cp, state([1e-3], top - 1e-5, vy=5.0))
    e.step(10)
    assert e.top_hits == 1
    assert e.vy[0] < -4.9 and e.y[0] < top


def test_an_overlap_beyond_half_a_diameter_names_both_grains(quick):
    """The pair loop's own failure: two grains placed 0.6 d into each other (among others
    that touch nothing) stop the step with a SolverError naming the pair."""
    cp = contact_parameters(quick)
    w = quick.bed.width
    xs = [0.2 * w, 0.2 * w + 0.4 * D, 0.6 * w, 0.8 * w]
    e = Engine(quick, cp, state(xs, 0.1))
    with pytest.raises(SolverError, match=r"grain-grain overlap beyond half a diameter "
                                          r"\(grain [01] and grain [01];"):
        e.step(1)
