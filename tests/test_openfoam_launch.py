"""harness.launch: argument lists, one log per command, failures as SolverError."""
from __future__ import annotations

import sys

import pytest

from harness import launch
from harness.errors import CommandFailed, SolverError, TimedOut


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
    assert isinstance(err, CommandFailed) and isinstance(err, SolverError)
    assert err.exit_code == 3 and err.returncode == 4 and err.directory == tmp_path
    assert "exit status 4" in str(err) and "the last words" in str(err)
    assert (tmp_path / "log.demo").is_file()


def test_a_killed_command_names_its_signal_and_a_timeout_is_its_own_error(tmp_path):
    """The three ways an external command fails are three exception classes callers can
    act on (issue 21): exit status, killed by a signal, past its time limit."""
    with pytest.raises(CommandFailed) as info:
        launch.run(["sh", "-c", "exit 3"], cwd=tmp_path, env={}, solver="x", log_name="a")
    assert info.value.returncode == 3 and info.value.signal is None
    with pytest.raises(CommandFailed) as info:
        launch.run(["sh", "-c", "kill -9 $$"], cwd=tmp_path, env={}, solver="x", log_name="b")
    assert info.value.signal == 9 and "killed by signal 9" in str(info.value)
    with pytest.raises(TimedOut) as info:
        launch.run(["sleep", "30"], cwd=tmp_path, env={}, solver="x", log_name="c",
                   timeout_s=0.3)
    assert info.value.timeout_s == 0.3 and isinstance(info.value, SolverError)
    assert info.value.exit_code == 3 and info.value.command[-1] == "30"


def test_a_code_with_its_own_log_shows_that_log_on_failure(tmp_path):
    """LAMMPS writes its own log (-log FILE) and its stdout goes elsewhere: the error
    shows the code's log, the stdout file is named as asked."""
    (tmp_path / "own.log").write_text("ERROR: the real reason\n")
    with pytest.raises(CommandFailed) as info:
        launch.run(["sh", "-c", "echo noise; exit 1"], cwd=tmp_path, env={}, solver="x",
                   log_file="stdout.0001.txt", tail_log=tmp_path / "own.log")
    assert "the real reason" in str(info.value)
    assert "noise" in (tmp_path / "stdout.0001.txt").read_text()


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
    # a plain launcher name is looked up in launcher_dir first (LAMMPS: the mpich wheel's)
    (tmp_path / "bin").mkdir()
    (tmp_path / "bin" / "mympirun").write_text("#!/bin/sh\necho from-bin \"$@\"\n")
    (tmp_path / "bin" / "mympirun").chmod(0o755)
    log = launch.run([sys.executable, "-c", "pass"], cwd=tmp_path, env={}, solver="x",
                     nprocs=2, launcher=("mympirun",), np_flag="-n",
                     launcher_dir=tmp_path / "bin", log_name="bin")
    assert "from-bin -n 2" in log.read_text()


def test_a_runaway_under_a_sink_is_retried_with_halved_relaxation(tmp_path, monkeypatch):
    """The OpenFOAM wind's blow-up controller without OpenFOAM: the case's solve is
    replaced by one that raises Runaway (then CommandFailed with a signal, then a plain
    failure). A runaway or a killed solver under a k sink is started again with the k and
    epsilon relaxation halved, the failed attempt's logs kept in attempt_N/; an ordinary
    failure (exit status 1) is not retried."""
    import numpy as np

    from harness.errors import Runaway
    from harness.scene import load
    from harness.wind import openfoam
    from harness.wind.base import GrainSources

    wind = openfoam.OpenFOAMWind(load("quick", ["bed.grains=0"]))
    n = len(wind.column.centers_m)
    beta = np.zeros(n)
    beta[:5] = 50.0                       # 1/s: a drag layer, so k has a sink
    sources = GrainSources(beta, np.zeros(n), np.full(n, 1e-3))
    calls = []

    def fake(self, case, sources, previous, rows, plan, ceiling):
        calls.append((plan.relax_k, plan.relax_epsilon))
        (case / "log.simpleFoam").write_text(f"attempt {len(calls)}\n")
        if len(calls) == 1:
            raise Runaway("k ran away", solver="demo", directory=case)
        if len(calls) == 2:
            raise CommandFailed("killed", command=["simpleFoam"], returncode=-8,
                                log=case / "log.simpleFoam", solver="demo")
        if len(calls) == 3:
            return "solved"
        raise CommandFailed("failed", command=["simpleFoam"], returncode=1,
                            log=case / "log.simpleFoam", solver="demo")

    monkeypatch.setattr(openfoam.OpenFOAMWind, "_iterate_case", fake)
    case = tmp_path / "case"
    assert wind._solve_case(case, sources, None, None) == "solved"
    assert len(calls) == 3
    for (k0, e0), (k1, e1) in zip(calls, calls[1:]):
        assert k1 == pytest.approx(max(k0 / 2, openfoam.foam_case.RELAX_TURBULENCE_MIN))
        assert e1 == pytest.approx(max(e0 / 2, openfoam.foam_case.RELAX_TURBULENCE_MIN))
    assert (case / "attempt_1" / "log.simpleFoam").read_text() == "attempt 1\n"
    assert (case / "attempt_2" / "log.simpleFoam").read_text() == "attempt 2\n"
    calls[:] = [None, None, None]         # the next call fails with exit status 1
    with pytest.raises(CommandFailed):
        wind._solve_case(tmp_path / "case2", sources, None, None)
    assert len(calls) == 4
