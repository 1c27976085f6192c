"""Batch use (issue 10): machine profiles, recorded command lines, MPI ranks."""
from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from reference import REFERENCE_SCENE, exit_code_of
from harness import launch
from harness.backends import launcher_keys, parallel_options
from harness.cli import main
from harness.errors import SceneError
from harness.machine import Machine, load_machine


def _profile(tmp_path, text: str) -> Path:
    p = tmp_path / "machine.toml"
    p.write_text(text)
    return p


def test_a_cluster_profile_gives_its_launchers(tmp_path):
    m = load_machine(_profile(tmp_path, """
name = "cluster"
np = 4
[openfoam]
launcher = ["srun", "--mpi=pmix"]
np_flag = "-n"
[lammps]
launcher = ["srun", "--mpi=pmi2"]
np_flag = "-n"
"""))
    assert m.name == "cluster" and m.np == 4
    # each backend gets its own table's launcher, through its registry entry (what a run
    # passes to the constructors; harness.launch.run wraps the command with them)
    wind_kw, dem_kw, applies = parallel_options("openfoam", "lammps", 4, m)
    assert wind_kw == dict(ranks=4, launcher=("srun", "--mpi=pmix"), np_flag="-n")
    assert dem_kw == dict(mode="standalone", ranks=4, launcher=("srun", "--mpi=pmi2"),
                          np_flag="-n")
    assert applies == ["openfoam", "lammps"]
    assert parallel_options("native", "native", 4, m) == ({}, {}, [])
    rec = m.record(4, ["openfoam"])
    assert rec["openfoam_launcher"] == ["srun", "--mpi=pmix", "-n"]
    assert rec["lammps_launcher"] == ["srun", "--mpi=pmi2", "-n"]
    assert rec["profile"].endswith("machine.toml")


def test_no_profile_is_local_mpirun(monkeypatch):
    monkeypatch.delenv("SANDFLOW_MACHINE", raising=False)
    m = load_machine(None)
    assert m == Machine() and m.launcher("openfoam").command[0] == "mpirun" and m.np == 1
    assert set(m.launchers) == set(launcher_keys()) == {"openfoam", "lammps"}


@pytest.mark.parametrize("text, field", [
    ("np = 0", "np"),
    ("np = 1.5", "np"),
    ('[openfoam]\nlauncher = "mpirun"', "openfoam.launcher"),
    ('[lammps]\nlauncher = []', "lammps.launcher"),
    ('[openfoam]\nnp_flag = "n"', "openfoam.np_flag"),
    ('[openfoam]\nranks = 2', "openfoam.ranks"),
    ('cores = 2', "cores"),
])
def test_bad_profiles_are_refused_naming_the_field(tmp_path, text, field):
    with pytest.raises(SceneError) as err:
        load_machine(_profile(tmp_path, text))
    assert err.value.field == field


def test_bad_profile_or_rank_count_exits_2_before_anything_runs(tmp_path, capsys):
    bad = _profile(tmp_path, "np = -1")
    out = tmp_path / "run"
    assert main(["run", "quick", "--out", str(out), "--machine", str(bad), "--quiet"]) == 2
    assert "np = -1" in capsys.readouterr().err and not out.exists()
    assert main(["run", "quick", "--out", str(out), "--np", "0", "--quiet"]) == 2
    assert "--np 0" in capsys.readouterr().err and not out.exists()
    assert main(["run", "quick", "--out", str(out), "--machine", str(tmp_path / "nope.toml"),
                 "--quiet"]) == 2
    assert "cannot read" in capsys.readouterr().err


def test_every_command_is_recorded_and_the_record_reruns(tmp_path):
    case = tmp_path / "case"
    case.mkdir()
    env = dict(launch.os.environ, SANDFLOW_TEST_VAR="a b")
    log = launch.run(["sh", "-c", 'echo "$SANDFLOW_TEST_VAR" > out.txt; echo done'],
                     cwd=case, env=env, solver="test", log_name="first")
    launch.run(["ls"], cwd=case, env=env, solver="test")
    script = (case / launch.COMMANDS_FILE).read_text().splitlines()
    body = [line for line in script if not line.startswith("#") and line.strip()]
    assert body[:2] == ["set -e", 'cd "$(dirname "$0")"']
    assert body[2].startswith("SANDFLOW_TEST_VAR='a b' ") and body[2].endswith("> log.first 2>&1")
    assert body[3].endswith("ls > log.ls 2>&1") and len(body) == 4
    (case / "out.txt").unlink()
    log.unlink()
    subprocess.run(["sh", str(case / launch.COMMANDS_FILE)], check=True, cwd=tmp_path)
    assert (case / "out.txt").read_text() == "a b\n" and "done" in log.read_text()


@pytest.mark.openfoam
def test_openfoam_two_ranks_recorded_and_rerunnable_by_hand(tmp_path):
    """--np 2: decomposePar + mpirun -np 2 simpleFoam -parallel; the run directory records
    the launcher and ranks, and the case's commands.sh reproduces the solve by hand."""
    out = tmp_path / "run"
    assert main(["run", str(REFERENCE_SCENE), "--set", "bed.grains=0", "--fluid", "openfoam",
                 "--np", "2", "--out", str(out), "--quiet"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    par = summary["parallel"]
    assert par["np"] == 2 and par["applies_to"] == ["openfoam"]
    # no --allow-run-as-root: other launchers reject it; Open MPI reads OMPI_ALLOW_RUN_AS_ROOT
    assert par["openfoam_launcher"] == ["mpirun", "-np"]
    assert json.loads((out / "stages" / "machine.json").read_text()) == par
    # a 2-rank solve of a small column is slower than serial: the run says so
    assert "cells per rank the openfoam wind's parallel solve costs more" in (
        out / "logs" / "run.log").read_text()
    case = out / "stages" / "iter_00" / "wind"
    assert (case / "processor0").is_dir() and (case / "processor1").is_dir()
    commands = (case / launch.COMMANDS_FILE).read_text()
    assert "decomposePar" in commands and "reconstructPar" in commands
    assert " -np 2 " in commands and "simpleFoam -parallel > log.simpleFoam" in commands
    # by hand: a copy of the case, then its commands.sh (it replays in copy/replay/)
    copy = tmp_path / "by_hand"
    shutil.copytree(case, copy)
    subprocess.run(["sh", str(copy / launch.COMMANDS_FILE)], check=True, timeout=600)
    from harness.wind.openfoam.solver import REPLAY_DIR, _latest_time_dir, _read_field
    a = _read_field(_latest_time_dir(case) / "U")[:, 0]
    b = _read_field(_latest_time_dir(copy / REPLAY_DIR) / "U")[:, 0]
    assert np.max(np.abs(a - b)) <= 1e-12 * np.max(np.abs(a))


@pytest.mark.lammps
def test_lammps_two_ranks_recorded_and_commands_kept(tmp_path):
    """--dem lammps --np 2: the standalone lmp under the profile's launcher (the mpich
    wheel's mpirun), recorded in summary.json and in the stage's commands.sh."""
    sets = [a for s in ["coupling.mode=alternating", "bed.grains=120", "dem.settle_time=0.02",
                        "dem.check_interval=0.005",
                        "dem.max_time=0.01", "coupling.max_iterations=1", "coupling.window=1"]
            for a in ("--set", s)]
    out = tmp_path / "run"
    assert main(["run", "quick", "--dem", "lammps", "--np", "2", "--out", str(out),
                 "--quiet", *sets]) == exit_code_of(out)
    summary = json.loads((out / "summary.json").read_text())
    par = summary["parallel"]
    assert par["np"] == 2 and par["applies_to"] == ["lammps"]
    assert par["lammps_launcher"] == ["mpirun", "-np"]
    assert summary["versions"].get("lammps_mode") == "standalone"
    # one LAMMPS session serves the whole run: its directory is the bed stage's
    commands = (out / "stages" / "iter_00" / "dem" / "lammps" / launch.COMMANDS_FILE).read_text()
    lines = [line for line in commands.splitlines() if "lmp" in line and "-in" in line]
    assert lines and all(" -np 2 " in line for line in lines)
    assert "continuing from the restart" in commands
    from harness.grains import lammps_env
    assert f"{lammps_env.mpirun_executable()} -np 2 " in lines[0]   # the wheel's MPICH
    # issue 19: every interval keeps its input and log, so the script replays the session
    session = out / "stages" / "iter_00" / "dem" / "lammps"
    for i, line in enumerate(lines, start=1):
        for name in (f"input.{i:04d}.lammps", f"log.{i:04d}.lammps", f"stdout.{i:04d}.lammps"):
            assert name in line and (session / name).is_file(), (name, line)
    assert len(lines) >= 2 and not (session / "input.lammps").exists()
