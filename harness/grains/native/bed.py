"""Deterministic pour and settle of the bed (DEM frame: floor at y = 0, SI units).

Pour: grains (diameters drawn from bed.seed for a polydisperse bed) are placed on a
staggered grid of columns across the periodic width and rows 1.05 largest diameters
apart, each shifted sideways by a seeded random jitter that keeps neighbours apart;
they start at rest and fall under their buoyant weight. Settle: dem.settle_time of
simulated time, the first half with an extra viscous damping of POUR_DAMPING_PER_S on
every grain's velocity and spin (to drain the collapse's kinetic energy), then a quench
(all velocities and spins set to zero: a disc packing without rolling resistance has
rolling "ball-bearing" modes that no contact force damps, and the pour leaves momentum in
them), then the second half without any extra damping, so the kept state is a rest
state of the unmodified model.
"""
from __future__ import annotations

import math

import numpy as np

from ...errors import SceneError
from ...scene.model import Scene
from ..base import GrainState

POUR_DAMPING_PER_S = 50.0
ROW_SPACING = 1.05   # in largest diameters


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


def settle(engine, scene: Scene, progress=None, chunk_steps: int = 2000) -> None:
    """Run the engine for dem.settle_time with no wind (first half damped)."""
    dt = engine.cp.time_step_s
    total = int(math.ceil(scene.dem.settle_time / dt))
    half = total // 2
    done = 0
    engine.allow_sleep(False)      # the bed is prepared with every grain awake
    while done < total:
        k = min(chunk_steps, total - done)
        if done < half:
            k = min(k, half - done)
        engine.step(k, count=False,
                    extra_damping_per_s=POUR_DAMPING_PER_S if done < half else 0.0)
        done += k
        if done == half:
            engine.quench()
        if progress is not None:
            progress(done * dt, total * dt, "settling the bed")
    engine.allow_sleep(True)
