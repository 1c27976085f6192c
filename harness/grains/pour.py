"""The pour: the bed's initial grain diameters and positions, shared by every grain
backend (the same pour for native and LAMMPS, so their beds start alike). DEM frame: floor
at y = 0, SI units.

Grains (diameters drawn from bed.seed for a polydisperse bed) are placed on a staggered
grid of columns across the periodic width and rows 1.05 largest diameters apart, each
shifted sideways by a seeded random jitter that keeps neighbours apart; they start at
rest and fall under their buoyant weight. With bed.floor = "grains" the first grain ids
are a row of fixed grains on the plane (floor_grains). The settle is each backend's own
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


def floor_grains(scene: Scene) -> int:
    """How many grains make the floor: 0 on a flat floor (bed.floor = "flat"), else
    floor(width / d), the first grain ids of the bed (ids 0 .. n - 1 in every backend)."""
    if scene.bed.floor != "grains" or not scene.bed.grains:
        return 0
    return max(1, int(math.floor(float(scene.bed.width) / scene.sand.diameter)))


def floor_tiles(narrow: Scene, wide: Scene, k: int) -> bool:
    """Whether k copies of the narrow slab's floor make the wide slab's (always true on a
    flat floor): a state can be tiled into a slab k times as wide only then."""
    return floor_grains(wide) == k * floor_grains(narrow)


def diameters(scene: Scene) -> np.ndarray:
    """Grain diameters (m): uniform d, or uniform in d (1 +- p) drawn from bed.seed; the
    floor grains (bed.floor = "grains") have diameter d."""
    s, b = scene.sand, scene.bed
    n = int(b.grains)
    if s.polydispersity == 0.0:
        return np.full(n, s.diameter)
    rng = np.random.default_rng([b.seed, 1])
    d = s.diameter * (1.0 + s.polydispersity * rng.uniform(-1.0, 1.0, n))
    d[:floor_grains(scene)] = s.diameter
    return d


def pour(scene: Scene) -> GrainState:
    """Initial (unsettled) positions of the pour; velocities zero. With a floor of
    grains, grains 0 .. nf - 1 sit in a row on the plane and the others are poured
    above them."""
    b = scene.bed
    d = diameters(scene)
    n = len(d)
    nf = floor_grains(scene)
    width = float(b.width)
    if nf >= n:
        raise SceneError(f"bed.grains = {n}: a floor of grains takes {nf} of them "
                         f"(bed.width / sand.diameter), which leaves none to pour",
                         "bed.grains", n)
    dm = d[nf:]
    m = len(dm)
    dmax = float(dm.max())
    base = float(scene.sand.diameter) if nf else 0.0
    ncol = max(1, int(math.floor(width / (ROW_SPACING * dmax))))
    dx = width / ncol
    rows = int(math.ceil(m / ncol))
    dy = ROW_SPACING * dmax
    top = b.depth + scene.domain.height
    if base + (rows + 1) * dy > top:
        raise SceneError(f"bed.grains = {n}: the pour column ({base + (rows + 1) * dy:.3g} m) "
                         f"does not fit below the top of the DEM domain ({top:.3g} m)",
                         "bed.grains", n)
    rng = np.random.default_rng([b.seed, 2])
    k = np.arange(m)
    row, col = k // ncol, k % ncol
    jitter = 0.45 * (dx - dmax) * rng.uniform(-1.0, 1.0, m)
    x = (col + 0.5 + 0.5 * (row % 2)) * dx + jitter
    x %= width
    y = base + 0.5 * dmax + 0.05 * dmax + row * dy
    if nf:
        x = np.concatenate([(np.arange(nf) + 0.5) * (width / nf), x])
        y = np.concatenate([np.full(nf, 0.5 * scene.sand.diameter), y])
    z = np.zeros(n)
    return GrainState(x_m=x, y_m=y, vx_m_per_s=z.copy(), vy_m_per_s=z.copy(),
                      omega_rad_per_s=z.copy(), diameter_m=d)
