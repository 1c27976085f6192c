"""Sleeping grains (dem.sleep): what falls asleep, what wakes it, and that the machinery
changes nothing else (docs/dem.md, "Sleeping grains")."""
import dataclasses

import numpy as np
import pytest

from reference import REFERENCE_SCENE
from harness.grains.native import NativeDEM
from harness.grains.native.engine import Engine
from harness.scene import contact_parameters, load
from harness.wind.grid import column
from harness.wind.loglaw import log_law_wind

SLEEP_KEYS = ("awake", "pair_frozen", "sleep_rest_checks", "sleep_ref_x", "sleep_ref_y",
              "sleep_drag_n", "wake_pending")


@pytest.fixture(scope="module")
def bed():
    """A settled polydisperse bed of 400 grains, 20 d deep (every grain awake)."""
    scene = load(REFERENCE_SCENE, ["sand.polydispersity=0.2", "bed.grains=400",
                                   "bed.depth=0.006"])
    dem = NativeDEM(scene, column(scene))
    return scene, contact_parameters(scene), dem.prepare()


def with_dem(scene, **kw):
    return dataclasses.replace(scene, dem=dataclasses.replace(scene.dem, **kw))


def steps(cp, seconds):
    return int(round(seconds / cp.time_step_s))


def test_settle_keeps_every_grain_awake(bed):
    scene, cp, st = bed
    assert "awake" not in st.history          # prepared with sleeping off


def test_bookkeeping_alone_changes_nothing(bed):
    """Sleeping on with thresholds no grain can meet (sleep_speed 1e-30 m/s) integrates
    bit for bit as sleeping off, under a wind that makes the bed saltate."""
    scene, cp, st = bed
    wind = log_law_wind(scene, column(scene), -2 * scene.sand.diameter)
    out = []
    for sc in (with_dem(scene, sleep=False), with_dem(scene, sleep=True, sleep_speed=1e-30)):
        e = Engine(sc, cp, st)
        e.set_wind(wind)
        e.step(steps(cp, 0.02), count=True)
        assert e.sleeping_grains == 0
        out.append(e.get_state())
    for f in ("x_m", "y_m", "vx_m_per_s", "vy_m_per_s", "omega_rad_per_s"):
        assert np.array_equal(getattr(out[0], f), getattr(out[1], f))


def test_a_resting_bed_falls_asleep_and_stays_put(bed):
    scene, cp, st = bed
    e = Engine(scene, cp, st)
    e.step(steps(cp, 2 * scene.dem.sleep_time))
    assert e.sleeping_grains >= 0.9 * e.n
    before = e.get_state()
    a0 = e.awake_grain_steps
    e.step(steps(cp, 0.01))
    share = (e.awake_grain_steps - a0) / (e.n * steps(cp, 0.01))
    assert share < 0.1                        # a sleeping bed costs (almost) nothing
    after = e.get_state()
    asleep = ~after.history["awake"]
    assert np.array_equal(before.x_m[asleep], after.x_m[asleep])
    assert np.all(after.vx_m_per_s[asleep] == 0.0)
    # the frozen contacts are kept with their history
    assert after.history["pair_frozen"].sum() > 0.5 * len(after.history["pair_i"])


def test_resume_with_sleepers_is_bit_identical(bed):
    """Saltation over a partly sleeping bed, saved and reloaded mid-way (sleep flags,
    frozen contacts, rest counters, pending wakes): the same to the last bit."""
    scene, cp, st = bed
    wind = log_law_wind(scene, column(scene), -2 * scene.sand.diameter)
    a = Engine(scene, cp, st)
    a.set_wind(wind)
    a.step(steps(cp, 0.03), count=True)
    assert a.sleeping_grains > 0 and a.sleep_events[1] > 0   # some slept, some woke
    b = Engine(scene, cp, a.get_state())
    b.set_wind(wind)
    a.set_wind(wind)
    a.step(steps(cp, 0.01), count=True)
    b.step(steps(cp, 0.01), count=True)
    sa, sb = a.get_state(), b.get_state()
    for f in ("x_m", "y_m", "vx_m_per_s", "omega_rad_per_s"):
        assert np.array_equal(getattr(sa, f), getattr(sb, f))
    assert np.array_equal(sa.history["awake"], sb.history["awake"])


def test_a_changed_drag_wakes_the_grains_it_pushes(bed):
    scene, cp, st = bed
    e = Engine(scene, cp, st)
    e.step(steps(cp, 2 * scene.dem.sleep_time))
    asleep0 = ~e.get_state().history["awake"]
    wind = log_law_wind(scene, column(scene), -2 * scene.sand.diameter)
    e.set_wind(wind)
    e.step(1)
    h = e.get_state()
    woke = asleep0 & h.history["awake"]
    assert woke.sum() > 0
    # where the wind is zero (the log law is zero a cell below its surface) nothing wakes
    u = np.interp(h.y_m - scene.bed.depth, wind.column.centers_m, wind.U_m_per_s)
    calm = u == 0.0
    assert calm.sum() > 0.5 * h.n
    assert not np.any(woke & calm)
    assert np.all(~h.history["awake"][calm & asleep0])


def _impact(scene, cp, state, projectile, sleep, surface, n_blocks=40, block=100):
    """The projectile's velocity after each block of steps, and the ejecta at the end
    (grains other than the projectile more than one d above the bed top)."""
    e = Engine(with_dem(scene, sleep=sleep), cp, state)
    v = []
    for _ in range(n_blocks):
        e.step(block)
        g = e.get_state()
        v.append((g.vx_m_per_s[projectile], g.vy_m_per_s[projectile]))
    g = e.get_state()
    others = np.arange(e.n) != projectile
    return np.array(v), int(np.sum((g.y_m > surface + scene.sand.diameter) & others))


def test_an_impact_on_a_sleeping_bed_rebounds_as_on_an_awake_one(bed):
    """One grain hits the bed at 2.09 m/s, once on the awake bed at rest and once on the
    same bed asleep (every grain but the projectile, velocities zero, contacts frozen).
    The ejecta must fall within the range of the awake bed with its rest velocities
    re-drawn (three draws); the projectile's path may depart by at most 2 % of the
    impact speed, and its first rebound by 0.5 %. Not within round-off growth: a frozen
    bed does not relax while the projectile lands, and the default wake speed keeps
    slowly pushed sleepers rigid. Measured on two beds (docs/dem.md): path 0.5-1.1 %,
    rebound 0.006-0.17 %, 3-40 times the spread of the re-drawn rest noise."""
    scene, cp, st = bed
    d = scene.sand.diameter
    e = Engine(with_dem(scene, sleep=False), cp, st)
    e.step(steps(cp, 0.02))                  # the awake bed at rest
    rest = e.get_state()
    p = int(np.argmax(rest.y_m))
    surface = float(np.sort(rest.y_m)[-20:].mean())
    h = dict(rest.history)
    keep = (h["pair_i"] != p) & (h["pair_j"] != p)
    for k in ("pair_i", "pair_j", "shear_x", "shear_y"):
        h[k] = h[k][keep]
    for k in ("fx", "fy", "torque"):
        h.pop(k)
    h["wall_touch"] = h["wall_touch"].copy()
    h["wall_touch"][p] = False

    def launched(vx, vy, hist):
        x, y = rest.x_m.copy(), rest.y_m.copy()
        x[p], y[p] = 0.3 * scene.bed.width, rest.y_m.max() + 3 * d
        vx, vy = vx.copy(), vy.copy()
        vx[p], vy[p] = 2.0, -0.6
        om = rest.omega_rad_per_s.copy()
        om[p] = 0.0
        return dataclasses.replace(rest, x_m=x, y_m=y, vx_m_per_s=vx, vy_m_per_s=vy,
                                   omega_rad_per_s=om, history=hist)

    noise = float(np.sqrt(np.mean(rest.vx_m_per_s ** 2 + rest.vy_m_per_s ** 2)))
    assert 0.0 < noise < 1e-3
    awake_v, awake_ej = _impact(scene, cp, launched(rest.vx_m_per_s, rest.vy_m_per_s, h), p,
                                False, surface)
    ejecta = [awake_ej]
    for seed in range(3):
        rng = np.random.default_rng(seed)
        ang = rng.uniform(0, 2 * np.pi, rest.n)
        speed = np.hypot(rest.vx_m_per_s, rest.vy_m_per_s)
        v, ej = _impact(scene, cp, launched(speed * np.cos(ang), speed * np.sin(ang), h), p,
                        False, surface)
        ejecta.append(ej)
    # the sleeping bed: every grain but the projectile asleep, at rest, contacts frozen
    hs = dict(h, awake=np.arange(rest.n) == p, pair_frozen=np.ones(keep.sum(), dtype=bool))
    zero = np.zeros(rest.n)
    asleep_state = launched(zero, zero, hs)
    asleep_state.omega_rad_per_s[:] = 0.0
    up = np.flatnonzero(awake_v[:, 1] > 0)
    assert up.size > 0                       # it did hit and rebound
    k = int(up[0])                           # the block just after the first rebound
    first = awake_v[k]
    exact_v, exact_ej = _impact(with_dem(scene, wake_speed=0.0), cp, asleep_state, p, True,
                                surface)
    sleep_v, sleep_ej = _impact(scene, cp, asleep_state, p, True, surface)
    impact = np.hypot(2.0, 0.6)
    for v in (exact_v, sleep_v):
        assert np.abs(v - awake_v).max() < 0.02 * impact
        assert np.hypot(*(v[k] - first)) < 5e-3 * impact
    # the wake threshold is what costs accuracy: waking at any touch departs less
    assert np.abs(exact_v - awake_v).max() <= np.abs(sleep_v - awake_v).max()
    for ej in (exact_ej, sleep_ej):
        assert min(ejecta) - 1 <= ej <= max(ejecta) + 1, (ej, ejecta)


def test_a_scene_without_sleeping_wakes_a_saved_sleeping_bed(bed):
    scene, cp, st = bed
    e = Engine(scene, cp, st)
    e.step(steps(cp, 2 * scene.dem.sleep_time))
    saved = e.get_state()
    assert (~saved.history["awake"]).sum() > 0
    off = Engine(with_dem(scene, sleep=False), cp, saved)
    off.step(1)
    assert off.sleeping_grains == 0
