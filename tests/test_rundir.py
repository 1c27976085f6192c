"""Run directory: atomic writes, confinement, tables with units."""
from __future__ import annotations

import json
import os

import numpy as np
import pytest

from harness.errors import SceneError
from harness.output import rundir as rdmod
from harness.output.rundir import RunDir, read_table


def test_atomic_write_leaves_old_file_on_crash(tmp_path, monkeypatch):
    rd = RunDir(tmp_path / "r")
    rd.write_json("summary.json", {"converged": True, "flux_kg_per_m_s": 0.1})

    def boom(*a, **k):
        raise OSError("disk full (simulated)")
    monkeypatch.setattr(rdmod.os, "replace", boom)
    with pytest.raises(OSError, match="simulated"):
        rd.write_json("summary.json", {"converged": False})
    monkeypatch.undo()
    assert json.loads((rd.path / "summary.json").read_text())["converged"] is True
    leftovers = [p for p in os.listdir(rd.path) if p.endswith(".tmp")]
    assert leftovers == []


def test_paths_are_confined(tmp_path):
    rd = RunDir(tmp_path / "r")
    with pytest.raises(SceneError, match="leaves the run directory"):
        rd.file("../escape.txt")
    with pytest.raises(SceneError, match="leaves the run directory"):
        rd.write_text("/etc/passwd_copy", "x")


def test_force_allows_reuse(tmp_path):
    out = tmp_path / "r"
    RunDir(out).write_text("a.txt", "1")
    with pytest.raises(SceneError, match="not empty"):
        RunDir(out)
    RunDir(out, force=True)
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(SceneError, match="not a directory"):
        RunDir(f)


def test_table_round_trip_with_units(tmp_path):
    rd = RunDir(tmp_path / "r")
    y = np.array([0.1, 0.2, 0.3])
    u = np.array([1.0, np.nan, 3.0])
    rd.write_table("t.csv", {"y_m": y, "U": u}, {"y_m": "m", "U": "m/s"})
    back = read_table(rd.path / "t.csv")
    assert np.array_equal(back["y_m"], y)
    assert np.isnan(back["U"][1]) and back["U"][2] == 3.0
    units = json.loads((rd.path / "columns.json").read_text())
    assert units["t.csv"] == {"y_m": "m", "U": "m/s"}
    with pytest.raises(ValueError, match="no unit"):
        rd.write_table("u.csv", {"a": y}, {})
    # NaN never reaches JSON
    rd.write_json("s.json", {"x": float("nan")})
    assert json.loads((rd.path / "s.json").read_text())["x"] is None
