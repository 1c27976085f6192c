"""The wind-solver interface and the data that crosses it.

The coupler hands a wind solver the grains' sources per fluid cell and gets back a
WindProfile. Backends implement WindSolver; they never import each other.

Sign and unit conventions (per unit mass of air, so in m/s^2 for momentum):
  momentum source  S_u = beta (u_p - U)         beta in 1/s, u_p in m/s
  k source         S_k = -k_drag_closure beta k  (closure for the paper's drag-fluctuation
                                                 term; eps source C4-weighted, 0 by default)
  C                grain volume concentration per cell (enters eq. 9 and the 1/(1-C) factors)
Stresses are kinematic (m^2/s^2).
"""
from __future__ import annotations

import abc
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import SolverError
from .grid import Column


@dataclass(frozen=True)
class GrainSources:
    beta_per_s: np.ndarray        # (N,) linearised drag coefficient per unit mass of air, 1/s
    u_p_m_per_s: np.ndarray       # (N,) drag-weighted grain velocity, m/s
    concentration: np.ndarray     # (N,) grain volume fraction C, 1
    nu_t_frozen_m2_per_s: np.ndarray | None = None  # (N,) for 'frozen' buoyancy, m^2/s
    # (N,) k of the same frozen state, m^2/s^2: a negative frozen G_b acts as the sink
    # (G_b / k_frozen) k, so k stays positive (native: defaults to its previous solve's k)
    k_frozen_m2_per_s2: np.ndarray | None = None

    @staticmethod
    def none(n: int) -> "GrainSources":
        z = np.zeros(n)
        return GrainSources(z, z.copy(), z.copy())

    def check(self, n: int, solver: str, where: str) -> None:
        """The one check of what a grain solver hands a wind solver: n finite values per
        field, beta >= 0 and 0 <= C < 1 (SolverError naming the field: a grain backend
        produced them, not the user)."""
        for name in ("beta_per_s", "u_p_m_per_s", "concentration"):
            a = np.asarray(getattr(self, name))
            if a.shape != (n,) or not np.all(np.isfinite(a)):
                raise SolverError(f"sources.{name} must be {n} finite values",
                                  solver=solver, where=where)
        c = np.asarray(self.concentration)
        if np.any(np.asarray(self.beta_per_s) < 0) or np.any(c >= 1) or np.any(c < 0):
            raise SolverError("sources need beta >= 0 and 0 <= C < 1", solver=solver,
                              where=where)


#: WindProfile.extra keys every wind backend gives (see WindProfile.extra)
COMMON_EXTRA = ("drive_integral_m2_per_s2", "drag_integral_m2_per_s2", "u_star_fit_window_m",
                "nut_wall_m2_per_s")


@dataclass(frozen=True)
class WindProfile:
    column: Column
    U_m_per_s: np.ndarray
    k_m2_per_s2: np.ndarray
    epsilon_m2_per_s3: np.ndarray
    nu_t_m2_per_s: np.ndarray
    reynolds_stress_m2_per_s2: np.ndarray    # nu_t dU/dy at cell centres
    viscous_stress_m2_per_s2: np.ndarray     # nu dU/dy at cell centres
    total_stress_m2_per_s2: np.ndarray       # Reynolds + viscous
    wall_shear_m2_per_s2: float              # at the column floor
    u_star_recovered_m_per_s: float          # from the linear part of the Reynolds stress
    momentum_residual: float                 # |drive - wall - drag| / drive
    iterations: int
    converged: bool
    solver: str
    #: backend details; every backend gives the column's momentum budget as
    #: drive_integral_m2_per_s2 and drag_integral_m2_per_s2 (the integrals of the driving
    #: force and the grains' drag over the column, per unit mass of air), u_star_fit_window_m
    #: and nut_wall_m2_per_s
    extra: dict = field(default_factory=dict)

    def U_at(self, y_m) -> np.ndarray:
        """Linear interpolation of U at heights y_m (clamped inside the column), m/s."""
        yc = self.column.centers_m
        return np.interp(y_m, yc, self.U_m_per_s)


class WindSolver(abc.ABC):
    """Steady k-epsilon column with grain sources."""
    name: str = "?"

    @abc.abstractmethod
    def solve(self, sources: GrainSources | None, *, initial: WindProfile | None = None,
              workdir: Path | None = None, progress=None) -> WindProfile:
        """Solve to steady state. Raise SolverError (exit 3) on failure, never
        return non-finite fields. ``progress`` (harness.output.progress.Progress or None)
        gets a line per unit of long work (OpenFOAM: each SIMPLE segment)."""

    @classmethod
    def parallel_options(cls, ranks: int, launcher) -> dict:
        """Constructor keywords for ``ranks`` MPI ranks under ``launcher`` (the machine
        profile's harness.machine.Launcher for this backend's registry table); a backend
        that runs under MPI overrides this (and names its table in harness/backends.py)."""
        return {}

    #: True when advance() integrates the column in time (coupling.mode = "concurrent")
    concurrent: bool = False
    #: why not, for the exit-2 message when concurrent is False
    concurrent_refusal: str = "this wind backend has no time-accurate step"

    def advance(self, sources: GrainSources | None, state: WindProfile, dt_s: float, *,
                inertia_scale: np.ndarray | None = None) -> WindProfile:
        """One implicit time step of dt_s seconds under frozen sources from ``state``
        (only backends with ``concurrent = True``)."""
        raise NotImplementedError(f"{self.name}: {self.concurrent_refusal}")

    def relax(self, sources: GrainSources | None, state: WindProfile, dt_s: float, *,
              inertia_scale: np.ndarray | None = None) -> WindProfile:
        """The steady solution under frozen sources, reached from ``state``."""
        return self.solve(sources, initial=state)

    def inertia_scale(self, inertial_height_m: float | None) -> np.ndarray | None:
        return None

    def versions(self) -> dict:
        return {}
