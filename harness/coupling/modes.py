"""The coupling's half of the mode registry: each coupling mode's coupler, built for the
runner from one context (issue 40). The scene's half, ``harness.scene.modes``, holds what a
mode means for the scene's keys; ``tests/test_modes.py`` holds the two to the same names.

The runner builds a ``RunContext`` and asks ``COUPLERS[scene.coupling.mode]`` two things:
``refusal(wind, grains)`` before anything is written (a pair of backends the mode cannot
couple), then ``build(ctx)``, a coupler that answers ``CouplerProtocol``. A run on copies
(--copies N > 1) is the concurrent mode's: ``harness.scene.modes.Mode.poolable``.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from ..scene.modes import MODES
from .protocol import CouplerProtocol


@dataclass
class RunContext:
    """What the runner hands a mode's builder: the solvers, the run directory's paths and
    callbacks, and how the run starts."""
    scene: Any
    wind: Any
    grains: Any
    run_dir: Path
    progress: Any
    on_iteration: Callable
    on_wind: Callable
    #: a coupling iteration's stage directory, (iteration, kind) -> Path
    stage_dir: Callable[[int, str], Path]
    resume: bool
    start: Any
    identity: dict
    start_record: dict
    copies: int = 1
    fluid: str = "native"
    dem: str = "native"
    scheduler: str | None = None
    #: the native DEM's threads for the whole run (split among local copies)
    threads: int = 1


def _no_refusal(wind, grains) -> str | None:
    return None


def _alternating(ctx: RunContext) -> CouplerProtocol:
    from .coupler import Coupler
    return Coupler(ctx.scene, ctx.wind, ctx.grains, stage_dir=ctx.stage_dir,
                   progress=ctx.progress, on_iteration=ctx.on_iteration, on_wind=ctx.on_wind,
                   checkpoint_dir=lambda it: ctx.run_dir / f"stages/iter_{it:02d}",
                   resume=ctx.resume, start=ctx.start, identity=ctx.identity)


def _concurrent_refusal(wind, grains) -> str | None:
    from .concurrent import refusal
    return refusal(wind, grains)


def _concurrent(ctx: RunContext) -> CouplerProtocol:
    from .concurrent import CHECKPOINT_DIR, ConcurrentCoupler

    def concurrent_dir(it: int, kind: str) -> Path:
        p = ctx.run_dir / CHECKPOINT_DIR / kind
        p.mkdir(parents=True, exist_ok=True)
        return p

    spin = ctx.start_record.get("spin_up_s")
    phase = None
    if ctx.copies == 1 or spin is None:   # (copies after a saturated start need none)
        phase = ConcurrentCoupler(ctx.scene, ctx.wind, ctx.grains, stage_dir=concurrent_dir,
                                  progress=ctx.progress, on_iteration=ctx.on_iteration,
                                  on_wind=ctx.on_wind,
                                  checkpoint_dir=ctx.run_dir / CHECKPOINT_DIR,
                                  resume=ctx.resume, start=ctx.start, identity=ctx.identity,
                                  spin_up_s=spin)
    if ctx.copies == 1:
        return phase
    from .start import START_COPY_DIR
    from .copies import CopiesCoupler
    return CopiesCoupler(ctx.scene, ctx.wind, ctx.grains, copies=ctx.copies,
                         run_dir=ctx.run_dir, fluid=ctx.fluid, dem=ctx.dem,
                         progress=ctx.progress, on_iteration=ctx.on_iteration,
                         on_wind=ctx.on_wind, phase=phase,
                         start_dir=ctx.run_dir / START_COPY_DIR, resume=ctx.resume,
                         identity=ctx.identity, scheduler=ctx.scheduler,
                         threads=max(1, ctx.threads // ctx.copies))


@dataclass(frozen=True)
class CouplerEntry:
    """A mode's coupler: why a pair of backends cannot run it, and how it is built."""
    refusal: Callable[[Any, Any], str | None]
    build: Callable[[RunContext], CouplerProtocol]


COUPLERS: dict[str, CouplerEntry] = {
    "alternating": CouplerEntry(_no_refusal, _alternating),
    "concurrent": CouplerEntry(_concurrent_refusal, _concurrent),
}
assert set(COUPLERS) == set(MODES), "every coupling mode has a coupler and the reverse"


def coupler_for(scene) -> CouplerEntry:
    """The coupler of scene.coupling.mode; a scene without grains couples nothing (one
    steady wind solve, the alternating coupler's first step), whatever its mode."""
    return COUPLERS[scene.coupling.mode if scene.has_grains else "alternating"]
