"""The native DEM's arrays and one entry point to the numba kernel.

An Engine holds one grain system (DEM frame, SI units): positions, velocities, spins,
the forces of the last evaluation, the contact table and the wall histories. It knows
nothing about statistics or convergence (solver.py does).
"""
from __future__ import annotations

import math
import time

import numpy as np

from ...errors import SolverError
from ...physics import contact as pc
from ...physics.constants import A2, DRAG_COEFFICIENT_INF, GRAVITY_M_PER_S2
from ...scene.derived import ContactParameters
from ...scene.model import Scene
from ...wind.base import WindProfile
from ..base import GrainState
from ..pour import floor_grains
from . import kernel as K
from .neighbours import cell_grid, load_pairs, slots_per_grain, touching_pairs
from . import threads
from .threads import max_threads

INERTIA_FACTOR = {"sphere": 0.4, "disc": 0.5}


def eddy_scales(k_m2_per_s2, epsilon_m2_per_s3, c_mu: float) -> np.ndarray:
    """The discrete random walk's scales on the wind's cells (kernel._new_eddy): row 0 the
    eddy speed sqrt(2k/3) (m/s), row 1 the eddy size C_mu^(3/4) k^(3/2) / epsilon (m)."""
    k = np.maximum(np.asarray(k_m2_per_s2, dtype=float), 0.0)
    eps = np.maximum(np.asarray(epsilon_m2_per_s3, dtype=float), 1e-300)
    return np.ascontiguousarray(np.vstack([np.sqrt(2.0 * k / 3.0),
                                           c_mu ** 0.75 * k ** 1.5 / eps]))
RESORT_MIN_GRAINS = 4096     # smaller beds fit in cache: never renumbered
RESORT_EVERY = 1000          # steps
#: fewer awake grains than this and every loop stays on one thread (starting the pool
#: each step costs about what it saves: docs/dem.md, "Threads")
PARALLEL_MIN_GRAINS = 2000
#: the kernel mass of a fixed floor grain, in its own masses: a pair with it then has the
#: effective mass of the moving grain (to within a unit in the last place), as LAMMPS's
#: fix freeze gives; a fixed grain is never integrated, so nothing else sees this mass
FIXED_MASS_FACTOR = 1e30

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
        s, b = scene.sand, scene.bed
        d = np.ascontiguousarray(state.diameter_m, dtype=float)
        n = len(d)
        self.n = n
        #: fixed floor grains (bed.floor = "grains"): grain ids 0 .. n_fixed - 1, asleep for
        #: good (never integrated, never woken), seen by the awake grains as sleepers are
        self.n_fixed = min(floor_grains(scene), n)
        self.width_m = float(b.width)
        self.depth_m = float(b.depth)
        self.top_m = float(b.depth + scene.domain.height)
        dmin, dmax = float(d.min()), float(d.max())
        nx, cx, cy, rows = cell_grid(self.width_m, self.top_m, dmax)
        self.nslot = slots_per_grain(dmin, dmax)
        self.row_map = np.zeros(rows + 1, dtype=np.int64)
        self.cell_start = np.zeros(min(n, rows) * nx + 1, dtype=np.int64)
        self.cellof = np.zeros(n, dtype=np.int64)
        self.order = np.zeros(n, dtype=np.int64)
        # per-thread scratch of the parallel pair loop (kernel.compute_forces)
        nt = max_threads()
        nchunk = (rows // K.CHUNK_ROWS + 2) * K.column_chunks(nx)[0]
        ch = lambda: np.zeros(nchunk, dtype=np.int64)
        self.th = (np.zeros((nt, 2 * n + 64), dtype=np.int64),   # candidates of one grain
                   ch(), ch(), ch(), ch(), np.zeros((nchunk, 2), dtype=np.int64),
                   np.zeros(nt + 1, dtype=np.int64),
                   np.zeros((nt, n), dtype=np.int64), np.zeros(nt, dtype=np.int64),
                   np.zeros((nt, n * self.nslot + 64), dtype=np.int64),
                   np.zeros(nt, dtype=np.int64))
        self.slot_j = np.zeros((n, self.nslot), dtype=np.int64)
        self.slot_stamp = np.zeros((n, self.nslot), dtype=np.int64)
        self.slot_sx = np.zeros((n, self.nslot))
        self.slot_sy = np.zeros((n, self.nslot))
        self.slot_sr = np.zeros((n, self.nslot))    # rolling spring torques (N m)
        self.drag_c = np.zeros(n)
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
        self.par[K.P_MUR] = scene.contact.rolling_friction
        self.par[K.P_ETAR] = scene.contact.rolling_damping
        self.par[K.P_IFAC] = INERTIA_FACTOR[cp.inertia]
        self.rolling = scene.contact.rolling_friction > 0.0
        # the eddies of dem.wind_fluctuations = "drw": per grain (u', v' in m/s, the time
        # left of its eddy in s) and the eddies drawn so far (its stream's counter)
        self.turbulent = scene.dem.wind_fluctuations == "drw"
        self.par[K.P_TURB] = 1.0 if self.turbulent else 0.0
        self.c_mu = scene.fluid.c_mu
        self.par[K.P_WIDTH], self.par[K.P_YTOP] = self.width_m, self.top_m
        self.par[K.P_CELLX], self.par[K.P_CELLY] = cx, cy
        self.par[K.P_DEPTH] = self.depth_m
        self.par[K.P_BINH] = scene.dem.bin_height * s.diameter
        self.par[K.P_VCAP2] = speed_cap_m_per_s ** 2
        self.cnt = np.zeros(K.NCNT, dtype=np.int64)
        self.cnt[K.C_TSEED] = int(scene.bed.seed)
        self.steps_run = 0          # steps advanced since the engine was made
        self.cnt[K.C_NX], self.cnt[K.C_ROWCAP], self.cnt[K.C_NSLOT] = nx, rows, self.nslot
        self.parallel_min_grains = PARALLEL_MIN_GRAINS
        self.chooser = threads.Chooser()
        self.s_cell_start = np.zeros(rows * nx + 1, dtype=np.int64)
        self.s_order = np.zeros(n, dtype=np.int64)
        self.wlist = np.zeros(n, dtype=np.int64)
        self.wflag = np.zeros(n, dtype=np.uint8)
        self._configure_sleep(scene, cp)
        self.err = np.zeros(2, dtype=np.int64)
        self.coll = np.zeros(1)
        self.set_wind(None)
        self.forces_valid = False
        self.set_state(state)
        if self.n >= RESORT_MIN_GRAINS and "internal_order" not in (state.history or {}):
            self.resort()

    # ------------------------------------------------------------------ state
    # Grains are stored in an internal order (perm[k] = grain id of internal row k) that
    # resort() keeps close to the cell traversal order, for memory locality on large beds.
    PER_GRAIN = ("x", "y", "vx", "vy", "om", "fx", "fy", "tq", "rad", "mass", "grain_mass",
                 "dtfm", "dtirot", "weight", "drag_a", "drag_b", "drag_c", "wtouch", "wsx",
                 "wsy", "perm", "awake", "rest", "xref", "yref", "fdrag0", "fixed", "eddy",
                 "eddy_n")

    def set_state(self, st: GrainState) -> None:
        if st.n != self.n:
            raise ValueError(f"state has {st.n} grains, engine {self.n}")
        h = st.history or {}
        n = self.n
        perm = np.asarray(h.get("internal_order", np.arange(n)), dtype=np.int64)
        if perm.shape != (n,) or not np.array_equal(np.sort(perm), np.arange(n)):
            raise ValueError("history['internal_order'] is not a permutation of the grains")
        inv = np.empty(n, dtype=np.int64)
        inv[perm] = np.arange(n)
        self.perm = perm
        s, a, cp = self.scene.sand, self.scene.air, self.cp
        d = np.asarray(st.diameter_m, dtype=float)[perm]
        self.rad = 0.5 * d
        self.fixed = (perm < self.n_fixed).astype(np.uint8)
        self.mass = pc.inertial_mass_kg(d, s.density, a.density)
        self.mass[self.fixed == 1] *= FIXED_MASS_FACTOR
        self.grain_mass = pc.grain_mass_kg(d, s.density)
        dtf = 0.5 * cp.time_step_s
        self.dtfm = dtf / self.mass
        self.dtirot = (dtf / INERTIA_FACTOR[cp.inertia]) / (self.rad * self.rad * self.mass)
        self.weight = pc.buoyant_weight_n(d, s.density, a.density, GRAVITY_M_PER_S2)
        self.drag_a = 0.5 * a.density * A2 * d ** 2 * DRAG_COEFFICIENT_INF
        self.drag_b = 0.5 * a.density * A2 * d ** 2 * 24.0 * a.kinematic_viscosity / d
        self.drag_c = np.zeros(n)
        take = lambda v, dtype=float: np.ascontiguousarray(np.asarray(v, dtype=dtype)[perm])
        self.x = take(st.x_m) % self.width_m
        self.x[self.x >= self.width_m] = 0.0    # a tiny negative x rounds to the width
        self.y = take(st.y_m)
        self.vx, self.vy = take(st.vx_m_per_s), take(st.vy_m_per_s)
        self.om = take(st.omega_rad_per_s)
        self.time_s, self.step_count = float(st.time_s), int(st.step)
        pi = np.asarray(h.get("pair_i", []), dtype=np.int64)
        pj = np.asarray(h.get("pair_j", []), dtype=np.int64)
        load_pairs(inv[pi], inv[pj], h.get("shear_x", []), h.get("shear_y", []),
                   h.get("rolling_torque"), int(self.cnt[K.C_EV]), self.slot_j,
                   self.slot_stamp, self.slot_sx, self.slot_sy, self.slot_sr,
                   h.get("pair_frozen"))
        self.awake = take(h.get("awake", np.ones(n)), np.uint8)
        self.awake[self.fixed == 1] = 0
        self.rest = take(h.get("sleep_rest_checks", np.zeros(n)), np.int64)
        self.xref = take(h.get("sleep_ref_x", st.x_m)) % self.width_m
        self.yref = take(h.get("sleep_ref_y", st.y_m))
        self.fdrag0 = take(h.get("sleep_drag_n", np.zeros(n)))
        self.alist = np.zeros(n, dtype=np.int64)
        order = np.flatnonzero(self.awake)      # the awake list is kept ascending
        self.alist[:order.size] = order
        self.cnt[K.C_NAWAKE] = order.size
        pend = inv[np.asarray(h.get("wake_pending", []), dtype=np.int64)]
        self.wlist[:pend.size] = pend
        self.cnt[K.C_NPEND] = pend.size
        self.wflag[:] = 0
        self.wflag[pend] = 1
        self.wflag[self.fixed == 1] = 1     # flagged for good: never queued for a wake
        if self.n_fixed:
            for v in (self.vx, self.vy, self.om):
                v[self.fixed == 1] = 0.0
        self._bin_sleepers()
        if not self.sleep_allowed:      # a state saved with sleepers, a scene without
            self.wake_all()
        self.wtouch = take(h.get("wall_touch", np.zeros(n)), np.uint8)
        self.wsx = take(h.get("wall_shear_x", np.zeros(n)))
        self.wsy = take(h.get("wall_rolling_torque", np.zeros(n)))   # N m
        self.eddy = np.zeros((n, 3))
        if "eddy_velocity" in h:
            self.eddy[:, :2] = take(h["eddy_velocity"])
            self.eddy[:, 2] = take(h["eddy_time_left"])
        self.eddy_n = take(h.get("eddy_draws", np.zeros(n)), np.int64)
        if all(k in h for k in ("fx", "fy", "torque")):
            self.fx, self.fy, self.tq = take(h["fx"]), take(h["fy"]), take(h["torque"])
            self.forces_valid = True
        else:
            self.fx, self.fy, self.tq = np.zeros(n), np.zeros(n), np.zeros(n)
            self.forces_valid = False

    def get_state(self) -> GrainState:
        """The state in grain-id order. History: contacts (pair_i, pair_j, shear_x/y for
        del = x_i - x_j), floor contacts, the forces of the last evaluation and the
        internal order (so a reload sums forces in the same order, bit for bit)."""
        p = self.perm

        def out(v):
            r = np.empty_like(v)
            r[p] = v
            return r

        lo, hi, sx, sy, sr, fr = touching_pairs(int(self.cnt[K.C_EV]), self.slot_j,
                                                self.slot_stamp, self.slot_sx, self.slot_sy,
                                                self.slot_sr)
        gi, gj = p[lo], p[hi]
        flip = gi > gj                     # report i < j; history of (j, i) is minus (i, j)
        gi, gj = np.where(flip, gj, gi), np.where(flip, gi, gj)
        sx, sy = np.where(flip, -sx, sx), np.where(flip, -sy, sy)
        key = np.lexsort((gj, gi))
        hist = {"pair_i": gi[key], "pair_j": gj[key], "shear_x": sx[key], "shear_y": sy[key],
                "wall_touch": out(self.wtouch).astype(bool), "wall_shear_x": out(self.wsx),
                "internal_order": p.copy()}
        if self.rolling:                   # the rolling springs (N m), on pair_i / the grain
            hist.update({"rolling_torque": np.where(flip, -sr, sr)[key],
                         "wall_rolling_torque": out(self.wsy)})
        if self.turbulent:                 # each grain's eddy: m/s, s left, draws so far
            hist.update({"eddy_velocity": out(self.eddy[:, :2]),
                         "eddy_time_left": out(self.eddy[:, 2]),
                         "eddy_draws": out(self.eddy_n)})
        if self.sleeping_grains or self.cnt[K.C_NPEND] or np.any(self.rest):
            npend = int(self.cnt[K.C_NPEND])
            hist.update({"pair_frozen": fr[key], "awake": out(self.awake).astype(bool),
                         "sleep_rest_checks": out(self.rest), "sleep_ref_x": out(self.xref),
                         "sleep_ref_y": out(self.yref), "sleep_drag_n": out(self.fdrag0),
                         "wake_pending": p[self.wlist[:npend]]})
        if self.forces_valid:
            hist.update({"fx": out(self.fx), "fy": out(self.fy), "torque": out(self.tq)})
        return GrainState(x_m=out(self.x), y_m=out(self.y), vx_m_per_s=out(self.vx),
                          vy_m_per_s=out(self.vy), omega_rad_per_s=out(self.om),
                          diameter_m=out(2.0 * self.rad), time_s=self.time_s,
                          step=self.step_count, history=hist)

    def resort(self) -> None:
        """Renumber the grains internally in cell traversal order (rows, then x). Only the
        summation order of the forces changes; get_state() is unaffected."""
        o = np.lexsort((self.x, np.floor(self.y / self.par[K.P_CELLY])))
        if np.array_equal(o, np.arange(self.n)):
            return
        inv = np.empty(self.n, dtype=np.int64)
        inv[o] = np.arange(self.n)
        lo, hi, sx, sy, sr, fr = touching_pairs(int(self.cnt[K.C_EV]), self.slot_j,
                                                self.slot_stamp, self.slot_sx, self.slot_sy,
                                                self.slot_sr)
        for name in self.PER_GRAIN:
            setattr(self, name, np.ascontiguousarray(getattr(self, name)[o]))
        load_pairs(inv[lo], inv[hi], sx, sy, sr, int(self.cnt[K.C_EV]), self.slot_j,
                   self.slot_stamp, self.slot_sx, self.slot_sy, self.slot_sr, fr)
        na, npend = int(self.cnt[K.C_NAWAKE]), int(self.cnt[K.C_NPEND])
        self.alist[:na] = np.sort(inv[self.alist[:na]])
        self.wlist[:npend] = inv[self.wlist[:npend]]
        self._bin_sleepers()

    # ------------------------------------------------------------------ sleeping
    SLEEP_CHECKS = 4     # consecutive checks at rest, dem.sleep_time apart / SLEEP_CHECKS

    def _configure_sleep(self, scene: Scene, cp: ContactParameters) -> None:
        dem = scene.dem
        self.awake = np.ones(self.n, dtype=np.uint8)
        self.sleep_allowed = bool(dem.sleep)
        self.par[K.P_SLEEP_V2] = dem.sleep_speed ** 2
        self.par[K.P_WAKE_V2] = dem.wake_speed ** 2
        self.par[K.P_SLEEP_D2] = (dem.sleep_distance * scene.sand.diameter) ** 2
        self.wake_drag = float(dem.wake_drag)
        every = max(1, int(round(dem.sleep_time / self.SLEEP_CHECKS / cp.time_step_s)))
        self.cnt[K.C_SLEEP_EVERY], self.cnt[K.C_SLEEP_NEED] = every, self.SLEEP_CHECKS
        self.cnt[K.C_SLEEP] = int(self.sleep_allowed)

    def allow_sleep(self, on: bool) -> None:
        """Switch the putting to sleep on (if the scene allows it) or off; off wakes every
        sleeper at the next evaluation (bed preparation runs with every grain awake)."""
        self.cnt[K.C_SLEEP] = int(bool(on) and self.sleep_allowed)
        if not self.cnt[K.C_SLEEP]:
            self.wake_all()

    def wake_all(self) -> None:
        """Every sleeper wakes at the next evaluation (the fixed floor grains never do)."""
        self._ask_wake(np.flatnonzero((self.awake == 0) & (self.fixed == 0)))

    def _ask_wake(self, grains: np.ndarray) -> None:
        new = grains[self.wflag[grains] == 0]
        if new.size == 0:
            return
        k = int(self.cnt[K.C_NPEND])
        self.wlist[k:k + new.size] = new
        self.wflag[new] = 1
        self.cnt[K.C_NPEND] = k + new.size
        self.forces_valid = False

    def _sl(self) -> tuple:
        return (self.awake, self.alist, self.rest, self.xref, self.yref, self.fdrag0,
                self.s_cell_start, self.s_order, self.wlist, self.wflag)

    def _bin_sleepers(self) -> None:
        self.cnt[K.C_SROWS] = K.bin_sleepers(self.x, self.y, self.awake, self.par[K.P_CELLX],
                                             self.par[K.P_CELLY], int(self.cnt[K.C_NX]),
                                             int(self.cnt[K.C_ROWCAP]), self.s_cell_start,
                                             self.s_order)

    def _sleepers_drag(self) -> None:
        """A new wind: the drag coefficient of every sleeper (at rest) for the drag sources,
        and a wake for each one whose drag changed by more than dem.wake_drag of its
        buoyant weight since it fell asleep."""
        s = np.flatnonzero(self.awake == 0)
        if s.size == 0:
            return
        if self.has_wind:
            u = np.interp(self.y[s] - self.depth_m, self.wind_y, self.wind_u)
            c = self.drag_a[s] * np.abs(u) + self.drag_b[s]
            f = c * u
        else:
            c = f = np.zeros(s.size)
        self.drag_c[s] = c
        self._ask_wake(s[np.abs(f - self.fdrag0[s]) > self.wake_drag * self.weight[s]])

    @property
    def sleeping_grains(self) -> int:
        """Grains asleep now (the fixed floor grains not counted)."""
        return self.n - self.n_fixed - int(self.cnt[K.C_NAWAKE])

    @property
    def moving_grains(self) -> int:
        """Grains that may move: all but the fixed floor grains."""
        return self.n - self.n_fixed

    @property
    def grain_steps(self) -> int:
        """Grain-steps of the moving grains since the engine was made, asleep or not."""
        return self.moving_grains * self.steps_run

    @property
    def awake_grain_steps(self) -> int:
        """Grain-steps integrated since the engine was made (grain_steps with no
        sleeper)."""
        return int(self.cnt[K.C_AWAKE_STEPS])

    @property
    def sleep_events(self) -> tuple[int, int]:
        """(grains put to sleep, grains woken) since the engine was made."""
        return int(self.cnt[K.C_SLEEPS]), int(self.cnt[K.C_WAKES])

    # ------------------------------------------------------------------ wind
    def set_wind(self, wind: WindProfile | None) -> None:
        if wind is None:
            self.has_wind = False
            self.wind_y, self.wind_u = np.array([0.0, 1.0]), np.zeros(2)
            self.turb = np.zeros((2, 2))
        else:
            self.has_wind = True
            self.wind_y = np.ascontiguousarray(wind.column.centers_m, dtype=float)
            self.wind_u = np.ascontiguousarray(wind.U_m_per_s, dtype=float)
            if not np.all(np.diff(self.wind_y) > 0):
                raise ValueError("wind profile heights must increase")
            self.turb = eddy_scales(wind.k_m2_per_s2, wind.epsilon_m2_per_s3, self.c_mu)
        # lookup table: interval of wind_y holding each of ~2 points per smallest cell
        y = self.wind_y
        step = 0.5 * float(np.min(np.diff(y)))
        m = max(1, int(np.ceil((y[-1] - y[0]) / step)))
        self.par[K.P_LUTH] = step
        grid = y[0] + step * np.arange(m)
        self.wind_lut = np.clip(np.searchsorted(y, grid, side="right") - 1, 0,
                                len(y) - 2).astype(np.int64)
        self.drag_c[:] = 0.0
        self._sleepers_drag()
        self.forces_valid = False   # the drag part of the stored forces changed

    def set_collision_bins(self, nbins: int) -> None:
        self.coll = np.zeros(max(1, nbins))

    # ------------------------------------------------------------------ run
    def setup(self) -> None:
        """Forces of the current state without advancing the histories (what LAMMPS
        does at the start of every ``run``)."""
        self.cnt[K.C_THREADS] = 1
        st = K.compute_forces(False, False, self.x, self.y, self.vx, self.vy, self.om,
                              self.fx, self.fy, self.tq, self.rad, self.mass, self.dtfm,
                              self.dtirot, self.weight, self.drag_a, self.drag_b,
                              self.drag_c, self.wind_y, self.wind_u, self.wind_lut,
                              self.has_wind, self.slot_j, self.slot_stamp, self.slot_sx,
                              self.slot_sy, self.slot_sr, self.wtouch, self.wsx, self.wsy,
                              self.turb, self.eddy, self.eddy_n, self.perm, self.coll,
                              self.row_map, self.cell_start, self.cellof, self.order,
                              self.par, self.cnt, self.err, self._sl(), self.th)
        self._check(st, 0)
        self.forces_valid = True

    def step(self, nsteps: int, count: bool = False, extra_damping_per_s: float = 0.0) -> None:
        """Advance nsteps steps. Beds of RESORT_MIN_GRAINS or more are renumbered every
        RESORT_EVERY steps of the absolute step count (deterministic)."""
        if not self.forces_valid:
            self.setup()
        self.par[K.P_DAMP] = extra_damping_per_s
        left = int(nsteps)
        while left > 0:
            k = left
            if self.n >= RESORT_MIN_GRAINS:
                k = min(k, RESORT_EVERY - self.step_count % RESORT_EVERY)
            self._run(k, count)
            left -= k
            if self.n >= RESORT_MIN_GRAINS and self.step_count % RESORT_EVERY == 0:
                self.resort()

    def _run(self, nsteps: int, count: bool) -> None:
        self.cnt[K.C_ABS_STEP] = self.step_count
        pool = threads.current() > 1 and self.cnt[K.C_NAWAKE] >= self.parallel_min_grains
        nt = self.chooser.pick(threads.current()) if pool else 1
        self.cnt[K.C_THREADS] = nt
        self.cnt[K.C_PARALLEL_MIN] = self.parallel_min_grains
        t0 = time.perf_counter()
        steps = K.run_steps if nt > 1 else K.run_steps_one_thread
        st, done = steps(nsteps, count, self.x, self.y, self.vx, self.vy, self.om,
                               self.fx, self.fy, self.tq, self.rad, self.mass, self.dtfm,
                               self.dtirot, self.weight, self.drag_a, self.drag_b, self.drag_c,
                               self.wind_y, self.wind_u, self.wind_lut, self.has_wind,
                               self.slot_j, self.slot_stamp, self.slot_sx, self.slot_sy,
                               self.slot_sr, self.wtouch, self.wsx, self.wsy, self.turb,
                               self.eddy, self.eddy_n, self.perm, self.coll, self.row_map,
                               self.cell_start, self.cellof, self.order, self.par,
                               self.cnt, self.err, self._sl(), self.th)
        if pool:
            self.chooser.record(nt, (time.perf_counter() - t0)
                                / max(1, int(done) * int(self.cnt[K.C_NAWAKE])))
        self.step_count += int(done)
        self.steps_run += int(done)
        self.time_s += int(done) * self.cp.time_step_s
        self._check(st, done)

    def _check(self, status: int, done: int) -> None:
        if status == K.OK:
            return
        self.forces_valid = False
        i, j = int(self.perm[self.err[0]]), int(self.err[1])
        j = int(self.perm[j]) if j >= 0 else -1
        who = f"grain {i}" + (f" and grain {j}" if j >= 0 else "")
        text = _STATUS_TEXT.get(status, "unknown failure")
        if status == K.BAD_POSITION:
            k = int(self.err[0])
            y = float(self.y[k])
            text = (f"grain lost through the floor (centre at y = {y:.3g} m)"
                    if math.isfinite(y) and y <= -self.rad[k] else
                    "non-finite or out-of-domain grain position")
        raise SolverError(
            f"{text} ({who}; {self._step_setting()}: dt = {self.cp.time_step_s:.3g} s, "
            f"stable limit {self.cp.critical_time_step_s:.3g} s)",
            solver="native DEM", where=f"step {self.step_count + done + 1}, {who}")

    def _step_setting(self) -> str:
        """The scene key that set the step, with its value (for error messages)."""
        dem = self.scene.dem
        key = (f"dem.time_step = {dem.time_step:g}" if dem.time_step is not None else
               f"dem.steps_per_contact = {dem.steps_per_contact:g}")
        return key + (", dem.allow_unstable = true" if dem.allow_unstable else "")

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
