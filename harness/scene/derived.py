"""Quantities derived from a resolved scene, shared by every backend.

The contact coefficients are derived here once, so the native DEM and the LAMMPS input
writer use exactly the same numbers.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from ..physics import contact as pc
from ..physics import flux as pf
from ..physics.constants import GRAVITY_M_PER_S2
from .model import Scene
from .modes import mode_of


@dataclass(frozen=True)
class ContactParameters:
    kn_n_per_m: float
    kt_n_per_m: float
    gamma_n_per_s: float
    gamma_t_per_s: float
    friction: float
    inertia: str            # 'sphere' | 'disc'
    mass_kg: float          # inertial mass (grain + added mass) of a mean grain
    m_eff_kg: float         # reduced mass of two mean grains
    contact_time_s: float
    critical_time_step_s: float
    time_step_s: float
    wall_restitution: float  # restitution against the floor (m_eff = m there)

    @property
    def steps_per_contact(self) -> float:
        return self.contact_time_s / self.time_step_s


def contact_parameters(scene: Scene) -> ContactParameters:
    s, a, c, dem = scene.sand, scene.air, scene.contact, scene.dem
    m = pc.inertial_mass_kg(s.diameter, s.density, a.density)
    m_eff = 0.5 * m
    # the stiffest pair is the smallest one (polydisperse beds)
    d_min = s.diameter * (1.0 - s.polydispersity)
    m_eff_min = 0.5 * pc.inertial_mass_kg(d_min, s.density, a.density)
    kn = c.stiffness
    gn = pc.gamma_n_from_restitution(c.restitution, kn, m_eff)
    tc = pc.contact_time_s(kn, m_eff, gn)
    tc_min = pc.contact_time_s(kn, m_eff_min, gn)
    dt_crit = pc.critical_time_step_s(kn, m_eff_min, gn, c.stiffness_ratio)
    dt = dem.time_step if dem.time_step is not None else tc_min / dem.steps_per_contact
    return ContactParameters(
        kn_n_per_m=kn, kt_n_per_m=c.stiffness_ratio * kn, gamma_n_per_s=gn,
        gamma_t_per_s=c.tangential_damping_ratio * gn, friction=c.friction,
        inertia=c.inertia, mass_kg=m, m_eff_kg=m_eff, contact_time_s=tc,
        critical_time_step_s=dt_crit, time_step_s=dt,
        wall_restitution=pc.restitution(kn, m, gn))


#: resources, measured on this machine class (docs/backends.md, "Sizes and costs"): the
#: native DEM's arrays take 760 bytes per grain (tracemalloc, 2e4 -> 8e4 grains), kept
#: snapshots and samples add about as much again per kept copy: 4 kB per grain bounds
#: both; the native wind column takes 3.9 kB per cell, and one steady solve took 1 s of
#: CPU at 2000 cells and 63 s at 8000 (cells^3)
BYTES_PER_GRAIN = 4000
BYTES_PER_CELL = 4000
#: memory and disk per height bin of the grain statistics (measured 2026-12-22: a 60-grain
#: quick with 3.3e6 bins, dem.bin_height 0.1 under 100 m of air, took 972 MB and wrote
#: 258 MB in a 0.1 s run; the accumulators, the profiles, the figures' and VTK's arrays)
BYTES_PER_BIN = 300
OUTPUT_BYTES_PER_BIN = 80
OUTPUT_BYTES_PER_CELL = 2000
FLUID_SOLVE_CPU_S_AT_2000_CELLS = 1.0
FLUID_SOLVE_MIN_CPU_S = 0.05
#: `sandflow run` refuses a scene whose worst-case CPU estimate exceeds this (--max-cost);
#: the paper scene's is about 2e3 s
DEFAULT_MAX_COST_S = 1.0e5

#: grain-steps per CPU second the worst-case estimate assumes (a conservative native rate
#: on one core)
DEM_COST_RATE = 5.0e6


def fluid_cells(scene: Scene) -> int:
    """Cells of the fluid column: those above the initial bed surface and the bed's."""
    return scene.fluid.cells + (scene.fluid.bed_cells or 0)


def resources(scene: Scene) -> dict:
    """Worst-case CPU seconds (DEM at 5e6 grain-steps/s plus the fluid's steady solves,
    each exchange of the concurrent mode counted as one) and the memory estimate."""
    cells = fluid_cells(scene)
    per_solve = max(FLUID_SOLVE_MIN_CPU_S, FLUID_SOLVE_CPU_S_AT_2000_CELLS * (cells / 2000) ** 3)
    mode = mode_of(scene)
    fluid_cpu = mode.fluid_solves(scene) * per_solve
    dem_cpu = 0.0
    if scene.has_grains:
        cp = contact_parameters(scene)
        sim = scene.dem.settle_time + mode.simulated_time_s(scene)
        dem_cpu = sim / cp.time_step_s * scene.bed.grains / DEM_COST_RATE
    bins = statistics_bins(scene)
    grid = 0.0
    if scene.has_grains:     # the DEM's cell grid: rows x columns (neighbours.cell_grid)
        dmax = scene.sand.diameter * (1.0 + scene.sand.polydispersity)
        rows = math.ceil((scene.bed.depth + scene.domain.height) / dmax) + 3
        nx = max(3, math.floor(scene.bed.width / dmax))
        grid = 8.0 * (rows * nx + min(scene.bed.grains, rows) * nx + rows)
    return {"fluid_cells": cells, "worst_case_fluid_cpu_s": fluid_cpu,
            "worst_case_cpu_s": dem_cpu + fluid_cpu, "statistics_bins": bins,
            "memory_estimate_bytes": float(scene.bed.grains * BYTES_PER_GRAIN
                                           + cells * BYTES_PER_CELL + bins * BYTES_PER_BIN
                                           + grid),
            "output_estimate_bytes": float(bins * OUTPUT_BYTES_PER_BIN
                                           + cells * OUTPUT_BYTES_PER_CELL)}


def statistics_bins(scene: Scene) -> int:
    """Height bins of the grain statistics (dem.bin_height diameters from the floor to the
    top of the domain): 0 without grains."""
    if not scene.has_grains:
        return 0
    top = scene.bed.depth + scene.domain.height
    return int(math.ceil(top / (scene.dem.bin_height * scene.sand.diameter)))


def report(scene: Scene) -> dict:
    """What a user needs to know before spending CPU (``sandflow check``)."""
    s, a, b = scene.sand, scene.air, scene.bed
    out: dict = {
        "grain_mass_kg": pc.grain_mass_kg(s.diameter, s.density),
        "threshold_u_star_m_per_s": pf.bagnold_threshold_u_star(s.diameter, s.density, a.density),
    }
    ut = out["threshold_u_star_m_per_s"]
    out["kawamura_flux_kg_per_m_s"] = pf.kawamura_flux(scene.wind.u_star, ut, a.density)
    if not scene.has_grains:
        out["dem"] = "none (bed.grains = 0: wind-only run)"
        out.update(resources(scene))
        return out
    cp = contact_parameters(scene)
    w = pc.buoyant_weight_n(s.diameter, s.density, a.density, GRAVITY_M_PER_S2)
    grains_per_column = b.grains * s.diameter / b.width
    # a grain in a triangular packing rests on two below at 30 degrees from vertical
    weight_overlap = grains_per_column * w / (math.sqrt(3.0) * cp.kn_n_per_m)
    steps_per_s = 1.0 / cp.time_step_s
    sim_time = scene.dem.settle_time + mode_of(scene).simulated_time_s(scene)
    rate = DEM_COST_RATE
    out.update({
        "inertial_mass_kg": cp.mass_kg,
        "kn_n_per_m": cp.kn_n_per_m, "kt_n_per_m": cp.kt_n_per_m,
        "gamma_n_per_s": cp.gamma_n_per_s, "gamma_t_per_s": cp.gamma_t_per_s,
        "wall_restitution": cp.wall_restitution,
        "contact_time_s": cp.contact_time_s,
        "stable_time_step_s": cp.critical_time_step_s,
        "time_step_s": cp.time_step_s,
        "steps_per_contact": cp.steps_per_contact,
        "steps_per_simulated_second": steps_per_s,
        "bed_width_m": b.width, "bed_width_over_d": b.width / s.diameter,
        "grains_per_column": grains_per_column,
        "overlap_under_bed_weight_over_d": weight_overlap / s.diameter,
        "overlap_at_impact_over_d": pc.impact_overlap_m(
            cp.kn_n_per_m, scene.contact.impact_speed, cp.m_eff_kg) / s.diameter,
        "impact_speed_m_per_s": scene.contact.impact_speed,
        "worst_case_simulated_time_s": sim_time,
        "worst_case_grain_steps": sim_time * steps_per_s * b.grains,
        "worst_case_cpu_s_at_5M_grain_steps_per_s": sim_time * steps_per_s * b.grains / rate,
    })
    out.update(resources(scene))
    out.update(grains_in_flight(scene))
    dem = scene.dem
    out["sleeping"] = (
        f"on (native DEM only): asleep after {dem.sleep_time:g} s within "
        f"{dem.sleep_distance:g} d of rest and below {dem.sleep_speed:g} m/s; woken by a "
        f"touch faster than {dem.wake_speed:g} m/s or a drag change of {dem.wake_drag:g} "
        "weights (dem.sleep = false integrates every grain)" if dem.sleep else
        "off: every grain integrated (dem.sleep = false)")
    for text in mode_of(scene).warnings(scene):
        out.setdefault("warnings", []).append(text)
    return out


#: horizontal speed of saltating grains used to turn an expected flux into grains in
#: flight: of order 1 m/s for 0.3 mm sand and nearly independent of u* (Creyssels et al.
#: 2009, Ho et al. 2011). Concurrent quick runs at u* = 0.6 m/s measure a mass-weighted
#: 0.42 m/s for every grain more than 1 d above the bed surface (slow reptating grains
#: included) and 24 grains in flight where this estimate gives 13: it errs low, on the
#: safe side (docs/fluxlaw_runs.md)
SALTATION_SPEED_M_PER_S = 1.0
#: fewer expected grains in flight than this and the saltation of a periodic slab is one
#: unlucky second from dying out (docs/fluxlaw_runs.md)
MIN_GRAINS_IN_FLIGHT = 10.0


def widening(per_slab: float, need: float, cap: int) -> int:
    """The smallest power of two m (at most ``cap``, the first power of two reaching it)
    for which m slabs side by side hold ``need`` when one holds ``per_slab``."""
    m = 1
    while per_slab * m < need and m < cap:
        m *= 2
    return m


def _times_grains(grains: int, expected: float) -> int:
    """bed.grains of the slab, widened by the smallest power of two, that is expected to
    hold MIN_GRAINS_IN_FLIGHT (the width follows the grains at the same depth)."""
    return widening(expected, MIN_GRAINS_IN_FLIGHT, 1024) * int(grains)


def grains_in_flight(scene: Scene) -> dict:
    """The grains a slab of this width holds in flight at the scene's u*, expected from the
    Kok et al. (2012) flux law (q = M u: mass in flight M per unit bed area times the
    grains' speed), and the width that would hold MIN_GRAINS_IN_FLIGHT; a warning when
    fewer are expected."""
    s, a, b = scene.sand, scene.air, scene.bed
    ut = pf.bagnold_threshold_u_star(s.diameter, s.density, a.density)
    q = pf.kok_2012_flux(scene.wind.u_star, ut, a.density)
    m = pc.grain_mass_kg(s.diameter, s.density)
    per_width = q * s.diameter / (m * SALTATION_SPEED_M_PER_S)    # grains per m of width
    n = per_width * b.width
    out = {"expected_grains_in_flight": n,
           "width_for_10_grains_in_flight_m": (MIN_GRAINS_IN_FLIGHT / per_width
                                               if per_width > 0 else math.inf)}
    if n < MIN_GRAINS_IN_FLIGHT:
        out["warnings"] = [
            f"about {n:.2g} grains in flight expected at u* = {scene.wind.u_star} m/s on a "
            f"{b.width:.3g} m wide slab (Kok et al. 2012 flux, grains at "
            f"{SALTATION_SPEED_M_PER_S:g} m/s): fewer than {MIN_GRAINS_IN_FLIGHT:g}, so "
            f"transport may die out by chance; a width of "
            f"{out['width_for_10_grains_in_flight_m']:.3g} m holds {MIN_GRAINS_IN_FLIGHT:g}"
            + (f" (--set bed.grains={_times_grains(b.grains, n)}; a run of this slab "
               "continues on the wider one by --from RUN_DIR --tile)"
               if q > 0 and b.grains else "")
            + (" (below the Bagnold threshold no flux is expected from rest: start --from "
               "a transporting state)" if q == 0 else "")]
    return out
