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


class StageLog:
    """The bookkeeping of one DEM stage, shared by the backends: per interval its
    accumulator, summary and record; the convergence verdict and its reason; the
    statistics of the stage (the last two intervals)."""

    def __init__(self, tolerance: float, min_intervals: int, max_time_s: float):
        self.tolerance, self.min_intervals, self.max_time_s = tolerance, min_intervals, max_time_s
        self.summaries: list[IntervalSummary] = []
        self.accumulators: list = []
        self.records: list[dict] = []
        self.converged = False
        self.reason = ""

    def add(self, acc, time_s: float, interval_s: float) -> tuple[bool, float, float]:
        """Close an interval (its Accumulator, the stage clock at its end); returns
        (converged, profile change, flux change)."""
        u, n = acc.velocity_profile()
        self.summaries.append(IntervalSummary(time_s=time_s, flux_kg_per_m_s=acc.flux_kg_per_m_s,
                                              u_p_m_per_s=u, samples=n, n_samples=acc.samples))
        self.accumulators.append(acc)
        ok, dp, dq = judge(self.summaries, self.tolerance, self.min_intervals)
        self.records.append({"time_s": time_s, "flux_kg_per_m_s": acc.flux_kg_per_m_s,
                             "profile_change": dp, "flux_change": dq})
        self.converged = ok
        k = len(self.records)
        if ok:
            self.reason = (f"converged after {k} intervals of {interval_s:.4g} s: profile "
                           f"change {dp:.3g} and flux change {dq:.3g} < {self.tolerance}")
        else:
            self.reason = (f"not converged: reached dem.max_time = {self.max_time_s} s "
                           f"({k} intervals); last profile change {dp:.3g}, flux change "
                           f"{dq:.3g} (tolerance {self.tolerance})")
        return ok, dp, dq

    def message(self, label: str = "") -> str:
        r = self.records[-1]
        return (f"DEM interval {len(self.records)}{label}: q = {r['flux_kg_per_m_s']:.4g} "
                f"kg/(m s), profile change {r['profile_change']:.3g}, flux change "
                f"{r['flux_change']:.3g}")

    def final(self):
        """The stage's statistics accumulate the last two intervals (or the only one)."""
        a = self.accumulators
        return a[-1] + a[-2] if len(a) >= 2 else a[-1]

    @property
    def averaged_intervals(self) -> int:
        return min(2, len(self.accumulators))
