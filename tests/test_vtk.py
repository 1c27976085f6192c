"""The VTK writer on its own (harness.output.vtk), without a run: one timeline in
simulated seconds, FieldData that VTK readers see, a series that survives a resume, and
each snapshot's drag from its own wind."""
from __future__ import annotations

import dataclasses
import json
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from harness.grains.base import GrainState
from harness.output.rundir import RunDir
from harness.output.vtk import UNITS, VtkWriter
from harness.scene import load
from harness.wind.grid import column
from harness.wind.loglaw import log_law_wind

meshio = pytest.importorskip("meshio")


@pytest.fixture()
def setup(tmp_path):
    scene = load("quick")
    wind = log_law_wind(scene, column(scene))
    return scene, wind, RunDir(tmp_path / "run")


def _series(path):
    return [(float(e.get("timestep")), e.get("file"))
            for e in ET.parse(path).getroot().iter("DataSet")]


def test_winds_are_a_time_series_in_seconds_that_a_resume_keeps(setup):
    scene, wind, rd = setup
    v = VtkWriter(rd, scene)
    v.wind(0, wind, None, time_s=0.2)
    v.wind(1, wind, None, time_s=0.3)
    VtkWriter(rd, scene).wind(2, wind, None, time_s=0.4)      # a resumed run's writer
    assert _series(rd.file("vtk/wind.pvd")) == [(0.2, "wind_iter_00.vtu"),
                                                (0.3, "wind_iter_01.vtu"),
                                                (0.4, "wind_iter_02.vtu")]
    v.wind(3, wind, None, time_s=0.4, name="wind_result.vtu")  # a mean: not in the series
    assert rd.file("vtk/wind_result.vtu").is_file()
    assert [f for _, f in _series(rd.file("vtk/wind.pvd"))][-1] == "wind_iter_02.vtu"
    m = meshio.read(rd.file("vtk/wind_iter_01.vtu"))
    assert m.field_data["time_s"][0] == 0.3 and m.field_data["coupling_iteration"][0] == 1
    assert set(m.cell_data) == set(UNITS["wind_cell_data"])
    assert json.loads(rd.file("vtk/units.json").read_text()) == UNITS


def test_each_snapshot_gets_the_drag_of_its_own_wind(setup):
    scene, wind, rd = setup
    d = scene.sand.diameter
    one = GrainState(x_m=np.array([1e-3]), y_m=np.array([scene.bed.depth + 20 * d]),
                     vx_m_per_s=np.zeros(1), vy_m_per_s=np.zeros(1),
                     omega_rad_per_s=np.zeros(1), diameter_m=np.array([d]), time_s=1.0)
    later = dataclasses.replace(one, time_s=1.1)
    calm = dataclasses.replace(wind, U_m_per_s=0.5 * wind.U_m_per_s)
    VtkWriter(rd, scene).grains([one, later], [wind, calm])
    a, b = (meshio.read(rd.file(f"vtk/grains_000{k}.vtu")) for k in (0, 1))
    fa, fb = a.point_data["drag_force"][0, 0], b.point_data["drag_force"][0, 0]
    assert fa > 0 and 0 < fb < fa            # the calmer wind pushes the same grain less
    assert a.field_data["time_s"][0] == 1.0 and b.field_data["time_s"][0] == 1.1
    assert _series(rd.file("vtk/grains.pvd")) == [(1.0, "grains_0000.vtu"),
                                                  (1.1, "grains_0001.vtu")]


def test_every_array_carries_its_unit_for_vtk_and_meshio_still_reads_it(setup):
    """The units are in the files (VTK's UNITS_LABEL key, issue 19 point 3): VTK reads
    them back for every data array and field, and meshio, which `sandflow view` uses,
    still reads the same files."""
    pv = pytest.importorskip("pyvista")
    from vtkmodules.vtkCommonCore import vtkDataArray
    scene, wind, rd = setup
    v = VtkWriter(rd, scene)
    v.wind(1, wind, None, time_s=0.3)
    d = scene.sand.diameter
    one = GrainState(x_m=np.array([1e-3]), y_m=np.array([scene.bed.depth + 20 * d]),
                     vx_m_per_s=np.ones(1), vy_m_per_s=np.zeros(1),
                     omega_rad_per_s=np.zeros(1), diameter_m=np.array([d]), time_s=1.0)
    v.grains([one], wind)

    def label(arr):
        return arr.GetInformation().Get(vtkDataArray.UNITS_LABEL())

    for name, part, attrs in (("wind_iter_01.vtu", "wind_cell_data", "GetCellData"),
                              ("grains_0000.vtu", "grain_point_data", "GetPointData")):
        grid = pv.read(rd.file(f"vtk/{name}"))
        data = getattr(grid, attrs)()
        for array, unit in UNITS[part].items():
            assert label(data.GetArray(array)) == unit.split(" ")[0], (name, array)
        assert label(grid.GetFieldData().GetArray("time_s")) == "s"
        assert label(grid.GetPoints().GetData()) == "m"
        m = meshio.read(rd.file(f"vtk/{name}"))
        assert m.field_data["time_s"][0] in (0.3, 1.0)
    assert meshio.read(rd.file("vtk/grains_0000.vtu")).point_data["speed"][0] == 1.0
