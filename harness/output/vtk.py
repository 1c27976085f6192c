"""VTK output that ParaView opens without help (VTK XML, binary, zlib-compressed, via meshio).

vtk/wind_iter_NN.vtu   the fluid column as quad cells (x over the bed width, y the cell
                       faces from the initial bed surface), cell data U, k, epsilon, nu_t,
                       reynolds_stress, C, beta, u_p_drag, drag_source; one per iteration;
vtk/wind_result.vtu    the run's result: the wind of the window-mean sources (last entry);
vtk/wind.pvd           the wind files as a series over coupling iterations;
vtk/grains_NNNN.vtu    grain snapshots of the final DEM stage as vertex cells with point
                       data radius, velocity, spin, speed, contact_count, drag_force;
vtk/grains.pvd         the snapshots as a time series (ParaView plays it as an animation).

Heights are from the initial bed surface (m); z = 0.
"""
from __future__ import annotations

import xml.etree.ElementTree as ET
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


def _write(path: Path, mesh) -> None:
    tmp = path.with_name(f".{path.name}.tmp.vtu")
    _meshio().write(tmp, mesh, file_format="vtu", binary=True, compression="zlib")
    tmp.replace(path)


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
        self.wind_entries: list[tuple[float, str]] = []

    def wind(self, iteration: int, wind, sources, name: str | None = None) -> None:
        """One wind file; the series index is the coupling iteration."""
        name = name or f"wind_iter_{iteration:02d}.vtu"
        _write(self.dir / name, wind_mesh(self.scene, wind, sources))
        self.wind_entries = [e for e in self.wind_entries if e[1] != name] + [(iteration, name)]
        write_pvd(self.dir / "wind.pvd", self.wind_entries)

    def grains(self, snapshots, wind) -> None:
        entries = []
        for k, state in enumerate(snapshots):
            name = f"grains_{k:04d}.vtu"
            _write(self.dir / name, grain_mesh(self.scene, state, wind))
            entries.append((state.time_s, name))
        write_pvd(self.dir / "grains.pvd", entries)
