"""One statistics sample of the native DEM's grains, compiled: what
``Accumulator.add_sample`` does in NumPy (harness/grains/stats.py, the definitions), in one
pass over the grains.

A concurrent run samples its grains every dem.sample_every steps (20: every 50 us of
simulated time); NumPy's dozen calls per sample cost about a quarter of `quick`'s DEM
time (docs/history/dem_measurements_2026-12.md, "Sampling"). The sums are the same up to round-off (the flux is
summed in grain order here, pairwise in NumPy; the counts are exact).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..stats import Accumulator


@njit(cache=True)
def _sample(y, depth_m, vx, rad, drag_c, with_drag, bin_h_m, nbins, top_m, faces_m,
            density_kg_m3, count, volume, u_sum, cell_vol, cell_c, cell_cu):
    """Add one sample of grains (centres y from the floor, m) to the per-bin and per-cell
    sums; return (samples near the top, samples below the floor, sum of m u in kg m/s)."""
    ncell = faces_m.size - 1
    near_top, below, flux = 0, 0, 0.0
    for i in range(y.size):
        yi = y[i] - depth_m                # from the initial bed surface
        d = 2.0 * rad[i]
        vol = math.pi / 6.0 * d ** 3
        u = vx[i]
        if yi > top_m - bin_h_m:
            near_top += 1
        if yi < -depth_m:
            below += 1
        b = int(math.floor((yi + depth_m) / bin_h_m))
        b = min(max(b, 0), nbins - 1)
        count[b] += 1.0
        volume[b] += vol
        u_sum[b] += u
        flux += density_kg_m3 * vol * u
        c = min(max(np.searchsorted(faces_m, yi, side="right") - 1, 0), ncell - 1)
        cell_vol[c] += vol
        if with_drag:
            cell_c[c] += drag_c[i]
            cell_cu[c] += drag_c[i] * u
    return near_top, below, flux


def add_sample(acc: Accumulator, y_floor_m, vx_m_per_s, rad_m, drag_c_kg_per_s=None) -> None:
    """``acc.add_sample(y_floor_m - bed depth, vx, 2 rad, drag_c)``, compiled: heights from
    the floor (the engine's y), radii, drag coefficients c (kg/s) or None."""
    g = acc.geom
    with_drag = drag_c_kg_per_s is not None
    c = drag_c_kg_per_s if with_drag else rad_m
    near_top, below, flux = _sample(
        y_floor_m, float(g.bed_depth_m), vx_m_per_s, rad_m, c, with_drag,
        float(g.bin_height_m), int(g.nbins), float(g.top_m), g.column.faces_m,
        float(g.grain_density_kg_m3), acc.count, acc.volume, acc.u_sum, acc.cell_vol,
        acc.cell_c, acc.cell_cu)
    acc.near_top += int(near_top)
    acc.below_floor += int(below)
    acc.flux_sum += float(flux)
    acc.samples += 1
