"""Where a maintained library does what sandflow once did by hand (issue 38, item 7): the
library is used, or sandflow's own is held to it on the same input."""
from __future__ import annotations

import numpy as np
import pytest

from harness.analysis import timeseries as ts
from harness.wind.profile_tools import non_increasing_fit


def _pava(a, w):
    """The hand-written pool-adjacent-violators fit sandflow used until 2026-12-22."""
    vals, wts, counts = [], [], []
    for v, x in zip(np.asarray(a, float), np.asarray(w, float)):
        vals.append(v)
        wts.append(x)
        counts.append(1)
        while len(vals) > 1 and vals[-2] < vals[-1]:
            w2 = wts[-2] + wts[-1]
            v2 = (vals[-2] * wts[-2] + vals[-1] * wts[-1]) / w2
            c2 = counts[-2] + counts[-1]
            del vals[-2:], wts[-2:], counts[-2:]
            vals.append(v2)
            wts.append(w2)
            counts.append(c2)
    return np.repeat(vals, counts)


@pytest.mark.parametrize("seed", range(20))
def test_the_non_increasing_fit_is_scipys_and_gives_the_old_result(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 80))
    c = np.exp(-np.linspace(0, 5, n)) + rng.normal(0, 0.05, n)   # a noisy falling C(y)
    w = rng.uniform(1e-4, 5e-3, n)                               # cell heights (m)
    got = non_increasing_fit(c, w)
    assert np.all(np.diff(got) <= 1e-15)
    np.testing.assert_allclose(got, _pava(c, w), rtol=0, atol=1e-15)


def _ar1(phi: float, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    e = rng.normal(size=n)
    x = np.empty(n)
    x[0] = e[0] / np.sqrt(1 - phi ** 2)
    for i in range(1, n):
        x[i] = phi * x[i - 1] + e[i]
    return x


@pytest.mark.parametrize("phi", [0.0, 0.5, 0.8, 0.95])
def test_the_integrated_time_agrees_with_emcee(phi):
    """sandflow's tau_int (Sokal's convention, 1/2 + sum rho, window M >= 5 tau) against
    emcee's integrated_time (1 + 2 sum rho, window M >= 5 tau_emcee): the same quantity, so
    tau_emcee / 2 on the same series, within 5 % (the windows differ by a factor of two;
    the exact value for AR(1) is (1 + phi) / (2 (1 - phi)))."""
    import emcee     # a test dependency (pyproject's test extra)
    x = _ar1(phi, 200_000, seed=int(phi * 100))
    ours = ts.integrated_time(x, 1.0)
    theirs = float(emcee.autocorr.integrated_time(x, c=5, quiet=True)[0]) / 2
    exact = (1 + phi) / (2 * (1 - phi))
    assert ours == pytest.approx(theirs, rel=0.05)
    assert ours == pytest.approx(exact, rel=0.05)
