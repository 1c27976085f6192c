"""The fluid column's cell faces, shared by every wind backend (native and OpenFOAM).

y is measured from the initial bed surface (y = 0), upward, in metres. With grains the
column starts at the bed floor (y = -bed.depth): the bed's grains feel the local wind
and their drag absorbs the momentum (the canopy reading of the paper; see docs/model.md).
Below y = 0 the cells are uniform (fluid.bed_cells of them); above, fluid.cells cells
grow geometrically from fluid.first_cell_height to the top, exactly as blockMesh grades
a block with expansion ratio r^(n-1).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from ..scene.model import Scene


def geometric_ratio(total_m: float, first_m: float, n: int) -> float:
    """Common ratio r of n cells growing from first_m that sum to total_m."""
    if n == 1 or abs(first_m * n - total_m) <= 1e-12 * total_m:
        return 1.0
    f = lambda r: first_m * (r ** n - 1.0) / (r - 1.0) - total_m
    # the last cell cannot exceed the total: r^(n-1) <= total/first bounds r (no overflow)
    upper = (total_m / first_m) ** (1.0 / (n - 1)) * (1.0 + 1e-9)
    return brentq(f, 1.0 + 1e-12, upper, xtol=1e-15, rtol=1e-15, maxiter=500)


@dataclass(frozen=True)
class Column:
    faces_m: np.ndarray     # N+1 face heights, m, from the initial bed surface
    bed_cells: int          # the lowest bed_cells cells lie below y = 0
    air_ratio: float        # geometric ratio of the air block's cells

    @property
    def centers_m(self) -> np.ndarray:
        return 0.5 * (self.faces_m[1:] + self.faces_m[:-1])

    @property
    def heights_m(self) -> np.ndarray:
        return np.diff(self.faces_m)

    @property
    def n(self) -> int:
        return len(self.faces_m) - 1

    @property
    def bottom_m(self) -> float:
        return float(self.faces_m[0])

    @property
    def top_m(self) -> float:
        return float(self.faces_m[-1])

    @property
    def expansion_ratio(self) -> float:
        """blockMesh simpleGrading of the air block: last cell / first cell."""
        n_air = self.n - self.bed_cells
        return self.air_ratio ** (n_air - 1)


def column(scene: Scene) -> Column:
    f, h = scene.fluid, scene.domain.height
    r = geometric_ratio(h, f.first_cell_height, f.cells)
    sizes = f.first_cell_height * r ** np.arange(f.cells)
    air = np.concatenate([[0.0], np.cumsum(sizes)])
    air[-1] = h
    if f.bed_cells:
        bed = np.linspace(-scene.bed.depth, 0.0, f.bed_cells + 1)[:-1]
        faces = np.concatenate([bed, air])
    else:
        faces = air
    return Column(faces_m=faces, bed_cells=f.bed_cells, air_ratio=r)
