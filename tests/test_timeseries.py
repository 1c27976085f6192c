"""The error of a correlated mean and the swing detector (harness.analysis.timeseries),
and the alternating mode's use of them (coupler.window_uncertainty, coupler._cycle)."""
from __future__ import annotations

import math

import numpy as np

from harness.analysis import timeseries as ts
from harness.coupling.coupler import _cycle, window_uncertainty


def _ar1(n, phi, rng):
    x = np.empty(n)
    x[0] = rng.standard_normal()
    for i in range(1, n):
        x[i] = phi * x[i - 1] + math.sqrt(1 - phi * phi) * rng.standard_normal()
    return x


def test_integrated_time_of_an_ar1_series():
    """tau_int of AR(1) with coefficient phi is (1 + phi) / (2 (1 - phi)) samples."""
    rng = np.random.default_rng(1)
    for phi in (0.0, 0.5, 0.8):
        tau = ts.integrated_time(_ar1(40000, phi, rng), 1.0)
        expect = 0.5 * (1 + phi) / (1 - phi)
        assert abs(tau - max(expect, 0.5)) < 0.15 * expect + 0.05, (phi, tau, expect)


def test_batch_means_error_covers_the_true_mean():
    """Over 200 correlated series the 2-SE interval holds the true mean (0) in 90-99 %
    of them; the naive sd/sqrt(n) interval, blind to the correlation, far less often."""
    rng = np.random.default_rng(2)
    hit = naive = 0
    for _ in range(200):
        x = _ar1(800, 0.8, rng)
        est = ts.mean_error(x)
        assert est["batches"] >= ts.MIN_BATCHES
        hit += abs(est["mean"]) <= 2 * est["std_error"]
        naive += abs(np.mean(x)) <= 2 * np.std(x, ddof=1) / math.sqrt(len(x))
    assert 180 <= hit <= 199, hit
    assert naive < 150, naive


def test_batch_means_error_covers_a_mean_under_a_slow_swing():
    """A swing of 60 samples (random phase) on AR(1) noise, over windows of 2.5 and 5
    periods (what a concurrent run at u* = 0.5 m/s sees): the batch-means 2-SE interval
    still holds the true mean (0) in at least 90 % of 200 series, where the naive
    sd/sqrt(n) interval misses it in a quarter or more (docs/coupling.md)."""
    rng = np.random.default_rng(6)
    for n in (150, 300):
        hit = naive = 0
        for _ in range(200):
            x = np.sin(2 * np.pi * np.arange(n) / 60 + rng.uniform(0, 2 * np.pi)) \
                + _ar1(n, 0.7, rng)
            est = ts.mean_error(x)
            hit += abs(est["mean"]) <= 2 * est["std_error"]
            naive += abs(np.mean(x)) <= 2 * np.std(x, ddof=1) / math.sqrt(n)
        assert hit >= 180, (n, hit)
        assert naive <= 160, (n, naive)


def test_swing_is_found_and_noise_is_not():
    rng = np.random.default_rng(3)
    t = np.arange(60)
    swing = 1.0 + 0.5 * np.sin(2 * np.pi * t / 15) + 0.1 * rng.standard_normal(60)
    p = ts.dominant_period(swing)
    assert p is not None and 13 <= p <= 17, p
    found = sum(ts.dominant_period(rng.standard_normal(60)) is not None for _ in range(100))
    assert found <= 15, found


def test_halves_flag_a_drift():
    rng = np.random.default_rng(4)
    flat = 1.0 + 0.1 * rng.standard_normal(200)
    assert ts.halves(flat, 0.5)["agree"]
    drift = flat + np.linspace(0.0, 0.5, 200)
    h = ts.halves(drift, 0.5)
    assert not h["agree"] and h["second"] > h["first"]


def test_alternating_window_error_and_cycle_veto():
    """The alternating result's error counts the stage-to-stage correlation; a swing with
    a period longer than the window is reported (and vetoes convergence in the coupler)."""
    rng = np.random.default_rng(5)
    K = 8
    it = np.arange(48)
    q = 0.05 + 0.03 * np.sin(2 * np.pi * it / 15) + 0.003 * rng.standard_normal(48)
    assert _cycle(list(q), K) is not None and _cycle(list(q), K) > K
    noisy = list(0.05 + 0.01 * rng.standard_normal(48))
    assert _cycle(noisy, K) is None
    u = [0.6] * 48
    est = window_uncertainty(noisy, u, K)
    assert est["window_iterations"] == K
    assert est["flux_std_error_kg_per_m_s"] > 0
    assert abs(est["flux_mean_kg_per_m_s"] - np.mean(noisy[-K:])) < 1e-15
    # a correlated series: the error is larger than the uncorrelated sd / sqrt(K)
    corr = list(0.05 + 0.01 * _ar1(48, 0.9, rng))
    e = window_uncertainty(corr, u, K)
    assert e["flux_std_error_kg_per_m_s"] > np.std(corr[-K:], ddof=1) / math.sqrt(K)
