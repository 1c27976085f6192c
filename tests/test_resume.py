"""`sandflow run --resume`: a native `quick` run killed (SIGKILL) during a DEM stage
continues from its last finished coupling iteration and ends bit-identical to an
uninterrupted run; what finished is not recomputed; bad resumes are refused (exit 2)."""
from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from reference import exit_code_of
from harness.errors import NO_RESULT_EXIT
from harness.cli import main

pytestmark = pytest.mark.slow

# a third of quick's slab (200 grains, 1.2 cm): each DEM stage still takes a few seconds,
# long enough to be killed inside, at a third of the cost
SETS = ["--set", "coupling.mode=alternating", "--set", "coupling.max_iterations=6",
        "--set", "coupling.window=2", "--set", "bed.grains=200"]
KILL_AFTER = 3          # kill while iteration KILL_AFTER + 1 runs its DEM stage
REPO = Path(__file__).resolve().parents[1]


def _numbers(summary: dict) -> dict:
    return {k: summary[k] for k in ("flux_kg_per_m_s", "u_star_m_per_s", "coupling_iterations",
                                    "converged", "reason", "wind", "grains")}


@pytest.fixture(scope="module")
def straight(tmp_path_factory):
    out = tmp_path_factory.mktemp("straight") / "run"
    assert main(["run", "quick", "--out", str(out), "--quiet", *SETS]) == exit_code_of(out)
    return out


@pytest.fixture(scope="module")
def killed(tmp_path_factory):
    """A run SIGKILLed during the DEM stage of iteration KILL_AFTER + 1."""
    out = tmp_path_factory.mktemp("killed") / "run"
    marker = out / "stages" / f"iter_{KILL_AFTER:02d}" / "done.json"
    proc = subprocess.Popen([sys.executable, "-m", "harness", "run", "quick", "--out", str(out),
                             "--quiet", *SETS], cwd=REPO, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 120
        while not marker.exists():
            assert proc.poll() is None, proc.stderr.read().decode()
            assert time.monotonic() < deadline, "the run never finished iteration 3"
            time.sleep(0.02)
        time.sleep(0.5)    # a stage takes ~5 s: now inside the next DEM stage
        assert proc.poll() is None, "the run ended before it could be killed"
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == -signal.SIGKILL
    assert not (out / "summary.json").exists()
    assert not (out / "stages" / f"iter_{KILL_AFTER + 1:02d}" / "done.json").exists()
    return out


@pytest.fixture(scope="module")
def resumed(killed):
    before = {p: p.stat().st_mtime_ns for i in range(1, KILL_AFTER + 1)
              for p in (killed / "stages" / f"iter_{i:02d}").rglob("*") if p.is_file()}
    assert main(["run", "quick", "--out", str(killed), "--quiet", "--resume", *SETS]) == exit_code_of(killed)
    return killed, before


def test_resumed_run_equals_the_uninterrupted_one(straight, resumed):
    out, _ = resumed
    a = json.loads((straight / "summary.json").read_text())
    b = json.loads((out / "summary.json").read_text())
    assert a["coupling_iterations"] == 6
    assert _numbers(b) == _numbers(a)
    for name in ("wind_profile.csv", "grain_profile.csv", "columns.json", "scene.toml"):
        assert (out / name).read_bytes() == (straight / name).read_bytes(), name
    # the DEM's last state too: same positions, velocities and contact history, bit for bit
    assert ((out / "stages/iter_06/dem/dem_state.npz").read_bytes()
            == (straight / "stages/iter_06/dem/dem_state.npz").read_bytes())
    hist_a = (straight / "history.csv").read_text().splitlines()
    hist_b = (out / "history.csv").read_text().splitlines()
    assert len(hist_b) == len(hist_a) == 8
    strip = lambda line: line.rsplit(",", 1)[0]     # the last column is the wall time
    assert [strip(r) for r in hist_b] == [strip(r) for r in hist_a]


def test_a_resumed_run_counts_both_segments_and_keeps_both_logs(resumed):
    """Issue 20, point 8: a resumed summary's wall_time_s counted only the last segment.
    The killed segment counts up to its last finished iteration (stages/segments.json)."""
    out, _ = resumed
    s = json.loads((out / "summary.json").read_text())
    segs = s["segments"]
    assert len(segs) == 2 and segs[0]["wall_s"] > 1.0 and segs[1]["wall_s"] > 0, segs
    assert s["wall_time_s"] == pytest.approx(sum(g["wall_s"] for g in segs))
    assert s["cpu_time_s"] == pytest.approx(sum(g["cpu_s"] for g in segs))
    log = (out / "logs" / "run.log").read_text()
    assert log.count(f"sandflow run 'quick' -> {out}") == 2 and "resuming" in log


def test_finished_iterations_are_not_recomputed(resumed):
    out, before = resumed
    after = {p: p.stat().st_mtime_ns for p in before}
    assert before and after == before


def test_resume_of_a_finished_run_does_nothing(straight, capsys):
    summary = straight / "summary.json"
    stamp = summary.stat().st_mtime_ns
    assert main(["run", "quick", "--out", str(straight), "--resume", *SETS]) == exit_code_of(straight)
    assert "already finished" in capsys.readouterr().err
    assert summary.stat().st_mtime_ns == stamp


def test_resume_without_a_run_directory_is_bad_input(tmp_path, capsys):
    assert main(["run", "quick", "--out", str(tmp_path), "--resume", "--quiet"]) == 2
    assert "no scene.toml" in capsys.readouterr().err


def test_resume_with_other_overrides_is_refused(straight, capsys):
    rc = main(["run", "quick", "--out", str(straight), "--resume", "--quiet",
               "--set", "coupling.max_iterations=7", "--set", "coupling.window=2"])
    assert rc == 2
    assert "differ" in capsys.readouterr().err


def _interrupted_copy(straight, tmp_path):
    """A copy of the finished run without its summary: what a kill after iteration 6
    leaves, so --resume reads the checkpoints."""
    import shutil
    out = tmp_path / "copy"
    shutil.copytree(straight, out)
    (out / "summary.json").unlink()
    return out


def test_checkpoints_are_data_not_pickles(straight):
    folder = straight / "stages" / "iter_03"
    assert (folder / "checkpoint.npz").is_file() and (folder / "checkpoint.json").is_file()
    assert not list(straight.rglob("*.pkl"))
    import numpy as np
    with np.load(folder / "checkpoint.npz", allow_pickle=False) as z:
        assert all(z[k].dtype != object for k in z.files)


def test_a_damaged_checkpoint_is_refused(straight, tmp_path, capsys):
    out = _interrupted_copy(straight, tmp_path)
    npz = out / "stages" / "iter_04" / "checkpoint.npz"
    npz.write_bytes(npz.read_bytes()[:100])            # truncated
    assert main(["run", "quick", "--out", str(out), "--resume", "--quiet", *SETS]) == 2
    err = capsys.readouterr().err
    assert "iter_04" in err and "cannot be read" in err


def test_a_checkpoint_of_another_run_is_refused(straight, tmp_path, capsys):
    """A checkpoint planted from a run with another scene (seed 2) is not trusted."""
    out = _interrupted_copy(straight, tmp_path)
    other = tmp_path / "other"
    assert main(["run", "quick", "--out", str(other), "--quiet", *SETS,
                 "--set", "coupling.max_iterations=2", "--set", "bed.seed=2"]) == exit_code_of(other)
    # the whole set, its digest too: a consistent checkpoint, only not this run's
    for name in ("checkpoint.npz", "checkpoint.json", "checkpoint.sha256", "done.json"):
        (out / "stages" / "iter_02" / name).write_bytes(
            (other / "stages" / "iter_02" / name).read_bytes())
    assert main(["run", "quick", "--out", str(out), "--resume", "--quiet", *SETS]) == 2
    assert "written by another run" in capsys.readouterr().err


@pytest.mark.slow
def test_a_run_killed_at_a_random_moment_resumes_to_the_same_result(straight, tmp_path):
    """Issue 20: a fault at a random point, not only during one chosen stage. SIGINT or
    SIGKILL at a time drawn uniformly over 15-95 % of the uninterrupted run's wall time
    (the seed is in the message: set SANDFLOW_KILL_SEED to repeat it), then
    --resume: the same numbers and profiles as the uninterrupted run, bit for bit."""
    import os
    import random
    from killing import run_until
    seed = int(os.environ.get("SANDFLOW_KILL_SEED", random.SystemRandom().randrange(10**6)))
    rng = random.Random(seed)
    wall = json.loads((straight / "summary.json").read_text())["wall_time_s"]
    at = rng.uniform(0.15, 0.95) * wall
    sig = rng.choice([signal.SIGINT, signal.SIGKILL])
    out = tmp_path / "run"
    args = ["run", "quick", "--out", str(out), "--quiet", *SETS]
    t0 = time.monotonic()
    rc, err = run_until(args, lambda: time.monotonic() - t0 >= at, sig, timeout_s=600,
                        may_finish=True)
    where = f"seed {seed}: {signal.Signals(sig).name} after {at:.1f} s of {wall:.1f} s"
    if rc in (0, NO_RESULT_EXIT):
        pytest.skip(f"{where}: the run finished before the signal (a less loaded machine)")
    assert rc in (-signal.SIGKILL, 130, -signal.SIGINT), (where, rc, err[-2000:])
    if (out / "summary.json").exists() and json.loads((out / "summary.json").read_text())[
            "converged"] is not False:
        pytest.skip(f"{where}: the run had finished before the signal")
    assert main([*args, "--resume"]) == exit_code_of(out), where
    a = json.loads((straight / "summary.json").read_text())
    b = json.loads((out / "summary.json").read_text())
    assert _numbers(b) == _numbers(a), where
    for name in ("wind_profile.csv", "grain_profile.csv"):
        assert (out / name).read_bytes() == (straight / name).read_bytes(), (where, name)
