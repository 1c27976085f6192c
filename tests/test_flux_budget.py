"""The momentum budget behind the Kawamura check (harness.physics.flux)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from harness.physics import flux as pf


def test_grain_borne_stress_integrates_the_drag_above_a_height():
    faces = np.array([-1.0, 0.0, 1.0, 3.0])          # cells of 1, 1 and 2 m
    drag = np.array([-0.5, -0.2, -0.05])              # m/s^2
    assert pf.grain_borne_stress(faces, drag, 3.0) == 0.0
    assert pf.grain_borne_stress(faces, drag, 1.0) == pytest.approx(0.1)
    assert pf.grain_borne_stress(faces, drag, 0.0) == pytest.approx(0.3)
    assert pf.grain_borne_stress(faces, drag, 0.5) == pytest.approx(0.2)   # half of cell 2
    assert pf.grain_borne_stress(faces, drag, -1.0) == pytest.approx(0.8)


def test_budget_factors_multiply_to_the_kawamura_ratio():
    ut, us, rho = 0.255, 0.6, 1.2
    qk = pf.kawamura_flux(us, ut, rho)
    # the theory's own state: grains carry u*^2 - u*t^2 and move q_K
    b = pf.kawamura_budget(qk, us, ut, rho, us ** 2 - ut ** 2)
    assert b["stress_share"] == pytest.approx(1.0)
    assert b["transport_efficiency"] == pytest.approx(1.0)
    assert b["surface_fluid_u_star_m_per_s"] == pytest.approx(ut)
    for q, tau in ((0.04, 0.35), (0.1, 0.2), (0.02, 0.36)):
        b = pf.kawamura_budget(q, us, ut, rho, tau)
        assert b["stress_share"] * b["transport_efficiency"] == pytest.approx(q / qk, rel=1e-12)
    b = pf.kawamura_budget(0.0, us, ut, rho, 0.0)
    assert math.isnan(b["transport_efficiency"])


def test_owen_flux_matches_its_formula_and_vanishes_below_threshold():
    ut, rho, ws = 0.255, 1.2, 3.39
    q = pf.owen_flux(0.6, ut, rho, ws)
    assert q == pytest.approx((0.25 + ws / 1.8) * rho / 9.81 * 0.216 * (1 - (ut / 0.6) ** 2),
                              rel=1e-3)
    assert pf.owen_flux(0.2, ut, rho, ws) == 0.0
    c = pf.classic_fluxes(0.6, 3e-4, 2650.0, 1.2, 1.5e-5)
    # the settling velocity balances the paper's drag law (eq. 14) against the buoyant weight
    w = c["settling_velocity_m_per_s"]
    cd = 0.4 + 24 * 1.5e-5 / (3e-4 * w)
    assert 0.5 * 1.2 * cd * w ** 2 * math.pi / 4 * 9e-8 == pytest.approx(
        (2650 - 1.2) * math.pi / 6 * 2.7e-11 * 9.81, rel=1e-6)
    assert set(c) >= {"kawamura_1951", "owen_1964", "bagnold_1941", "lettau_1978"}
