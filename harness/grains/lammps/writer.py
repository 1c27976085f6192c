"""The LAMMPS input for a scene: a pure function of the scene, the column and the wind.

One template (dem_inputs/grains.lammps) holds every command; ``input_text`` fills its
``{{name}}`` slots with validated finite numbers (or lists of them) and nothing else, so
a scene can never inject a command. The same text serves both drag modes: the library
mode stops at the "standalone run" marker and drives the runs from Python.

How the paper's grain model maps onto LAMMPS (the same numbers as harness.scene.derived,
hence the same as the native DEM):
- per-grain mass = inertial mass (sigma + C_M rho) pi d^3/6 (added mass C_M = 0.5 enters
  every inertial term: contacts' reduced mass, nve/sphere, the moment of inertia);
- gravity = buoyant weight (sigma - rho) pi d^3/6 g, applied as fix gravity with
  g' = g (sigma - rho)/(sigma + C_M rho) on the inertial mass;
- moment of inertia 2/5 m r^2 (sphere) or 1/2 m r^2 (nve/sphere disc).
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from ...physics.constants import (A2, ADDED_MASS_COEFFICIENT, DRAG_COEFFICIENT_INF,
                                  GRAVITY_M_PER_S2)
from ...scene.derived import contact_parameters
from ...scene.model import Scene
from ...templates import read_template
from ...wind.grid import Column
from ..pour import floor_grains
from .wind_table import table

TEMPLATE = "grains.lammps"   # in dem_inputs/ (harness/templates.py)
STANDALONE_MARKER = "# ---- standalone run"
_SLOT = re.compile(r"\{\{(\w+)\}\}")


@dataclass(frozen=True)
class RunSpec:
    """What one input is asked to do."""
    standalone: bool = False
    from_restart: bool = False
    drag: bool = True
    start_step: int = 0
    steps: int = 0
    sample_every: int = 1
    thermo_every: int = 100000
    pour_damping_per_s: float = 0.0   # extra viscous damping -c m v (settling only)
    quench: bool = False              # set all velocities and spins to 0 first (settling)


def _number(name: str, value) -> str:
    if isinstance(value, bool):
        return "1" if value else "0"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"template slot {name}: non-finite value {value!r}")
    return format(v, ".17g")


def _format(name: str, value) -> str:
    if isinstance(value, (list, tuple, np.ndarray)):
        if len(value) == 0:
            raise ValueError(f"template slot {name}: empty list")
        return ",".join(_number(name, v) for v in value)
    if not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"template slot {name}: only numbers fill the template, got "
                        f"{type(value).__name__}")
    return _number(name, value)


def fill(template: str, values: dict) -> str:
    """Substitute every {{name}}; a missing or unused value is an error."""
    slots = set(_SLOT.findall(template))
    missing, unused = slots - set(values), set(values) - slots
    if missing or unused:
        raise KeyError(f"template slots missing: {sorted(missing)}, unused: {sorted(unused)}")
    text = {k: _format(k, v) for k, v in values.items()}
    return _SLOT.sub(lambda m: text[m.group(1)], template)


def slot_values(scene: Scene, column: Column, wind_U_m_per_s, run: RunSpec) -> dict:
    s, a, b = scene.sand, scene.air, scene.bed
    cp = contact_parameters(scene)
    top = b.depth + scene.domain.height
    if wind_U_m_per_s is None:
        wind_U_m_per_s = np.zeros(column.n)
    tab = table(column, wind_U_m_per_s, check_from_m=-b.depth, check_to_m=scene.domain.height)
    inertial_density = s.density + ADDED_MASS_COEFFICIENT * a.density
    return {
        "bed_depth_m": b.depth, "top_m": top,
        "from_restart": run.from_restart, "standalone": run.standalone, "drag": run.drag,
        "inertial_density_kg_m3": inertial_density,
        "kn_n_per_m": cp.kn_n_per_m, "kt_n_per_m": cp.kt_n_per_m,
        "gamma_n_per_s": cp.gamma_n_per_s, "gamma_t_per_s": cp.gamma_t_per_s,
        "friction": cp.friction, "gamma_t_over_gamma_n": cp.gamma_t_per_s / cp.gamma_n_per_s,
        # half the largest diameter: rebuilds stay rare in the bed, cheap in the air
        "skin_m": 0.5 * s.diameter * (1.0 + s.polydispersity),
        "time_step_s": cp.time_step_s,
        "buoyant_gravity_m_per_s2": GRAVITY_M_PER_S2 * (s.density - a.density) / inertial_density,
        "wind_U_m_per_s": tab.U_m_per_s, "wind_slope_per_s": tab.slope_per_s,
        "wind_centre_m": tab.centre_m,
        "bed_offset_m": -tab.bed_bottom_m, "bed_cell_m": tab.bed_cell_m,
        "bed_cells": tab.bed_cells, "air_cells": tab.air_cells,
        "uniform_air": tab.uniform_air, "first_cell_m": tab.first_cell_m,
        "air_p_m": tab.air_p_m, "air_q_m": tab.air_q_m,
        "air_guard": 1.0 / (tab.ratio * tab.ratio),
        "ln_ratio": math.log(tab.ratio) if not tab.uniform_air else 1.0,
        "half_rho_a2_kg_m3": 0.5 * a.density * A2, "cd_inf": DRAG_COEFFICIENT_INF,
        "stokes_m2_per_s": 24.0 * a.kinematic_viscosity,
        "disc": scene.contact.inertia == "disc",
        "thermo_every": run.thermo_every, "start_step": run.start_step,
        "sample_every": run.sample_every, "steps": run.steps,
        "pour_damping_per_s": run.pour_damping_per_s, "quench": run.quench,
        "floor_grains": floor_grains(scene),
    }


def input_text(scene: Scene, column: Column, wind_U_m_per_s=None, run: RunSpec = RunSpec(),
               template: str | None = None) -> str:
    """The LAMMPS input for this scene, column and wind (U per fluid cell, m/s; None means
    no wind). Library mode (run.standalone False): the text ends before the run section."""
    tpl = read_template("dem_inputs", TEMPLATE) if template is None else template
    text = fill(tpl, slot_values(scene, column, wind_U_m_per_s, run))
    if not run.standalone:
        text = text[:text.index(STANDALONE_MARKER)]
    return text


def commands(text: str) -> list[str]:
    """The input's commands, one per entry (comments and blank lines dropped)."""
    out = []
    for line in text.splitlines():
        line = line.strip()
        if line and not line.startswith("#"):
            out.append(line)
    return out
