"""The pour: the bed's initial grain diameters and positions, shared by every grain
backend (the same pour for native and LAMMPS, so their beds start alike). DEM frame: floor
at y = 0, SI units.

Grains (diameters drawn from bed.seed for a polydisperse bed) are placed on a staggered
grid of columns across the periodic width and rows 1.05 largest diameters apart, each
shifted sideways by a seeded random jitter that keeps neighbours apart; they start at
rest and fall under their buoyant weight. The settle is each backend's own
(harness/grains/native/bed.py for the native one).
"""
from __future__ import annotations

import math

import numpy as np

from ..errors import SceneError
from ..scene.model import Scene
from .base import GrainState

ROW_SPACING = 1.05   # in largest diameters
#: extra viscous damping (1/s) on every grain during the first half of the settle; both
#: backends' settles use it
POUR_DAMPING_PER_S = 50.0


def diameters(scene: Scene) -> np.ndarray:
    """Grain diameters (m): uniform d, or uniform in d (1 +- p) drawn from bed.seed."""
    s, b = scene.sand, scene.bed
    n = int(b.grains)
    if s.polydispersity == 0.0:
        return np.full(n, s.diameter)
    rng = np.random.default_rng([b.seed, 1])
    return s.diameter * (1.0 + s.polydispersity * rng.uniform(-1.0, 1.0, n))


def pour(scene: Scene) -> GrainState:
    """Initial (unsettled) positions of the pour; velocities zero."""
    b = scene.bed
    d = diameters(scene)
    n = len(d)
    dmax = float(d.max())
    width = float(b.width)
    ncol = max(1, int(math.floor(width / (ROW_SPACING * dmax))))
    dx = width / ncol
    rows = int(math.ceil(n / ncol))
    dy = ROW_SPACING * dmax
    top = b.depth + scene.domain.height
    if (rows + 1) * dy > top:
        raise SceneError(f"bed.grains = {n}: the pour column ({(rows + 1) * dy:.3g} m) does "
                         f"not fit below the top of the DEM domain ({top:.3g} m)",
                         "bed.grains", n)
    rng = np.random.default_rng([b.seed, 2])
    k = np.arange(n)
    row, col = k // ncol, k % ncol
    jitter = 0.45 * (dx - dmax) * rng.uniform(-1.0, 1.0, n)
    x = (col + 0.5 + 0.5 * (row % 2)) * dx + jitter
    x %= width
    y = 0.5 * dmax + 0.05 * dmax + row * dy
    z = np.zeros(n)
    return GrainState(x_m=x, y_m=y, vx_m_per_s=z.copy(), vy_m_per_s=z.copy(),
                      omega_rad_per_s=z.copy(), diameter_m=d)
