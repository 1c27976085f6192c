"""The frozen wind as a LAMMPS table: exact linear interpolation in O(1) per grain.

The native backend and the library mode evaluate U(y) = WindProfile.U_at(y), i.e.
``np.interp`` between the column's cell centres (clamped outside). A pure input script
cannot call NumPy, and a piecewise expression with one term per segment costs O(cells)
per grain (docs/backends.md: 40x slower). Instead the script computes, per grain, the index
of its segment from a closed formula and looks the segment's (U_j, slope_j, c_j) up with
``compute global/atom`` in three vector-style variables:

  U(y) = U_j + slope_j (y - c_j),  j = 1 + n(y),  n(y) = number of cell centres <= y.

The column (harness.wind.grid) has n_b uniform bed cells of height h_b from its bottom
y_b and n_a geometric cells above y = 0 growing from h_1 by the ratio r, so

  n_bed(y) = clamp(floor((y - y_b)/h_b + 1/2), 0, n_b)
  n_air(y) = clamp(floor(ln((y + P)/Q) / ln r) + 1, 0, n_a),  P = h_1/(r-1), Q = P + h_1/2

(for r = 1: n_air = clamp(floor(y/h_1 + 1/2), 0, n_a)). Segment 1 (below the first
centre) and segment N+1 (above the last) have zero slope, which is np.interp's clamping.
Where rounding puts a grain exactly at a centre into the neighbouring segment, the
interpolant is continuous, so the value differs only by rounding (~1e-16 relative).
``table`` checks the formula against np.interp on the real column before any use.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ...errors import SceneError
from ...wind.grid import Column


@dataclass(frozen=True)
class WindTable:
    """Everything the input template needs; heights from the initial bed surface, m."""
    U_m_per_s: np.ndarray        # (N+1,) value at the segment's left centre
    slope_per_s: np.ndarray      # (N+1,) dU/dy on the segment
    centre_m: np.ndarray         # (N+1,) the segment's left centre
    bed_bottom_m: float          # y_b
    bed_cell_m: float            # h_b (1.0 when there are no bed cells)
    bed_cells: int               # n_b
    first_cell_m: float          # h_1
    ratio: float                 # r
    air_cells: int               # n_a

    @property
    def uniform_air(self) -> bool:
        return self.ratio == 1.0

    @property
    def air_p_m(self) -> float:
        return self.first_cell_m / (self.ratio - 1.0) if not self.uniform_air else 0.0

    @property
    def air_q_m(self) -> float:
        return self.air_p_m + 0.5 * self.first_cell_m

    def segment(self, y_m) -> np.ndarray:
        """1-based segment index by the same formula the input script evaluates."""
        y = np.asarray(y_m, dtype=float)
        nb = np.floor((y - self.bed_bottom_m) / self.bed_cell_m + 0.5)
        nb = np.clip(nb, 0, self.bed_cells)
        if self.uniform_air:
            na = np.floor(y / self.first_cell_m + 0.5)
        else:
            arg = (y + self.air_p_m) / self.air_q_m
            guard = 1.0 / (self.ratio * self.ratio)
            arg = np.where(arg > guard, arg, guard)
            na = np.floor(np.log(arg) / math.log(self.ratio)) + 1.0
        na = np.clip(na, 0, self.air_cells)
        return (1 + nb + na).astype(int)

    def U_at(self, y_m) -> np.ndarray:
        j = self.segment(y_m) - 1
        return self.U_m_per_s[j] + self.slope_per_s[j] * (np.asarray(y_m) - self.centre_m[j])


def table(column: Column, U_m_per_s: np.ndarray, *, check_from_m: float,
          check_to_m: float) -> WindTable:
    """The table for this column and wind, checked against np.interp on [from, to] (m)."""
    yc = column.centers_m
    U = np.asarray(U_m_per_s, dtype=float)
    if U.shape != yc.shape or not np.isfinite(U).all():
        raise SceneError(f"wind profile has {U.shape} values (finite: {np.isfinite(U).all()}) "
                         f"for {yc.size} cells", "wind")
    slope = np.diff(U) / np.diff(yc)
    seg_U = np.concatenate([[U[0]], U[:-1], [U[-1]]])
    seg_s = np.concatenate([[0.0], slope, [0.0]])
    seg_c = np.concatenate([[yc[0]], yc[:-1], [yc[-1]]])
    nb = column.bed_cells
    faces = column.faces_m
    hb = (faces[nb] - faces[0]) / nb if nb else 1.0
    tab = WindTable(U_m_per_s=seg_U, slope_per_s=seg_s, centre_m=seg_c,
                    bed_bottom_m=float(faces[0]), bed_cell_m=float(hb), bed_cells=nb,
                    first_cell_m=float(faces[nb + 1] - faces[nb]), ratio=float(column.air_ratio),
                    air_cells=column.n - nb)
    _check(tab, yc, U, column, check_from_m, check_to_m)
    return tab


def _check(tab: WindTable, yc, U, column: Column, lo: float, hi: float) -> None:
    """The closed-form index must reproduce np.interp wherever a grain can be."""
    probes = [np.linspace(lo, hi, 20001), yc, column.faces_m]
    eps = 1e-9 * max(abs(lo), abs(hi), 1e-3)
    probes += [yc + eps, yc - eps, 0.5 * (yc[1:] + yc[:-1])]
    y = np.concatenate(probes)
    y = y[(y >= lo) & (y <= hi)]
    ref = np.interp(y, yc, U)
    err = np.max(np.abs(tab.U_at(y) - ref)) if y.size else 0.0
    scale = max(float(np.max(np.abs(U))), 1e-30)
    if not err <= 1e-12 * scale:
        raise SceneError(f"the LAMMPS wind table does not reproduce the column's linear "
                         f"interpolation (max error {err:.3g} m/s): the column is not "
                         f"uniform-bed + geometric-air as harness.wind.grid builds it", "fluid")
