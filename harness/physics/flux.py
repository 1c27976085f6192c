"""Classical transport-rate formulas and the threshold friction velocity (SI)."""
from __future__ import annotations

import math

import numpy as np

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


def owen_flux(u_star, u_star_t, rho_kg_m3, settling_m_per_s,
              g_m_per_s2: float = GRAVITY_M_PER_S2) -> float:
    """Owen (1964): q = (0.25 + w_s / (3 u*)) rho/g u*^3 (1 - u*t^2/u*^2), kg/(m s), with
    w_s the grains' terminal (settling) velocity; 0 below threshold."""
    if u_star <= u_star_t:
        return 0.0
    return ((0.25 + settling_m_per_s / (3.0 * u_star)) * rho_kg_m3 / g_m_per_s2
            * u_star ** 3 * (1.0 - (u_star_t / u_star) ** 2))


def classic_fluxes(u_star, diameter_m, sigma_kg_m3, rho_kg_m3, nu_m2_per_s) -> dict:
    """The four classic transport-rate formulas at u*, kg/(m s) (Owen's with the settling
    velocity of the model's own drag law, eq. 14)."""
    from .drag import terminal_velocity_m_per_s
    ut = bagnold_threshold_u_star(diameter_m, sigma_kg_m3, rho_kg_m3)
    ws = terminal_velocity_m_per_s(diameter_m, sigma_kg_m3, rho_kg_m3, nu_m2_per_s)
    return {"kawamura_1951": kawamura_flux(u_star, ut, rho_kg_m3),
            "owen_1964": owen_flux(u_star, ut, rho_kg_m3, ws),
            "bagnold_1941": bagnold_flux(u_star, rho_kg_m3, diameter_m),
            "lettau_1978": lettau_flux(u_star, ut, rho_kg_m3, diameter_m),
            "settling_velocity_m_per_s": ws}


def grain_borne_stress(faces_m, drag_source_m_per_s2, y_m: float) -> float:
    """Kinematic stress the grains take from the air above height y, m^2/s^2:
    -integral_y^top F dy, with F = beta (u_p - U) the cell-averaged drag source of the wind
    column (m/s^2, negative where the grains slow the air) on cells between faces_m. Linear
    in y inside a cell."""
    faces = np.asarray(faces_m, dtype=float)
    f = np.asarray(drag_source_m_per_s2, dtype=float) * np.diff(faces)
    above = np.concatenate([np.cumsum(f[::-1])[::-1], [0.0]])   # integral from each face up
    return float(-np.interp(y_m, faces, above))


def kawamura_budget(flux_kg_per_m_s: float, u_star: float, u_star_t: float, rho_kg_m3: float,
                    tau_g_m2_per_s2: float, k: float = KAWAMURA_K,
                    g_m_per_s2: float = GRAVITY_M_PER_S2) -> dict:
    """Where a counted flux q stands against Kawamura's, as two exact factors.

    Kawamura's formula is the Bagnold-Owen momentum budget: the fluid stress at the surface
    falls to the threshold, so the grains carry tau_K = u*^2 - u*t^2 (kinematic), and each
    unit of that stress moves q_K / (rho tau_K) = K (u* + u*t) / g seconds of flux. With
    the grain-borne stress tau_g measured at the bed surface,

        q / q_K = (tau_g / tau_K) x [(q / (rho tau_g)) / (K (u* + u*t) / g)]
                =  stress_share    x  transport_efficiency.

    stress_share < 1: the grains take less of the wind's momentum than the theory assumes
    (the surface stress stays above threshold); transport_efficiency < 1: each unit of the
    momentum they take moves less sand (slower grains or shorter hops per momentum gained).
    """
    tau_k = u_star ** 2 - u_star_t ** 2
    per_stress_k = k * (u_star + u_star_t) / g_m_per_s2
    fluid = u_star ** 2 - tau_g_m2_per_s2
    out = {"grain_borne_stress_m2_per_s2": tau_g_m2_per_s2,
           "kawamura_grain_borne_stress_m2_per_s2": tau_k,
           "surface_fluid_u_star_m_per_s": math.sqrt(fluid) if fluid > 0 else 0.0,
           "flux_per_grain_borne_stress_s": math.nan,
           "kawamura_flux_per_grain_borne_stress_s": per_stress_k,
           "stress_share": tau_g_m2_per_s2 / tau_k if tau_k > 0 else math.nan,
           "transport_efficiency": math.nan}
    if tau_g_m2_per_s2 > 0 and tau_k > 0:
        per = flux_kg_per_m_s / (rho_kg_m3 * tau_g_m2_per_s2)
        out["flux_per_grain_borne_stress_s"] = per
        out["transport_efficiency"] = per / per_stress_k
    return out
