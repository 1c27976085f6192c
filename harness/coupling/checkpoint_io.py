"""Checkpoints as data: NumPy arrays in an .npz and everything else as JSON, never pickles.

``pack`` turns a record (dicts, lists, numbers, strings, arrays and the project's data
classes: GrainState, GrainStatistics, GrainStageResult, GrainSources, WindProfile,
Column) into a JSON tree plus a dict of arrays; ``unpack`` rebuilds it, and knows only
the classes listed in TYPES, so a planted file can name no other code to run. Floats go
through JSON's repr (exact), arrays through .npz (exact), so a record round-trips bit for
bit. ``write`` and ``read`` put the pair on disk (arrays first, the JSON last, both
atomically); ``read`` opens the .npz with allow_pickle=False and turns any damage into a
SceneError (exit 2) that names the file.
"""
from __future__ import annotations

import dataclasses
import json
import math
import zipfile
from pathlib import Path

import numpy as np

from ..atomic import atomic_file
from ..errors import SceneError
from ..grains.base import GrainState, GrainStageResult, GrainStatistics
from ..grains.state_io import digest
from ..wind.base import GrainSources, WindProfile
from ..wind.grid import Column

TYPES = {cls.__name__: cls for cls in (GrainState, GrainStatistics, GrainStageResult,
                                       GrainSources, WindProfile, Column)}


def pack(obj, arrays: dict, path: str = "r"):
    """The JSON tree of ``obj``; its arrays go into ``arrays`` under unique keys."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        name = type(obj).__name__
        if name not in TYPES:
            raise TypeError(f"checkpoint: cannot store a {name}")
        return {"__dc__": name, "f": {f.name: pack(getattr(obj, f.name), arrays,
                                                   f"{path}.{f.name}")
                                      for f in dataclasses.fields(obj)}}
    if isinstance(obj, np.ndarray):
        key = f"a{len(arrays)}"
        arrays[key] = obj
        return {"__nd__": key}
    if isinstance(obj, np.generic):
        return pack(obj.item(), arrays, path)
    if isinstance(obj, dict):
        return {"__map__": [[str(k), pack(v, arrays, f"{path}.{k}")] for k, v in obj.items()]}
    if isinstance(obj, (list, tuple)):
        return {"__seq__": [pack(v, arrays, f"{path}[{i}]") for i, v in enumerate(obj)],
                "tuple": isinstance(obj, tuple)}
    if isinstance(obj, float) and not math.isfinite(obj):
        return {"__float__": repr(obj)}
    if obj is None or isinstance(obj, (bool, int, float, str)):
        return obj
    raise TypeError(f"checkpoint: cannot store {type(obj).__name__} at {path}")


def unpack(tree, arrays: dict):
    if isinstance(tree, dict):
        if "__dc__" in tree:
            cls = TYPES.get(tree["__dc__"])
            if cls is None:
                raise ValueError(f"unknown record type {tree['__dc__']!r}")
            return cls(**{k: unpack(v, arrays) for k, v in tree["f"].items()})
        if "__nd__" in tree:
            return np.array(arrays[tree["__nd__"]])
        if "__map__" in tree:
            return {k: unpack(v, arrays) for k, v in tree["__map__"]}
        if "__seq__" in tree:
            seq = [unpack(v, arrays) for v in tree["__seq__"]]
            return tuple(seq) if tree.get("tuple") else seq
        if "__float__" in tree:
            return float(tree["__float__"])
        raise ValueError("malformed record")
    return tree




def write(folder: Path, stem: str, record) -> tuple[Path, Path]:
    """folder/stem.npz (the arrays) then folder/stem.json (the tree)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    arrays: dict = {}
    tree = pack(record, arrays)
    npz, js = folder / f"{stem}.npz", folder / f"{stem}.json"
    text = json.dumps(tree)
    atomic_file(npz, lambda fh: np.savez(fh, **arrays))
    atomic_file(js, lambda fh: fh.write(text.encode()))
    # written last: the digest of both, so an edit to either (or a pair torn by a kill
    # between the two replaces) is seen on --resume
    sha = folder / f"{stem}.sha256"
    atomic_file(sha, lambda fh: fh.write(digest(arrays, text).encode()))
    return npz, js


def read(folder: Path, stem: str):
    """The record written by ``write``; a missing, truncated or foreign file is exit 2."""
    folder = Path(folder)
    npz, js = folder / f"{stem}.npz", folder / f"{stem}.json"
    sha = folder / f"{stem}.sha256"
    try:
        text = js.read_text()
        tree = json.loads(text)
        with np.load(npz, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
        if sha.is_file() and sha.read_text().strip() != digest(arrays, text):
            raise SceneError(f"checkpoint {npz} / {js.name} is damaged: its contents do not "
                             f"match the digest {sha.name} written with them; not continued "
                             "from. Rerun without --resume (or with --force)", "--resume",
                             str(js))
        return unpack(tree, arrays)
    except (OSError, ValueError, KeyError, TypeError, EOFError, zipfile.BadZipFile) as exc:
        raise SceneError(f"checkpoint {npz} / {js.name} cannot be read ({exc}): the run "
                         "directory is damaged; rerun without --resume (or --force)",
                         "--resume", str(npz)) from None
