"""Settle of the poured bed by the native engine (the pour itself, shared by every
backend: harness/grains/pour.py). Settle: dem.settle_time of
simulated time, the first half with an extra viscous damping of POUR_DAMPING_PER_S on
every grain's velocity and spin (to drain the collapse's kinetic energy), then a quench
(all velocities and spins set to zero: a disc packing without rolling resistance has
rolling "ball-bearing" modes that no contact force damps, and the pour leaves momentum in
them), then the second half without any extra damping, so the kept state is a rest
state of the unmodified model.
"""
from __future__ import annotations

import math

from ...scene.model import Scene
from ..pour import POUR_DAMPING_PER_S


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
