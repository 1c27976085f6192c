"""Classical transport-rate formulas and the threshold friction velocity (SI)."""
from __future__ import annotations

import math

from .constants import BAGNOLD_A, GRAVITY_M_PER_S2, KAWAMURA_K


def bagnold_threshold_u_star(diameter_m, sigma_kg_m3, rho_kg_m3, a: float = BAGNOLD_A,
                             g_m_per_s2: float = GRAVITY_M_PER_S2) -> float:
    """u*t = A sqrt((sigma - rho)/rho g d), m/s."""
    return a * math.sqrt((sigma_kg_m3 - rho_kg_m3) / rho_kg_m3 * g_m_per_s2 * diameter_m)


def kawamura_flux(u_star, u_star_t, rho_kg_m3, k: float = KAWAMURA_K,
                  g_m_per_s2: float = GRAVITY_M_PER_S2) -> float:
    """Kawamura (1951): q = K rho/g (u* - u*t)(u* + u*t)^2, kg/(m s); 0 below threshold."""
    if u_star <= u_star_t:
        return 0.0
    return k * rho_kg_m3 / g_m_per_s2 * (u_star - u_star_t) * (u_star + u_star_t) ** 2


def lettau_flux(u_star, u_star_t, rho_kg_m3, diameter_m, c: float = 6.7,
                d_ref_m: float = 2.5e-4, g_m_per_s2: float = GRAVITY_M_PER_S2) -> float:
    """Lettau & Lettau (1978): q = C sqrt(d/D) rho/g u*^2 (u* - u*t), kg/(m s)."""
    if u_star <= u_star_t:
        return 0.0
    return (c * math.sqrt(diameter_m / d_ref_m) * rho_kg_m3 / g_m_per_s2
            * u_star ** 2 * (u_star - u_star_t))


def bagnold_flux(u_star, rho_kg_m3, diameter_m, c: float = 1.8,
                 d_ref_m: float = 2.5e-4, g_m_per_s2: float = GRAVITY_M_PER_S2) -> float:
    """Bagnold (1941): q = C sqrt(d/D) rho/g u*^3, kg/(m s) (C = 1.8 for naturally graded sand)."""
    return c * math.sqrt(diameter_m / d_ref_m) * rho_kg_m3 / g_m_per_s2 * u_star ** 3
