"""Diagnostics of a solved wind column shared by every backend (native, OpenFOAM).

The definitions are the native solver's (harness/wind/native/solver.py, fv_column.py), so both
backends report stresses and u* the same way. All stresses are kinematic (m^2/s^2);
heights in m from the initial bed surface.
"""
from __future__ import annotations

import math

import numpy as np

from .grid import Column


def face_interpolate(a, column: Column) -> np.ndarray:
    """Linear interpolation of cell values to the N-1 internal faces."""
    yc, faces = column.centers_m, column.faces_m
    w_low = (yc[1:] - faces[1:-1]) / np.diff(yc)
    a = np.asarray(a, float)
    return w_low * a[:-1] + (1.0 - w_low) * a[1:]


def gauss_gradient(a, column: Column) -> np.ndarray:
    """Gauss-linear cell gradient (OpenFOAM 'Gauss linear'): face values linearly
    interpolated, the two boundary faces take the cell value (zero gradient)."""
    a = np.asarray(a, float)
    af = np.concatenate([[a[0]], face_interpolate(a, column), [a[-1]]])
    return np.diff(af) / column.heights_m


def non_increasing_fit(a, weights) -> np.ndarray:
    """The weighted least-squares non-increasing sequence closest to a (isotonic
    regression, scipy's pool-adjacent-violators): a concentration profile without its
    bin-to-bin inversions. (sandflow's own loop until 2026-12-22 gave the same to 1e-15:
    tests/test_libraries.py.)"""
    from scipy.optimize import isotonic_regression
    a = np.asarray(a, float)
    if a.size == 0:
        return a.copy()
    return np.asarray(isotonic_regression(a, weights=np.asarray(weights, float),
                                          increasing=False).x)


def buoyancy_gradient(concentration, column: Column, mode: str = "monotone") -> np.ndarray:
    """dC/dy for the buoyancy production G (eq. 9), 1/m: the Gauss-linear gradient of C,
    or ('monotone') of its non-increasing fit weighted by cell height. The time-averaged C
    of a short DEM stage rises between neighbouring bins by sampling noise; taken as
    unstable stratification, each rise is a turbulence source G > 0 (with OpenFOAM one
    fed a second, near-still k-epsilon state; docs/openfoam.md)."""
    c = np.asarray(concentration, float)
    if mode == "monotone":
        c = non_increasing_fit(c, column.heights_m)
    elif mode != "raw":
        raise ValueError(f"buoyancy gradient mode {mode!r}")
    return gauss_gradient(c, column)


def stresses(column: Column, U_m_per_s, nu_t_m2_per_s, nu_m2_per_s: float,
             nu_t_wall_m2_per_s: float, faces: bool = False):
    """(reynolds, viscous, total) at cell centres: face stresses (wall face
    nu_t_wall U0 / y_p, internal faces nu_t_f dU/dy, stress-free top) averaged to centres.
    With ``faces``: (reynolds, viscous, reynolds_faces, viscous_faces) instead."""
    U = np.asarray(U_m_per_s, float)
    yc = column.centers_m
    y_p = yc[0] - column.faces_m[0]
    grad_f = np.diff(U) / np.diff(yc)
    nut_f = face_interpolate(nu_t_m2_per_s, column)
    rey_f = np.concatenate([[nu_t_wall_m2_per_s * U[0] / y_p], nut_f * grad_f, [0.0]])
    vis_f = np.concatenate([[nu_m2_per_s * U[0] / y_p], nu_m2_per_s * grad_f, [0.0]])
    rey = 0.5 * (rey_f[1:] + rey_f[:-1])
    vis = 0.5 * (vis_f[1:] + vis_f[:-1])
    if faces:
        return rey, vis, rey_f, vis_f
    return rey, vis, rey + vis


def transport_top_m(y_m, drag_per_mass, dy_m, fraction: float = 1e-3) -> float:
    """Top of the transport layer: the lowest face above which less than ``fraction`` of
    the column's total |drag| lies (0 when there is no drag), m."""
    drag = np.abs(np.asarray(drag_per_mass, float)) * np.asarray(dy_m, float)
    total = float(drag.sum())
    if total <= 0.0:
        return 0.0
    above = np.cumsum(drag[::-1])[::-1]          # drag in this cell and above
    inside = np.nonzero(above >= fraction * total)[0]
    k = int(inside[-1])
    return float(np.asarray(y_m)[k] + 0.5 * np.asarray(dy_m)[k])


def recover_u_star(y_m, reynolds, drag_per_mass, dy_m, h_m):
    """u* from the linear part of the Reynolds stress (the paper's method).

    Window: cell centres with max(0.1 h, 2 y_tl) <= y <= 0.9 h, y_tl the top of the
    transport layer (``transport_top_m``: 99.9% of the drag lies below it). A straight
    line tau = a + b y is fitted by least squares and extrapolated to the initial bed
    surface: u* = sqrt(a). Where fewer than 3 cells are left above the transport layer,
    or the intercept is not positive, u* is undefined (NaN): the grains reach too close
    to the top of the domain for a linear part to exist. Returns (u*, (y_lo, y_hi))."""
    y_m, reynolds = np.asarray(y_m, float), np.asarray(reynolds, float)
    y_tl = transport_top_m(y_m, drag_per_mass, dy_m)
    lo, hi = max(0.1 * h_m, 2.0 * y_tl), 0.9 * h_m
    sel = (y_m >= lo) & (y_m <= hi)
    if np.count_nonzero(sel) < 3:
        return float("nan"), (lo, hi)
    b, a = np.polyfit(y_m[sel], reynolds[sel], 1)
    return (math.sqrt(a) if a > 0 else float("nan")), (lo, hi)


def momentum_budget(column: Column, body_x_m_per_s2, beta_per_s, u_p_m_per_s, U_m_per_s,
                    wall_shear_m2_per_s2: float) -> dict:
    """Column-integrated x-momentum per unit area and mass of air (m^2/s^2):
    drive = sum body dy, drag = sum beta (U - u_p) dy, residual = |drive - wall - drag|/drive."""
    dy = column.heights_m
    drive = float(np.sum(np.asarray(body_x_m_per_s2) * dy))
    drag = float(np.sum(np.asarray(beta_per_s) * (np.asarray(U_m_per_s) - u_p_m_per_s) * dy))
    residual = abs(drive - wall_shear_m2_per_s2 - drag) / drive
    return dict(drive=drive, drag=drag, wall=float(wall_shear_m2_per_s2), residual=residual)
