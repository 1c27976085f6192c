"""VTK output that ParaView opens without help (VTK XML, binary, zlib-compressed, via meshio).

One timeline: every series is on the grains' simulated clock (GrainState.time_s, s), so
ParaView's time axis runs through the winds and the grain snapshots in step.

vtk/wind_iter_NN.vtu   the fluid column as quad cells (x over the bed width, y the cell
                       faces from the initial bed surface), cell data U, k, epsilon, nu_t,
                       reynolds_stress, C, beta, u_p_drag, drag_source; one per coupling
                       iteration (alternating) or statistics block (concurrent), the wind
                       the grains felt from its time on;
vtk/wind.pvd           those files as a time series (simulated seconds);
vtk/wind_result.vtu    the run's result: the wind of the window-mean sources (not in the
                       series: it is a mean, not a moment);
vtk/grains_NNNN.vtu    grain snapshots of the averaging window as vertex cells with point
                       data radius, velocity, spin, speed, contact_count, drag_force (the
                       drag of the wind that snapshot's grains felt);
vtk/grains.pvd         the snapshots as a time series (ParaView plays it as an animation);
vtk/units.json         the unit of every array and field, with what it means.

Every data array also carries its unit in the file, as VTK's own string key UNITS_LABEL
(`vtkDataArray.UNITS_LABEL()`; VTK >= 9 and ParaView read it, meshio skips it):
pyvista's `mesh.point_data.GetArray("speed").GetInformation().Get(vtkDataArray.UNITS_LABEL())`
gives "m/s". A string FieldData array would carry them too, but meshio refuses to read
such a file, and `sandflow view` reads with meshio.

Every file carries field data time_s (s); the wind files also coupling_iteration (the
coupling iteration, or statistics block, after which that wind was solved). Heights are from the initial
bed surface (m); z = 0.
"""
from __future__ import annotations

import json
import re
import xml.etree.ElementTree as ET
from xml.sax.saxutils import escape
from pathlib import Path

import numpy as np

from ..physics.drag import drag_linear_coefficient
from .rundir import RunDir, atomic_write_text


def _meshio():
    try:
        import meshio
    except ImportError:  # pragma: no cover - meshio is a core dependency
        raise ImportError("VTK output needs meshio: pip install meshio") from None
    return meshio


_ARRAY = re.compile(r'(<DataArray\b[^>]*\bName="([^"]+)"[^>]*>)(.*?)(</DataArray>)', re.S)


def _unit_labels(text: str) -> str:
    """Every DataArray whose name has a unit (UNIT_LABELS) gets VTK's UNITS_LABEL key,
    after its data, where VTK's own writer puts it (and meshio's reader skips it)."""
    def one(m):
        unit = UNIT_LABELS.get(m.group(2))
        if unit is None:
            return m.group(0)
        key = f'<InformationKey name="UNITS_LABEL" location="vtkDataArray">{escape(unit)}</InformationKey>\n'
        return m.group(1) + m.group(3) + key + m.group(4)
    return _ARRAY.sub(one, text)


def _write(path: Path, mesh, fields: dict | None = None) -> None:
    """The mesh as VTU; ``fields``: {name: number} written as the grid's FieldData (one
    tuple each, ascii), which meshio's writer leaves out; every array with its unit."""
    import os
    import tempfile
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    tmp = Path(name)
    try:         # meshio writes a file by name; the edited text is then written atomically
        _meshio().write(tmp, mesh, file_format="vtu", binary=True, compression="zlib")
        text = tmp.read_text()
    finally:
        tmp.unlink(missing_ok=True)
    if fields:
        arrays = "".join(
            f'<DataArray type="{"Int64" if isinstance(v, int) else "Float64"}" Name="{k}" '
            f'NumberOfTuples="1" format="ascii">{v if isinstance(v, int) else repr(float(v))}'
            "</DataArray>\n" for k, v in fields.items())
        tag = "<UnstructuredGrid>\n"
        assert tag in text, "meshio's VTU layout changed"
        text = text.replace(tag, f"{tag}<FieldData>\n{arrays}</FieldData>\n", 1)
    atomic_write_text(path, _unit_labels(text))


UNITS = {
    "points": "m (x along the bed, y from the initial bed surface, z = 0)",
    "field_data": {"time_s": "s (the grains' simulated clock)", "coupling_iteration": "1"},
    "wind_cell_data": {"U": "m/s", "k": "m^2/s^2", "epsilon": "m^2/s^3", "nu_t": "m^2/s",
                       "reynolds_stress": "m^2/s^2", "C": "1 (grain volume fraction)",
                       "beta": "1/s (drag coefficient per unit mass of air)",
                       "u_p_drag": "m/s (drag-weighted grain velocity)",
                       "drag_source": "m/s^2 (beta (u_p - U), on the air)"},
    "grain_point_data": {"radius": "m", "velocity": "m/s", "spin": "rad/s", "speed": "m/s",
                         "contact_count": "1", "drag_force": "N (on the grain, a sphere of its diameter)"},
}


# the unit alone (UNITS' first word), as the files carry it; "1" for a pure number
UNIT_LABELS = {"Points": "m", **{name: unit.split(" ")[0]
                                 for part in ("field_data", "wind_cell_data", "grain_point_data")
                                 for name, unit in UNITS[part].items()}}


def _fields(time_s: float, iteration: int | None = None) -> dict:
    out = {"time_s": float(time_s)}
    if iteration is not None:
        out["coupling_iteration"] = int(iteration)
    return out


def wind_mesh(scene, wind, sources):
    meshio = _meshio()
    faces = wind.column.faces_m
    n = len(faces) - 1
    width = scene.bed.width if scene.has_grains else 0.02 * scene.domain.height
    pts = np.zeros((2 * (n + 1), 3))
    pts[0::2, 0], pts[1::2, 0] = 0.0, width
    pts[0::2, 1] = pts[1::2, 1] = faces
    i = np.arange(n)
    quads = np.stack([2 * i, 2 * i + 1, 2 * i + 3, 2 * i + 2], axis=1)
    z = np.zeros(n)
    beta = sources.beta_per_s if sources is not None else z
    up = sources.u_p_m_per_s if sources is not None else z
    conc = sources.concentration if sources is not None else z
    data = {
        "U": wind.U_m_per_s, "k": wind.k_m2_per_s2, "epsilon": wind.epsilon_m2_per_s3,
        "nu_t": wind.nu_t_m2_per_s, "reynolds_stress": wind.reynolds_stress_m2_per_s2,
        "C": conc, "beta": beta, "u_p_drag": up, "drag_source": beta * (up - wind.U_m_per_s),
    }
    return meshio.Mesh(pts, [("quad", quads)],
                       cell_data={k: [np.asarray(v, dtype=float)] for k, v in data.items()})


def contact_counts(scene, state) -> np.ndarray:
    """Number of touching neighbours of each grain (periodic in x), floor not counted."""
    from scipy.spatial import cKDTree
    n = state.n
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    w = scene.bed.width
    big = 4.0 * (scene.bed.depth + scene.domain.height) + 1.0
    pos = np.column_stack([np.mod(state.x_m, w), np.clip(state.y_m, 0.0, None)])
    tree = cKDTree(pos, boxsize=[w, big])
    pairs = tree.query_pairs(float(np.max(state.diameter_m)), output_type="ndarray")
    counts = np.zeros(n, dtype=np.int64)
    if len(pairs):
        i, j = pairs[:, 0], pairs[:, 1]
        dx = pos[i, 0] - pos[j, 0]
        dx -= w * np.round(dx / w)
        dist = np.hypot(dx, pos[i, 1] - pos[j, 1])
        touch = dist < 0.5 * (state.diameter_m[i] + state.diameter_m[j])
        np.add.at(counts, i[touch], 1)
        np.add.at(counts, j[touch], 1)
    return counts


def grain_mesh(scene, state, wind):
    meshio = _meshio()
    y = state.y_m - scene.bed.depth
    pts = np.column_stack([state.x_m, y, np.zeros(state.n)])
    vel = np.column_stack([state.vx_m_per_s, state.vy_m_per_s, np.zeros(state.n)])
    if wind is not None:
        urel_x = wind.U_at(y) - state.vx_m_per_s
        urel_y = -state.vy_m_per_s
        c = drag_linear_coefficient(np.hypot(urel_x, urel_y), state.diameter_m,
                                    scene.air.density, scene.air.kinematic_viscosity)
        drag = np.column_stack([c * urel_x, c * urel_y, np.zeros(state.n)])
    else:
        drag = np.zeros_like(vel)
    data = {
        "radius": 0.5 * state.diameter_m, "velocity": vel,
        "spin": np.asarray(state.omega_rad_per_s, dtype=float),
        "speed": np.hypot(state.vx_m_per_s, state.vy_m_per_s),
        "contact_count": contact_counts(scene, state).astype(float),
        "drag_force": drag,
    }
    cells = [("vertex", np.arange(state.n).reshape(-1, 1))]
    return meshio.Mesh(pts, cells, point_data={k: np.asarray(v, dtype=float)
                                               for k, v in data.items()})


def write_pvd(path: Path, entries: list[tuple[float, str]]) -> None:
    """A ParaView collection listing (time, file) entries in time order."""
    root = ET.Element("VTKFile", type="Collection", version="0.1", byte_order="LittleEndian")
    coll = ET.SubElement(root, "Collection")
    for t, name in sorted(entries, key=lambda e: e[0]):
        ET.SubElement(coll, "DataSet", timestep=repr(float(t)), group="", part="0", file=name)
    ET.indent(root)
    atomic_write_text(path, ET.tostring(root, encoding="unicode", xml_declaration=True) + "\n")


class VtkWriter:
    """Keeps the run's vtk/ folder and its .pvd collections up to date."""

    def __init__(self, rd: RunDir, scene):
        self.rd, self.scene = rd, scene
        self.dir = rd.file("vtk")
        self.dir.mkdir(exist_ok=True)
        pvd = self.dir / "wind.pvd"
        # a resumed run keeps the series written before it stopped
        self.wind_entries: list[tuple[float, str]] = [
            (float(e.get("timestep")), e.get("file"))
            for e in ET.parse(pvd).getroot().iter("DataSet")] if pvd.is_file() else []
        atomic_write_text(self.dir / "units.json", json.dumps(UNITS, indent=1) + "\n")

    def wind(self, iteration: int, wind, sources, time_s: float | None = None,
             name: str | None = None) -> None:
        """One wind file, the wind the grains feel from ``time_s`` (their simulated clock,
        s; None: placed at its iteration number) on; ``name`` given: a file outside the
        series (the result)."""
        t = float(iteration) if time_s is None else float(time_s)
        mesh = wind_mesh(self.scene, wind, sources)
        fields = _fields(t, iteration)
        if name is not None:
            _write(self.dir / name, mesh, fields)
            return
        name = f"wind_iter_{iteration:02d}.vtu"
        _write(self.dir / name, mesh, fields)
        # a resumed run rewrites an iteration: one entry per file and per time
        self.wind_entries = [e for e in self.wind_entries if e[1] != name and e[0] != t] \
            + [(t, name)]
        write_pvd(self.dir / "wind.pvd", self.wind_entries)

    def grains(self, snapshots, winds) -> None:
        """The snapshots, each with the drag of its own wind (``winds``: one profile per
        snapshot, or one for all)."""
        if not isinstance(winds, (list, tuple)):
            winds = [winds] * len(snapshots)
        entries = []
        for k, (state, wind) in enumerate(zip(snapshots, winds)):
            name = f"grains_{k:04d}.vtu"
            _write(self.dir / name, grain_mesh(self.scene, state, wind), _fields(state.time_s))
            entries.append((state.time_s, name))
        write_pvd(self.dir / "grains.pvd", entries)
