"""The run directory: never silently overwritten, written atomically, explains itself.

Layout: scene.toml (resolved scene), summary.json, wind_profile.csv, grain_profile.csv,
history.csv, columns.json (the unit of every CSV column), logs/, figures/, stages/.
"""
from __future__ import annotations

import csv
import io
import json
import math
import os
import re
from pathlib import Path

import numpy as np

# the atomic writes live in harness/atomic.py; their names are this module's API too
from ..atomic import atomic_file, atomic_write_bytes, atomic_write_text  # noqa: F401
from ..errors import SceneError




def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, np.ndarray):
        return [_jsonable(v) for v in obj.tolist()]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None  # JSON has no NaN; null means "undefined here"
    if isinstance(obj, Path):
        return str(obj)
    return obj


def atomic_write_json(path: Path, data: dict) -> None:
    atomic_write_text(path, json.dumps(_jsonable(data), indent=2, sort_keys=False) + "\n")


def table_text(columns: dict[str, np.ndarray]) -> str:
    """A plain CSV: one header row, one row per entry; NaN written as empty."""
    names = list(columns)
    arrays = [np.asarray(columns[n]) for n in names]
    n = len(arrays[0]) if arrays else 0
    for name, a in zip(names, arrays):
        if len(a) != n:
            raise ValueError(f"column {name} has {len(a)} rows, expected {n}")
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(names)
    for i in range(n):
        row = []
        for a in arrays:
            v = a[i]
            if isinstance(v, (float, np.floating)):
                row.append("" if not math.isfinite(v) else repr(float(v)))
            else:
                row.append(str(v.item() if isinstance(v, np.generic) else v))
        w.writerow(row)
    return buf.getvalue()


def read_table(path: Path) -> dict[str, np.ndarray]:
    """Read a CSV written by ``table_text`` back into float arrays (empty -> NaN)."""
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    names, body = rows[0], rows[1:]
    out = {}
    for j, name in enumerate(names):
        vals = [r[j] for r in body]
        try:
            out[name] = np.array([float(v) if v != "" else np.nan for v in vals])
        except ValueError:
            out[name] = np.array(vals)
    return out


MARK_FILE = ".sandflow-run.json"   # written first into every run directory
LOCK_FILE = ".sandflow-lock"       # held by the one process writing the directory


#: the temporary file atomic_write_bytes makes beside NAME (tempfile.mkstemp's random part)
_TEMP_NAME = re.compile(r"^\.(.+)\.[A-Za-z0-9_]{6,}\.tmp$")


class RunDir:
    """A run directory. A non-empty existing directory is refused unless ``force``, and
    ``force`` clears only a directory that holds nothing but what sandflow writes."""

    #: any of these at the top of a directory makes it a sandflow run directory
    MARKERS = (MARK_FILE, "scene.toml", "summary.json", "check.json", "stages")
    #: every name sandflow writes at the top of a run directory: --force removes these
    #: and nothing else
    OWN = frozenset({MARK_FILE, LOCK_FILE, "scene.toml", "check.json", "summary.json",
                     "history.csv", "wind_profile.csv", "grain_profile.csv", "columns.json",
                     "logs", "figures", "stages", "state", "vtk", "reruns", "README.txt",
                     "cost.json"})
    #: what does not make a directory "not empty": the lock of the process about to write it
    _IGNORED = frozenset({LOCK_FILE})

    def __init__(self, path: str | Path, force: bool = False, empty: bool = False,
                 identity: str | None = None, version: str | None = None):
        """``empty``: remove what a run directory holds first (``--force``: nothing of an
        earlier run is left beside the new one; only what sandflow wrote, see check).
        ``identity``, ``version``: the run's and sandflow's, written into the directory's
        marker first."""
        self.path = self.check(path, force)
        if empty and self.path.is_dir():
            import shutil
            for child in self.path.iterdir():
                if child.name in self._IGNORED:
                    continue
                if child.is_dir() and not child.is_symlink():
                    shutil.rmtree(child)
                else:
                    child.unlink()
        self.path.mkdir(parents=True, exist_ok=True)
        if empty or not (self.path / MARK_FILE).is_file():
            import time
            atomic_write_json(self.path / MARK_FILE, {
                "what": "a sandflow run directory (sandflow run --force clears only "
                        "directories holding nothing but what sandflow writes)",
                "sandflow": version, "identity": identity,
                "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())})
        for sub in ("logs", "figures", "stages"):
            (self.path / sub).mkdir(exist_ok=True)
        self.units: dict[str, dict[str, str]] = {}

    @staticmethod
    def owned(name: str) -> bool:
        """Whether a name at the top of a run directory is one sandflow writes: one of OWN,
        or the temporary file of an atomic write of one (``.NAME.XXXXXXXX.tmp``), which a
        run killed mid-write leaves behind."""
        if name in RunDir.OWN:
            return True
        m = _TEMP_NAME.match(name)
        return bool(m) and m.group(1) in RunDir.OWN

    @staticmethod
    def check(path: str | Path, force: bool = False) -> Path:
        """Refuse a path that is a file, or a non-empty directory unless ``force``; with
        ``force``, a directory that holds anything sandflow does not write (nothing is
        deleted then)."""
        p = Path(path).expanduser().resolve()
        long = [part for part in p.parts if len(part.encode()) > 255]
        if long:
            raise SceneError(f"--out: the name {long[0][:40]}... is {len(long[0].encode())} "
                             "bytes long; a file system takes at most 255", "--out",
                             str(path)[:300])
        for parent in p.parents:       # the first existing one must be a directory
            if parent.exists():
                if not parent.is_dir():
                    raise SceneError(f"--out {path}: {parent} is a file, not a directory",
                                     "--out", str(path))
                break
        if p.exists():
            if not p.is_dir():
                raise SceneError(f"--out {path}: exists and is not a directory", "--out", str(path))
            names = sorted(c.name for c in p.iterdir() if c.name not in RunDir._IGNORED)
            if names:
                if not force:
                    raise SceneError(f"--out {path}: directory is not empty; choose another "
                                     "or pass --force to overwrite", "--out", str(path))
                if not any((p / m).exists() for m in RunDir.MARKERS):
                    raise SceneError(f"--out {path}: --force empties the directory first, and "
                                     "this one is not a sandflow run directory (no "
                                     f"{MARK_FILE}, scene.toml, summary.json or stages/): "
                                     "refused, nothing was deleted", "--out", str(path))
                foreign = [n for n in names if not RunDir.owned(n)]
                if foreign:
                    shown = ", ".join(foreign[:5]) + (f" and {len(foreign) - 5} more"
                                                      if len(foreign) > 5 else "")
                    raise SceneError(f"--out {path}: --force empties a run directory of what "
                                     f"sandflow wrote, and this one also holds {shown}, which "
                                     "sandflow did not write: refused, nothing was deleted "
                                     "(move them out, or choose another --out)",
                                     "--out", str(path))
        return p

    def file(self, relative: str | Path) -> Path:
        """A path inside the run directory; anything resolving outside it is refused."""
        p = (self.path / relative).resolve()
        if p != self.path and self.path not in p.parents:
            raise SceneError(f"output path {relative} leaves the run directory", "output",
                             str(relative))
        return p

    def write_text(self, relative: str, text: str) -> Path:
        p = self.file(relative)
        atomic_write_text(p, text)
        return p

    def write_json(self, relative: str, data: dict) -> Path:
        p = self.file(relative)
        atomic_write_json(p, data)
        return p

    def write_table(self, relative: str, columns: dict[str, np.ndarray],
                    units: dict[str, str]) -> Path:
        missing = set(columns) - set(units)
        if missing:
            raise ValueError(f"{relative}: no unit for columns {sorted(missing)}")
        p = self.file(relative)
        atomic_write_text(p, table_text(columns))
        self.units[str(relative)] = {k: units[k] for k in columns}
        atomic_write_json(self.file("columns.json"), self.units)
        return p


class RunLock:
    """One writer per run directory: LOCK_FILE holds the writer's PID, host and start,
    created exclusively. A second run into the directory (--force or --resume while the
    first still writes) is refused (exit 2); a lock left by a process that is gone (same
    host, no such PID) is taken over; one from another host is reported, not broken."""

    def __init__(self, path: str | Path, what: str = "sandflow run"):
        self.dir = Path(path).expanduser().resolve()
        self.file = self.dir / LOCK_FILE
        self.what = what
        self.held = False

    def _mine(self) -> dict:
        import socket
        import time
        return {"pid": os.getpid(), "host": socket.gethostname(), "what": self.what,
                "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}

    def acquire(self) -> "RunLock":
        import socket
        try:
            self.dir.mkdir(parents=True, exist_ok=True)
            probe = self.dir / f".sandflow-write-test.{os.getpid()}"
            probe.write_bytes(b"")
            probe.unlink()
        except OSError as exc:   # read-only, no permission, no space: bad input, not a crash
            raise SceneError(f"--out {self.dir}: cannot be written ({exc.strerror or exc})",
                             "--out", str(self.dir)) from None
        text = json.dumps(self._mine())
        for _ in range(3):
            try:
                fd = os.open(self.file, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                try:
                    other = json.loads(self.file.read_text())
                except (OSError, ValueError):
                    other = {}
                pid, host = other.get("pid"), other.get("host")
                alive = True
                if host == socket.gethostname() and isinstance(pid, int):
                    try:
                        os.kill(pid, 0)
                    except ProcessLookupError:
                        alive = False
                    except PermissionError:
                        alive = True
                if alive:
                    raise SceneError(
                        f"--out {self.dir}: another sandflow process is writing this run "
                        f"directory ({other.get('what', 'a run')}, PID {pid} on {host}, since "
                        f"{other.get('started')}); refused. If it is gone, remove "
                        f"{self.file}", "--out", str(self.dir)) from None
                try:                       # stale: the writer is gone; take it over
                    self.file.unlink()
                except FileNotFoundError:
                    pass
                continue
            with os.fdopen(fd, "w") as fh:
                fh.write(text)
            self.held = True
            return self
        raise SceneError(f"--out {self.dir}: could not take the lock {self.file}", "--out",
                         str(self.dir))

    def release(self) -> None:
        if not self.held:
            return
        try:
            if json.loads(self.file.read_text()).get("pid") == os.getpid():
                self.file.unlink()
        except (OSError, ValueError):
            pass
        self.held = False
