"""Batch means for correlated time series, and the two-sample test built on them.

A DEM flux series is strongly autocorrelated (quick scene: rho(0.1 s) ~ 0.8, integrated
autocorrelation time ~0.4 s), so the spread of the samples says nothing about the error
of their mean. Batch means: cut the series into k consecutive batches of length b, take
each batch's mean; if b is several correlation times the batch means are nearly
independent and SE(mean)^2 = var(batch means) / k.

Choosing b: the integrated autocorrelation time tau_int = dt (1/2 + sum_t rho(t)) is
estimated with Sokal's automatic window (sum up to the first lag M with M >= 5 tau(M)),
and b = BATCH_TAUS * tau_int. For an exponentially decaying autocorrelation with time
tau, batches of b = 4 tau have a lag-1 correlation of their means of 0.16 and
underestimate SE by ~13 % (var(SE^2) factor 1 - (1 - e^-x)/x, x = b/tau), a compromise
with the number of batches a few seconds of DEM allow; the measured lag-1 correlation of
the batch means is reported with every result so the choice can be judged.

Ratio estimates (a mean grain velocity in a bin = sum u / number of samples, with the
number of samples itself random) use the delta method on the batch sums:
SE(R)^2 = sum_b (u_b - R n_b)^2 / (k (k - 1) nbar^2).

The difference of two independent estimates is tested against Student's t with the
Welch-Satterthwaite degrees of freedom.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..analysis.timeseries import (BATCH_TAUS, SOKAL_WINDOW,  # noqa: F401 (re-exported)
                                   autocorrelation, integrated_time)

MIN_BATCHES = 4           # fewer batches than this and the CI means little


@dataclass(frozen=True)
class BatchMean:
    mean: float
    se: float             # standard error of the mean, from the batches
    batches: int
    batch_s: float        # batch length, s
    lag1: float           # lag-1 correlation of the batch means (NaN below 3 batches)

    @property
    def dof(self) -> int:
        return self.batches - 1


def _lag1(m: np.ndarray) -> float:
    if len(m) < 3 or np.std(m[:-1]) == 0 or np.std(m[1:]) == 0:
        return math.nan
    return float(np.corrcoef(m[:-1], m[1:])[0, 1])


def batches(blocks: np.ndarray, per_batch: int) -> np.ndarray:
    """Sum consecutive groups of ``per_batch`` blocks (rows); a partial last group is
    dropped."""
    blocks = np.asarray(blocks, dtype=float)
    k = len(blocks) // per_batch
    return blocks[:k * per_batch].reshape(k, per_batch, *blocks.shape[1:]).sum(axis=1)


def batch_mean(values: np.ndarray, batch_s: float) -> BatchMean:
    """Mean and SE from per-batch means ``values`` (batches of equal length)."""
    v = np.asarray(values, dtype=float)
    k = len(v)
    se = float(np.std(v, ddof=1) / math.sqrt(k)) if k > 1 else math.inf
    return BatchMean(float(np.mean(v)) if k else math.nan, se, k, batch_s, _lag1(v))


def ratio_mean(num: np.ndarray, den: np.ndarray, batch_s: float) -> BatchMean:
    """R = sum num / sum den with the delta-method SE over the batches."""
    num, den = np.asarray(num, float), np.asarray(den, float)
    k = len(num)
    r = float(num.sum() / den.sum()) if den.sum() > 0 else math.nan
    if k < 2 or den.sum() <= 0:
        return BatchMean(r, math.inf, k, batch_s, math.nan)
    nbar = den.mean()
    se = math.sqrt(float(np.sum((num - r * den) ** 2)) / (k * (k - 1) * nbar * nbar))
    with np.errstate(invalid="ignore", divide="ignore"):
        per = np.where(den > 0, num / np.where(den > 0, den, 1.0), np.nan)
    return BatchMean(r, se, k, batch_s, _lag1(per[np.isfinite(per)]))


@dataclass(frozen=True)
class Difference:
    a: float
    b: float
    diff: float            # a - b
    ci_half: float         # half-width of the level CI of the difference
    dof: float
    rel_diff: float        # |a - b| / max(|a|, |b|)
    within_rel: bool       # rel_diff <= rel_tol
    within_ci: bool        # |a - b| <= ci_half
    ok: bool               # either

    def as_dict(self) -> dict:
        return {k: (float(v) if not isinstance(v, bool) else v) for k, v in vars(self).items()}


def difference(a: BatchMean, b: BatchMean, rel_tol: float = 0.10, level: float = 0.95
               ) -> Difference:
    """Is a - b zero within rel_tol (relative) or within the level CI (Welch t)?"""
    from scipy import stats
    va, vb = a.se ** 2, b.se ** 2
    se = math.sqrt(va + vb)
    if a.dof > 0 and b.dof > 0 and se > 0 and math.isfinite(se):
        dof = (va + vb) ** 2 / (va * va / a.dof + vb * vb / b.dof) if va + vb > 0 else math.inf
        half = float(stats.t.ppf(0.5 + level / 2, dof)) * se
    else:
        dof, half = 0.0, (0.0 if se == 0 else math.inf)
    d = a.mean - b.mean
    scale = max(abs(a.mean), abs(b.mean))
    rel = abs(d) / scale if scale > 0 else 0.0
    within_rel, within_ci = bool(rel <= rel_tol), bool(abs(d) <= half)
    return Difference(a.mean, b.mean, d, half, dof, rel, within_rel, within_ci,
                      within_rel or within_ci)
