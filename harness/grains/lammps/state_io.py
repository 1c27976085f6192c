"""GrainState <-> LAMMPS files: the data file a run starts from, the dumps it writes.

Numbers are written with 17 significant digits, so a state crosses the file boundary
bit for bit. Atom IDs are 1..n in the state's order; dumps are sorted by ID.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ...scene.model import Scene
from ..base import GrainState

_G = ".17g"


def wrap_x(x_m: np.ndarray, width_m: float) -> np.ndarray:
    """Periodic image in [0, width)."""
    x = np.mod(np.asarray(x_m, dtype=float), width_m)
    return np.where(x >= width_m, x - width_m, x)


def data_text(state: GrainState, scene: Scene) -> str:
    """A LAMMPS data file (atom_style sphere) holding the state. The density column is
    a placeholder: the input sets each grain's inertial mass afterwards."""
    b = scene.bed
    top = b.depth + scene.domain.height
    dz = 0.5 * float(np.max(state.diameter_m))
    x = wrap_x(state.x_m, b.width)
    rows = [f"sandflow grain state (DEM frame, SI), step {state.step}", "",
            f"{state.n} atoms", "1 atom types", "",
            f"0.0 {b.width:{_G}} xlo xhi", f"0.0 {top:{_G}} ylo yhi",
            f"{-dz:{_G}} {dz:{_G}} zlo zhi", "", "Atoms # sphere", ""]
    rho = scene.sand.density
    for i in range(state.n):
        rows.append(f"{i + 1} 1 {state.diameter_m[i]:{_G}} {rho:{_G}} "
                    f"{x[i]:{_G}} {state.y_m[i]:{_G}} 0.0")
    rows += ["", "Velocities", ""]
    for i in range(state.n):
        rows.append(f"{i + 1} {state.vx_m_per_s[i]:{_G}} {state.vy_m_per_s[i]:{_G}} 0.0 "
                    f"0.0 0.0 {state.omega_rad_per_s[i]:{_G}}")
    return "\n".join(rows) + "\n"


@dataclass
class DumpFrame:
    step: int
    id: np.ndarray
    columns: dict   # name -> (n,) float array, sorted by id


def read_dump(path: Path) -> list[DumpFrame]:
    """All frames of a ``dump custom`` text file (columns named from its header)."""
    frames: list[DumpFrame] = []
    lines = Path(path).read_text().splitlines()
    i = 0
    while i < len(lines):
        if lines[i].startswith("ITEM: TIMESTEP"):
            step = int(lines[i + 1])
            n = int(lines[i + 3])
            header = lines[i + 8].split()[2:]
            block = lines[i + 9:i + 9 + n]
            arr = np.loadtxt(block, ndmin=2) if n else np.zeros((0, len(header)))
            cols = {name: arr[:, k] for k, name in enumerate(header)}
            order = np.argsort(cols["id"], kind="stable")
            cols = {k: v[order] for k, v in cols.items()}
            frames.append(DumpFrame(step, cols["id"].astype(int), cols))
            i += 9 + n
        else:
            i += 1
    return frames


def state_from_columns(cols: dict, *, step: int, time_s: float) -> GrainState:
    return GrainState(x_m=cols["x"].copy(), y_m=cols["y"].copy(),
                      vx_m_per_s=cols["vx"].copy(), vy_m_per_s=cols["vy"].copy(),
                      omega_rad_per_s=cols["omegaz"].copy(),
                      diameter_m=2.0 * cols["radius"], time_s=time_s, step=step)
