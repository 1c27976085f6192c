"""The LAMMPS input writer and the wind table: pure functions, no LAMMPS needed."""
from __future__ import annotations

import re

import numpy as np
import pytest

from reference import REFERENCE_SCENE
from harness.errors import SceneError
from harness.grains.lammps import writer
from harness.grains.lammps.wind_table import table
from harness.scene import load
from harness.scene.derived import contact_parameters
from harness.wind.grid import column
from lammps_reference_case import REFERENCE, RUN, case_text

_NUM = re.compile(r"^[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")


def _tokens(text: str) -> list[str]:
    return re.split(r"[\s,\[\]()*/+]+", text)


def test_writer_matches_stored_reference():
    """Same commands, same words; numbers equal to 1e-12 relative (the stored file was
    written on another machine, where libm may round the last digit differently)."""
    got, ref = _tokens(case_text()), _tokens(REFERENCE.read_text())
    assert len(got) == len(ref)
    for a, b in zip(got, ref):
        if _NUM.match(a) and _NUM.match(b):
            assert float(a) == pytest.approx(float(b), rel=1e-12, abs=1e-300), (a, b)
        else:
            assert a == b


def test_writer_uses_the_derived_contact_coefficients():
    scene = load(REFERENCE_SCENE)
    cp = contact_parameters(scene)
    text = writer.input_text(scene, column(scene), None, RUN)
    pair = next(c for c in writer.commands(text) if c.startswith("pair_style"))
    kn, kt, gn, gt, mu = (float(v) for v in pair.split()[2:7])
    assert (kn, kt, gn, gt, mu) == (cp.kn_n_per_m, cp.kt_n_per_m, cp.gamma_n_per_s,
                                     cp.gamma_t_per_s, cp.friction)
    assert f"timestep        {cp.time_step_s!r}" in text
    # buoyant weight on the inertial mass
    s, a = scene.sand, scene.air
    g = float(re.search(r"gravity (\S+) vector", text).group(1))
    m_inertial = (s.density + 0.5 * a.density) * np.pi / 6 * s.diameter ** 3
    w = (s.density - a.density) * np.pi / 6 * s.diameter ** 3 * 9.81
    assert m_inertial * g == pytest.approx(w, rel=1e-14)
    assert "nve/sphere disc" in text


def test_library_text_stops_before_the_run_section():
    scene = load(REFERENCE_SCENE)
    text = writer.input_text(scene, column(scene), None, writer.RunSpec(standalone=False))
    assert "run " not in text and "write_restart" not in text
    assert "read_data ${statedir}/state.data" in text


def test_fill_refuses_anything_but_finite_numbers():
    with pytest.raises(TypeError):
        writer.fill("a {{x}}", {"x": "1\nshell rm -rf /"})
    with pytest.raises(ValueError):
        writer.fill("a {{x}}", {"x": float("nan")})
    with pytest.raises(KeyError):
        writer.fill("a {{x}} {{y}}", {"x": 1.0})
    with pytest.raises(KeyError):
        writer.fill("a {{x}}", {"x": 1.0, "z": 2.0})
    assert writer.fill("v [{{x}}]", {"x": [0.1, 2]}) == "v [0.10000000000000001,2]"


@pytest.mark.parametrize("scene_name", ["quick", "paper"])
def test_wind_table_is_np_interp_exactly(scene_name):
    """The closed-form segment index reproduces np.interp between the cell centres."""
    scene = load(scene_name)
    col = column(scene)
    rng = np.random.default_rng(3)
    U = np.cumsum(rng.uniform(0.0, 1.0, col.n))
    tab = table(col, U, check_from_m=-scene.bed.depth, check_to_m=scene.domain.height)
    y = np.concatenate([rng.uniform(-scene.bed.depth, scene.domain.height, 50000),
                        col.centers_m, col.faces_m])
    assert np.max(np.abs(tab.U_at(y) - np.interp(y, col.centers_m, U))) <= 1e-12 * U.max()
    seg = tab.segment(y)
    assert seg.min() >= 1 and seg.max() <= col.n + 1


def test_wind_table_refuses_a_column_it_cannot_index():
    scene = load(REFERENCE_SCENE)
    col = column(scene)
    faces = col.faces_m.copy()
    faces[col.bed_cells + 3] += 0.3 * (faces[col.bed_cells + 4] - faces[col.bed_cells + 3])
    bent = type(col)(faces_m=faces, bed_cells=col.bed_cells, air_ratio=col.air_ratio)
    with pytest.raises(SceneError):
        table(bent, np.linspace(0.0, 10.0, col.n), check_from_m=-scene.bed.depth,
              check_to_m=scene.domain.height)
