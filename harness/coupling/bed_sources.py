"""Sources of the settled, resting bed: step 1 of the coupling ("wind with no sand").

Before any grain moves, the packed bed still fills the lowest part of the column. Its
drag at rest (Stokes limit of eq. 14, |U_rel| -> 0: c = 3 pi rho nu d) shelters the bed, so
the first DEM stage sees the wind over the bed surface rather than a log law starting at
the bed floor (which would fluidise the whole bed at once).
"""
from __future__ import annotations

import numpy as np

from ..grains.base import GrainState
from ..grains.stats import Accumulator, Geometry
from ..physics.drag import drag_linear_coefficient
from ..wind.base import GrainSources
from ..wind.grid import Column


def geometry(scene, column: Column) -> Geometry:
    b, s = scene.bed, scene.sand
    return Geometry(width_m=float(b.width), thickness_m=s.diameter, bed_depth_m=b.depth,
                    top_m=scene.domain.height, bin_height_m=scene.dem.bin_height * s.diameter,
                    grain_density_kg_m3=s.density, air_density_kg_m3=scene.air.density,
                    column=column)


def resting_bed_sources(scene, column: Column, state: GrainState) -> GrainSources:
    acc = Accumulator(geometry(scene, column))
    y = state.y_m - scene.bed.depth
    c = drag_linear_coefficient(0.0, state.diameter_m, scene.air.density,
                                scene.air.kinematic_viscosity)
    acc.add_sample(y, np.zeros(state.n), state.diameter_m, c * np.ones(state.n))
    return acc.sources()
