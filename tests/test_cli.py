"""The command line: check output, exit codes, refusal to overwrite."""
from __future__ import annotations

import json
import subprocess
import sys

import pytest

from harness.cli import main


def test_check_prints_derived_quantities(capsys):
    for name in ("paper", "quick"):
        assert main(["check", name]) == 0
        out = capsys.readouterr().out
        for label in ("grain mass", "contact time", "stable DEM step", "chosen DEM step",
                      "steps per simulated second", "overlap under the bed's weight",
                      "overlap at impact", "Bagnold threshold u*t", "Kawamura flux",
                      "cost, worst case"):
            assert label in out, (name, label)


def test_check_json_and_set(capsys):
    assert main(["check", "quick", "--json", "--set", "contact.stiffness=600"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["kn_n_per_m"] == 600.0
    assert rep["time_step_s"] < rep["stable_time_step_s"]


@pytest.mark.parametrize("argv", [
    ["check", "quick", "--set", "wind.u_stat=1"],
    ["check", "quick", "--set", "dem.steps_per_contact=1.5"],
    ["check", "no_such_scene"],
    ["check"],
    ["frobnicate"],
    ["run", "quick"],  # --out missing
])
def test_bad_input_exits_2_without_traceback(argv, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and "error" in err


def test_unknown_backend_is_bad_input(tmp_path, capsys):
    assert main(["run", "quick", "--out", str(tmp_path / "r"), "--fluid", "bogus"]) == 2
    assert "unknown backend" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()  # nothing created for a refused run


def test_non_empty_run_directory_is_refused(tmp_path, capsys):
    out = tmp_path / "run"
    out.mkdir()
    (out / "precious.txt").write_text("keep me")
    rc = main(["run", "quick", "--out", str(out), "--set", "bed.grains=0"])
    assert rc == 2
    assert "not empty" in capsys.readouterr().err
    assert (out / "precious.txt").read_text() == "keep me"


def test_python_dash_m_entry_point():
    p = subprocess.run([sys.executable, "-m", "harness", "check", "quick", "--set",
                        "bed.grains=-1"], capture_output=True, text=True)
    assert p.returncode == 2
    assert "bed.grains = -1" in p.stderr and "Traceback" not in p.stderr
