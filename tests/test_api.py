"""The Python interface: docs/api.md's session runs as written, and open_batch reads a
sweep directory."""
from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np
import pytest

import harness
from harness.errors import SceneError

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_the_documented_session_runs(tmp_path, monkeypatch):
    text = (ROOT / "docs" / "api.md").read_text()
    code = re.search(r"```python\n(.*?)```", text, re.S).group(1)
    monkeypatch.chdir(tmp_path)
    env = {}
    exec(compile(code, "docs/api.md", "exec"), env)
    r = env["r"]
    assert r.summary["coupling_iterations"] == 2 and not r.converged
    assert r.flux_kg_per_m_s > 0 and np.isfinite(r.flux_kg_per_m_s)
    assert len(env["U"]) == len(env["y"]) and np.all(np.diff(env["y"]) > 0)
    assert r.units["wind_profile.csv"]["U"] == "m/s"
    assert "fig1_wind" in r.figures and r.figures["fig1_wind"].is_file()
    # the history's row 0 is the clear-air wind (docs/api.md), then one row per iteration
    h = r.history["flux_kg_per_m_s"]
    assert len(h) == 3 and np.isnan(h[0]) and np.all(np.isfinite(h[1:]))
    from matplotlib.figure import Figure
    fig = env["fig"]
    assert isinstance(fig, Figure) and fig.get_size_inches()[0] > 1
    with pytest.raises(SceneError, match="no figure 'nope'"):
        r.figure("nope")
    # a second call with the same keys is the same run (the API is the command line)
    again = harness.run("quick", out="runs/api_quick", force=True,
                        **{"coupling.mode": "alternating", "coupling.max_iterations": 2,
                           "bed.seed": 3})
    assert again.flux_kg_per_m_s == r.flux_kg_per_m_s


def test_open_batch_reads_a_sweep_and_bad_keys_are_scene_errors(tmp_path):
    out = tmp_path / "sw"
    from harness.cli import main
    assert main(["sweep", "paper", "--out", str(out), "--set", "bed.grains=0",
                 "--set", "wind.u_star=0.4,0.6", "--quiet"]) == 0
    b = harness.open_batch(out)
    assert b.kind == "sweep" and sorted(b.points) == ["wind.u_star=0.4", "wind.u_star=0.6"]
    assert np.allclose(sorted(b.table["wind.u_star"]), [0.4, 0.6])
    assert b.points["wind.u_star=0.4"].grains is None          # wind only
    assert abs(b.points["wind.u_star=0.6"].summary["u_star_m_per_s"] - 0.6) < 0.01
    with pytest.raises(SceneError, match="wind.u_star"):
        harness.run("paper", out=tmp_path / "bad", **{"wind.u_star": float("nan")})
    with pytest.raises(SceneError, match="no summary.json"):
        harness.open_run(tmp_path)
    assert not os.path.exists(tmp_path / "bad")


def test_a_notebook_shows_the_progress_and_a_script_does_not(tmp_path, monkeypatch, capsys):
    """Issue 38, item 4: harness.run was silent by default (124 s with no output); under
    IPython it now shows the progress lines, in a plain script it stays quiet."""
    import harness.api as api
    sets = {"bed.grains": 0, "fluid.cells": 20}          # a wind-only run: seconds
    monkeypatch.setattr(api, "in_notebook", lambda: True)
    harness.run("quick", out=tmp_path / "nb", **sets)
    shown = capsys.readouterr().err
    assert "wind with no sand" in shown
    assert shown.strip() and shown.strip().splitlines()[0] in \
        (tmp_path / "nb" / "logs" / "run.log").read_text()
    monkeypatch.setattr(api, "in_notebook", lambda: False)
    harness.run("quick", out=tmp_path / "script", **sets)
    assert "wind with no sand" not in capsys.readouterr().err
    monkeypatch.undo()
    assert api.in_notebook() is False          # pytest is no IPython session
