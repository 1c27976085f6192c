"""The OpenFOAM case writer against a stored reference case (no OpenFOAM needed).

Regenerate the reference after an intended change of the templates with
SANDFLOW_REGEN_FOAM_REFERENCE=1 and review the diff under tests/data/foam_reference/.
"""
from __future__ import annotations

import math
import os
import re
from pathlib import Path

import numpy as np
import pytest

from reference import REFERENCE_SCENE
from harness.errors import SolverError
from harness.scene import load
from harness.wind.openfoam.solver import foam_case
from harness.wind.base import GrainSources, WindProfile
from harness.wind.grid import column
from harness.wind.openfoam.solver import parse_log

REFERENCE = Path(__file__).parent / "data" / "foam_reference" / "small_bed"
NUMBER = re.compile(r"^[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")


def small_scene():
    return load(REFERENCE_SCENE, ["fluid.cells=12", "bed.depth=0.004", "fluid.bed_cells=4"])


def small_sources(col):
    y = col.centers_m
    beta = np.where(y < 0, 3000.0, np.where(y < 0.003, 40.0, 0.0))
    u_p = np.where(y < 0, 0.0, np.where(y < 0.003, 1.5, 0.0))
    conc = np.where(y < 0, 0.5, np.where(y < 0.003, 0.004, 0.0))
    return GrainSources(beta, u_p, conc, nu_t_frozen_m2_per_s=np.full(col.n, 2e-4))


def fake_profile(col, scene):
    y = col.centers_m
    U = 1.0 + np.maximum(y, 0.0) * 50.0
    k = np.full(col.n, 0.5)
    eps = np.full(col.n, 3.0)
    z = np.zeros(col.n)
    return WindProfile(col, U, k, eps, 0.09 * k ** 2 / eps, z, z, z, 0.36, 0.6, 0.0, 1, True,
                       "fake")


def small_case():
    scene = small_scene()
    col = column(scene)
    prev = fake_profile(col, scene)
    return scene, col, foam_case.case_files(scene, col, small_sources(col), initial=prev,
                                            previous=prev, nprocs=2)


def _tokens(text):
    return re.findall(r"[^\s();{}]+|[();{}]", text)


def _same(a: str, b: str) -> bool:
    ta, tb = _tokens(a), _tokens(b)
    if len(ta) != len(tb):
        return False
    for x, y in zip(ta, tb):
        if NUMBER.match(x) and NUMBER.match(y):
            if not np.isclose(float(x), float(y), rtol=1e-10, atol=1e-300):
                return False
        elif x != y:
            return False
    return True


def test_writer_matches_stored_reference_case():
    _, _, files = small_case()
    if os.environ.get("SANDFLOW_REGEN_FOAM_REFERENCE") == "1":
        foam_case.write_case(files, REFERENCE)
    stored = {str(p.relative_to(REFERENCE)): p.read_text()
              for p in REFERENCE.rglob("*") if p.is_file()}
    assert set(stored) == set(files)
    for rel, text in files.items():
        assert _same(text, stored[rel]), f"{rel} differs from the stored reference"


def test_every_template_value_is_filled():
    _, _, files = small_case()
    for rel, text in files.items():
        assert "$" not in text, rel


def _blockmesh_faces(text: str) -> np.ndarray:
    """Face heights that blockMesh makes from the written vertices and gradings."""
    verts = re.search(r"vertices\s*\((.*?)\n\);", text, re.S).group(1)
    ys = sorted({float(v.split()[1]) for v in re.findall(r"\(([^()]*)\)", verts)})
    blocks = re.findall(r"hex \([^)]*\) \(1 (\d+) 1\) simpleGrading \(1 (\S+) 1\)", text)
    faces = [ys[0]]
    for (cells, grading), (y0, y1) in zip(blocks, zip(ys[:-1], ys[1:])):
        n, R = int(cells), float(grading)
        r = R ** (1.0 / (n - 1)) if n > 1 else 1.0
        i = np.arange(1, n + 1)
        frac = i / n if abs(r - 1.0) < 1e-14 else (1.0 - r ** i) / (1.0 - r ** n)
        faces += list(y0 + (y1 - y0) * frac)
    return np.array(faces)


@pytest.mark.parametrize("overrides", [[], ["bed.grains=0"], ["fluid.cells=80"]])
def test_block_mesh_grading_reproduces_the_column_faces(overrides):
    scene = load(REFERENCE_SCENE, overrides)
    col = column(scene)
    text = foam_case.case_files(scene, col, None)["system/blockMeshDict"]
    faces = _blockmesh_faces(text)
    assert faces.shape == col.faces_m.shape
    np.testing.assert_allclose(faces, col.faces_m, rtol=0, atol=1e-12 * scene.domain.height)


def test_only_rows_with_sources_get_zones():
    scene, col, files = small_case()
    rows = foam_case.row_sources(scene, col, small_sources(col), fake_profile(col, scene))
    zones = re.findall(r"name\s+(row\d+);", files["system/topoSetDict"])
    assert zones == [foam_case.zone_name(i) for i in np.flatnonzero(rows.active)]
    assert 0 < len(zones) < col.n
    fv = files["constant/fvOptions"]
    assert fv.count("DarcyForchheimer") == int(np.count_nonzero(rows.beta_per_s))
    # wind only: no zones, only the drive
    empty = foam_case.case_files(scene, col, None)
    assert "cellZoneSet" not in empty["system/topoSetDict"]
    assert "cellZone " not in empty["constant/fvOptions"]


def test_row_sources_carry_the_physics():
    scene, col, _ = small_case()
    src, prev = small_sources(col), fake_profile(col, scene)
    rows = foam_case.row_sources(scene, col, src, prev)
    gx = scene.wind.u_star ** 2 / scene.domain.height
    np.testing.assert_allclose(rows.body_x, gx / (1 - src.concentration))
    np.testing.assert_allclose(rows.Su_x + gx, rows.body_x + src.beta_per_s * src.u_p_m_per_s)
    # the k sink is -k_drag_closure beta k plus the linearised buoyancy G / k_prev
    np.testing.assert_allclose(rows.k_Sp, -scene.fluid.k_drag_closure * src.beta_per_s
                               + rows.buoyancy_G / prev.k_m2_per_s2)
    assert np.any(rows.buoyancy_G < 0)       # C falls with height above the bed
    f = scene.fluid
    np.testing.assert_allclose(rows.epsilon_Sp, -f.c4 * f.k_drag_closure * src.beta_per_s
                               + f.c1 * (1 - f.c3) * rows.buoyancy_G / prev.k_m2_per_s2)


def test_kepsilon_coefficients_come_from_the_scene():
    scene = load(REFERENCE_SCENE, ["fluid.c_mu=0.1", "fluid.c2=1.9", "fluid.sigma_epsilon=1.2"])
    text = foam_case.case_files(scene, column(scene), None)["constant/turbulenceProperties"]
    assert re.search(r"Cmu\s+0\.1;", text) and re.search(r"C2\s+1\.9;", text)
    assert re.search(r"sigmaEps\s+1\.2;", text) and re.search(r"C3\s+0;", text)
    nut = foam_case.case_files(scene, column(scene), None)["0/nut"]
    assert f"Ks              uniform {scene.fluid.roughness_height!r}" in nut


def test_non_finite_sources_are_refused():
    scene = small_scene()
    col = column(scene)
    bad = small_sources(col)
    beta = bad.beta_per_s.copy()
    beta[3] = np.nan
    with pytest.raises(SolverError, match="finite"):
        foam_case.case_files(scene, col, GrainSources(beta, bad.u_p_m_per_s, bad.concentration))
    with pytest.raises(SolverError, match="non-finite"):
        foam_case._num(float("inf"))


def test_both_wind_backends_refuse_bad_sources_by_one_rule():
    """GrainSources.check is the one check: the native column and the OpenFOAM case
    writer refuse a negative beta and a C of 1 with the same words."""
    from harness.wind.native import NativeWind
    scene = small_scene()
    col = column(scene)
    ok = small_sources(col)
    neg = ok.beta_per_s.copy()
    neg[0] = -1.0
    full = ok.concentration.copy()
    full[0] = 1.0
    for bad in (GrainSources(neg, ok.u_p_m_per_s, ok.concentration),
                GrainSources(ok.beta_per_s, ok.u_p_m_per_s, full)):
        words = []
        for call in (lambda: foam_case.case_files(scene, col, bad),
                     lambda: NativeWind(scene).solve(bad)):
            with pytest.raises(SolverError) as info:
                call()
            words.append(str(info.value).split(": ", 1)[1].split(" at ")[0])
        assert words[0] == words[1] == "sources need beta >= 0 and 0 <= C < 1", words


def test_parse_log_reads_residuals_and_convergence():
    text = ("Time = 1\n\nDILUPBiCGStab:  Solving for k, Initial residual = 0.5, Final "
            "residual = 0.01, No Iterations 2\nTime = 2\n\nDILUPBiCGStab:  Solving for k, "
            "Initial residual = 1e-9, Final residual = 1e-11, No Iterations 1\n\n"
            "SIMPLE solution converged in 2 iterations\n")
    info = parse_log(text)
    assert info["iterations"] == 2 and info["simple_converged"]
    np.testing.assert_allclose(info["residuals"]["k"], [0.5, 1e-9])
    assert not parse_log("Time = 7\n")["simple_converged"]


def test_relaxation_keeps_the_explicit_k_sink_monotone():
    """v1912 applies a sink explicitly: alpha must satisfy alpha <= 1/(1 + S/A) cell by
    cell; no sink keeps the default relaxation and the default budgets."""
    scene = load(REFERENCE_SCENE)
    col = column(scene)
    fields = foam_case.initial_fields(scene, col, None)
    clear = foam_case.solve_plan(scene, col, foam_case.row_sources(scene, col, None), fields)
    assert clear.relax_k == clear.relax_epsilon == foam_case.RELAX_TURBULENCE
    assert clear.first_iterations == min(scene.fluid.max_iterations,
                                         foam_case.FIRST_SEGMENT_ITERATIONS)
    assert clear.segment_iterations % 2 == 1      # odd: a period-2 cycle cannot hide
    beta = np.where(col.centers_m < 0, 5000.0, 0.0)
    rows = foam_case.row_sources(scene, col, GrainSources(beta, 0 * beta, 0 * beta))
    plan = foam_case.solve_plan(scene, col, rows, fields)
    assert plan.sink_ratio > 1.0
    assert plan.relax_k == pytest.approx(max(foam_case.RELAX_TURBULENCE_MIN,
                                             1.0 / (1.0 + plan.sink_ratio)))
    assert plan.relax_epsilon == foam_case.RELAX_TURBULENCE    # C4 = 0: no epsilon sink
    slow = foam_case.RELAX_TURBULENCE / plan.relax_k
    assert plan.max_iterations == int(scene.fluid.max_iterations * slow)
    text = foam_case.case_files(scene, col, GrainSources(beta, 0 * beta, 0 * beta))[
        "system/fvSolution"]
    assert re.search(r"\bk\s+" + re.escape(repr(plan.relax_k)) + ";", text)


def test_a_positive_buoyancy_production_is_a_source_never_a_growth_rate():
    """G > 0 (C rising upward, inside a packed bed) as Sp = G/k_prev reached 5e8 1/s with
    k_prev ~ 1e-10 and drove k to 3e11; it must enter as a constant source."""
    scene = load(REFERENCE_SCENE, ['fluid.buoyancy_gradient="raw"'])   # keep the rise
    col = column(scene)
    n = col.n
    bed = col.centers_m < 0
    conc = np.where(bed, np.linspace(0.3, 0.5, n), 0.0)   # rises upward inside the bed
    src = GrainSources(np.where(bed, 3000.0, 0.0), np.zeros(n), conc,
                       nu_t_frozen_m2_per_s=np.full(n, 1e-5),
                       k_frozen_m2_per_s2=np.full(n, 1e-12))
    rows = foam_case.row_sources(scene, col, src)
    pos = rows.buoyancy_G > 0
    assert pos.any() and (rows.buoyancy_G < 0).any()
    assert np.all(rows.k_Sp <= 0) and np.all(rows.epsilon_Sp <= 0)
    np.testing.assert_allclose(rows.k_Su[pos], rows.buoyancy_G[pos])
    assert np.all(rows.epsilon_Su[pos] > 0) and np.all(rows.k_Su[~pos] == 0)


def test_monotone_buoyancy_gradient_removes_inversions_only():
    """The default dC/dy comes from the non-increasing least-squares fit of C: no G > 0
    from bin-to-bin noise, and a C that already falls with height is left as it is."""
    from harness.wind.profile_tools import buoyancy_gradient, gauss_gradient, non_increasing_fit
    scene = load(REFERENCE_SCENE)
    col = column(scene)
    rng = np.random.default_rng(7)
    falling = np.where(col.centers_m < 0, 0.55, 0.55 * np.exp(-col.centers_m / 2e-3))
    np.testing.assert_array_equal(buoyancy_gradient(falling, col), gauss_gradient(falling, col))
    noisy = np.clip(falling * (1 + 0.3 * rng.standard_normal(col.n)), 0, 0.9)
    assert np.any(gauss_gradient(noisy, col) > 0)
    g = buoyancy_gradient(noisy, col)
    assert np.all(g <= 0)
    fit = non_increasing_fit(noisy, col.heights_m)
    assert np.all(np.diff(fit) <= 0)
    assert np.sum(fit * col.heights_m) == pytest.approx(np.sum(noisy * col.heights_m))  # mass kept
    rows = foam_case.row_sources(scene, col, GrainSources(
        np.zeros(col.n), np.zeros(col.n), noisy, nu_t_frozen_m2_per_s=np.full(col.n, 1e-3),
        k_frozen_m2_per_s2=np.full(col.n, 0.1)))
    assert np.all(rows.buoyancy_G <= 0) and np.all(rows.k_Su == 0)


def test_replace_internal_field_swaps_only_the_cell_values():
    """The extrapolation writes new cell values into a written field file and keeps the
    rest (header, boundaryField) as it was; a list of the wrong length is refused."""
    scene = load("quick")
    col = column(scene)
    files = foam_case.case_files(scene, col, None, initial=None, previous=None, nprocs=1)
    for name, vector in (("0/U", True), ("0/k", False)):
        text = files[name]
        values = np.linspace(1.0, 2.0, col.n)
        new = foam_case.replace_internal_field(text, values)
        assert new.split("internalField")[0] == text.split("internalField")[0]
        assert new.split("boundaryField")[1] == text.split("boundaryField")[1]
        again = foam_case.replace_internal_field(new, values)
        assert again == new
        first = "(1.0 0 0)" if vector else "\n1.0\n"
        assert first in new.split("boundaryField")[0]
        with pytest.raises(ValueError):
            foam_case.replace_internal_field(text, values[:-1])


def test_extrapolation_only_for_a_steady_geometric_decay():
    from harness.wind.openfoam.solver import _extrapolation_factor
    assert _extrapolation_factor([8e-4, 4e-4, 2e-4]) == pytest.approx(1.0)     # rho 0.5
    assert _extrapolation_factor([1e-3, 9e-4, 8.1e-4]) == pytest.approx(9.0)   # rho 0.9
    assert _extrapolation_factor([4e-4, 2e-4]) is None                      # too few
    assert _extrapolation_factor([1e-3, 9e-4, 5e-4]) is None                # rate changed
    assert _extrapolation_factor([1e-3, 1e-3, 1e-3]) is None                # not contracting
    assert _extrapolation_factor([1e-3, 1e-4, 1e-5]) is None                # fast already


def test_a_constant_small_segment_change_is_a_stall():
    """A period-2 cycle below U_CHANGE_TOLERANCE that fails another acceptance test (the
    momentum balance) must halve the relaxation, not run out the budget."""
    from harness.wind.openfoam.solver import U_CHANGE_TOLERANCE, _stalled
    small = 0.88 * U_CHANGE_TOLERANCE
    assert _stalled([small, small])
    assert _stalled([1e-3, 9.9e-4])
    assert not _stalled([1e-3, 5e-4])          # contracting
    assert not _stalled([1e-14, 1e-14])        # round-off: a fixed point
    assert not _stalled([small])


def test_the_continuation_controller_on_synthetic_segment_sequences():
    """harness.wind.openfoam.Continuation, driven as _iterate_case drives it, without
    OpenFOAM: a geometric decay is extrapolated and then accepted, a cycle is a stall, a
    parallel case never jumps, and the jump count is bounded."""
    from harness.wind.openfoam.solver import (ITERATION_ERROR_TOLERANCE, MAX_EXTRAPOLATIONS,
                                       U_CHANGE_TOLERANCE, Continuation)
    c = Continuation()
    # rho = 0.5: no verdict from one or two segments, a jump of rho/(1-rho) = 1 at three
    assert c.segment(8e-2) == (False, math.inf) and c.jump() is None
    still, remaining = c.segment(4e-2)
    assert not still and remaining == pytest.approx(4e-2)        # d rho / (1 - rho)
    assert c.jump() is None
    c.segment(2e-2)
    assert c.jump() == pytest.approx(1.0) and c.jumps == 1 and c.changes == []
    # right after a jump the changes may rise: not a stall until three segments are in
    c.segment(3e-2)
    c.segment(3e-2)
    assert not c.stalled()
    c.segment(3e-2)
    assert c.stalled()
    # a contracting tail is accepted once its remaining error is below the tolerance
    d = Continuation(extrapolate=False)
    # rho = 0.5: the remaining error is the last change itself; 1e-2 * 0.5**7 = 7.8e-5
    verdicts = [d.segment(1e-2 * 0.5 ** i)[0] for i in range(8)]
    assert 1e-2 * 0.5 ** 6 > ITERATION_ERROR_TOLERANCE > 1e-2 * 0.5 ** 7
    assert verdicts == [False] * 7 + [True]
    assert d.jump() is None and d.jumps == 0                     # a parallel case: never
    # a still U is accepted whatever came before
    assert Continuation().segment(0.5 * U_CHANGE_TOLERANCE)[0]
    # at most MAX_EXTRAPOLATIONS jumps
    e = Continuation()
    for _ in range(MAX_EXTRAPOLATIONS + 3):
        for x in (8e-4, 4e-4, 2e-4):
            e.segment(x)
        e.jump()
    assert e.jumps == MAX_EXTRAPOLATIONS
