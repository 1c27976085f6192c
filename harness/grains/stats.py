"""Grain statistics shared by every DEM backend (plain NumPy, SI units).

A backend feeds an ``Accumulator`` with samples of the grains (heights from the initial
bed surface, horizontal velocities, diameters, linear drag coefficients c of
F = c (U - u)) and with contact onsets; ``statistics()`` and ``sources()`` turn the sums
into time averages. Definitions (docs/dem.md):

- bins of ``bin_height`` from the bed floor (y = -bed.depth) to the top of the domain;
  each grain counts in the bin of its centre;
- C = sum of sphere volumes / (bin height * width * d) per sample, averaged (the slab
  represented by the 2-D DEM is one mean diameter d thick);
- u_p = mean horizontal velocity of the grains in a bin (NaN where no grain was seen);
  ``coverage()`` counts the empty bins and the samples at the top or below the floor
  (statistics put them in ``extra``: nothing is averaged away silently);
- f_B = grain samples per bin / (all samples * bin height): integrates to 1;
- collision rate = grain-grain contact onsets located at the contact point, per unit
  volume (bin height * width * d) and time; floor onsets per unit floor area and time;
- q = sum m u / (width * d), m = sigma pi d^3 / 6 the grain (not inertial) mass;
- bed surface = height where C first drops below half its bulk value, going up from the
  bulk (the median C of the bins in the lower half of the bed, one diameter off the
  floor), linearly interpolated between bin centres;
- fluid-cell sources: beta_j = <sum c_i> / (rho (1 - C_j) V_j), u_p_j = <sum c_i u_i> /
  <sum c_i>, C_j = <sum volumes> / V_j, V_j = cell height * width * d.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..wind.base import GrainSources
from ..wind.grid import Column
from .base import GrainStatistics


@dataclass
class Geometry:
    """What the statistics need to know about the slab (SI units)."""
    width_m: float
    thickness_m: float          # slab thickness = mean grain diameter d
    bed_depth_m: float          # floor at y = -bed_depth_m
    top_m: float                # top of the domain, from the initial bed surface
    bin_height_m: float
    grain_density_kg_m3: float
    air_density_kg_m3: float
    column: Column

    @classmethod
    def for_scene(cls, scene, column: Column) -> "Geometry":
        b, s = scene.bed, scene.sand
        return cls(width_m=float(b.width), thickness_m=s.diameter, bed_depth_m=b.depth,
                   top_m=scene.domain.height, bin_height_m=scene.dem.bin_height * s.diameter,
                   grain_density_kg_m3=s.density, air_density_kg_m3=scene.air.density,
                   column=column)

    @property
    def edges_m(self) -> np.ndarray:
        """Bin edges from the floor up; the last bin ends at or above the top."""
        return -self.bed_depth_m + self.bin_height_m * np.arange(self.nbins + 1)

    @property
    def nbins(self) -> int:
        return int(math.ceil((self.top_m + self.bed_depth_m) / self.bin_height_m - 1e-9))

    def bin_of(self, y_m) -> np.ndarray:
        """Bin index of heights y (from the initial bed surface), clamped."""
        b = np.floor((np.asarray(y_m) + self.bed_depth_m) / self.bin_height_m).astype(np.int64)
        return np.clip(b, 0, self.nbins - 1)


@dataclass
class Accumulator:
    """Sums over samples and onsets; add two with ``+`` to average over both spans."""
    geom: Geometry
    samples: int = 0
    time_s: float = 0.0                      # time over which onsets were counted
    count: np.ndarray = field(default=None)  # grain samples per bin
    volume: np.ndarray = field(default=None)
    u_sum: np.ndarray = field(default=None)
    onsets: np.ndarray = field(default=None)
    floor_onsets: float = 0.0
    flux_sum: float = 0.0                    # sum over samples of sum m u, kg m/s
    cell_c: np.ndarray = field(default=None)
    cell_cu: np.ndarray = field(default=None)
    cell_vol: np.ndarray = field(default=None)
    near_top: int = 0                        # grain samples within one bin of the top
    below_floor: int = 0                     # grain samples with the centre below the floor

    def __post_init__(self):
        nb, nc = self.geom.nbins, self.geom.column.n
        for name, size in (("count", nb), ("volume", nb), ("u_sum", nb), ("onsets", nb),
                           ("cell_c", nc), ("cell_cu", nc), ("cell_vol", nc)):
            if getattr(self, name) is None:
                setattr(self, name, np.zeros(size))

    def add_sample(self, y_m, u_m_per_s, diameter_m, drag_coeff_kg_per_s=None) -> None:
        """One snapshot of all grains: heights from the initial bed surface, horizontal
        velocities, diameters and (optional) drag coefficients c (kg/s)."""
        g = self.geom
        y, u, d = (np.asarray(a, dtype=float) for a in (y_m, u_m_per_s, diameter_m))
        vol = math.pi / 6.0 * d ** 3
        b = g.bin_of(y)
        nb = g.nbins
        self.near_top += int(np.count_nonzero(y > g.top_m - g.bin_height_m))
        self.below_floor += int(np.count_nonzero(y < -g.bed_depth_m))
        self.count += np.bincount(b, minlength=nb)
        self.volume += np.bincount(b, weights=vol, minlength=nb)
        self.u_sum += np.bincount(b, weights=u, minlength=nb)
        self.flux_sum += float(np.sum(g.grain_density_kg_m3 * vol * u))
        faces = g.column.faces_m
        cell = np.clip(np.searchsorted(faces, y, side="right") - 1, 0, g.column.n - 1)
        self.cell_vol += np.bincount(cell, weights=vol, minlength=g.column.n)
        if drag_coeff_kg_per_s is not None:
            c = np.asarray(drag_coeff_kg_per_s, dtype=float)
            self.cell_c += np.bincount(cell, weights=c, minlength=g.column.n)
            self.cell_cu += np.bincount(cell, weights=c * u, minlength=g.column.n)
        self.samples += 1

    def add_onsets(self, heights_m=(), floor: int = 0) -> None:
        """Grain-grain contact onsets at these contact-point heights; floor onsets."""
        h = np.asarray(heights_m, dtype=float)
        if h.size:
            self.onsets += np.bincount(self.geom.bin_of(h), minlength=self.geom.nbins)
        self.floor_onsets += floor

    def add_onset_counts(self, counts_per_bin, floor: int = 0) -> None:
        """Onsets already binned on ``geom.edges_m`` (what a compiled kernel counts)."""
        self.onsets += np.asarray(counts_per_bin, dtype=float)
        self.floor_onsets += floor

    def add_time(self, seconds: float) -> None:
        self.time_s += float(seconds)

    def add(self, other: "Accumulator") -> "Accumulator":
        """Add ``other``'s sums to this one's, in place (the same samples and onsets fed
        to both would give the same sums, up to round-off); returns self."""
        self.samples += other.samples
        self.time_s += other.time_s
        self.floor_onsets += other.floor_onsets
        self.flux_sum += other.flux_sum
        self.near_top += other.near_top
        self.below_floor += other.below_floor
        for name in ("count", "volume", "u_sum", "onsets", "cell_c", "cell_cu", "cell_vol"):
            getattr(self, name)[:] += getattr(other, name)
        return self

    def __add__(self, other: "Accumulator") -> "Accumulator":
        return Accumulator(self.geom).add(self).add(other)

    # ------------------------------------------------------------------ results
    @property
    def flux_kg_per_m_s(self) -> float:
        g = self.geom
        return self.flux_sum / max(self.samples, 1) / (g.width_m * g.thickness_m)

    def velocity_profile(self) -> tuple[np.ndarray, np.ndarray]:
        """(u_p per bin, NaN where empty; samples per bin)."""
        with np.errstate(invalid="ignore", divide="ignore"):
            u = np.where(self.count > 0, self.u_sum / np.maximum(self.count, 1), np.nan)
        return u, self.count.copy()

    def statistics(self, extra: dict | None = None) -> GrainStatistics:
        g = self.geom
        edges = g.edges_m
        ns = max(self.samples, 1)
        bin_vol = g.bin_height_m * g.width_m * g.thickness_m
        C = self.volume / (ns * bin_vol)
        u, count = self.velocity_profile()
        total = self.count.sum()
        f_B = self.count / (total * g.bin_height_m) if total > 0 else np.zeros_like(C)
        t = self.time_s
        rate = self.onsets / (bin_vol * t) if t > 0 else np.zeros_like(C)
        floor = self.floor_onsets / (g.width_m * g.thickness_m * t) if t > 0 else 0.0
        extra = dict(extra or {})
        extra.update(self.coverage())
        return GrainStatistics(
            y_m=0.5 * (edges[1:] + edges[:-1]), bin_height_m=g.bin_height_m, C=C,
            u_p_m_per_s=u, f_B_per_m=f_B, collision_rate_per_m3_s=rate, samples=count,
            floor_collisions_per_m2_s=float(floor), flux_kg_per_m_s=self.flux_kg_per_m_s,
            bed_surface_m=bed_surface_m(0.5 * (edges[1:] + edges[:-1]), C, g.bed_depth_m,
                                        g.thickness_m),
            averaging_time_s=float(t), extra=extra)

    def coverage(self) -> dict:
        """What the profiles cannot show: grain samples that reached the top bin or fell
        below the floor (clamped into the end bins), and the empty bins (u_p is NaN
        there) below the highest occupied one (a hole in the bed or the saltation layer)."""
        occupied = np.nonzero(self.count > 0)[0]
        holes = 0
        if occupied.size:
            holes = int(np.count_nonzero(self.count[:occupied[-1]] == 0))
        return {"samples_near_top": int(self.near_top),
                "samples_below_floor": int(self.below_floor),
                "empty_bins": int(np.count_nonzero(self.count == 0)),
                "empty_bins_below_top_grain": holes}

    def sources(self) -> GrainSources:
        g = self.geom
        ns = max(self.samples, 1)
        V = g.column.heights_m * g.width_m * g.thickness_m
        C = self.cell_vol / (ns * V)
        csum = self.cell_c / ns
        with np.errstate(invalid="ignore", divide="ignore"):
            u_p = np.where(self.cell_c > 0, self.cell_cu / np.where(self.cell_c > 0,
                                                                    self.cell_c, 1.0), 0.0)
        beta = csum / (g.air_density_kg_m3 * np.clip(1.0 - C, 1e-6, None) * V)
        return GrainSources(beta_per_s=beta, u_p_m_per_s=u_p, concentration=C)


def bed_surface_m(y_m: np.ndarray, C: np.ndarray, bed_depth_m: float, d_m: float) -> float:
    """Height where C drops to half its bulk value (see the module docstring), m."""
    y, C = np.asarray(y_m), np.asarray(C)
    lower = (y > -bed_depth_m + d_m) & (y < -0.5 * bed_depth_m)
    if not lower.any():
        lower = y < 0.0
    if not lower.any() or not np.any(C > 0):
        return float("nan")
    bulk = float(np.median(C[lower]))
    if bulk <= 0:
        return float("nan")
    start = int(np.nonzero(lower)[0][-1])
    half = 0.5 * bulk
    for k in range(start, len(C) - 1):
        if C[k] >= half > C[k + 1]:
            return float(y[k] + (C[k] - half) / (C[k] - C[k + 1]) * (y[k + 1] - y[k]))
    return float(y[-1])
