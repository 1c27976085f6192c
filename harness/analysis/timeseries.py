"""The error of a time average of a correlated series, and the cycles in it.

A coupled run's flux series (per DEM stage in the alternating mode, per block of
dem.check_interval seconds in the concurrent mode) is autocorrelated: the spread of its
values says nothing about the error of their mean until the correlation is counted.

- ``integrated_time``: tau_int = dt (1/2 + sum_t rho(t)) with Sokal's automatic window
  (the sum runs to the first lag M with M >= 5 tau(M));
- ``mean_error``: the mean and its standard error by batch means: batches of
  ceil(BATCH_TAUS tau_int) samples, SE^2 = var(batch means) / k; with fewer than
  MIN_BATCHES batches the error falls back on sd sqrt(2 tau_int / n) (flagged);
- ``dominant_period``: the lag of the highest autocorrelation peak after the first zero
  crossing, if it stands above both 0.2 and the 2/sqrt(n) noise level of the estimate:
  a swing of the series rather than noise (a window shorter than the swing cannot give
  a steady mean);
- ``halves``: the means of the two halves of a series and whether they agree within
  2 combined standard errors (a drift that the mean of the whole would hide).
"""
from __future__ import annotations

import math

import numpy as np

BATCH_TAUS = 4.0          # batch length in integrated autocorrelation times
SOKAL_WINDOW = 5.0        # c of Sokal's automatic window M >= c tau(M)
MIN_BATCHES = 4           # fewer batches than this: the sd sqrt(2 tau/n) estimate instead
PERIOD_MIN_CORRELATION = 0.2
HALVES_SIGMAS = 2.0


def autocorrelation(x: np.ndarray) -> np.ndarray:
    """Normalised autocorrelation rho(lag) of a series (FFT, biased estimator)."""
    x = np.asarray(x, dtype=float) - np.mean(x)
    n = len(x)
    f = np.fft.rfft(x, 2 * n)
    ac = np.fft.irfft(f * np.conj(f))[:n]
    return ac / ac[0] if ac[0] > 0 else np.zeros(n)


def integrated_time(x: np.ndarray, dt_s: float) -> float:
    """Integrated autocorrelation time of the series (in the unit of dt_s), at least
    dt_s / 2 (uncorrelated samples), Sokal's automatic window."""
    rho = autocorrelation(x)
    if len(rho) < 2 or not np.any(rho):
        return 0.5 * dt_s
    tau = 0.5 + np.cumsum(rho[1:])          # tau(M) in samples, window M = 1, 2, ...
    m = np.arange(1, len(rho))
    ok = np.nonzero(m >= SOKAL_WINDOW * tau)[0]
    t = tau[ok[0]] if ok.size else tau[-1]
    return float(max(t, 0.5) * dt_s)


def mean_error(x, dt_s: float = 1.0, tau_from=None) -> dict:
    """{"mean", "std_error", "tau_int", "n", "batches", "method"} of the series x sampled
    every dt_s. ``tau_from``: a longer series of the same process to estimate tau_int
    from (e.g. all post-transient stages when only the last few are averaged)."""
    x = np.asarray(x, dtype=float)
    n = len(x)
    if n == 0:
        return {"mean": math.nan, "std_error": math.nan, "tau_int": math.nan, "n": 0,
                "batches": 0, "method": "empty"}
    mean = float(np.mean(x))
    if n < 2:
        return {"mean": mean, "std_error": math.inf, "tau_int": math.nan, "n": n,
                "batches": 0, "method": "one sample"}
    ref = x if tau_from is None or len(tau_from) < n else np.asarray(tau_from, float)
    tau = integrated_time(ref, 1.0)                 # in samples
    per = max(1, int(math.ceil(BATCH_TAUS * tau)))
    k = n // per
    if k >= MIN_BATCHES:
        m = x[:k * per].reshape(k, per).mean(axis=1)
        se = float(np.std(m, ddof=1) / math.sqrt(k))
        method = f"batch means ({k} batches of {per})"
    else:
        se = float(np.std(x, ddof=1) * math.sqrt(2.0 * tau / n))
        method = f"sd sqrt(2 tau/n) (only {k} batches of {per}: a rough estimate)"
    return {"mean": mean, "std_error": se, "tau_int": tau * dt_s, "n": n, "batches": k,
            "method": method}


def dominant_period(x) -> float | None:
    """The period (in samples) of a significant swing of the series, else None."""
    x = np.asarray(x, dtype=float)
    n = len(x)
    if n < 6:
        return None
    rho = autocorrelation(x)
    neg = np.nonzero(rho[1:] < 0)[0]
    if not neg.size:
        return None
    first = int(neg[0]) + 1
    tail = rho[first:n // 2 + 1] if n // 2 + 1 > first else rho[first:]
    if tail.size < 2:
        return None
    lag = int(np.argmax(tail)) + first
    peak = float(rho[lag])
    if peak < max(PERIOD_MIN_CORRELATION, 2.0 / math.sqrt(n)):
        return None
    return float(lag)


def halves(x, tau_samples: float) -> dict:
    """Means of the first and second half of x, their standard errors (sd sqrt(2 tau/m)
    with the whole series' tau_int in samples) and whether they agree within
    HALVES_SIGMAS combined errors."""
    x = np.asarray(x, dtype=float)
    m = len(x) // 2
    if m < 2:
        return {"first": math.nan, "second": math.nan, "z": math.nan, "agree": False,
                "se_first": math.nan, "se_second": math.nan}
    a, b = x[:m], x[len(x) - m:]
    t = max(float(tau_samples), 0.5)
    se = [float(np.std(v, ddof=1) * math.sqrt(2.0 * t / m)) for v in (a, b)]
    comb = math.hypot(*se)
    d = float(np.mean(b) - np.mean(a))
    z = abs(d) / comb if comb > 0 else (0.0 if d == 0 else math.inf)
    return {"first": float(np.mean(a)), "second": float(np.mean(b)), "z": z,
            "agree": bool(z <= HALVES_SIGMAS), "se_first": se[0], "se_second": se[1]}


def _sokal_tau(rho: np.ndarray) -> float:
    """tau_int (in samples) of a normalised autocorrelation by Sokal's window."""
    if len(rho) < 2:
        return 0.5
    t = 0.5 + np.cumsum(rho[1:])
    lags = np.arange(1, len(rho))
    ok = np.nonzero(lags >= SOKAL_WINDOW * t)[0]
    return float(max(t[ok[0]] if ok.size else t[-1], 0.5))


def _mean_acf(xs, centre) -> np.ndarray:
    """The autocorrelations of the series about centre(x), averaged weighted by length,
    to the shortest length."""
    m = min(len(x) for x in xs)
    rho, w = np.zeros(m), 0.0
    for x in xs:
        d = x - centre(x)
        f = np.fft.rfft(d, 2 * len(d))
        ac = np.fft.irfft(f * np.conj(f))[:len(d)]
        if ac[0] > 0:
            rho += len(d) * ac[:m] / ac[0]
            w += len(d)
    return rho / w if w > 0 else np.zeros(m)


def _copy_errors(xs, tau: float):
    per = max(1, int(math.ceil(BATCH_TAUS * tau)))
    out, batches, methods = [], 0, set()
    for x in xs:
        k = len(x) // per
        if k >= MIN_BATCHES:
            b = x[:k * per].reshape(k, per).mean(axis=1)
            se = float(np.std(b, ddof=1) / math.sqrt(k))
            methods.add("batch means")
        elif len(x) > 1:
            se = float(np.std(x, ddof=1) * math.sqrt(2.0 * tau / len(x)))
            methods.add("sd sqrt(2 tau/n)")
        else:
            se = math.inf
            methods.add("one sample")
        batches += k
        out.append(se)
    return out, batches, per, methods


def pooled(series, dt_s: float = 1.0) -> dict:
    """The mean of N independent series of one process (the copies of a run: each its
    own window of block fluxes sampled every dt_s) and its standard error, with one
    integrated autocorrelation time for all, from the copies' autocorrelations averaged
    (weighted by length; Sokal's window). Two such times: about each copy's own mean
    (tau_own: what the copies' agreement is judged with, chi2_per_dof of their means
    about the pooled one in their own errors over N - 1, and its p-value
    ``consistency_p``), and about the pooled mean (which a short copy's own mean biases
    less: 10 copies of 100 samples of an AR(1) process of tau 4.5 gave 3.2 each alone,
    3.9 pooled, over 20 draws). The error takes the larger: tau_pooled where the copies agree, and where
    they do not (an offset lengthens it) a conservative error beside a chi^2 that says
    so. Each copy's error is by batch means of ceil(BATCH_TAUS tau) samples (sd sqrt(2
    tau / n) with fewer than MIN_BATCHES batches); SE^2 = sum n_k^2 SE_k^2 / (sum n_k)^2.
    Returns {"mean", "std_error", "tau_int" (in the unit of dt_s), "tau_own", "n",
    "batches", "copies": [{"mean", "std_error", "n"}], "chi2_per_dof", "consistency_p",
    "method"}."""
    xs = [np.asarray(x, dtype=float) for x in series]
    xs = [x for x in xs if len(x)]
    n_all = sum(len(x) for x in xs)
    if n_all == 0:
        return {"mean": math.nan, "std_error": math.nan, "tau_int": math.nan,
                "tau_own": math.nan, "n": 0, "batches": 0, "copies": [],
                "chi2_per_dof": math.nan, "consistency_p": math.nan, "method": "empty"}
    mean = float(sum(x.sum() for x in xs) / n_all)
    tau_own = _sokal_tau(_mean_acf(xs, np.mean))
    tau = max(tau_own, _sokal_tau(_mean_acf(xs, lambda x: mean)))
    se_own, _, _, _ = _copy_errors(xs, tau_own)
    se, batches, per, methods = _copy_errors(xs, tau)
    copies = [{"mean": float(np.mean(x)), "std_error": e, "n": int(len(x))}
              for x, e in zip(xs, se)]
    se_all = math.sqrt(sum((c["n"] * c["std_error"]) ** 2 for c in copies)) / n_all
    chi2, p = math.nan, math.nan
    if len(xs) > 1 and all(0 < e < math.inf for e in se_own):
        c2 = sum(((c["mean"] - mean) / e) ** 2 for c, e in zip(copies, se_own))
        dof = len(xs) - 1
        chi2 = c2 / dof
        from scipy.stats import chi2 as chi2_dist
        p = float(chi2_dist.sf(c2, dof))
    return {"mean": mean, "std_error": se_all, "tau_int": tau * dt_s,
            "tau_own": tau_own * dt_s, "n": n_all, "batches": batches, "copies": copies,
            "chi2_per_dof": chi2, "consistency_p": p,
            "method": f"{len(xs)} copies pooled, {' / '.join(sorted(methods))} "
                      f"(batches of {per}, one tau_int)"}
