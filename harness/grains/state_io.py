"""Save and load a GrainState as .npz (positions, velocities, spins, diameters, clock,
and every history array), so a run can restart from it exactly.

Every file carries a digest of its own contents (``DIGEST_KEY``: sha256 over each array's
name, dtype, shape and bytes), and a loaded file whose digest does not match, or whose
positions, velocities, spins or diameters are not finite, is ``Damaged``: an edited or
corrupted state is never continued from as if it were the one that was written. Files
written before digests existed load unchecked. The same digest guards the concurrent
checkpoint and the alternating one (harness/coupling).
"""
from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numpy as np

from .base import GrainState

_FIELDS = ("x_m", "y_m", "vx_m_per_s", "vy_m_per_s", "omega_rad_per_s", "diameter_m")
DIGEST_KEY = "digest__sha256"

#: the layout of a run's saved final state (coupling/start.py writes it, ``--from`` and the
#: analyses read it): RUN/state/{grains.npz, wind.npz, meta.json}
STATE_DIR = "state"
GRAINS_FILE = "grains.npz"
WIND_FILE = "wind.npz"
META_FILE = "meta.json"


def cache_directory(env_var: str, name: str) -> Path | None:
    """A cache of states: ``$env_var`` (a directory; ``off`` turns the cache off: None),
    else ``$XDG_CACHE_HOME/sandflow/NAME``, else ``~/.cache/sandflow/NAME``."""
    v = os.environ.get(env_var, "").strip()
    if v.lower() in ("off", "0", "false", "no", "none"):
        return None
    if v:
        return Path(v).expanduser()
    base = os.environ.get("XDG_CACHE_HOME", "").strip() or str(Path.home() / ".cache")
    return Path(base) / "sandflow" / name


class Damaged(ValueError):
    """A state or checkpoint file whose contents are not what was written."""


def digest(arrays: dict, text: str = "") -> str:
    """sha256 over the arrays (sorted by name: name, dtype, shape, bytes; DIGEST_KEY left
    out) and ``text``."""
    h = hashlib.sha256()
    for k in sorted(arrays):
        if k == DIGEST_KEY:
            continue
        a = np.ascontiguousarray(arrays[k])
        h.update(f"{k}|{a.dtype.str}|{a.shape}|".encode())
        h.update(a.tobytes())
    h.update(text.encode())
    return h.hexdigest()


def verify(arrays: dict, path, text: str = "", finite=()) -> None:
    """Damaged (naming ``path``) if the arrays carry a digest that does not match them (and
    ``text``), or an array named in ``finite`` holds a NaN or an infinity."""
    want = arrays.get(DIGEST_KEY)
    if want is not None and str(np.asarray(want)) != digest(arrays, text):
        raise Damaged(f"{path} is damaged: its contents do not match the digest written "
                      "with them (edited or corrupted after it was written)")
    for k in finite:
        a = arrays.get(k)
        if a is not None and np.issubdtype(np.asarray(a).dtype, np.floating) \
                and not np.isfinite(a).all():
            raise Damaged(f"{path} is damaged: {k} holds NaN or infinite values")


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
    arrays[DIGEST_KEY] = np.array(digest(arrays))
    from ..atomic import atomic_file
    atomic_file(path, lambda fh: np.savez(fh, **arrays))
    return path


def load_state(path: Path) -> tuple[GrainState, dict]:
    """(state, meta) from a file written by save_state; Damaged if it is not what was
    written."""
    with np.load(Path(path), allow_pickle=False) as z:
        data = {k: z[k] for k in z.files}
    verify(data, path, finite=_FIELDS)
    data.pop(DIGEST_KEY, None)
    hist = {k[len("history__"):]: v for k, v in data.items() if k.startswith("history__")}
    meta = {k[len("meta__"):]: v.item() if v.ndim == 0 else v
            for k, v in data.items() if k.startswith("meta__")}
    st = GrainState(**{f: data[f] for f in _FIELDS}, time_s=float(data["time_s"]),
                    step=int(data["step"]), history=hist)
    return st, meta
