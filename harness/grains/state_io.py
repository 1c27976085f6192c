"""Save and load a GrainState as .npz (positions, velocities, spins, diameters, clock,
and every history array), so a run can restart from it exactly."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .base import GrainState

_FIELDS = ("x_m", "y_m", "vx_m_per_s", "vy_m_per_s", "omega_rad_per_s", "diameter_m")


def save_state(path: Path, state: GrainState, meta: dict | None = None) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays = {f: np.asarray(getattr(state, f)) for f in _FIELDS}
    arrays["time_s"] = np.array(state.time_s)
    arrays["step"] = np.array(state.step)
    for k, v in (state.history or {}).items():
        arrays["history__" + k] = np.asarray(v)
    for k, v in (meta or {}).items():
        arrays["meta__" + k] = np.asarray(v)
    tmp = path.with_suffix(".tmp.npz")
    np.savez(tmp, **arrays)
    tmp.replace(path)
    return path


def load_state(path: Path) -> tuple[GrainState, dict]:
    """(state, meta) from a file written by save_state."""
    with np.load(Path(path)) as z:
        data = {k: z[k] for k in z.files}
    hist = {k[len("history__"):]: v for k, v in data.items() if k.startswith("history__")}
    meta = {k[len("meta__"):]: v.item() if v.ndim == 0 else v
            for k, v in data.items() if k.startswith("meta__")}
    st = GrainState(**{f: data[f] for f in _FIELDS}, time_s=float(data["time_s"]),
                    step=int(data["step"]), history=hist)
    return st, meta
