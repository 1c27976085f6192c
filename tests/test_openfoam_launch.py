"""harness.launch: argument lists, one log per command, failures as SolverError."""
from __future__ import annotations

import sys

import pytest

from harness import launch
from harness.errors import SolverError


def test_command_output_goes_to_its_log(tmp_path):
    log = launch.run([sys.executable, "-c", "print('hello; $HOME')"], cwd=tmp_path,
                     env=launch.openfoam_environment(), solver="t", log_name="greet")
    assert log == tmp_path / "log.greet"
    assert "hello; $HOME" in log.read_text()        # no shell: nothing expanded


def test_environment_names_the_openfoam_tree(monkeypatch):
    monkeypatch.delenv("WM_PROJECT_DIR", raising=False)
    env = launch.openfoam_environment()
    assert env["WM_PROJECT_DIR"] == str(launch.OPENFOAM_PROJECT_DIR)
    monkeypatch.setenv("WM_PROJECT_DIR", "/nonexistent")    # not an OpenFOAM tree: ignored
    assert launch.openfoam_environment()["WM_PROJECT_DIR"] == str(launch.OPENFOAM_PROJECT_DIR)


def test_failure_names_command_status_directory_and_log_tail(tmp_path):
    code = "import sys; print('line one'); print('the last words'); sys.exit(4)"
    with pytest.raises(SolverError) as info:
        launch.run([sys.executable, "-c", code], cwd=tmp_path, env={}, solver="demo",
                   log_name="demo")
    err = info.value
    assert err.exit_code == 3 and err.returncode == 4 and err.directory == tmp_path
    assert "exit status 4" in str(err) and "the last words" in str(err)
    assert (tmp_path / "log.demo").is_file()


def test_missing_executable_is_a_solver_error(tmp_path):
    with pytest.raises(SolverError, match="not found"):
        launch.run(["no-such-code-anywhere"], cwd=tmp_path, env={}, solver="x")


def test_parallel_wraps_in_the_launcher(tmp_path):
    fake = tmp_path / "fakempirun"
    fake.write_text("#!/bin/sh\necho launched \"$@\"\n")
    fake.chmod(0o755)
    log = launch.run([sys.executable, "-c", "pass"], cwd=tmp_path, env={}, solver="x",
                     nprocs=3, launcher=(str(fake), "--flag"), parallel_flag="-parallel",
                     log_name="par")
    out = log.read_text()
    assert "launched --flag -np 3" in out and out.rstrip().endswith("-parallel")
