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
