"""The grain-solver interface and the data that crosses it.

Frames: a DEM backend works in its own frame with the floor at y_dem = 0 (as LAMMPS
does); heights reported to the coupler and in every profile are from the initial bed
surface, y = y_dem - bed.depth (m). x is periodic over bed.width.

The coupler calls ``prepare`` once (pour and settle, or reload a saved state), then
``run_stage`` with a frozen wind once per coupling iteration; the DEM continues from its
last state. ``advance`` runs a given state for a number of steps with no statistics and
no convergence test: the micro-checks and the backend cross-checks use it.
"""
from __future__ import annotations

import abc
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from ..wind.base import GrainSources, WindProfile


@dataclass
class GrainState:
    """Everything needed to continue a DEM run exactly (DEM frame, SI units)."""
    x_m: np.ndarray
    y_m: np.ndarray
    vx_m_per_s: np.ndarray
    vy_m_per_s: np.ndarray
    omega_rad_per_s: np.ndarray   # spin about z (counter-clockwise positive)
    diameter_m: np.ndarray
    time_s: float = 0.0
    step: int = 0
    history: dict = field(default_factory=dict)  # tangential contact history, backend-defined

    @property
    def n(self) -> int:
        return len(self.x_m)


@dataclass(frozen=True)
class GrainStatistics:
    """Time-averaged profiles on bins of dem.bin_height diameters (heights from the
    initial bed surface). Every array has one entry per bin."""
    y_m: np.ndarray                 # bin centres, m
    bin_height_m: float
    C: np.ndarray                   # grain volume concentration, 1
    u_p_m_per_s: np.ndarray         # mean horizontal grain velocity (NaN in empty bins)
    f_B_per_m: np.ndarray           # grain existence probability density, 1/m (integrates to 1)
    collision_rate_per_m3_s: np.ndarray   # grain-grain collision onsets per unit volume and time
    samples: np.ndarray             # grain samples per bin (to judge empty bins)
    floor_collisions_per_m2_s: float
    flux_kg_per_m_s: float          # sum m u / (width * d), per unit span
    bed_surface_m: float            # where C falls to half its bulk value, from y = 0
    averaging_time_s: float
    extra: dict = field(default_factory=dict)


@dataclass
class GrainStageResult:
    stats: GrainStatistics
    sources: GrainSources           # per fluid cell of the column
    converged: bool
    reason: str                     # why the stage stopped
    simulated_time_s: float         # of this stage
    intervals: list = field(default_factory=list)  # per interval: time, flux, profile change
    snapshots: list = field(default_factory=list)  # GrainState copies from the stage
    wall_time_s: float = 0.0
    #: the wind each snapshot's grains felt (one WindProfile per snapshot; empty: the
    #: stage's frozen wind for all)
    snapshot_winds: list = field(default_factory=list)


Progress = Callable[[float, float, str], None]   # (simulated s, cap s, message)


class GrainSolver(abc.ABC):
    name: str = "?"

    @abc.abstractmethod
    def prepare(self, workdir: Path | None = None, progress: Progress | None = None) -> GrainState:
        """Pour and settle the bed deterministically from the scene's seed (or load the
        state saved in workdir); return the settled state."""

    @abc.abstractmethod
    def run_stage(self, wind: WindProfile, *, workdir: Path | None = None,
                  progress: Progress | None = None) -> GrainStageResult:
        """Run with the wind frozen until the grain velocity profile stops changing."""

    @abc.abstractmethod
    def advance(self, state: GrainState, wind: WindProfile | None, steps: int) -> GrainState:
        """Integrate a given state for ``steps`` steps (no statistics)."""

    @property
    @abc.abstractmethod
    def state(self) -> GrainState: ...

    @classmethod
    def parallel_options(cls, ranks: int, launcher) -> dict:
        """Constructor keywords for ``ranks`` MPI ranks under ``launcher`` (the machine
        profile's harness.machine.Launcher for this backend's registry table); a backend
        that runs under MPI overrides this (and names its table in harness/backends.py)."""
        return {}

    #: True when load() exists (--from, a seeded start, --resume of a concurrent run)
    loads_state: bool = False

    def load(self, state: GrainState) -> None:
        """Replace the grains by a saved state (same grains and geometry): positions,
        velocities and contact history; only backends with ``loads_state = True``."""
        raise NotImplementedError(f"{self.name}: this grain backend cannot load a state")

    def close(self) -> None:
        """Release what the backend holds (a LAMMPS instance, MPI ranks); a no-op by
        default. The runner calls it once, when the run ends or fails."""

    #: True when run_interval() exists (coupling.mode = "concurrent")
    concurrent: bool = False
    #: why not, for the exit-2 message when concurrent is False
    concurrent_refusal: str = "this grain backend cannot advance by exchange intervals"

    def run_interval(self, wind: WindProfile | None, duration_s: float,
                     accumulators: list) -> dict:
        """Advance about duration_s under the frozen wind, sampling into each
        harness.grains.stats.Accumulator; {"time_s", "steps", "top_wall_hits"}."""
        raise NotImplementedError(f"{self.name}: {self.concurrent_refusal}")

    def work(self) -> dict:
        """What the grain solver integrated since it was made (this process): e.g.
        {"grain_steps", "integrated_grain_steps", "asleep_share"}; {} if it does not say."""
        return {}

    def versions(self) -> dict:
        return {}


def asleep_text(grain_steps: int, integrated: int) -> str:
    """', N % of grain-steps asleep' for a progress line ('' when nothing slept)."""
    if grain_steps <= 0 or integrated >= grain_steps:
        return ""
    return f", {100.0 * (1.0 - integrated / grain_steps):.0f} % of grain-steps asleep"
