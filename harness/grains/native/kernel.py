"""The native DEM's hot loop (numba, one implementation).

One call integrates ``nsteps`` velocity-Verlet steps exactly as LAMMPS ``fix nve/sphere``
does, with the forces of ``pair gran/hooke/history``, ``fix wall/gran hooke/history ...
yplane 0.0 NULL``, ``fix wall/reflect yhi EDGE``, a buoyant weight and the wind drag of a
``fix external`` callback (all evaluated at the new positions and half-step velocities).
See docs/dem.md for the conventions. 2-D: z components are zero, spin is about z.

Parameters are packed in a float array ``par`` (indices P_*) so the signature stays
short; counters live in an int array ``cnt`` (indices C_*).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit


# float parameters
P_KN, P_KT, P_GN, P_GT, P_MU, P_DT, P_WIDTH, P_YTOP, P_CELLX, P_CELLY, P_DAMP, \
    P_DEPTH, P_BINH, P_VCAP2, P_LUTH = range(15)
NPAR = 15
# integer counters / settings
C_EV, C_FLOOR_ONSETS, C_TOP_HITS, C_NX, C_ROWCAP, C_NSLOT, C_STEP, C_PAIR_ONSETS, \
    C_CONTACTS = range(9)
NCNT = 9

# status codes
OK, BAD_OVERLAP, BAD_FLOOR_OVERLAP, BAD_SPEED, BAD_POSITION, BAD_SLOTS = range(6)


@njit(cache=True)
def bin_grains(x, y, cell_x, cell_y, nx, rows_cap, row_map, cell_start, cellof, order):
    """Counting sort of grains into cells, row-compressed: only rows holding grains get
    cells, so a grain flying high costs one row, not a column of empty cells.

    Fills row_map (rows + 1 entries: compact index of each row, -1 if empty; the extra
    entry is an empty sentinel), cell_start (cells + 1), cellof and order (grains by
    cell, ascending within a cell). Returns the number of rows spanned."""
    n = x.shape[0]
    ymax = 0.0
    for i in range(n):
        if y[i] > ymax:
            ymax = y[i]
    rows = int(ymax / cell_y) + 1
    if rows > rows_cap - 1:
        rows = rows_cap - 1
    for r in range(rows + 1):
        row_map[r] = 0
    for i in range(n):
        r = int(y[i] / cell_y)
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
    for i in range(n):
        col = int(x[i] / cell_x)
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
    for i in range(n):
        c = cellof[i]
        order[cell_start[c]] = i
        cell_start[c] += 1
    for c in range(ncell, 0, -1):
        cell_start[c] = cell_start[c - 1]
    cell_start[0] = 0
    return rows


@njit(cache=True)
def compute_forces(update, count, x, y, vx, vy, om, fx, fy, tq, rad, mass, dtfm, dtirot,
                   weight, drag_a,
                   drag_b, drag_c, wind_y, wind_u, wind_lut, has_wind, slot_j, slot_stamp,
                   slot_sx, slot_sy, wtouch, wsx, wsy, coll, row_map, cell_start, cellof, order,
                   cand, par, cnt, err):
    """All forces and torques at the current positions and velocities (one evaluation).
    update: advance the tangential histories (False for a LAMMPS-style setup call);
    count: record contact onsets. Returns a status code."""
    n = x.shape[0]
    cnt[C_EV] += 1
    ev = cnt[C_EV]
    ncontact = 0
    for i in range(n):
        fx[i] = 0.0
        fy[i] = 0.0
        tq[i] = 0.0
    nx = cnt[C_NX]
    rows = bin_grains(x, y, par[P_CELLX], par[P_CELLY], nx, cnt[C_ROWCAP], row_map,
                      cell_start, cellof, order)
    kn, kt, gn, gt, mu = par[P_KN], par[P_KT], par[P_GN], par[P_GT], par[P_MU]
    dt = par[P_DT]
    w = par[P_WIDTH]
    hw = 0.5 * w
    binh = par[P_BINH]
    ncoll = coll.shape[0]
    nslot = cnt[C_NSLOT]
    prev = ev - 1
    # pair gran/hooke/history over a half stencil of cells: for each grain the
    # candidates are collected first, then one inlined loop computes the contacts
    # (numba passes arrays to non-inlined calls expensively)
    for row in range(rows):
        cr = row_map[row]
        if cr < 0:
            continue
        ra = row_map[row + 1]
        up = ra >= 0
        for col in range(nx):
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
                    cand[nc] = order[q]
                    nc += 1
                for q in range(cell_start[ce], cell_start[ce + 1]):
                    cand[nc] = order[q]
                    nc += 1
                if up:
                    for q in range(cell_start[b0], cell_start[b1]):
                        cand[nc] = order[q]
                        nc += 1
                    for q in range(cell_start[e0], cell_start[e1]):
                        cand[nc] = order[q]
                        nc += 1
                for q in range(nc):
                    j = cand[q]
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
                    rsq = delx * delx + dely * dely
                    radi = rad[lo]
                    radj = rad[hi]
                    radsum = radi + radj
                    if rsq >= radsum * radsum:
                        continue
                    # ---- pair gran/hooke/history (LAMMPS sign conventions, del = lo - hi)
                    r = math.sqrt(rsq)
                    if radsum - r > min(radi, radj):
                        err[0], err[1] = lo, hi
                        return BAD_OVERLAP
                    rinv = 1.0 / r
                    rsqinv = 1.0 / rsq
                    vr1 = vx[lo] - vx[hi]
                    vr2 = vy[lo] - vy[hi]
                    vnnr = vr1 * delx + vr2 * dely
                    vn1 = delx * vnnr * rsqinv
                    vn2 = dely * vnnr * rsqinv
                    vt1 = vr1 - vn1
                    vt2 = vr2 - vn2
                    wr3 = (radi * om[lo] + radj * om[hi]) * rinv
                    mi = mass[lo]
                    mj = mass[hi]
                    meff = mi * mj / (mi + mj)
                    damp = meff * gn * vnnr * rsqinv
                    ccel = kn * (radsum - r) * rinv - damp
                    vtr1 = vt1 + dely * wr3
                    vtr2 = vt2 - delx * wr3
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
                    if s >= 0:
                        sx = slot_sx[lo, s]
                        sy = slot_sy[lo, s]
                    else:
                        if free < 0:
                            err[0], err[1] = lo, hi
                            return BAD_SLOTS
                        s = free
                        slot_j[lo, s] = hi
                        sx = 0.0
                        sy = 0.0
                        if count:
                            cnt[C_PAIR_ONSETS] += 1
                            yc = y[hi] + dely * rinv * (radj - 0.5 * (radsum - r))
                            bb = int(yc / binh)
                            if bb < 0:
                                bb = 0
                            elif bb >= ncoll:
                                bb = ncoll - 1
                            coll[bb] += 1.0
                    slot_stamp[lo, s] = ev
                    ncontact += 1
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
                    slot_sx[lo, s] = sx
                    slot_sy[lo, s] = sy
                    fxp = delx * ccel + fs1
                    fyp = dely * ccel + fs2
                    fx[lo] += fxp
                    fy[lo] += fyp
                    fx[hi] -= fxp
                    fy[hi] -= fyp
                    tor3 = rinv * (delx * fs2 - dely * fs1)
                    tq[lo] -= radi * tor3
                    tq[hi] -= radj * tor3
    cnt[C_CONTACTS] = ncontact
    damp_extra = par[P_DAMP]
    depth = par[P_DEPTH]
    nw = wind_y.shape[0]
    nlut = wind_lut.shape[0]
    lut_h = par[P_LUTH]
    for i in range(n):
        # fix wall/gran hooke/history yplane 0.0 NULL (GranularModel, classic tangential)
        dy = y[i]
        radi = rad[i]
        if dy * dy < radi * radi:
            r = abs(dy)
            if radi - r > radi:
                err[0], err[1] = i, -1
                return BAD_FLOOR_OVERLAP
            ny = dy / r
            meff = mass[i]
            vnnr = vy[i] * ny
            vt1 = vx[i]
            vtr1 = vt1 + radi * om[i] * ny
            fne = kn * (radi - r)
            fntot = fne - gn * meff * vnnr
            if wtouch[i] == 0:
                wtouch[i] = 1
                wsx[i] = 0.0
                wsy[i] = 0.0
                if count:
                    cnt[C_FLOOR_ONSETS] += 1
            hx = wsx[i]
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
            wsx[i] = hx
            fx[i] += fs1
            fy[i] += fntot * ny
            tq[i] += radi * ny * fs1
        elif wtouch[i] != 0:
            wtouch[i] = 0
            wsx[i] = 0.0
            wsy[i] = 0.0
        # buoyant weight
        fy[i] -= weight[i]
        # wind drag F = c (U(y) - u, -v)
        if has_wind:
            # U(y) = np.interp(y - depth, wind_y, wind_u) (clamped at both ends)
            h = y[i] - depth
            if h <= wind_y[0]:
                u_air = wind_u[0]
            elif h >= wind_y[nw - 1]:
                u_air = wind_u[nw - 1]
            else:
                # largest lo with wind_y[lo] <= h: start from the lookup table
                k = int((h - wind_y[0]) / lut_h)
                if k >= nlut:
                    k = nlut - 1
                lo = wind_lut[k]
                while lo > 0 and wind_y[lo] > h:
                    lo -= 1
                while wind_y[lo + 1] <= h:
                    lo += 1
                hi = lo + 1
                u_air = ((wind_u[hi] - wind_u[lo]) / (wind_y[hi] - wind_y[lo])
                         * (h - wind_y[lo]) + wind_u[lo])
            ur = u_air - vx[i]
            vr = -vy[i]
            c = drag_a[i] * math.sqrt(ur * ur + vr * vr) + drag_b[i]
            drag_c[i] = c
            fx[i] += c * ur
            fy[i] += c * vr
        if damp_extra > 0.0:
            fx[i] -= damp_extra * mass[i] * vx[i]
            fy[i] -= damp_extra * mass[i] * vy[i]
            tq[i] -= damp_extra * om[i] * mass[i] * (dtfm[i] / dtirot[i])  # I = m dtfm/dtirot
    return OK


@njit(cache=True)
def run_steps(nsteps, count, x, y, vx, vy, om, fx, fy, tq, rad, mass, dtfm, dtirot, weight,
              drag_a, drag_b, drag_c, wind_y, wind_u, wind_lut, has_wind, slot_j, slot_stamp,
              slot_sx, slot_sy, wtouch, wsx, wsy, coll, row_map, cell_start, cellof, order, cand,
              par, cnt, err):
    """nsteps velocity-Verlet steps (fix nve/sphere). Forces fx, fy, tq must hold the
    forces of the current state on entry. Returns (status, steps done)."""
    n = x.shape[0]
    dt = par[P_DT]
    width = par[P_WIDTH]
    ytop = par[P_YTOP]
    vcap2 = par[P_VCAP2]
    for step in range(nsteps):
        for i in range(n):
            vx[i] += dtfm[i] * fx[i]
            vy[i] += dtfm[i] * fy[i]
            x[i] += dt * vx[i]
            y[i] += dt * vy[i]
            om[i] += dtirot[i] * tq[i]
            if y[i] > ytop:           # fix wall/reflect yhi EDGE (post_integrate)
                y[i] = ytop - (y[i] - ytop)
                vy[i] = -vy[i]
                cnt[C_TOP_HITS] += 1
            if x[i] >= width:
                x[i] -= width
            elif x[i] < 0.0:
                x[i] += width
            if not (y[i] > -rad[i] and y[i] <= ytop and x[i] >= 0.0 and x[i] < width):
                err[0], err[1] = i, -1
                return BAD_POSITION, step
        st = compute_forces(True, count, x, y, vx, vy, om, fx, fy, tq, rad, mass, dtfm,
                            dtirot, weight,
                            drag_a, drag_b, drag_c, wind_y, wind_u, wind_lut, has_wind, slot_j,
                            slot_stamp, slot_sx, slot_sy, wtouch, wsx, wsy, coll,
                            row_map, cell_start, cellof, order, cand, par, cnt, err)
        if st != OK:
            return st, step
        for i in range(n):
            vx[i] += dtfm[i] * fx[i]
            vy[i] += dtfm[i] * fy[i]
            om[i] += dtirot[i] * tq[i]
            if not (vx[i] * vx[i] + vy[i] * vy[i] <= vcap2):
                err[0], err[1] = i, -1
                return BAD_SPEED, step
        cnt[C_STEP] += 1
    return OK, nsteps
