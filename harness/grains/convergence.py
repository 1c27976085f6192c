"""The DEM stage's convergence rule (paper section 2.3), shared by every backend.

After each interval of dem.check_interval seconds the interval-averaged horizontal
grain velocity profile u_p(y) and the flux q are compared with the previous interval:

  profile change = sqrt( sum_j w_j (u_j - u'_j)^2 / sum_j w_j max(ubar_j^2, u_floor^2) )

over the bins j seen in both intervals, with weights w_j = (n_j + n'_j) / 2 the mean
number of grain samples per interval in bin j (so the profile is weighted by where the
grains are, and a bin visited by one grain once cannot dominate), ubar_j = (u_j + u'_j)/2
and u_floor = PROFILE_FLOOR_M_PER_S (a bed at rest is not "changing by 100%" because its
velocities are 1e-6 m/s of noise);

  flux change = |q - q'| / max(|q|, |q'|, FLUX_FLOOR_KG_PER_M_S).

The stage has converged when both changes are below dem.tolerance, after at least
max(dem.min_intervals, 2) intervals; it stops unconverged at dem.max_time.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

PROFILE_FLOOR_M_PER_S = 1.0e-3
FLUX_FLOOR_KG_PER_M_S = 1.0e-6


@dataclass(frozen=True)
class IntervalSummary:
    time_s: float                 # simulated time at the end of the interval (stage clock)
    flux_kg_per_m_s: float
    u_p_m_per_s: np.ndarray       # per bin, NaN where empty
    samples: np.ndarray           # grain samples per bin in this interval
    n_samples: int                # snapshots in this interval


def profile_change(cur: IntervalSummary, prev: IntervalSummary) -> float:
    n_cur = cur.samples / max(cur.n_samples, 1)
    n_prev = prev.samples / max(prev.n_samples, 1)
    both = (cur.samples > 0) & (prev.samples > 0)
    if not both.any():
        return float("inf")
    w = 0.5 * (n_cur + n_prev)[both]
    u, v = cur.u_p_m_per_s[both], prev.u_p_m_per_s[both]
    ubar2 = np.maximum((0.5 * (u + v)) ** 2, PROFILE_FLOOR_M_PER_S ** 2)
    return float(np.sqrt(np.sum(w * (u - v) ** 2) / np.sum(w * ubar2)))


def flux_change(cur: IntervalSummary, prev: IntervalSummary) -> float:
    q, p = cur.flux_kg_per_m_s, prev.flux_kg_per_m_s
    return abs(q - p) / max(abs(q), abs(p), FLUX_FLOOR_KG_PER_M_S)


def judge(intervals: list[IntervalSummary], tolerance: float, min_intervals: int
          ) -> tuple[bool, float, float]:
    """(converged, profile change, flux change) after the latest interval."""
    if len(intervals) < 2:
        return False, float("inf"), float("inf")
    dp = profile_change(intervals[-1], intervals[-2])
    dq = flux_change(intervals[-1], intervals[-2])
    ok = len(intervals) >= max(min_intervals, 2) and dp < tolerance and dq < tolerance
    return ok, dp, dq
