"""The native DEM's arrays and one entry point to the numba kernel.

An Engine holds one grain system (DEM frame, SI units): positions, velocities, spins,
the forces of the last evaluation, the contact table and the wall histories. It knows
nothing about statistics or convergence (solver.py does).
"""
from __future__ import annotations

import math

import numpy as np

from ...errors import SolverError
from ...physics import contact as pc
from ...physics.constants import A2, DRAG_COEFFICIENT_INF, GRAVITY_M_PER_S2
from ...scene.derived import ContactParameters
from ...scene.model import Scene
from ...wind.base import WindProfile
from ..base import GrainState
from . import kernel as K
from .neighbours import cell_grid, load_pairs, slots_per_grain, touching_pairs

INERTIA_FACTOR = {"sphere": 0.4, "disc": 0.5}

_STATUS_TEXT = {
    K.BAD_OVERLAP: "grain-grain overlap beyond half a diameter",
    K.BAD_FLOOR_OVERLAP: "grain-floor overlap beyond half a diameter",
    K.BAD_SPEED: "non-finite or runaway grain speed (kinetic energy blow-up)",
    K.BAD_POSITION: "non-finite position or grain through the floor",
    K.BAD_SLOTS: "too many contacts on one grain (overlaps far too large)",
}


class Engine:
    """One DEM system; ``step(n)`` advances it with the kernel."""

    def __init__(self, scene: Scene, cp: ContactParameters, state: GrainState,
                 speed_cap_m_per_s: float | None = None):
        self.scene, self.cp = scene, cp
        s, a, b = scene.sand, scene.air, scene.bed
        d = np.ascontiguousarray(state.diameter_m, dtype=float)
        n = len(d)
        self.n = n
        self.width_m = float(b.width)
        self.depth_m = float(b.depth)
        self.top_m = float(b.depth + scene.domain.height)
        self.rad = 0.5 * d
        self.mass = pc.inertial_mass_kg(d, s.density, a.density)
        self.grain_mass = pc.grain_mass_kg(d, s.density)
        dtf = 0.5 * cp.time_step_s
        self.dtfm = dtf / self.mass
        self.dtirot = (dtf / INERTIA_FACTOR[cp.inertia]) / (self.rad * self.rad * self.mass)
        self.weight = pc.buoyant_weight_n(d, s.density, a.density, GRAVITY_M_PER_S2)
        self.drag_a = 0.5 * a.density * A2 * d ** 2 * DRAG_COEFFICIENT_INF
        self.drag_b = 0.5 * a.density * A2 * d ** 2 * 24.0 * a.kinematic_viscosity / d
        self.drag_c = np.zeros(n)
        dmin, dmax = float(d.min()), float(d.max())
        nx, cx, cy, rows = cell_grid(self.width_m, self.top_m, dmax)
        self.nslot = slots_per_grain(dmin, dmax)
        self.row_map = np.zeros(rows + 1, dtype=np.int64)
        self.cell_start = np.zeros(min(n, rows) * nx + 1, dtype=np.int64)
        self.cellof = np.zeros(n, dtype=np.int64)
        self.order = np.zeros(n, dtype=np.int64)
        self.slot_j = np.zeros((n, self.nslot), dtype=np.int64)
        self.slot_stamp = np.zeros((n, self.nslot), dtype=np.int64)
        self.slot_sx = np.zeros((n, self.nslot))
        self.slot_sy = np.zeros((n, self.nslot))
        self.wtouch = np.zeros(n, dtype=np.uint8)
        self.wsx = np.zeros(n)
        self.wsy = np.zeros(n)
        self.fx = np.zeros(n)
        self.fy = np.zeros(n)
        self.tq = np.zeros(n)
        if speed_cap_m_per_s is None:
            g_fall = math.sqrt(2.0 * GRAVITY_M_PER_S2 * self.top_m)
            u_top = scene.wind.u_star / scene.wind.von_karman * math.log(
                1.0 + scene.domain.height / scene.wind.roughness_length)
            speed_cap_m_per_s = max(50.0, 3.0 * u_top, 3.0 * g_fall)
        self.speed_cap = speed_cap_m_per_s
        self.par = np.zeros(K.NPAR)
        self.par[K.P_KN], self.par[K.P_KT] = cp.kn_n_per_m, cp.kt_n_per_m
        self.par[K.P_GN], self.par[K.P_GT] = cp.gamma_n_per_s, cp.gamma_t_per_s
        self.par[K.P_MU], self.par[K.P_DT] = cp.friction, cp.time_step_s
        self.par[K.P_WIDTH], self.par[K.P_YTOP] = self.width_m, self.top_m
        self.par[K.P_CELLX], self.par[K.P_CELLY] = cx, cy
        self.par[K.P_DEPTH] = self.depth_m
        self.par[K.P_BINH] = scene.dem.bin_height * s.diameter
        self.par[K.P_VCAP2] = speed_cap_m_per_s ** 2
        self.cnt = np.zeros(K.NCNT, dtype=np.int64)
        self.cnt[K.C_NX], self.cnt[K.C_ROWCAP], self.cnt[K.C_NSLOT] = nx, rows, self.nslot
        self.err = np.zeros(2, dtype=np.int64)
        self.coll = np.zeros(1)
        self.set_wind(None)
        self.forces_valid = False
        self.set_state(state)

    # ------------------------------------------------------------------ state
    def set_state(self, st: GrainState) -> None:
        if st.n != self.n:
            raise ValueError(f"state has {st.n} grains, engine {self.n}")
        self.x = np.array(st.x_m, dtype=float)
        self.y = np.array(st.y_m, dtype=float)
        self.vx = np.array(st.vx_m_per_s, dtype=float)
        self.vy = np.array(st.vy_m_per_s, dtype=float)
        self.om = np.array(st.omega_rad_per_s, dtype=float)
        self.x %= self.width_m
        self.time_s, self.step_count = float(st.time_s), int(st.step)
        h = st.history or {}
        ev = int(self.cnt[K.C_EV])
        load_pairs(h, ev, self.slot_j, self.slot_stamp, self.slot_sx, self.slot_sy)
        self.wtouch[:] = np.asarray(h.get("wall_touch", np.zeros(self.n)), dtype=np.uint8)
        self.wsx[:] = np.asarray(h.get("wall_shear_x", np.zeros(self.n)), dtype=float)
        self.wsy[:] = 0.0
        if all(k in h for k in ("fx", "fy", "torque")):
            self.fx[:], self.fy[:], self.tq[:] = h["fx"], h["fy"], h["torque"]
            self.forces_valid = True
        else:
            self.forces_valid = False

    def get_state(self) -> GrainState:
        ev = int(self.cnt[K.C_EV])
        hist = touching_pairs(ev, self.slot_j, self.slot_stamp, self.slot_sx, self.slot_sy)
        hist.update({"wall_touch": self.wtouch.astype(bool).copy(),
                     "wall_shear_x": self.wsx.copy()})
        if self.forces_valid:
            hist.update({"fx": self.fx.copy(), "fy": self.fy.copy(), "torque": self.tq.copy()})
        return GrainState(x_m=self.x.copy(), y_m=self.y.copy(), vx_m_per_s=self.vx.copy(),
                          vy_m_per_s=self.vy.copy(), omega_rad_per_s=self.om.copy(),
                          diameter_m=2.0 * self.rad, time_s=self.time_s,
                          step=self.step_count, history=hist)

    # ------------------------------------------------------------------ wind
    def set_wind(self, wind: WindProfile | None) -> None:
        if wind is None:
            self.has_wind = False
            self.wind_y, self.wind_u = np.array([0.0, 1.0]), np.zeros(2)
        else:
            self.has_wind = True
            self.wind_y = np.ascontiguousarray(wind.column.centers_m, dtype=float)
            self.wind_u = np.ascontiguousarray(wind.U_m_per_s, dtype=float)
            if not np.all(np.diff(self.wind_y) > 0):
                raise ValueError("wind profile heights must increase")
        # lookup table: interval of wind_y holding each of ~2 points per smallest cell
        y = self.wind_y
        step = 0.5 * float(np.min(np.diff(y)))
        m = max(1, int(np.ceil((y[-1] - y[0]) / step)))
        self.par[K.P_LUTH] = step
        grid = y[0] + step * np.arange(m)
        self.wind_lut = np.clip(np.searchsorted(y, grid, side="right") - 1, 0,
                                len(y) - 2).astype(np.int64)
        self.drag_c[:] = 0.0
        self.forces_valid = False   # the drag part of the stored forces changed

    def set_collision_bins(self, nbins: int) -> None:
        self.coll = np.zeros(max(1, nbins))

    # ------------------------------------------------------------------ run
    def setup(self) -> None:
        """Forces of the current state without advancing the histories (what LAMMPS
        does at the start of every ``run``)."""
        st = K.compute_forces(False, False, self.x, self.y, self.vx, self.vy, self.om, self.fx,
                              self.fy, self.tq, self.rad, self.mass, self.dtfm, self.dtirot,
                              self.weight, self.drag_a,
                              self.drag_b, self.drag_c, self.wind_y, self.wind_u,
                              self.wind_lut, self.has_wind, self.slot_j, self.slot_stamp, self.slot_sx,
                              self.slot_sy, self.wtouch, self.wsx, self.wsy, self.coll,
                              self.row_map, self.cell_start, self.cellof, self.order, self.par, self.cnt,
                              self.err)
        self._check(st, 0)
        self.forces_valid = True

    def step(self, nsteps: int, count: bool = False, extra_damping_per_s: float = 0.0) -> None:
        if not self.forces_valid:
            self.setup()
        self.par[K.P_DAMP] = extra_damping_per_s
        st, done = K.run_steps(nsteps, count, self.x, self.y, self.vx, self.vy, self.om,
                               self.fx, self.fy, self.tq, self.rad, self.mass, self.dtfm,
                               self.dtirot, self.weight, self.drag_a, self.drag_b, self.drag_c,
                               self.wind_y, self.wind_u, self.wind_lut, self.has_wind, self.slot_j,
                               self.slot_stamp, self.slot_sx, self.slot_sy, self.wtouch,
                               self.wsx, self.wsy, self.coll, self.row_map, self.cell_start, self.cellof,
                               self.order, self.par, self.cnt, self.err)
        self.step_count += int(done)
        self.time_s += int(done) * self.cp.time_step_s
        self._check(st, done)

    def _check(self, status: int, done: int) -> None:
        if status == K.OK:
            return
        self.forces_valid = False
        i, j = int(self.err[0]), int(self.err[1])
        who = f"grain {i}" + (f" and grain {j}" if j >= 0 else "")
        raise SolverError(
            f"{_STATUS_TEXT.get(status, 'unknown failure')} ({who}; dt = "
            f"{self.cp.time_step_s:.3g} s, stable limit {self.cp.critical_time_step_s:.3g} s)",
            solver="native DEM", where=f"step {self.step_count + done + 1}, {who}")

    def quench(self) -> None:
        """Set all velocities and spins to zero (bed preparation only)."""
        self.vx[:] = 0.0
        self.vy[:] = 0.0
        self.om[:] = 0.0
        self.forces_valid = False

    # ------------------------------------------------------------------ helpers
    def kinetic_energy_j(self) -> float:
        inert = INERTIA_FACTOR[self.cp.inertia] * self.mass * self.rad ** 2
        return float(0.5 * np.sum(self.mass * (self.vx ** 2 + self.vy ** 2))
                     + 0.5 * np.sum(inert * self.om ** 2))

    @property
    def floor_onsets(self) -> int:
        return int(self.cnt[K.C_FLOOR_ONSETS])

    @property
    def top_hits(self) -> int:
        return int(self.cnt[K.C_TOP_HITS])
