"""Linear spring-dashpot contacts as in LAMMPS gran/hooke/history (SI units).

LAMMPS convention (pair gran/hooke/history, fix wall/gran hooke/history):
  F_n = k_n delta n - m_eff gamma_n v_n,   F_t = -(k_t xi + m_eff gamma_t v_t), |F_t| <= mu |F_n|
with m_eff = m_i m_j / (m_i + m_j) for a pair and m_eff = m_i against the wall; gamma in 1/s.
Masses here are *inertial* masses: grain mass plus added mass, (sigma + C_M rho) A3 d^3,
which is how eq. 11's left-hand side enters an integrator.
"""
from __future__ import annotations

import math

from .constants import A3, ADDED_MASS_COEFFICIENT, GRAVITY_M_PER_S2


def inertial_mass_kg(diameter_m, sigma_kg_m3, rho_kg_m3):
    """rho (sigma/rho + C_M) A3 d^3: grain plus added mass (eq. 11), kg."""
    return (sigma_kg_m3 + ADDED_MASS_COEFFICIENT * rho_kg_m3) * A3 * diameter_m ** 3


def grain_mass_kg(diameter_m, sigma_kg_m3):
    return sigma_kg_m3 * A3 * diameter_m ** 3


def buoyant_weight_n(diameter_m, sigma_kg_m3, rho_kg_m3, g_m_per_s2: float = GRAVITY_M_PER_S2):
    """rho (sigma/rho - 1) A3 d^3 g (eq. 12), N."""
    return (sigma_kg_m3 - rho_kg_m3) * A3 * diameter_m ** 3 * g_m_per_s2


def gamma_n_from_restitution(restitution: float, kn_n_per_m: float, m_eff_kg: float) -> float:
    """gamma_n (1/s) giving restitution e for a head-on impact of reduced mass m_eff.

    m x'' + m gamma x' + k x = 0 gives e = exp(-gamma t_c / 2) with
    t_c = pi / sqrt(k/m - gamma^2/4), hence gamma = -2 ln(e) w0 / sqrt(pi^2 + ln(e)^2)."""
    if not 0.0 < restitution <= 1.0:
        raise ValueError(f"restitution must be in (0, 1], got {restitution}")
    w0 = math.sqrt(kn_n_per_m / m_eff_kg)
    le = math.log(restitution)
    return -2.0 * le * w0 / math.sqrt(math.pi ** 2 + le ** 2)


def contact_time_s(kn_n_per_m: float, m_eff_kg: float, gamma_n_per_s: float) -> float:
    """Duration of a head-on spring-dashpot contact, s."""
    wd2 = kn_n_per_m / m_eff_kg - 0.25 * gamma_n_per_s ** 2
    if wd2 <= 0.0:
        return math.inf  # overdamped
    return math.pi / math.sqrt(wd2)


def restitution(kn_n_per_m: float, m_eff_kg: float, gamma_n_per_s: float) -> float:
    """Analytic normal restitution of a head-on impact (force may turn attractive near the
    end of contact in this model; LAMMPS does not clip it, neither do we)."""
    tc = contact_time_s(kn_n_per_m, m_eff_kg, gamma_n_per_s)
    return 0.0 if math.isinf(tc) else math.exp(-0.5 * gamma_n_per_s * tc)


def stiffness_for_overlap(overlap_m: float, impact_speed_m_per_s: float, m_eff_kg: float) -> float:
    """k_n so that an undamped head-on impact at this speed overlaps by overlap_m, N/m."""
    return m_eff_kg * impact_speed_m_per_s ** 2 / overlap_m ** 2


def impact_overlap_m(kn_n_per_m: float, impact_speed_m_per_s: float, m_eff_kg: float) -> float:
    """Peak overlap of an undamped head-on impact, m (an upper bound with damping)."""
    return impact_speed_m_per_s * math.sqrt(m_eff_kg / kn_n_per_m)


# Highest vibration mode of a dense triangular packing with normal springs k_n and
# tangential springs k_t: omega_max^2 = (6 k_n + 2 k_t)/m = (3 + k_t/k_n) k_n / m_eff.
def packing_mode_factor(stiffness_ratio: float) -> float:
    return math.sqrt(3.0 + stiffness_ratio)


def critical_time_step_s(kn_n_per_m: float, m_eff_kg: float, gamma_n_per_s: float,
                         stiffness_ratio: float) -> float:
    """Largest stable velocity-Verlet step for the stiffest mode of a packed bed, s.

    For a damped oscillator (frequency w, damping ratio z) velocity Verlet is stable for
    w dt < 2 (sqrt(1 + z^2) - z). In the packing's highest mode w = f w0 and z = f z0 with
    f = packing_mode_factor; w0 = sqrt(k_n/m_eff), z0 = gamma_n / (2 w0)."""
    f = packing_mode_factor(stiffness_ratio)
    w0 = math.sqrt(kn_n_per_m / m_eff_kg)
    z = f * gamma_n_per_s / (2.0 * w0)
    return 2.0 * (math.sqrt(1.0 + z * z) - z) / (f * w0)
