"""Grain drag, eqs 11, 12 and 14 of the paper.

F = 1/2 rho C_D |U_rel| U_rel A2 d^2 with C_D = C_Dinf + 24 nu / (d |U_rel|), so
F = c U_rel with the linear coefficient

    c(|U_rel|) = 1/2 rho A2 d^2 (C_Dinf |U_rel| + 24 nu / d)   [kg/s],

which is smooth at U_rel = 0 (Stokes limit). All functions broadcast over NumPy arrays.
"""
from __future__ import annotations

import math

import numpy as np

from .constants import A2, A3, DRAG_COEFFICIENT_INF, GRAVITY_M_PER_S2


def drag_coefficient(rel_speed_m_per_s, diameter_m, nu_m2_per_s):
    """C_D of eq. 14 (dimensionless); infinite at zero relative speed."""
    return DRAG_COEFFICIENT_INF + 24.0 * nu_m2_per_s / (diameter_m * np.asarray(rel_speed_m_per_s))


def drag_linear_coefficient(rel_speed_m_per_s, diameter_m, rho_kg_m3, nu_m2_per_s):
    """c in F = c (U - u_p), kg/s, for a relative speed |U - u_p| in m/s."""
    return 0.5 * rho_kg_m3 * A2 * diameter_m ** 2 * (
        DRAG_COEFFICIENT_INF * rel_speed_m_per_s + 24.0 * nu_m2_per_s / diameter_m)


def sphere_volume_m3(diameter_m):
    return A3 * diameter_m ** 3


def terminal_velocity_m_per_s(diameter_m, sigma_kg_m3, rho_kg_m3, nu_m2_per_s,
                              g_m_per_s2: float = GRAVITY_M_PER_S2) -> float:
    """Settling speed w in still air where drag balances the buoyant weight:
    1/2 rho A2 d^2 (C_Dinf w^2 + 24 nu w / d) = (sigma - rho) A3 d^3 g."""
    a = 0.5 * rho_kg_m3 * A2 * diameter_m ** 2 * DRAG_COEFFICIENT_INF
    b = 0.5 * rho_kg_m3 * A2 * diameter_m * 24.0 * nu_m2_per_s
    c = (sigma_kg_m3 - rho_kg_m3) * A3 * diameter_m ** 3 * g_m_per_s2
    return (-b + math.sqrt(b * b + 4.0 * a * c)) / (2.0 * a)
