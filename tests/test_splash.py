"""harness.analysis.splash (behind scripts/splash.py): one grain shot into the settled
reference bed, no wind. What must hold whatever the contact parameters: a rebound keeps
less than the impact's energy, a fast impact ejects more grains than a slow one, and the
Beladjine fits are self-consistent."""
from __future__ import annotations

import math

import numpy as np
import pytest

from reference import REFERENCE_SCENE
from harness.analysis.splash import beladjine, one_impact, with_impactor
from harness.grains.native.solver import NativeDEM
from harness.scene import load
from harness.wind.grid import column


@pytest.fixture(scope="module")
def bed():
    scene = load(REFERENCE_SCENE)
    dem = NativeDEM(scene, column(scene))
    return scene, dem.cp, dem.prepare()


def test_impacts_lose_energy_and_fast_ones_eject_more(bed):
    scene, cp, settled = bed
    d = scene.sand.diameter
    xs = np.linspace(0.1, 0.9, 4) * scene.bed.width
    slow = [one_impact(scene, cp, settled, x, 0.5, 30.0, d) for x in xs]
    fast = [one_impact(scene, cp, settled, x, 4.0, 15.0, d) for x in xs]
    for r in slow + fast:
        if r["rebound"]:
            assert 0.0 < r["e"] < 1.0 and r["e_z"] > 0.0
    assert any(r["rebound"] for r in fast)
    assert sum(r["ejected"] for r in fast) > sum(r["ejected"] for r in slow)


def test_the_impactor_is_appended_and_the_bed_untouched(bed):
    scene, _, settled = bed
    s = with_impactor(settled, 1e-3, 0.02, 1.0, -1.0, scene.sand.diameter)
    assert s.n == settled.n + 1 and s.vx_m_per_s[-1] == 1.0
    np.testing.assert_array_equal(s.x_m[:-1], settled.x_m)
    assert len(s.history["wall_touch"]) == s.n


@pytest.mark.parametrize("angle", [10.0, 15.0, 30.0])
def test_beladjine_fits_are_consistent(angle):
    b = beladjine(angle)
    th = math.radians(angle)
    out_x, out_z = b["beladjine_e_x"] * math.cos(th), b["beladjine_e_z"] * math.sin(th)
    assert math.hypot(out_x, out_z) == pytest.approx(b["beladjine_e"], rel=1e-12)
