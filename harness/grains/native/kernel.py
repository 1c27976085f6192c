"""The native DEM's hot loop (numba, one implementation).

One call integrates ``nsteps`` velocity-Verlet steps exactly as LAMMPS ``fix nve/sphere``
does, with the forces of ``pair gran/hooke/history``, ``fix wall/gran hooke/history ...
yplane 0.0 NULL``, ``fix wall/reflect yhi EDGE``, a buoyant weight and the wind drag of a
``fix external`` callback (all evaluated at the new positions and half-step velocities).
See docs/dem.md for the conventions. 2-D: z components are zero, spin is about z.

Sleeping grains (``dem.sleep``, docs/dem.md "Sleeping grains"): a grain that has stayed
put for a while, with every grain it touches at rest too, is taken out of the
integration: it is a fixed obstacle with zero velocity whose contacts with other
sleepers are neither evaluated nor forgotten (their slots carry the stamp FROZEN). The
awake grains are binned every step and see the sleepers through a second, static grid.
A sleeper wakes at the end of the evaluation in which an awake grain makes a new contact
with it or touches it while moving faster than the wake speed; its full force of that
evaluation is then computed from all its contacts, so the second half-kick it gets is
the one it would have got awake. With sleeping off every grain stays awake and the
results are bit for bit those of the kernel without sleeping.

Parameters are packed in a float array ``par`` (indices P_*) so the signature stays
short; counters live in an int array ``cnt`` (indices C_*); the sleeping arrays travel
in one tuple ``sl`` (indices S_*).
"""
from __future__ import annotations

import math

import numpy as np

from numba import literally, njit, prange


# float parameters
P_KN, P_KT, P_GN, P_GT, P_MU, P_DT, P_WIDTH, P_YTOP, P_CELLX, P_CELLY, P_DAMP, \
    P_DEPTH, P_BINH, P_VCAP2, P_LUTH, P_SLEEP_V2, P_WAKE_V2, P_SLEEP_D2, P_MUR, P_ETAR, \
    P_IFAC, P_TURB = range(22)
NPAR = 22
# integer counters / settings
C_EV, C_FLOOR_ONSETS, C_TOP_HITS, C_NX, C_ROWCAP, C_NSLOT, C_STEP, C_PAIR_ONSETS, \
    C_CONTACTS, C_SLEEP, C_NAWAKE, C_SROWS, C_SLEEP_EVERY, C_SLEEP_NEED, C_ABS_STEP, \
    C_AWAKE_STEPS, C_WAKES, C_SLEEPS, C_NPEND, C_ROWS, C_PARALLEL_MIN, C_THREADS, \
    C_TSEED = range(23)
NCNT = 23
# the sleeping arrays, in the tuple sl
S_AWAKE, S_ALIST, S_REST, S_XREF, S_YREF, S_FDRAG0, S_CSTART, S_ORDER, S_WLIST, \
    S_WFLAG = range(10)

FROZEN = 1 << 62     # slot stamp of a contact between two sleepers (kept, not evaluated)

# status codes
OK, BAD_OVERLAP, BAD_FLOOR_OVERLAP, BAD_SPEED, BAD_POSITION, BAD_SLOTS = range(6)


@njit(cache=True)
def bin_grains(x, y, alist, na, cell_x, cell_y, nx, rows_cap, row_map, cell_start, cellof,
               order):
    """Counting sort of the awake grains alist[:na] into cells, row-compressed: only rows
    holding grains get cells, so a grain flying high costs one row, not a column of empty
    cells.

    Fills row_map (rows + 1 entries: compact index of each row, -1 if empty; the extra
    entry is an empty sentinel), cell_start (cells + 1), cellof and order (grains by
    cell, in alist order within a cell). Returns the number of rows spanned."""
    ymax = 0.0
    for a in range(na):
        i = alist[a]
        if y[i] > ymax:
            ymax = y[i]
    rows = np.int64(ymax / cell_y) + 1
    if rows > rows_cap - 1:
        rows = rows_cap - 1
    for r in range(rows + 1):
        row_map[r] = 0
    for a in range(na):
        i = alist[a]
        r = np.int64(y[i] / cell_y)
        if r < 0:
            r = 0
        elif r >= rows:
            r = rows - 1
        cellof[i] = r
        row_map[r] = 1
    nact = 0
    for r in range(rows):
        if row_map[r] != 0:
            row_map[r] = nact
            nact += 1
        else:
            row_map[r] = -1
    row_map[rows] = -1
    ncell = nact * nx
    for c in range(ncell + 1):
        cell_start[c] = 0
    for a in range(na):
        i = alist[a]
        col = np.int64(x[i] / cell_x)
        if col < 0:
            col = 0
        elif col >= nx:
            col = nx - 1
        c = row_map[cellof[i]] * nx + col
        cellof[i] = c
        cell_start[c + 1] += 1
    for c in range(ncell):
        cell_start[c + 1] += cell_start[c]
    # scatter using cell_start[c] as a cursor, then shift back
    for a in range(na):
        i = alist[a]
        c = cellof[i]
        order[cell_start[c]] = i
        cell_start[c] += 1
    for c in range(ncell, 0, -1):
        cell_start[c] = cell_start[c - 1]
    cell_start[0] = 0
    return rows


@njit(cache=True)
def bin_sleepers(x, y, awake, cell_x, cell_y, nx, rows_cap, s_cell_start, s_order):
    """The static grid of the sleepers: every row from 0 to the highest sleeper's, cell
    (row, col) at row * nx + col, grains ascending within a cell. Returns its rows."""
    n = x.shape[0]
    srows = 0
    for i in range(n):
        if awake[i] == 0:
            r = np.int64(y[i] / cell_y) + 1
            if r > srows:
                srows = r
    if srows > rows_cap - 1:
        srows = rows_cap - 1
    ncell = srows * nx
    for c in range(ncell + 1):
        s_cell_start[c] = 0
    for i in range(n):
        if awake[i] == 0:
            s_cell_start[_sleeper_cell(x[i], y[i], cell_x, cell_y, nx, srows) + 1] += 1
    for c in range(ncell):
        s_cell_start[c + 1] += s_cell_start[c]
    for i in range(n):
        if awake[i] == 0:
            c = _sleeper_cell(x[i], y[i], cell_x, cell_y, nx, srows)
            s_order[s_cell_start[c]] = i
            s_cell_start[c] += 1
    for c in range(ncell, 0, -1):
        s_cell_start[c] = s_cell_start[c - 1]
    s_cell_start[0] = 0
    return srows


@njit(inline="always")
def _sleeper_cell(xi, yi, cell_x, cell_y, nx, srows):
    r = np.int64(yi / cell_y)
    if r < 0:
        r = 0
    elif r >= srows:
        r = srows - 1
    col = np.int64(xi / cell_x)
    if col < 0:
        col = 0
    elif col >= nx:
        col = nx - 1
    return r * nx + col


@njit(inline="always")
def _wind_at(h, wind_y, wind_u, wind_lut, lut_h):
    """U(h) = np.interp(h, wind_y, wind_u) (clamped at both ends), m/s."""
    nw = wind_y.shape[0]
    if h <= wind_y[0]:
        return wind_u[0]
    if h >= wind_y[nw - 1]:
        return wind_u[nw - 1]
    # largest lo with wind_y[lo] <= h: start from the lookup table
    k = np.int64((h - wind_y[0]) / lut_h)
    if k >= wind_lut.shape[0]:
        k = wind_lut.shape[0] - 1
    lo = wind_lut[k]
    while lo > 0 and wind_y[lo] > h:
        lo -= 1
    while wind_y[lo + 1] <= h:
        lo += 1
    hi = lo + 1
    return ((wind_u[hi] - wind_u[lo]) / (wind_y[hi] - wind_y[lo]) * (h - wind_y[lo])
            + wind_u[lo])


@njit(inline="always")
def _mix64(z):
    """splitmix64's finaliser (Steele, Lea & Flood 2014) of a uint64."""
    z = z + np.uint64(0x9E3779B97F4A7C15)
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


@njit(cache=True)
def normal_pair(seed, key, draw):
    """Two independent standard normal deviates, a pure function of (seed, key, draw)
    (a counter-based stream: grain ``key``'s ``draw``-th eddy, the same whatever the
    threads, the grain order or a resume): splitmix64 hashes, Box-Muller."""
    h1 = _mix64(_mix64(np.uint64(seed)) ^ _mix64(np.uint64(key) * np.uint64(0x100000001B3)
                                                  ^ np.uint64(draw)))
    h2 = _mix64(h1)
    u1 = (np.float64(h1 >> np.uint64(11)) + 0.5) * (1.0 / 9007199254740992.0)
    u2 = np.float64(h2 >> np.uint64(11)) * (1.0 / 9007199254740992.0)
    r = math.sqrt(-2.0 * math.log(u1))
    return r * math.cos(2.0 * math.pi * u2), r * math.sin(2.0 * math.pi * u2)


@njit(cache=True)
def _new_eddy(i, h, ur, vr, wind_y, turb, wind_lut, lut_h, eddy, eddy_n, perm, seed):
    """Grain i meets a new eddy (the discrete random walk of Gosman & Ioannides 1983):
    velocity sqrt(2k/3) (z1, z2) at its height h, held for the interaction time, the
    shorter of the eddy's lifetime L_e / sqrt(2k/3) and the time the grain, slipping at
    |(ur, vr)| against the mean wind, takes to cross it, L_e / |slip|; L_e = C_mu^(3/4)
    k^(3/2) / epsilon. turb[0], turb[1]: sqrt(2k/3) and L_e on the wind's cell centres."""
    sig = _wind_at(h, wind_y, turb[0], wind_lut, lut_h)
    le = _wind_at(h, wind_y, turb[1], wind_lut, lut_h)
    z1, z2 = normal_pair(seed, perm[i], eddy_n[i])
    eddy_n[i] += 1
    eddy[i, 0] = sig * z1
    eddy[i, 1] = sig * z2
    slip = math.sqrt(ur * ur + vr * vr)
    life = le / sig if sig > 0.0 else 0.0
    if slip * life > le:
        life = le / slip
    eddy[i, 2] = life


@njit(inline="always")
def _ordered(i, j, x, y, w, hw):
    """(lo, hi, delx, dely, rsq) of grains i and j: lo the lower index, del = x_lo - x_hi
    with the periodic image nearest in x."""
    if i < j:
        lo, hi = i, j
    else:
        lo, hi = j, i
    delx = x[lo] - x[hi]
    if delx > hw:
        delx -= w
    elif delx < -hw:
        delx += w
    dely = y[lo] - y[hi]
    return lo, hi, delx, dely, delx * delx + dely * dely


@njit(inline="always")
def _pair(delx, dely, r, rsq, radi, radj, vr1, vr2, om_lo, om_hi, mi, mj, sx, sy, update,
          kn, kt, gn, gt, mu, dt):
    """pair gran/hooke/history for one touching pair (LAMMPS sign conventions, del = lo -
    hi, history (sx, sy) of the pair). Returns the force on lo (fxp, fyp), the torque
    factor tor3 (tq[lo] -= radi tor3, tq[hi] -= radj tor3), the new history and the
    normal force's magnitude |F_n| (N, the rolling resistance's limit)."""
    rinv = 1.0 / r
    rsqinv = 1.0 / rsq
    radsum = radi + radj
    vnnr = vr1 * delx + vr2 * dely
    vn1 = delx * vnnr * rsqinv
    vn2 = dely * vnnr * rsqinv
    vt1 = vr1 - vn1
    vt2 = vr2 - vn2
    wr3 = (radi * om_lo + radj * om_hi) * rinv
    meff = mi * mj / (mi + mj)
    damp = meff * gn * vnnr * rsqinv
    ccel = kn * (radsum - r) * rinv - damp
    vtr1 = vt1 + dely * wr3
    vtr2 = vt2 - delx * wr3
    if update:
        sx += vtr1 * dt
        sy += vtr2 * dt
    shrmag = math.sqrt(sx * sx + sy * sy)
    if update:
        rsht = (sx * delx + sy * dely) * rsqinv
        sx -= rsht * delx
        sy -= rsht * dely
    fs1 = -(kt * sx + meff * gt * vtr1)
    fs2 = -(kt * sy + meff * gt * vtr2)
    fs = math.sqrt(fs1 * fs1 + fs2 * fs2)
    fn = mu * abs(ccel * r)
    if fs > fn:
        if shrmag != 0.0:
            sx = (fn / fs) * (sx + meff * gt * vtr1 / kt) - meff * gt * vtr1 / kt
            sy = (fn / fs) * (sy + meff * gt * vtr2 / kt) - meff * gt * vtr2 / kt
            fs1 *= fn / fs
            fs2 *= fn / fs
        else:
            fs1 = 0.0
            fs2 = 0.0
    fxp = delx * ccel + fs1
    fyp = dely * ccel + fs2
    tor3 = rinv * (delx * fs2 - dely * fs1)
    return fxp, fyp, tor3, sx, sy, abs(ccel * r)


@njit(inline="always")
def _rolling(omr, reff, fn, ir, mk, update, kn, mur, etar, dt):
    """Rolling resistance of one contact: the elastic-plastic spring-dashpot model (Ai,
    Chen, Rotter & Ooi 2011, Powder Technology 206, 269, their model C; EDEM's "type C")
    in 2-D, where the relative rotation is a scalar. omr (rad/s): the relative spin
    (omega_lo - omega_hi; omega of the grain on the floor); reff (m): the rolling radius
    r_i r_j / (r_i + r_j) (r on the floor); fn (N): |F_n|; ir (kg m^2): the inertia of the
    rotational mode about the contact point, 1/ir = 1/(I_i + m_i r_i^2) + 1/(I_j + m_j
    r_j^2); mk (N m): the spring torque so far. Stiffness k_r = 2.25 k_n mu_r^2 reff^2
    (N m/rad); the spring torque is held to mu_r reff fn; the dashpot, etar 2 sqrt(ir
    k_r), acts only below that limit. Returns (the torque on lo, the new spring
    torque)."""
    kr = 2.25 * kn * mur * mur * reff * reff
    if update:
        mk -= kr * omr * dt
    mlim = mur * reff * fn
    if mk > mlim:
        return mlim, mlim
    if mk < -mlim:
        return -mlim, -mlim
    return mk - etar * 2.0 * math.sqrt(ir * kr) * omr, mk


@njit(inline="always")
def _mode_inertia(mi, mj, radi, radj, ifac):
    """ir of _rolling for grains of masses mi, mj (kg) and radii radi, radj (m), I = ifac m
    r^2 each."""
    ai = (ifac + 1.0) * mi * radi * radi
    aj = (ifac + 1.0) * mj * radj * radj
    return ai * aj / (ai + aj)


@njit(inline="always")
def _floor(dy, radi, vxi, vyi, omi, meff, hx, hr, update, kn, kt, gn, gt, mu, dt, mur, etar,
           ifac):
    """fix wall/gran hooke/history yplane 0.0 NULL (GranularModel, classic tangential) on
    a grain with centre height dy < radi, and (mur > 0) the rolling resistance against
    the floor (_rolling, rolling radius radi, history hr). Returns (fx, fy, torque, new
    history x, new rolling history)."""
    r = abs(dy)
    ny = dy / r
    vnnr = vyi * ny
    vtr1 = vxi + radi * omi * ny
    fne = kn * (radi - r)
    fntot = fne - gn * meff * vnnr
    if update:
        hx += dt * vtr1
    shrmag = abs(hx)
    # projection onto the tangent plane: the history has no y part in 2-D
    fdamp1 = -(gt * meff) * vtr1
    fs1 = -kt * hx + fdamp1
    magfs = abs(fs1)
    fscrit = abs(fntot) * mu
    if magfs > fscrit:
        if shrmag != 0.0:
            fs1 *= fscrit / magfs
            hx = -(fs1 - fdamp1) / kt
        else:
            fs1 = 0.0
    t3 = radi * ny * fs1
    if mur > 0.0:
        troll, hr = _rolling(omi, radi, abs(fntot), (ifac + 1.0) * meff * radi * radi, hr,
                             update, kn, mur, etar, dt)
        t3 += troll
    return fs1, fntot * ny, t3, hx, hr


@njit(inline="always")
def _slot_of(lo, hi, ev, slot_j, slot_stamp, nslot):
    """The slot of lo holding its contact with hi stamped ev (-1 if none)."""
    for k in range(nslot):
        if slot_stamp[lo, k] == ev and slot_j[lo, k] == hi:
            return k
    return -1


@njit(cache=True)
def unfreeze(g, ev, x, y, par, cnt, slot_j, slot_stamp, sl):
    """Grain g wakes: its frozen contacts (in its own slots and in those of lower-index
    sleepers in the 3 x 3 sleeper cells around it) become continuing contacts of
    evaluation ev, histories intact; g joins the awake list."""
    awake, alist, rest, xref, yref = sl[S_AWAKE], sl[S_ALIST], sl[S_REST], sl[S_XREF], \
        sl[S_YREF]
    s_cell_start, s_order = sl[S_CSTART], sl[S_ORDER]
    nslot = cnt[C_NSLOT]
    for k in range(nslot):
        if slot_stamp[g, k] == FROZEN:
            slot_stamp[g, k] = ev
    nx, srows = cnt[C_NX], cnt[C_SROWS]
    if srows > 0:
        c0 = _sleeper_cell(x[g], y[g], par[P_CELLX], par[P_CELLY], nx, srows)
        r0, col0 = c0 // nx, c0 % nx
        for rr in range(max(0, r0 - 1), min(srows, r0 + 2)):
            for dc in range(-1, 2):
                c = rr * nx + (col0 + dc + nx) % nx
                for q in range(s_cell_start[c], s_cell_start[c + 1]):
                    k2 = s_order[q]
                    if k2 < g:
                        for k in range(nslot):
                            if slot_stamp[k2, k] == FROZEN and slot_j[k2, k] == g:
                                slot_stamp[k2, k] = ev
    awake[g] = 1
    # the awake list stays ascending (a saved state needs no record of its order)
    a = cnt[C_NAWAKE]
    while a > 0 and alist[a - 1] > g:
        alist[a] = alist[a - 1]
        a -= 1
    alist[a] = g
    cnt[C_NAWAKE] += 1
    rest[g] = 0
    xref[g] = x[g]
    yref[g] = y[g]
    cnt[C_WAKES] += 1


@njit(cache=True)
def woken_force(g, rows, x, y, vx, vy, om, fx, fy, tq, rad, mass, weight, drag_a, drag_b,
                drag_c, wind_y, wind_u, wind_lut, has_wind, slot_j, slot_stamp, slot_sx,
                slot_sy, slot_sr, wtouch, wsx, wsy, row_map, cell_start, order, par, cnt, sl):
    """The full force and torque on grain g (just woken, zero velocity) at the current
    state, from every contact (histories as they stand after evaluation C_EV, not
    advanced), the floor, its weight and the drag: what the evaluation would have given
    it awake."""
    awake, wflag = sl[S_AWAKE], sl[S_WFLAG]
    s_cell_start, s_order = sl[S_CSTART], sl[S_ORDER]
    kn, kt, gn, gt, mu, dt = par[P_KN], par[P_KT], par[P_GN], par[P_GT], par[P_MU], par[P_DT]
    mur, etar, ifac = par[P_MUR], par[P_ETAR], par[P_IFAC]
    w = par[P_WIDTH]
    hw = 0.5 * w
    cx, cy = par[P_CELLX], par[P_CELLY]
    nx, srows, nslot, ev = cnt[C_NX], cnt[C_SROWS], cnt[C_NSLOT], cnt[C_EV]
    fxg, fyg, tqg = 0.0, 0.0, 0.0
    rg = int(y[g] / cy)
    colg = int(x[g] / cx)
    if colg >= nx:
        colg = nx - 1
    for grid in range(2):
        for rr in range(rg - 1, rg + 2):
            if rr < 0:
                continue
            if grid == 0:                       # awake grains binned this evaluation
                if rr >= rows or row_map[rr] < 0:
                    continue
                base = row_map[rr] * nx
            else:                               # the sleeper grid
                if rr >= srows:
                    continue
                base = rr * nx
            for dc in range(-1, 2):
                c = base + (colg + dc + nx) % nx
                if grid == 0:
                    q0, q1 = cell_start[c], cell_start[c + 1]
                else:
                    q0, q1 = s_cell_start[c], s_cell_start[c + 1]
                for q in range(q0, q1):
                    j = order[q] if grid == 0 else s_order[q]
                    if j == g:
                        continue
                    # a grain in the sleeper grid is taken from there unless it was
                    # awake (and so binned) at this evaluation
                    if grid == 1 and awake[j] == 1 and wflag[j] == 0:
                        continue
                    lo, hi, delx, dely, rsq = _ordered(g, j, x, y, w, hw)
                    radsum = rad[lo] + rad[hi]
                    if rsq >= radsum * radsum:
                        continue
                    s = _slot_of(lo, hi, ev, slot_j, slot_stamp, nslot)
                    sx = slot_sx[lo, s] if s >= 0 else 0.0
                    sy = slot_sy[lo, s] if s >= 0 else 0.0
                    r = math.sqrt(rsq)
                    fxp, fyp, tor3, sx, sy, fnp = _pair(
                        delx, dely, r, rsq, rad[lo], rad[hi], vx[lo] - vx[hi],
                        vy[lo] - vy[hi], om[lo], om[hi], mass[lo], mass[hi], sx, sy, False,
                        kn, kt, gn, gt, mu, dt)
                    troll = 0.0
                    if mur > 0.0:
                        troll, sr = _rolling(
                            om[lo] - om[hi], rad[lo] * rad[hi] / (rad[lo] + rad[hi]), fnp,
                            _mode_inertia(mass[lo], mass[hi], rad[lo], rad[hi], ifac),
                            slot_sr[lo, s] if s >= 0 else 0.0, False, kn, mur, etar, dt)
                    if lo == g:
                        fxg += fxp
                        fyg += fyp
                        tqg -= rad[lo] * tor3
                        if mur > 0.0:
                            tqg += troll
                    else:
                        fxg -= fxp
                        fyg -= fyp
                        tqg -= rad[hi] * tor3
                        if mur > 0.0:
                            tqg -= troll
    if y[g] * y[g] < rad[g] * rad[g] and wtouch[g] != 0:
        f1, f2, t3, hx, hr = _floor(y[g], rad[g], vx[g], vy[g], om[g], mass[g], wsx[g],
                                    wsy[g], False, kn, kt, gn, gt, mu, dt, mur, etar, ifac)
        fxg += f1
        fyg += f2
        tqg += t3
    fyg -= weight[g]
    if has_wind:
        ur = _wind_at(y[g] - par[P_DEPTH], wind_y, wind_u, wind_lut, par[P_LUTH]) - vx[g]
        vr = -vy[g]
        c = drag_a[g] * math.sqrt(ur * ur + vr * vr) + drag_b[g]
        drag_c[g] = c
        fxg += c * ur
        fyg += c * vr
    fx[g], fy[g], tq[g] = fxg, fyg, tqg


@njit(inline="always")
def _grain_forces(i, update, count, x, y, vx, vy, om, fx, fy, tq, rad, mass, dtfm, dtirot,
                  weight, drag_a, drag_b, drag_c, wind_y, wind_u, wind_lut, has_wind, wtouch,
                  wsx, wsy, drw, par, damp_extra):
    """The one-grain forces of grain i: the floor (a centre above -r, which the
    integration guarantees, never overlaps the floor by more than r), the buoyant weight,
    the wind drag (with par[P_TURB] its eddy's velocity added: _new_eddy, drawn when the
    last one's time is up; drw = (turb, eddy, eddy_n, perm, seed), one argument: a call of
    more than 30 makes CPython pass a tuple, which numba cannot inline) and the settling
    damping. Returns 1 for a new (counted) floor contact."""
    kn, kt, gn, gt, mu, dt = par[P_KN], par[P_KT], par[P_GN], par[P_GT], par[P_MU], par[P_DT]
    onset = 0
    dy = y[i]
    radi = rad[i]
    if dy * dy < radi * radi:
        if wtouch[i] == 0:
            wtouch[i] = 1
            wsx[i] = 0.0
            wsy[i] = 0.0
            if count:
                onset = 1
        f1, f2, t3, hx, hr = _floor(dy, radi, vx[i], vy[i], om[i], mass[i], wsx[i], wsy[i],
                                    update, kn, kt, gn, gt, mu, dt, par[P_MUR], par[P_ETAR],
                                    par[P_IFAC])
        wsx[i] = hx
        wsy[i] = hr
        fx[i] += f1
        fy[i] += f2
        tq[i] += t3
    elif wtouch[i] != 0:
        wtouch[i] = 0
        wsx[i] = 0.0
        wsy[i] = 0.0
    # buoyant weight
    fy[i] -= weight[i]
    # wind drag F = c (U(y) + u' - u, v' - v)
    if has_wind:
        h = y[i] - par[P_DEPTH]
        ur = _wind_at(h, wind_y, wind_u, wind_lut, par[P_LUTH]) - vx[i]
        vr = -vy[i]
        if par[P_TURB] > 0.0:
            turb, eddy, eddy_n, perm, seed = drw
            if update:
                eddy[i, 2] -= par[P_DT]
                if eddy[i, 2] <= 0.0:
                    _new_eddy(i, h, ur, vr, wind_y, turb, wind_lut, par[P_LUTH], eddy,
                              eddy_n, perm, seed)
            ur += eddy[i, 0]
            vr += eddy[i, 1]
        c = drag_a[i] * math.sqrt(ur * ur + vr * vr) + drag_b[i]
        drag_c[i] = c
        fx[i] += c * ur
        fy[i] += c * vr
    if damp_extra > 0.0:
        fx[i] -= damp_extra * mass[i] * vx[i]
        fy[i] -= damp_extra * mass[i] * vy[i]
        tq[i] -= damp_extra * om[i] * mass[i] * (dtfm[i] / dtirot[i])  # I = m dtfm/dtirot
    return onset


@njit(inline="always")
def _first_half(i, x, y, vx, vy, om, fx, fy, tq, rad, dtfm, dtirot, dt, width, ytop):
    """Half-kick and drift of grain i, the top wall's reflection and the periodic wrap.
    Returns (top-wall hits, 1 if the grain left the domain)."""
    vx[i] += dtfm[i] * fx[i]
    vy[i] += dtfm[i] * fy[i]
    x[i] += dt * vx[i]
    y[i] += dt * vy[i]
    om[i] += dtirot[i] * tq[i]
    hit = 0
    if y[i] > ytop:           # fix wall/reflect yhi EDGE (post_integrate)
        y[i] = ytop - (y[i] - ytop)
        vy[i] = -vy[i]
        hit = 1
    if x[i] >= width:
        x[i] -= width
    elif x[i] < 0.0:
        x[i] += width
        if x[i] >= width:     # a tiny negative x rounds to the width (LAMMPS remap too)
            x[i] = 0.0
    bad = 0 if (y[i] > -rad[i] and y[i] <= ytop and x[i] >= 0.0 and x[i] < width) else 1
    return hit, bad


@njit(inline="always")
def _second_half(i, vx, vy, om, fx, fy, tq, dtfm, dtirot, vcap2):
    """The closing half-kick of grain i; 1 if its speed is non-finite or past the cap."""
    vx[i] += dtfm[i] * fx[i]
    vy[i] += dtfm[i] * fy[i]
    om[i] += dtirot[i] * tq[i]
    return 0 if vx[i] * vx[i] + vy[i] * vy[i] <= vcap2 else 1


CHUNK_ROWS = 2     # cell rows per chunk of the parallel pair loop (fixed: see below)
CHUNK_COLUMNS = 8  # the narrowest column chunk
COLUMN_CHUNKS = 4  # column chunks across a bed wide enough (an even number)


@njit(cache=True)
def column_chunks(nx):
    """(number, width) of the column chunks: COLUMN_CHUNKS (fewer on a bed narrower than
    COLUMN_CHUNKS x CHUNK_COLUMNS, always an even number, the last taking the rest) so that
    alternate chunks never touch across the periodic seam; one chunk for a bed narrower
    than 2 CHUNK_COLUMNS. Few wide chunks, not many narrow ones: the pair loop then reads
    each cell row in long runs the memory prefetch can follow (8-column chunks cost 0.66
    of the single-pass rate on 4e5 grains, docs/dem.md). Depends on the bed alone, never on
    the threads, so the results do not either."""
    ncc = nx // CHUNK_COLUMNS
    if ncc < 2:
        return 1, nx
    if ncc > COLUMN_CHUNKS:
        ncc = COLUMN_CHUNKS
    if ncc % 2 == 1:
        ncc -= 1
    return ncc, nx // ncc


@njit(cache=True)
def _chunks_body(sleepers, rolling, t, split, todo, ncc, cw, nx, rows, update, count, x, y, vx, vy, om,
                 fx, fy, tq, rad, mass, slot_j, slot_stamp, slot_sx, slot_sy, slot_sr, row_map,
                 cell_start, order, cand, par, cnt, errk, awake, wflag, s_cell_start, s_order,
                 srows, wbuf, wcnt, obins, ocnt, ncoll, kstat, kres):
    """Thread t's run of chunks, split[t] .. split[t + 1] - 1 of todo: for each, the pairs of
    the cells in rows r0 .. r0 + CHUNK_ROWS - 1, columns c0 .. c1 - 1 (thread t's scratch),
    its status in kstat and its contacts in kres. A chunk writes grains and contacts of the
    cells one row and one column around its own only, so two chunks of one colour never
    touch the same grain or contact. At the first bad contact the thread stops (kstat of
    that chunk, its pair in errk; the caller set every kstat to OK). One call per thread
    and colour, the chunks' loop inside: a call per chunk cost ~10 % of the step in calls
    and reference counting of its ~40 arrays (perf profile, docs/dem.md).

    ``sleepers`` is a constant of each compiled variant (_thread_chunks picks one):
    False drops every test that only a bed with sleepers needs (their stencil, the wake
    flags, the one-sided force), the same arithmetic in the same order otherwise; those
    tests in the inner loop cost 16 % of a step of an all-awake bed (docs/dem.md).
    ``rolling`` (contact.rolling_friction > 0) likewise: off, the rolling resistance's
    tests and its spring slots are compiled out (they cost 4 % of a step as run-time
    tests)."""
    literally(sleepers)     # compiled once per value: the False branches fold away
    literally(rolling)
    tid = t
    ct = cand[tid]          # this thread's candidate list (a 1-D view: cheaper indexing)
    nx = cnt[C_NX]
    kn, kt, gn, gt, mu = par[P_KN], par[P_KT], par[P_GN], par[P_GT], par[P_MU]
    dt = par[P_DT]
    mur, etar, ifac = par[P_MUR], par[P_ETAR], par[P_IFAC]
    w = par[P_WIDTH]
    hw = 0.5 * w
    binh = par[P_BINH]
    wake_v2 = par[P_WAKE_V2]
    nslot = cnt[C_NSLOT]
    ev = cnt[C_EV]
    prev = ev - 1
    for kq in range(split[t], split[t + 1]):
        k = todo[kq]
        kr, kc = k // ncc, k % ncc
        r0 = kr * CHUNK_ROWS
        c0 = kc * cw
        c1 = nx if kc == ncc - 1 else c0 + cw
        ncontact = 0
        r1 = r0 + CHUNK_ROWS if r0 + CHUNK_ROWS < rows else rows
        for row in range(r0, r1):
            cr = row_map[row]
            if cr < 0:
                continue
            ra = row_map[row + 1]
            up = ra >= 0
            for col in range(c0, c1):
                c = cr * nx + col
                ce = cr * nx + (col + 1) % nx
                cn = ra * nx + col
                cnw = ra * nx + (col - 1 + nx) % nx
                cne = ra * nx + (col + 1) % nx
                if col == 0:
                    b0, b1, e0, e1 = cn, cne + 1, cnw, cnw + 1
                elif col == nx - 1:
                    b0, b1, e0, e1 = cnw, cn + 1, cne, cne + 1
                else:
                    b0, b1, e0, e1 = cnw, cne + 1, 0, 0
                for a in range(cell_start[c], cell_start[c + 1]):
                    i = order[a]
                    nc = 0
                    for q in range(a + 1, cell_start[c + 1]):
                        ct[nc] = order[q]
                        nc += 1
                    for q in range(cell_start[ce], cell_start[ce + 1]):
                        ct[nc] = order[q]
                        nc += 1
                    if up:
                        for q in range(cell_start[b0], cell_start[b1]):
                            ct[nc] = order[q]
                            nc += 1
                        for q in range(cell_start[e0], cell_start[e1]):
                            ct[nc] = order[q]
                            nc += 1
                    nawake_cand = nc
                    if sleepers and row - 1 < srows:
                        ra0 = row - 1 if row > 0 else 0
                        ra1 = row + 2 if row + 2 < srows else srows
                        for rr in range(ra0, ra1):
                            for dc in range(-1, 2):
                                cs = rr * nx + (col + dc + nx) % nx
                                for q in range(s_cell_start[cs], s_cell_start[cs + 1]):
                                    j = s_order[q]
                                    if awake[j] == 0:
                                        ct[nc] = j
                                        nc += 1
                    fast = sleepers and (vx[i] * vx[i] + vy[i] * vy[i] > wake_v2
                                         or om[i] * om[i] * rad[i] * rad[i] > wake_v2)
                    for q in range(nc):
                        j = ct[q]
                        lo, hi, delx, dely, rsq = _ordered(i, j, x, y, w, hw)
                        radi = rad[lo]
                        radj = rad[hi]
                        radsum = radi + radj
                        if rsq >= radsum * radsum:
                            continue
                        r = math.sqrt(rsq)
                        if radsum - r > (radi if radi < radj else radj):
                            errk[kq, 0], errk[kq, 1] = lo, hi
                            kstat[kq] = BAD_OVERLAP
                            kres[kq] = ncontact
                            return
                        # history slot of the pair: continuing (stamped by the previous
                        # evaluation) or a free one for a new contact
                        s = -1
                        free = -1
                        for k in range(nslot):
                            stk = slot_stamp[lo, k]
                            if stk == prev:
                                if slot_j[lo, k] == hi:
                                    s = k
                                    break
                            elif stk < prev and free < 0:
                                free = k
                        asleep_j = sleepers and q >= nawake_cand
                        if s >= 0:
                            sx = slot_sx[lo, s]
                            sy = slot_sy[lo, s]
                            if asleep_j and fast and wflag[j] == 0:
                                wflag[j] = 1
                                wbuf[tid, wcnt[tid]] = j
                                wcnt[tid] += 1
                        else:
                            if free < 0:
                                errk[kq, 0], errk[kq, 1] = lo, hi
                                kstat[kq] = BAD_SLOTS
                                kres[kq] = ncontact
                                return
                            s = free
                            slot_j[lo, s] = hi
                            sx = 0.0
                            sy = 0.0
                            if rolling:
                                slot_sr[lo, s] = 0.0
                            if count:
                                yc = y[hi] + dely * (1.0 / r) * (radj - 0.5 * (radsum - r))
                                bb = np.int64(yc / binh)
                                if bb < 0:
                                    bb = 0
                                elif bb >= ncoll:
                                    bb = ncoll - 1
                                obins[tid, ocnt[tid]] = bb
                                ocnt[tid] += 1
                            if asleep_j and wflag[j] == 0:
                                wflag[j] = 1
                                wbuf[tid, wcnt[tid]] = j
                                wcnt[tid] += 1
                        slot_stamp[lo, s] = ev
                        ncontact += 1
                        fxp, fyp, tor3, sx, sy, fnp = _pair(
                            delx, dely, r, rsq, radi, radj, vx[lo] - vx[hi], vy[lo] - vy[hi],
                            om[lo], om[hi], mass[lo], mass[hi], sx, sy, update,
                            kn, kt, gn, gt, mu, dt)
                        slot_sx[lo, s] = sx
                        slot_sy[lo, s] = sy
                        troll = 0.0
                        if rolling:
                            troll, slot_sr[lo, s] = _rolling(
                                om[lo] - om[hi], radi * radj / radsum, fnp,
                                _mode_inertia(mass[lo], mass[hi], radi, radj, ifac),
                                slot_sr[lo, s], update, kn, mur, etar, dt)
                        if not asleep_j or lo == i:
                            fx[lo] += fxp
                            fy[lo] += fyp
                            tq[lo] -= radi * tor3
                            if rolling:
                                tq[lo] += troll
                        if not asleep_j or hi == i:
                            fx[hi] -= fxp
                            fy[hi] -= fyp
                            tq[hi] -= radj * tor3
                            if rolling:
                                tq[hi] -= troll
        kstat[kq] = OK
        kres[kq] = ncontact


CHUNKS_SLEEPERS, CHUNKS_AWAKE, CHUNKS_ROLLING = range(3)


@njit(cache=True)
def _thread_chunks(variant, t, split, todo, ncc, cw, nx, rows, update, count, x, y, vx, vy,
                   om, fx, fy, tq, rad, mass, slot_j, slot_stamp, slot_sx, slot_sy, slot_sr,
                   row_map, cell_start, order, cand, par, cnt, errk, awake, wflag,
                   s_cell_start, s_order, srows, wbuf, wcnt, obins, ocnt, ncoll, kstat, kres):
    """_chunks_body compiled for the bed: CHUNKS_SLEEPERS (sleepers or fixed floor
    grains), CHUNKS_AWAKE (every grain awake), CHUNKS_ROLLING (rolling resistance on; the
    sleepers' tests kept, as they are exact on an all-awake bed too)."""
    if variant == CHUNKS_AWAKE:
        _chunks_body(False, False, t, split, todo, ncc, cw, nx, rows, update, count, x, y,
                     vx, vy, om, fx, fy, tq, rad, mass, slot_j, slot_stamp, slot_sx, slot_sy,
                     slot_sr, row_map, cell_start, order, cand, par, cnt, errk, awake, wflag,
                     s_cell_start, s_order, srows, wbuf, wcnt, obins, ocnt, ncoll, kstat,
                     kres)
    elif variant == CHUNKS_SLEEPERS:
        _chunks_body(True, False, t, split, todo, ncc, cw, nx, rows, update, count, x, y,
                     vx, vy, om, fx, fy, tq, rad, mass, slot_j, slot_stamp, slot_sx, slot_sy,
                     slot_sr, row_map, cell_start, order, cand, par, cnt, errk, awake, wflag,
                     s_cell_start, s_order, srows, wbuf, wcnt, obins, ocnt, ncoll, kstat,
                     kres)
    else:
        _chunks_body(True, True, t, split, todo, ncc, cw, nx, rows, update, count, x, y,
                     vx, vy, om, fx, fy, tq, rad, mass, slot_j, slot_stamp, slot_sx, slot_sy,
                     slot_sr, row_map, cell_start, order, cand, par, cnt, errk, awake, wflag,
                     s_cell_start, s_order, srows, wbuf, wcnt, obins, ocnt, ncoll, kstat,
                     kres)


@njit(cache=True, parallel=True)
def compute_forces(update, count, x, y, vx, vy, om, fx, fy, tq, rad, mass, dtfm, dtirot,
                   weight, drag_a,
                   drag_b, drag_c, wind_y, wind_u, wind_lut, has_wind, slot_j, slot_stamp,
                   slot_sx, slot_sy, slot_sr, wtouch, wsx, wsy, turb, eddy, eddy_n, perm, coll,
                   row_map, cell_start, cellof, order,
                   par, cnt, err, sl, th):
    """All forces and torques at the current positions and velocities (one evaluation).
    update: advance the tangential histories (False for a LAMMPS-style setup call);
    count: record contact onsets. Returns a status code."""
    awake, alist, wlist, wflag = sl[S_AWAKE], sl[S_ALIST], sl[S_WLIST], sl[S_WFLAG]
    s_cell_start, s_order = sl[S_CSTART], sl[S_ORDER]
    cand, todo, kstat, kcon, kres, errk, split, wbuf, wcnt, obins, ocnt = th
    cnt[C_EV] += 1
    ev = cnt[C_EV]
    prev = ev - 1
    # wakes asked for between evaluations (a changed drag): awake from this evaluation on
    npend = cnt[C_NPEND]
    for q in range(npend):
        g = wlist[q]
        wflag[g] = 0
        if awake[g] == 0:
            unfreeze(g, prev, x, y, par, cnt, slot_j, slot_stamp, sl)
    cnt[C_NPEND] = 0
    na = cnt[C_NAWAKE]
    sleepers = na < x.shape[0]
    nwake = 0
    ncontact = 0
    for a in range(na):
        i = alist[a]
        fx[i] = 0.0
        fy[i] = 0.0
        tq[i] = 0.0
    nx = cnt[C_NX]
    srows = cnt[C_SROWS] if sleepers else 0
    rows = bin_grains(x, y, alist, na, par[P_CELLX], par[P_CELLY], nx, cnt[C_ROWCAP],
                      row_map, cell_start, cellof, order)
    cnt[C_ROWS] = rows
    ncoll = coll.shape[0]
    # pair gran/hooke/history over a half stencil of cells, in chunks of CHUNK_ROWS
    # rows: the even chunks in parallel, then the odd ones. Each grain's forces are summed
    # in the same order whatever the number of threads (its own chunk's pairs, then those
    # of the chunk below), so the results do not depend on it, bit for bit.
    nrc = (rows + CHUNK_ROWS - 1) // CHUNK_ROWS
    ncc, cw = column_chunks(nx)
    for t in range(wcnt.shape[0]):
        wcnt[t] = 0
        ocnt[t] = 0
    status = OK
    for colour in range(4):
        # the chunks of this colour that hold grains, with their grain counts
        m = 0
        total = 0
        for kr in range(colour // 2, nrc, 2):
            for kc in range(colour % 2, ncc, 2):
                c0 = kc * cw
                c1 = nx if kc == ncc - 1 else c0 + cw
                held = 0
                for row in range(kr * CHUNK_ROWS, min((kr + 1) * CHUNK_ROWS, rows)):
                    cr = row_map[row]
                    if cr >= 0:
                        held += cell_start[cr * nx + c1] - cell_start[cr * nx + c0]
                if held > 0:
                    todo[m] = kr * ncc + kc
                    kcon[m] = held
                    total += held
                    m += 1
        # the chunks whose cells reach the sleeper grid first (their first row at most
        # srows: a grain's sleeper stencil spans its row +-1), compiled with the sleepers'
        # tests; the rest without (two chunks of one colour share no grain, so their order
        # changes nothing): a floor of fixed grains costs the bottom rows only
        mn = 0
        if sleepers:
            for q in range(m):
                if (todo[q] // ncc) * CHUNK_ROWS <= srows:
                    todo[mn], todo[q] = todo[q], todo[mn]
                    kcon[mn], kcon[q] = kcon[q], kcon[mn]
                    mn += 1
        for q in range(m):
            kstat[q] = OK
            kres[q] = 0
        for part in range(2):
            lo_q = 0 if part == 0 else mn
            hi_q = mn if part == 0 else m
            mp = hi_q - lo_q
            if mp == 0:
                continue
            # thread t takes a run of these chunks holding about 1/nt of their grains
            nt = cnt[C_THREADS] if mp > 1 and na >= cnt[C_PARALLEL_MIN] else 1
            if nt > mp:
                nt = mp
            total = 0
            for q in range(lo_q, hi_q):
                total += kcon[q]
            split[0] = lo_q
            q, acc = lo_q, 0
            for t in range(1, nt):
                while q < hi_q and acc + kcon[q] <= t * total // nt:
                    acc += kcon[q]
                    q += 1
                split[t] = q
            split[nt] = hi_q
            variant = (CHUNKS_ROLLING if par[P_MUR] > 0.0 else
                       CHUNKS_SLEEPERS if part == 0 else CHUNKS_AWAKE)
            if nt > 1:
                for t in prange(nt):
                    _thread_chunks(variant, t, split, todo, ncc, cw, nx, rows, update, count,
                                   x, y, vx, vy, om, fx, fy, tq, rad, mass, slot_j,
                                   slot_stamp, slot_sx, slot_sy, slot_sr, row_map, cell_start,
                                   order, cand, par, cnt, errk, awake, wflag, s_cell_start,
                                   s_order, srows, wbuf, wcnt, obins, ocnt, ncoll, kstat, kres)
            else:                # one thread: no pool at all
                _thread_chunks(variant, 0, split, todo, ncc, cw, nx, rows, update, count, x,
                               y, vx, vy, om, fx, fy, tq, rad, mass, slot_j, slot_stamp,
                               slot_sx, slot_sy, slot_sr, row_map, cell_start, order, cand,
                               par, cnt, errk, awake, wflag, s_cell_start, s_order, srows,
                               wbuf, wcnt, obins, ocnt, ncoll, kstat, kres)
        for q in range(m):
            ncontact += kres[q]
            if kstat[q] != OK and status == OK:
                status = kstat[q]
                err[0], err[1] = errk[q, 0], errk[q, 1]
        if status != OK:
            return status
    for t in range(wcnt.shape[0]):
        for q in range(wcnt[t]):
            wlist[nwake] = wbuf[t, q]
            nwake += 1
        for q in range(ocnt[t]):
            coll[obins[t, q]] += 1.0
        cnt[C_PAIR_ONSETS] += ocnt[t]
    cnt[C_CONTACTS] = ncontact
    damp_extra = par[P_DAMP]
    drw = (turb, eddy, eddy_n, perm, cnt[C_TSEED])
    floor_onsets = 0
    if cnt[C_THREADS] > 1 and na >= cnt[C_PARALLEL_MIN]:
        for a in prange(na):
            floor_onsets += _grain_forces(alist[a], update, count, x, y, vx, vy, om, fx, fy,
                                          tq, rad, mass, dtfm, dtirot, weight, drag_a, drag_b,
                                          drag_c, wind_y, wind_u, wind_lut, has_wind, wtouch,
                                          wsx, wsy, drw, par, damp_extra)
    elif not sleepers:      # every grain awake: alist is 0 .. n - 1, no gather
        for i in range(na):
            floor_onsets += _grain_forces(i, update, count, x, y, vx, vy, om, fx, fy,
                                          tq, rad, mass, dtfm, dtirot, weight, drag_a, drag_b,
                                          drag_c, wind_y, wind_u, wind_lut, has_wind, wtouch,
                                          wsx, wsy, drw, par, damp_extra)
    else:
        for a in range(na):
            floor_onsets += _grain_forces(alist[a], update, count, x, y, vx, vy, om, fx, fy,
                                          tq, rad, mass, dtfm, dtirot, weight, drag_a, drag_b,
                                          drag_c, wind_y, wind_u, wind_lut, has_wind, wtouch,
                                          wsx, wsy, drw, par, damp_extra)
    cnt[C_FLOOR_ONSETS] += floor_onsets
    # sleepers an awake grain disturbed wake now, with the force this evaluation gives them
    for q in range(nwake):
        unfreeze(wlist[q], ev, x, y, par, cnt, slot_j, slot_stamp, sl)
    for q in range(nwake):
        woken_force(wlist[q], rows, x, y, vx, vy, om, fx, fy, tq, rad, mass, weight, drag_a,
                    drag_b, drag_c, wind_y, wind_u, wind_lut, has_wind, slot_j, slot_stamp,
                    slot_sx, slot_sy, slot_sr, wtouch, wsx, wsy, row_map, cell_start, order,
                    par, cnt, sl)
    for q in range(nwake):
        wflag[wlist[q]] = 0
    return OK


@njit(cache=True)
def sleep_check(x, y, vx, vy, om, rad, drag_a, drag_b, drag_c, wind_y, wind_u, wind_lut,
                has_wind, slot_j, slot_stamp, row_map, cell_start, order, par, cnt, sl):
    """Every C_SLEEP_EVERY steps: an awake grain still within the sleep distance of where
    its rest period began and slower than the sleep speed (centre and rim) counts one
    more check at rest (else a new rest period begins where it is); one at rest for
    C_SLEEP_NEED checks whose touching grains are all at rest too (or asleep) falls
    asleep: zero velocity, its contacts with sleepers frozen. Uses the cells of the last
    evaluation (positions have not moved since)."""
    awake, alist, rest, xref, yref, fdrag0, wflag = sl[S_AWAKE], sl[S_ALIST], sl[S_REST], \
        sl[S_XREF], sl[S_YREF], sl[S_FDRAG0], sl[S_WFLAG]
    n = x.shape[0]
    na = cnt[C_NAWAKE]
    w = par[P_WIDTH]
    hw = 0.5 * w
    v2, d2 = par[P_SLEEP_V2], par[P_SLEEP_D2]
    need = cnt[C_SLEEP_NEED]
    ncand = 0
    for a in range(na):
        g = alist[a]
        dx = x[g] - xref[g]
        if dx > hw:
            dx -= w
        elif dx < -hw:
            dx += w
        dy = y[g] - yref[g]
        if (dx * dx + dy * dy <= d2 and vx[g] * vx[g] + vy[g] * vy[g] <= v2
                and om[g] * om[g] * rad[g] * rad[g] <= v2):
            rest[g] += 1
        else:                       # a new rest period starts here
            rest[g] = 0
            xref[g] = x[g]
            yref[g] = y[g]
        if rest[g] >= need:
            wflag[g] = 2
            ncand += 1
    if ncand == 0:
        return 0
    # the cell grid of the last evaluation (grains woken at its end are not in it)
    nx, cx, cy = cnt[C_NX], par[P_CELLX], par[P_CELLY]
    rows = cnt[C_ROWS]
    for a in range(na):
        g = alist[a]
        if wflag[g] != 2:
            continue
        rg = int(y[g] / cy)
        if rg >= rows:
            rg = rows - 1
        colg = int(x[g] / cx)
        if colg >= nx:
            colg = nx - 1
        ok = True
        for rr in range(max(0, rg - 1), min(rows, rg + 2)):
            if row_map[rr] < 0:
                continue
            for dc in range(-1, 2):
                c = row_map[rr] * nx + (colg + dc + nx) % nx
                for q in range(cell_start[c], cell_start[c + 1]):
                    j = order[q]
                    if j == g or wflag[j] >= 2:
                        continue
                    rs = rad[g] + rad[j]
                    if _ordered(g, j, x, y, w, hw)[4] < rs * rs:
                        ok = False
                        break
                if not ok:
                    break
            if not ok:
                break
        if ok:
            wflag[g] = 3
    slept = 0
    for a in range(na):
        g = alist[a]
        if wflag[g] == 3:
            awake[g] = 0
            vx[g] = 0.0
            vy[g] = 0.0
            om[g] = 0.0
            rest[g] = 0
            drag_c[g] = 0.0
            fdrag0[g] = 0.0
            if has_wind:
                u = _wind_at(y[g] - par[P_DEPTH], wind_y, wind_u, wind_lut, par[P_LUTH])
                drag_c[g] = drag_a[g] * abs(u) + drag_b[g]
                fdrag0[g] = drag_c[g] * u
            slept += 1
        wflag[g] = 0
    if slept == 0:
        return 0
    # contacts between two sleepers are kept as they are
    ev = cnt[C_EV]
    nslot = cnt[C_NSLOT]
    for i in range(n):
        if awake[i] == 0:
            for k in range(nslot):
                if slot_stamp[i, k] == ev and awake[slot_j[i, k]] == 0:
                    slot_stamp[i, k] = FROZEN
    k = 0
    for i in range(n):
        if awake[i] != 0:
            alist[k] = i
            k += 1
    cnt[C_NAWAKE] = k
    cnt[C_SLEEPS] += slept
    cnt[C_SROWS] = bin_sleepers(x, y, awake, cx, cy, nx, cnt[C_ROWCAP], sl[S_CSTART],
                                sl[S_ORDER])
    return slept


@njit(cache=True)
def _first_bad_position(alist, na, x, y, rad, width, ytop):
    for a in range(na):
        i = alist[a]
        if not (y[i] > -rad[i] and y[i] <= ytop and x[i] >= 0.0 and x[i] < width):
            return i
    return alist[0]


@njit(cache=True, parallel=True)
def run_steps(nsteps, count, x, y, vx, vy, om, fx, fy, tq, rad, mass, dtfm, dtirot, weight,
              drag_a, drag_b, drag_c, wind_y, wind_u, wind_lut, has_wind, slot_j, slot_stamp,
              slot_sx, slot_sy, slot_sr, wtouch, wsx, wsy, turb, eddy, eddy_n, perm, coll,
              row_map, cell_start, cellof, order,
              par, cnt, err, sl, th):
    """nsteps velocity-Verlet steps (fix nve/sphere) of the awake grains. Forces fx, fy,
    tq must hold the forces of the current state on entry. Returns (status, steps
    done)."""
    alist = sl[S_ALIST]
    n = x.shape[0]
    dt = par[P_DT]
    width = par[P_WIDTH]
    ytop = par[P_YTOP]
    vcap2 = par[P_VCAP2]
    every = cnt[C_SLEEP_EVERY]
    for step in range(nsteps):
        na = cnt[C_NAWAKE]
        pool = cnt[C_THREADS] > 1 and na >= cnt[C_PARALLEL_MIN]
        hits, bad = 0, 0
        if pool:
            for a in prange(na):
                h, b = _first_half(alist[a], x, y, vx, vy, om, fx, fy, tq, rad, dtfm, dtirot,
                                   dt, width, ytop)
                hits += h
                bad += b
        elif na == n:           # every grain awake: alist is 0 .. n - 1, no gather
            for i in range(n):
                h, b = _first_half(i, x, y, vx, vy, om, fx, fy, tq, rad, dtfm, dtirot,
                                   dt, width, ytop)
                hits += h
                bad += b
        else:
            for a in range(na):
                h, b = _first_half(alist[a], x, y, vx, vy, om, fx, fy, tq, rad, dtfm, dtirot,
                                   dt, width, ytop)
                hits += h
                bad += b
        cnt[C_TOP_HITS] += hits
        if bad:
            err[0], err[1] = _first_bad_position(alist, na, x, y, rad, width, ytop), -1
            return BAD_POSITION, step
        st = compute_forces(True, count, x, y, vx, vy, om, fx, fy, tq, rad, mass, dtfm,
                            dtirot, weight,
                            drag_a, drag_b, drag_c, wind_y, wind_u, wind_lut, has_wind, slot_j,
                            slot_stamp, slot_sx, slot_sy, slot_sr, wtouch, wsx, wsy, turb,
                            eddy, eddy_n, perm, coll,
                            row_map, cell_start, cellof, order, par, cnt, err, sl, th)
        if st != OK:
            return st, step
        na = cnt[C_NAWAKE]
        bad = 0
        if pool and na >= cnt[C_PARALLEL_MIN]:
            for a in prange(na):
                bad += _second_half(alist[a], vx, vy, om, fx, fy, tq, dtfm, dtirot, vcap2)
        elif na == n:
            for i in range(n):
                bad += _second_half(i, vx, vy, om, fx, fy, tq, dtfm, dtirot, vcap2)
        else:
            for a in range(na):
                bad += _second_half(alist[a], vx, vy, om, fx, fy, tq, dtfm, dtirot, vcap2)
        if bad:
            for a in range(na):
                i = alist[a]
                if not (vx[i] * vx[i] + vy[i] * vy[i] <= vcap2):
                    err[0], err[1] = i, -1
                    return BAD_SPEED, step
        cnt[C_STEP] += 1
        cnt[C_ABS_STEP] += 1
        cnt[C_AWAKE_STEPS] += na
        if cnt[C_SLEEP] != 0 and cnt[C_ABS_STEP] % every == 0:
            sleep_check(x, y, vx, vy, om, rad, drag_a, drag_b, drag_c, wind_y, wind_u,
                        wind_lut, has_wind, slot_j, slot_stamp, row_map, cell_start, order,
                        par, cnt, sl)
    return OK, nsteps


@njit(cache=True)
def run_steps_one_thread(nsteps, count, x, y, vx, vy, om, fx, fy, tq, rad, mass, dtfm,
                         dtirot, weight, drag_a, drag_b, drag_c, wind_y, wind_u, wind_lut,
                         has_wind, slot_j, slot_stamp, slot_sx, slot_sy, slot_sr, wtouch, wsx, wsy,
                         turb, eddy, eddy_n, perm,
                         coll, row_map, cell_start, cellof, order, par, cnt, err, sl, th):
    """run_steps, entered from a function that is not parallel: the same compiled steps,
    without the thread pool's start-up checks that numba makes on every call from Python
    into a parallel function (0.8 CPU-s per simulated second of ``quick``, 1.3 % of it,
    called every dem.sample_every steps). For C_THREADS = 1 only."""
    return run_steps(nsteps, count, x, y, vx, vy, om, fx, fy, tq, rad, mass, dtfm, dtirot,
                     weight, drag_a, drag_b, drag_c, wind_y, wind_u, wind_lut, has_wind,
                     slot_j, slot_stamp, slot_sx, slot_sy, slot_sr, wtouch, wsx, wsy, turb, eddy,
                     eddy_n, perm, coll, row_map,
                     cell_start, cellof, order, par, cnt, err, sl, th)
