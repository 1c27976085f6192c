"""Nothing lost, second pass (issue 39, items 1-3): --force clears only what sandflow
wrote, one writer per run directory, and checkpoints and states whose numbers are
verified (a digest written with them; an edit or a NaN is exit 2 "damaged")."""
from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from reference import TINY_CONCURRENT, exit_code_of
from harness.errors import NO_RESULT_EXIT
from harness.cli import main
from harness.coupling.concurrent import CHECKPOINT_DIR, CHECKPOINT_NPZ, META_KEY
from harness.grains.state_io import DIGEST_KEY
from harness.output.rundir import LOCK_FILE, MARK_FILE

REPO = Path(__file__).resolve().parents[1]
W = ["--set", "bed.grains=0"]          # the reproducer: a wind-only run
TINY = TINY_CONCURRENT + ["coupling.max_time=0.1", "output.figures=false"]


def _sets(items):
    return [a for s in items for a in ("--set", s)]


# ------------------------------------------------------------------ --force

def test_force_refuses_a_directory_holding_files_sandflow_did_not_write(tmp_path, capsys):
    p = tmp_path / "P"
    (p / "stages").mkdir(parents=True)
    (p / "thesis.tex").write_text("x")
    assert main(["run", "quick", "--out", str(p), *W, "--force", "--quiet"]) == 2
    assert (p / "thesis.tex").read_text() == "x"
    err = capsys.readouterr().err
    assert "thesis.tex" in err and "nothing was deleted" in err


def test_force_refuses_a_foreign_file_in_a_marked_run_directory(tmp_path, capsys):
    p = tmp_path / "run"
    assert main(["run", "quick", "--out", str(p), *W, "--quiet"]) == 0
    assert json.loads((p / MARK_FILE).read_text())["identity"]
    (p / "notes.md").write_text("mine")
    assert main(["run", "quick", "--out", str(p), *W, "--force", "--quiet"]) == 2
    assert (p / "notes.md").read_text() == "mine" and (p / "summary.json").is_file()
    (p / "notes.md").unlink()
    (p / "figures" / "old.png").write_text("stale")      # inside sandflow's own folders
    assert main(["run", "quick", "--out", str(p), *W, "--force", "--quiet"]) == 0
    assert not (p / "figures" / "old.png").exists()
    assert not (p / LOCK_FILE).exists()


# ------------------------------------------------------------------ one writer

def _start(out: Path, sets: list[str]) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "harness", "run", "quick", "--out",
                             str(out), "--quiet", *sets], cwd=REPO,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def test_a_second_writer_is_refused_and_a_stale_lock_taken_over(tmp_path, capsys):
    out = tmp_path / "busy"
    sets = _sets(TINY[:-2] + ["coupling.max_time=3", "output.figures=false"])
    first = _start(out, sets)
    try:
        ck = out / CHECKPOINT_DIR / "checkpoint.json"
        deadline = time.monotonic() + 120
        while not ck.exists():
            assert first.poll() is None, first.stderr.read().decode()
            assert time.monotonic() < deadline
            time.sleep(0.05)
        lock = json.loads((out / LOCK_FILE).read_text())
        assert lock["pid"] == first.pid
        assert main(["run", "quick", "--out", str(out), "--force", "--quiet", *sets]) == 2
        assert f"PID {first.pid}" in capsys.readouterr().err
        assert main(["run", "quick", "--out", str(out), "--resume", "--quiet", *sets]) == 2
        assert "another sandflow process" in capsys.readouterr().err
        first.send_signal(signal.SIGKILL)          # gone without releasing its lock
        first.wait(timeout=30)
    finally:
        if first.poll() is None:
            first.kill()
            first.wait()
    assert (out / LOCK_FILE).is_file()
    short = _sets(TINY[:-2] + ["coupling.max_time=3", "output.figures=false"])
    # the stale lock is taken over; the resume then runs to the end
    assert main(["run", "quick", "--out", str(out), "--resume", "--quiet", *short]) == exit_code_of(out)
    assert not (out / LOCK_FILE).exists()


# ------------------------------------------------------------------ digests

@pytest.fixture(scope="module")
def killed_concurrent(tmp_path_factory):
    """A tiny concurrent run stopped after its 5th block (its summary removed, as a
    kill leaves it), and the result of its uninterrupted twin."""
    base = tmp_path_factory.mktemp("digest")
    straight = base / "straight"
    assert main(["run", "quick", "--out", str(straight), "--quiet", *_sets(TINY)]) == exit_code_of(straight)
    return base, json.loads((straight / "summary.json").read_text())


def _stopped_copy(base: Path, name: str) -> Path:
    """A copy of the straight run, rewound to the state a kill after block 5 leaves."""
    import shutil
    out = base / name
    shutil.rmtree(out, ignore_errors=True)
    rc = subprocess.run([sys.executable, "-m", "harness", "run", "quick", "--out", str(out),
                         "--quiet", *_sets(TINY[:-2] + ["coupling.max_time=0.05",
                                                          "output.figures=false"])],
                        cwd=REPO, capture_output=True)
    assert rc.returncode == exit_code_of(out)
    return out


def _resume(out: Path) -> int:
    (out / "summary.json").unlink(missing_ok=True)
    return main(["run", "quick", "--out", str(out), "--quiet", "--resume",
                 *_sets(TINY[:-2] + ["coupling.max_time=0.05", "output.figures=false"])])


def _edit_npz(npz: Path, change) -> None:
    with np.load(npz, allow_pickle=False) as z:
        arrays = {k: z[k].copy() for k in z.files}
    change(arrays)
    with open(npz, "wb") as fh:
        np.savez(fh, **arrays)


@pytest.mark.parametrize("edit", ["grains up 5 mm", "block 1000", "NaN velocity"])
def test_an_edited_concurrent_checkpoint_is_damaged(killed_concurrent, edit, capsys):
    base, _ = killed_concurrent
    out = _stopped_copy(base, edit.replace(" ", "_"))
    npz = out / CHECKPOINT_DIR / CHECKPOINT_NPZ

    def change(a):
        if edit == "grains up 5 mm":
            a["g_y_m"] = a["g_y_m"] + 0.005
        elif edit == "block 1000":
            meta = json.loads(a[META_KEY].tobytes().decode())
            meta["block"] = 1000
            a[META_KEY] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
        else:
            a["g_vx_m_per_s"][3] = np.nan
            from harness.grains.state_io import digest
            a[DIGEST_KEY] = np.array(digest(a))     # a NaN is damage even with a good digest
    _edit_npz(npz, change)
    assert _resume(out) == 2
    err = capsys.readouterr().err
    assert "damaged" in err and str(npz) in err


def test_an_edited_alternating_checkpoint_is_damaged(tmp_path, capsys):
    out = tmp_path / "alt"
    sets = _sets(["bed.grains=60", "fluid.cells=20", "dem.settle_time=0.05",
                  "dem.check_interval=0.01", "dem.max_time=0.02", "coupling.mode=alternating",
                  "coupling.max_iterations=3", "coupling.window=1", "output.figures=false"])
    assert main(["run", "quick", "--out", str(out), "--quiet", *sets]) == exit_code_of(out)
    ck = out / "stages" / "iter_01" / "checkpoint.json"
    text = ck.read_text()
    assert "flux_kg_per_m_s" in text
    tree = json.loads(text)

    def bump(node):          # every recorded flux becomes 9.99
        if isinstance(node, dict):
            return {k: bump(v) for k, v in node.items()}
        if isinstance(node, list):
            if len(node) == 2 and node[0] == "flux_kg_per_m_s":
                return [node[0], 9.99]
            return [bump(v) for v in node]
        return node
    ck.write_text(json.dumps(bump(tree)))
    (out / "summary.json").unlink()
    import shutil
    shutil.rmtree(out / "stages" / "iter_03")
    assert main(["run", "quick", "--out", str(out), "--quiet", "--resume", *sets]) == 2
    err = capsys.readouterr().err
    assert "damaged" in err and "checkpoint" in err


def test_a_from_state_edited_is_refused(tmp_path, capsys):
    src = tmp_path / "src"
    assert main(["run", "quick", "--out", str(src), "--quiet", *_sets(TINY)]) == exit_code_of(src)
    _edit_npz(src / "state" / "wind.npz", lambda a: a.__setitem__("U", a["U"] * 1.1))
    assert main(["run", "quick", "--out", str(tmp_path / "b"), "--quiet", "--from", str(src),
                 *_sets(TINY)]) == 2
    err = capsys.readouterr().err
    assert "damaged" in err and "wind.npz" in err


def test_a_tampered_bed_cache_entry_is_settled_anew(tmp_path, monkeypatch):
    monkeypatch.setenv("SANDFLOW_BED_CACHE", str(tmp_path / "beds"))
    a = tmp_path / "a"
    assert main(["run", "quick", "--out", str(a), "--quiet", *_sets(TINY)]) == exit_code_of(a)
    (entry,) = (tmp_path / "beds").glob("*.npz")
    _edit_npz(entry, lambda z: z.__setitem__("vx_m_per_s", z["vx_m_per_s"] + 2.0))
    b = tmp_path / "b"
    assert main(["run", "quick", "--out", str(b), "--quiet", *_sets(TINY)]) == exit_code_of(b)
    sa, sb = (json.loads((d / "summary.json").read_text()) for d in (a, b))
    assert sb["dem_work"]["settled_bed"] == "poured and settled"
    assert sb["flux_kg_per_m_s"] == sa["flux_kg_per_m_s"]


@settings(max_examples=12, deadline=None, suppress_health_check=list(HealthCheck))
@given(data=st.data())
def test_random_edits_of_a_checkpoint_never_give_a_wrong_result(killed_concurrent, data):
    """A random byte flipped anywhere in checkpoint.npz, or a random number of a random
    array changed: the resume is refused (exit 2) or, where the edit touched nothing the
    run reads, ends exactly as the unedited resume does; never another result with 0."""
    base, _ = killed_concurrent
    ref = base / "ref"
    if not (ref / "summary.json").is_file():
        _stopped_copy(base, "ref")
        assert _resume(ref) == exit_code_of(ref)
    want = json.loads((ref / "summary.json").read_text())["flux_kg_per_m_s"]
    out = _stopped_copy(base, "edit")
    npz = out / CHECKPOINT_DIR / CHECKPOINT_NPZ
    if data.draw(st.booleans(), label="byte edit"):
        raw = bytearray(npz.read_bytes())     # (its length varies with the wall times
        at = data.draw(st.floats(0, 1, exclude_max=True), label="where")  # in its record)
        i = int(at * len(raw))
        raw[i] ^= data.draw(st.integers(1, 255), label="xor")
        npz.write_bytes(bytes(raw))
    else:
        with np.load(npz, allow_pickle=False) as z:
            names = [k for k in z.files if k != DIGEST_KEY and z[k].dtype.kind == "f"
                     and z[k].size]
        name = data.draw(st.sampled_from(sorted(names)), label="array")
        at = data.draw(st.floats(0, 1, exclude_max=True), label="where")

        def change(a):
            flat = a[name].reshape(-1)
            j = int(at * flat.size)
            flat[j] = flat[j] * 1.5 + 1e-3
        _edit_npz(npz, change)
    rc = _resume(out)
    assert rc in (0, 2, NO_RESULT_EXIT)
    if rc != 2:
        assert rc == exit_code_of(out)
        assert json.loads((out / "summary.json").read_text())["flux_kg_per_m_s"] == want


def test_dem_work_after_a_resume_counts_every_segment(tmp_path, monkeypatch, capsys):
    """Issue 39, item 10: a run killed and resumed reports the grain-steps of all its
    segments, as many as the uninterrupted run (which did the same steps once)."""
    from killing import run_until
    # both runs pour and settle their bed (a bed cached by the first would spare the second
    # its settling steps, and the counts would differ by them)
    monkeypatch.setenv("SANDFLOW_BED_CACHE", "off")
    sets = _sets(TINY[:-2] + ["coupling.max_time=0.12", "output.figures=false"])
    straight = tmp_path / "straight"
    assert main(["run", "quick", "--out", str(straight), "--quiet", *sets]) == exit_code_of(straight)
    out = tmp_path / "killed"
    marker = out / CHECKPOINT_DIR / "checkpoint.json"
    rc, _ = run_until(["run", "quick", "--out", str(out), "--quiet", *sets],
                      lambda: marker.exists() and json.loads(marker.read_text())["block"] >= 5,
                      signal.SIGKILL)
    assert rc == -signal.SIGKILL
    rc = main(["run", "quick", "--out", str(out), "--quiet", "--resume", *sets])
    assert rc == exit_code_of(out), capsys.readouterr().err
    a, b = (json.loads((d / "summary.json").read_text()) for d in (straight, out))
    assert len(b["segments"]) == 2
    # the killed segment's steps after its last checkpoint were done again: at least the
    # straight run's count, at most a block more (0.01 s of 60 grains)
    steps_block = 60 * 0.01 / json.loads((straight / "check.json").read_text())["time_step_s"]
    assert a["dem_work"]["grain_steps"] <= b["dem_work"]["grain_steps"] \
        <= a["dem_work"]["grain_steps"] + 2 * steps_block


def test_a_scene_name_with_mathtext_is_drawn_as_it_is(tmp_path):
    """Issue 39, item 9: a name matplotlib would parse as mathtext ran every point of a
    sweep, then failed (exit 3) drawing its figure."""
    toml = tmp_path / "odd.toml"
    toml.write_text('name = "$\\\\frac{a}$$^$"\n[bed]\ngrains = 0\n[fluid]\ncells = 20\n')
    out = tmp_path / "sw"
    assert main(["sweep", str(toml), "--out", str(out), "--set", "wind.u_star=0.5,0.6",
                 "--quiet"]) == 0
    assert (out / "flux_vs_u_star.png").stat().st_size > 0


@pytest.mark.parametrize("args, needle", [
    (["--u-star", "0.8:0.25:1e-9"], "more than 1000"),
    (["--u-star", "0.8:0.25:0.05", "--seeds", "100000000"], "more than 1000 chains")])
def test_fluxlaw_counts_its_points_before_it_builds_them(tmp_path, capsys, args, needle):
    """Issue 39, item 5: a tiny step ran until killed, a huge seed count was a MemoryError."""
    t0 = time.monotonic()
    assert main(["fluxlaw", "quick", "--out", str(tmp_path / "f"), *args]) == 2
    assert time.monotonic() - t0 < 5 and needle in capsys.readouterr().err


def test_a_sweep_value_given_twice_in_two_spellings_is_refused(tmp_path, capsys):
    assert main(["sweep", "quick", "--out", str(tmp_path / "s"), "--set",
                 "wind.u_star=0.5,5e-1", "--set", "bed.grains=0", "--quiet"]) == 2
    assert "same value" in capsys.readouterr().err and not (tmp_path / "s").exists()


def test_rerun_script_follows_the_umask(tmp_path):
    import subprocess
    out = tmp_path / "alt"
    code = ("import os, sys; os.umask(0o077); from harness.cli import main; "
            f"sys.exit(main(['run', 'quick', '--out', {str(out)!r}, '--quiet', "
            "'--set', 'coupling.mode=alternating', '--set', 'coupling.max_iterations=1', "
            "'--set', 'bed.grains=60', '--set', 'dem.settle_time=0.02', "
            "'--set', 'dem.max_time=0.01', '--set', 'fluid.cells=20', "
            "'--set', 'output.figures=false']))")
    assert subprocess.run([sys.executable, "-c", code], cwd=REPO).returncode == exit_code_of(out)
    mode = (out / "stages" / "iter_01" / "rerun.sh").stat().st_mode & 0o777
    assert mode == 0o700


def test_a_huge_value_is_not_echoed_whole(tmp_path, capsys):
    value = "9" * 900_000
    assert main(["check", "quick", "--set", f"wind.u_star=x{value}"]) == 2
    err = capsys.readouterr().err
    assert "wind.u_star" in err and len(err) < 3000 and "characters ...]" in err


@pytest.mark.parametrize("name", ["with space", "dollar$(x)", "quote'd"])
@pytest.mark.parametrize("flag", [["--fluid", "openfoam"], ["--dem", "lammps"]])
def test_paths_a_backend_cannot_take_are_refused_before_anything_is_written(tmp_path, capsys,
                                                                            name, flag):
    """Issue 39, item 8: OpenFOAM failed with exit 3 after the directory was written; the
    LAMMPS refusal left a populated directory behind."""
    out = tmp_path / name
    assert main(["run", "quick", "--out", str(out), *flag, "--quiet"]) == 2
    assert "choose an --out without them" in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.parametrize("toml, needle", [
    ("[bed]\nwidth = 1e300\n", "more than bed.grains may"),        # was OverflowError, exit 3
    ("[bed]\nwidth = 1e-300\n", "give bed.grains = 0 for a wind-only run"),  # was a wind run
])
def test_a_width_that_holds_no_grain_or_too_many_is_refused(tmp_path, capsys, toml, needle):
    p = tmp_path / "w.toml"
    p.write_text("name = 'w'\n" + toml)
    assert main(["check", str(p)]) == 2
    assert needle in capsys.readouterr().err


@pytest.mark.parametrize("value", ["fluid.c_mu=1e300", "fluid.c_mu=1e-300",
                                   "fluid.sigma_k=1e300", "fluid.sigma_epsilon=1e-300"])
def test_k_epsilon_constants_outside_what_the_model_takes_are_refused(capsys, value):
    """Issue 39, items 6-7: 1e300 was a ZeroDivisionError (exit 3); C_mu = 1e-300 converged
    to a 12 km/s wind with exit 0."""
    assert main(["check", "quick", "--set", value]) == 2
    assert value.split("=")[0] in capsys.readouterr().err


def test_check_says_when_run_would_refuse_the_scene_on_cost(capsys):
    assert main(["check", "paper", "--set", "bed.grains=400000"]) == 0
    assert "sandflow run refuses this scene" in capsys.readouterr().out


def test_the_memory_estimate_counts_the_statistics_bins(tmp_path, capsys, monkeypatch):
    """Issue 39, item 4: dem.bin_height 0.1 under 100 m of air is 3.3e6 bins: about 1 GB
    and 260 MB of output (measured 972 MB and 258 MB) that the estimate left out."""
    sets = ["--set", "bed.grains=60", "--set", "domain.height=100", "--set",
            "dem.bin_height=0.1"]
    assert main(["check", "quick", "--json", *sets]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["statistics_bins"] > 3e6 and rep["memory_estimate_bytes"] > 9e8
    assert rep["output_estimate_bytes"] > 2e8
    import harness.runner as runner
    monkeypatch.setattr(runner, "available_memory_bytes", lambda: 5e8)
    assert main(["run", "quick", "--out", str(tmp_path / "x"), *sets]) == 2
    err = capsys.readouterr().err
    assert "dem.bin_height" in err and "statistics bins" in err
    assert not (tmp_path / "x").exists()


def test_outs_that_cannot_be_written_are_bad_input(tmp_path, capsys):
    """Issue 39, item 6: --out under a file, a name longer than a file system takes, and a
    read-only file system were internal errors (exit 3)."""
    f = tmp_path / "file"
    f.write_text("x")
    for out, needle in ((f / "run", "is a file"), (tmp_path / ("a" * 300), "255")):
        assert main(["run", "quick", "--out", str(out), *W, "--quiet"]) == 2
        assert needle in capsys.readouterr().err
    ro = tmp_path / "ro"
    ro.mkdir()
    import subprocess
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1m,ro", "tmpfs", str(ro)],
                      capture_output=True).returncode != 0:
        pytest.skip("cannot mount a read-only file system here")
    try:
        assert main(["run", "quick", "--out", str(ro / "run"), *W, "--quiet"]) == 2
        assert "Read-only" in capsys.readouterr().err
    finally:
        subprocess.run(["umount", str(ro)])


def test_view_refuses_an_image_too_large_to_draw(tmp_path, capsys):
    assert main(["view", str(tmp_path), "--size", "100000x100000"]) == 2
    assert "at most 20000" in capsys.readouterr().err


def test_a_full_disk_says_so_and_leaves_a_summary(tmp_path, monkeypatch, capsys):
    """Issue 39, item 6: a full disk said 'see logs/traceback.txt', which was not written,
    and left no summary. Here every history write fails as on a full disk."""
    import errno
    import harness.runner as runner

    def full(*a, **k):
        raise OSError(errno.ENOSPC, "No space left on device", "history.csv")
    monkeypatch.setattr(runner.tables, "write_history", full)
    out = tmp_path / "run"
    assert main(["run", "quick", "--out", str(out), "--quiet", *_sets(TINY)]) == 3
    err = capsys.readouterr().err
    assert "No space left on device" in err and "internal error" not in err
    s = json.loads((out / "summary.json").read_text())
    assert s["reason"].startswith("failed") and "No space" in s["reason"]


def test_a_damaged_numba_cache_is_cleared_and_compiled_afresh(tmp_path, capsys):
    """Issue 39, item 6: a corrupted numba cache file (UnpicklingError) was an internal
    error; now it is removed, with a warning, and the function compiled again."""
    from harness.grains.native import jitcache, sampling
    d = sampling._sample
    files = sorted(Path(d._cache._cache_path).glob(
        d._cache._cache_file._index_name[:-len(".nbi")] + ".*.nbc"))
    if not files:     # not compiled yet: compile it by a run first
        assert main(["run", "quick", "--out", str(tmp_path / "first"), "--quiet",
                     *_sets(TINY)]) == exit_code_of(tmp_path / "first")
        files = sorted(Path(d._cache._cache_path).glob(
            d._cache._cache_file._index_name[:-len(".nbi")] + ".*.nbc"))
    assert files
    for f in files:
        f.write_bytes(b"\x80\x04garbage that is no pickle")
    assert main(["run", "quick", "--out", str(tmp_path / "run"), *_sets(TINY)]) == exit_code_of(tmp_path / "run")
    assert "could not be read (damaged)" in capsys.readouterr().err
    assert jitcache.repair() == []          # compiled and cached anew


def test_a_sweep_value_of_300_digits_runs_as_a_point(tmp_path):
    """Issue 39, item 6: its directory name was longer than a file system takes, and the
    OSError aborted the whole sweep (exit 3)."""
    out = tmp_path / "sw"
    value = "0." + "1" * 300
    assert main(["sweep", "quick", "--out", str(out), "--set", "bed.grains=0",
                 "--set", f"wind.u_star=0.5,{value}", "--set", "fluid.cells=20",
                 "--quiet"]) == 0
    names = [p.name for p in (out / "points").iterdir()]
    assert len(names) == 2 and all(len(n) <= 120 for n in names)


def test_a_dem_stage_shorter_than_its_interval_is_warned_of(capsys):
    """Issue 38, item 6: dem.max_time = 0.02 ran 0.05 s (one dem.check_interval) unsaid."""
    assert main(["check", "quick", "--set", "coupling.mode=alternating",
                 "--set", "dem.max_time=0.02"]) == 0
    assert "shorter than one dem.check_interval" in capsys.readouterr().out
