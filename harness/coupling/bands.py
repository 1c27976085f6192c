"""The uncertainty of the profiles: batch means over the averaging window.

A run's profiles (U and the Reynolds stress, u_p, f_B, C, the collision rate) are averages
over its window. Their standard error per bin comes from batch means: the window is cut
into consecutive batches of equal length, each batch gives its own profiles, and the
standard error of the window's profile is the standard deviation of the batch profiles
over the square root of their number (a batch much longer than the autocorrelation time
makes the batches nearly independent).

The concurrent mode does not know its window's length in advance, so ``BatchProfiles``
keeps between ``BATCHES`` and 2 ``BATCHES`` batches: blocks go into the last batch until it
holds as many blocks as the others, and when there are 2 BATCHES full ones, neighbours are
merged (each batch then twice as long). The alternating mode uses its window's stages as
the batches (successive stages are correlated through the wind: the error is then a lower
bound, as the docs say). Copies of a pooled run are independent: their batches are pooled.

Standard errors are NaN where fewer than two batches have a value (an empty bin of u_p).
"""
from __future__ import annotations

import numpy as np

from ..grains.stats import Accumulator, Geometry

#: fewest batches kept (between BATCHES and 2 BATCHES; a window of fewer blocks has one each)
BATCHES = 8

#: the per-bin profiles a band is given for (GrainStatistics attribute names), and the wind's
GRAIN_PROFILES = ("u_p_m_per_s", "f_B_per_m", "C", "collision_rate_per_m3_s")
WIND_PROFILES = ("U_m_per_s", "reynolds_stress_m2_per_s2")
_ACC_ARRAYS = ("count", "volume", "u_sum", "onsets", "cell_c", "cell_cu", "cell_vol")
_ACC_SCALARS = ("samples", "time_s", "floor_onsets", "flux_sum", "near_top", "below_floor")
_INT_SCALARS = ("samples", "near_top", "below_floor")


class BatchProfiles:
    """The window's blocks grouped into batches: each batch an Accumulator of its grain
    samples and the sums of the wind's U (m/s) and Reynolds stress (m^2/s^2) over its
    exchanges."""

    def __init__(self, geom: Geometry, ncells: int):
        self.geom, self.ncells = geom, int(ncells)
        self.accs: list[Accumulator] = []
        self.U_sum: list[np.ndarray] = []
        self.tau_sum: list[np.ndarray] = []
        self.n_wind: list[int] = []
        self.blocks: list[int] = []
        self.per_batch = 1                       # blocks per full batch

    def add_block(self, block: Accumulator, U_sum, tau_sum, n_wind: int) -> None:
        """One block of the window: its accumulator and its exchanges' wind sums."""
        if not self.blocks or self.blocks[-1] >= self.per_batch:
            if len(self.blocks) == 2 * BATCHES:
                self._merge()
            self.accs.append(Accumulator(self.geom))
            self.U_sum.append(np.zeros(self.ncells))
            self.tau_sum.append(np.zeros(self.ncells))
            self.n_wind.append(0)
            self.blocks.append(0)
        self.accs[-1].add(block)
        self.U_sum[-1] += U_sum
        self.tau_sum[-1] += tau_sum
        self.n_wind[-1] += int(n_wind)
        self.blocks[-1] += 1

    def _merge(self) -> None:
        """Neighbours merge pairwise: 2 BATCHES full batches become BATCHES."""
        for name in ("accs", "U_sum", "tau_sum", "n_wind", "blocks"):
            xs = getattr(self, name)
            merged = []
            for a, b in zip(xs[0::2], xs[1::2]):
                merged.append(a.add(b) if name == "accs" else a + b)
            setattr(self, name, merged)
        self.per_batch *= 2

    def profiles(self) -> list[dict]:
        """Each batch's profiles (the names of GRAIN_PROFILES and WIND_PROFILES)."""
        out = []
        for acc, U, tau, n in zip(self.accs, self.U_sum, self.tau_sum, self.n_wind):
            st = acc.statistics()
            row = {k: np.asarray(getattr(st, k), dtype=float) for k in GRAIN_PROFILES}
            row["U_m_per_s"] = U / max(n, 1)
            row["reynolds_stress_m2_per_s2"] = tau / max(n, 1)
            out.append(row)
        return out

    # ------------------------------------------------------------------ checkpoint
    def arrays(self, prefix: str = "band_") -> dict:
        """The batches as arrays for a checkpoint (.npz, no pickle)."""
        n = len(self.accs)
        out = {f"{prefix}meta": np.array([n, self.per_batch], dtype=np.int64),
               f"{prefix}blocks": np.array(self.blocks, dtype=np.int64),
               f"{prefix}n_wind": np.array(self.n_wind, dtype=np.int64),
               f"{prefix}U": np.array(self.U_sum).reshape(n, self.ncells),
               f"{prefix}tau": np.array(self.tau_sum).reshape(n, self.ncells)}
        for k in _ACC_ARRAYS:
            size = self.ncells if k.startswith("cell_") else self.geom.nbins
            out[f"{prefix}{k}"] = np.array([getattr(a, k) for a in self.accs]).reshape(n, size)
        out[f"{prefix}scalars"] = np.array([[float(getattr(a, k)) for k in _ACC_SCALARS]
                                            for a in self.accs]).reshape(n, len(_ACC_SCALARS))
        return out

    @classmethod
    def from_arrays(cls, geom: Geometry, ncells: int, data, prefix: str = "band_"):
        """The batches a checkpoint kept; empty if it kept none (written before bands)."""
        bp = cls(geom, ncells)
        if f"{prefix}meta" not in data:
            return bp
        n, bp.per_batch = (int(v) for v in data[f"{prefix}meta"])
        bp.blocks = [int(v) for v in data[f"{prefix}blocks"]]
        bp.n_wind = [int(v) for v in data[f"{prefix}n_wind"]]
        bp.U_sum = [np.array(r) for r in data[f"{prefix}U"]]
        bp.tau_sum = [np.array(r) for r in data[f"{prefix}tau"]]
        for i in range(n):
            acc = Accumulator(geom)
            for k in _ACC_ARRAYS:
                setattr(acc, k, np.array(data[f"{prefix}{k}"][i]))
            for k, v in zip(_ACC_SCALARS, data[f"{prefix}scalars"][i]):
                setattr(acc, k, int(v) if k in _INT_SCALARS else float(v))
            bp.accs.append(acc)
        return bp


def std_errors(batches: list[dict]) -> dict:
    """Per-bin standard error of the window mean of each profile over the batches:
    std (ddof 1) / sqrt(batches with a finite value); NaN where fewer than two have one.
    Also 'batches': how many there were."""
    out: dict = {"batches": len(batches)}
    if not batches:
        return out
    for k in batches[0]:
        x = np.array([b[k] for b in batches], dtype=float)
        finite = np.isfinite(x)
        n = finite.sum(axis=0)
        with np.errstate(invalid="ignore", divide="ignore"):
            mean = np.where(n > 0, np.nansum(x, axis=0) / np.maximum(n, 1), np.nan)
            dev = np.where(finite, x - mean, 0.0)
            var = np.sum(dev * dev, axis=0) / np.maximum(n - 1, 1)
            out[k] = np.where(n >= 2, np.sqrt(var / np.maximum(n, 1)), np.nan)
    return out


def stage_batches(stats: list, winds: list) -> list[dict]:
    """The alternating mode's batches: one per stage of the window (its GrainStatistics
    and the wind the stage ran under)."""
    out = []
    for st, w in zip(stats, winds):
        row = {k: np.asarray(getattr(st, k), dtype=float) for k in GRAIN_PROFILES}
        row.update({k: np.asarray(getattr(w, k), dtype=float) for k in WIND_PROFILES})
        out.append(row)
    return out
