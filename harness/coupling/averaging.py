"""Averages over the last coupling iterations (the window in which convergence is judged).

A DEM stage of a tenth of a second on a slab a few grains wide holds only a few
saltation hops, so one stage's statistics are noisy; the run's result is the average
over the last ``coupling.window`` stages, and the wind is re-solved once with the mean
of the sources applied over that window.
"""
from __future__ import annotations

import numpy as np

from ..grains.base import GrainStatistics
from ..grains.stats import bed_surface_m
from ..wind.base import GrainSources


def average_statistics(stats: list[GrainStatistics], bed_depth_m: float,
                       d_m: float) -> GrainStatistics:
    """Time-weighted average of stage statistics on the same bins (u_p sample-weighted)."""
    t = np.array([s.averaging_time_s for s in stats], dtype=float)
    w = t / t.sum()
    samples = np.sum([s.samples for s in stats], axis=0)
    u_sum = np.sum([np.nan_to_num(s.u_p_m_per_s) * s.samples for s in stats], axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        u_p = np.where(samples > 0, u_sum / np.maximum(samples, 1), np.nan)
    total = float(samples.sum())
    dy = stats[-1].bin_height_m
    f_B = samples / (total * dy) if total > 0 else np.zeros_like(samples, dtype=float)
    C = np.sum([wi * s.C for wi, s in zip(w, stats)], axis=0)
    rate = np.sum([wi * s.collision_rate_per_m3_s for wi, s in zip(w, stats)], axis=0)
    y = stats[-1].y_m
    extra = dict(stats[-1].extra)
    extra["averaged_stages"] = len(stats)
    if "top_wall_hits" in extra:
        extra["top_wall_hits"] = int(sum(s.extra.get("top_wall_hits", 0) for s in stats))
    return GrainStatistics(
        y_m=y, bin_height_m=dy, C=C, u_p_m_per_s=u_p, f_B_per_m=f_B,
        collision_rate_per_m3_s=rate, samples=samples,
        floor_collisions_per_m2_s=float(np.sum(w * [s.floor_collisions_per_m2_s
                                                    for s in stats])),
        flux_kg_per_m_s=float(np.sum(w * [s.flux_kg_per_m_s for s in stats])),
        bed_surface_m=bed_surface_m(y, C, bed_depth_m, d_m),
        averaging_time_s=float(t.sum()), extra=extra)


def average_sources(sources: list[GrainSources]) -> GrainSources:
    """Mean of applied sources: beta, the drag momentum beta u_p, and C averaged."""
    beta = np.mean([s.beta_per_s for s in sources], axis=0)
    mom = np.mean([s.beta_per_s * s.u_p_m_per_s for s in sources], axis=0)
    u_p = np.divide(mom, beta, out=np.zeros_like(beta), where=beta > 0)
    conc = np.mean([s.concentration for s in sources], axis=0)
    last = sources[-1]
    return GrainSources(beta, u_p, conc, nu_t_frozen_m2_per_s=last.nu_t_frozen_m2_per_s,
                        k_frozen_m2_per_s2=last.k_frozen_m2_per_s2)
