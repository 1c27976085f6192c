"""`sandflow check` against every key with hostile values: it answers 0 (valid) or 2 (the
key and the value named), never a traceback, never more than a second, and its --json is
strict JSON. Deterministic (a fixed list of values for every key of every section)."""
from __future__ import annotations

import io
import json
import time
from contextlib import redirect_stderr, redirect_stdout
from dataclasses import fields

from harness.cli import main
from harness.scene.model import SECTIONS

VALUES = ("0", "-1", "1e-300", "1e300", "1e-12", "1e12", "nan", "inf", "-inf", "true", "'x'",
          "3", "0.5", "[1, 2]", "1e308")


def test_check_never_crashes_on_hostile_values():
    tried = refused = 0
    with redirect_stdout(io.StringIO()):   # the first call imports what check needs
        assert main(["check", "quick", "--json"]) == 0
    for sec, cls in SECTIONS.items():
        for f in fields(cls):
            for v in VALUES:
                out, err = io.StringIO(), io.StringIO()
                t0 = time.monotonic()
                with redirect_stdout(out), redirect_stderr(err):
                    rc = main(["check", "quick", "--set", f"{sec}.{f.name}={v}", "--json"])
                spent = time.monotonic() - t0
                tried += 1
                where = f"{sec}.{f.name}={v}"
                assert rc in (0, 2), f"{where}: exit {rc}: {err.getvalue()}"
                assert "Traceback" not in err.getvalue(), where
                assert spent < 1.0, f"{where}: {spent:.2f} s"
                if rc == 0:
                    json.loads(out.getvalue(), parse_constant=lambda c: (_ for _ in ()).throw(
                        AssertionError(f"{where}: {c} in --json")))
                else:
                    refused += 1
                    assert f.name in err.getvalue() or sec in err.getvalue(), where
    assert tried > 900 and refused > tried / 2


def _main(argv):
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        rc = main(argv)
    return rc, err.getvalue()


def test_scene_and_machine_files_that_are_not_toml_text_are_refused(tmp_path):
    """Issue 20, points 4 and 8: a device, a FIFO, a huge file, deep nesting, non-UTF-8
    bytes and an empty name are exit 2 naming the file and why; a UTF-8 BOM is read."""
    import os
    from harness.scene.loader import MAX_TOML_BYTES
    bom = tmp_path / "bom.toml"
    bom.write_bytes(b"\xef\xbb\xbfname = 'bom'\n[wind]\nu_star = 0.5\n")
    assert _main(["check", str(bom)])[0] == 0
    deep = tmp_path / "deep.toml"
    deep.write_text("a = " + "[" * 3000 + "]" * 3000 + "\n")
    big = tmp_path / "big.toml"
    big.write_text("# padding\n" * (MAX_TOML_BYTES // 10 + 1))
    latin = tmp_path / "latin.toml"
    latin.write_bytes(b"name = 'caf\xe9'\n")
    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)
    cases = {"/dev/zero": "not a regular file", str(fifo): "not a regular file",
             str(deep): "nested too deeply", str(big): "-byte limit",
             str(latin): "not UTF-8 text (byte 0xe9 at offset 11)", "": "empty"}
    for path, why in cases.items():
        t0 = time.monotonic()
        rc, err = _main(["check", path])
        assert rc == 2 and why in err and "Traceback" not in err, (path, rc, err)
        assert time.monotonic() - t0 < 1.0, path
        if path:
            rc, err = _main(["run", "quick", "--set", "bed.grains=0", "--machine", path,
                             "--out", str(tmp_path / "never")])
            assert rc == 2 and why in err and f"--machine {path}" in err, (path, rc, err)
    assert not (tmp_path / "never").exists()
    rc, err = _main(["check", "quick", "--set", "wind.u_star=" + "[" * 3000 + "]" * 3000])
    assert rc == 2 and "nested too deeply" in err and len(err) < 300, err


def test_an_unknown_grain_backend_is_refused_without_grains_too(tmp_path):
    """Issue 20, point 8: `--dem bogus` on a wind-only scene was accepted."""
    rc, err = _main(["run", "quick", "--set", "bed.grains=0", "--dem", "bogus",
                     "--out", str(tmp_path / "r")])
    assert rc == 2 and "--dem bogus: unknown backend" in err, err
    assert not (tmp_path / "r").exists()


def test_run_refuses_what_would_cost_too_much_or_not_fit(tmp_path, monkeypatch):
    """Issue 20, point 4: a resource guard before anything is written. The worst-case CPU
    (DEM and fluid, as `check` prints it) against --max-cost (default 1e5 s; the paper
    passes), the memory estimate against the memory available."""
    from harness import runner
    from harness.scene import load, report
    from harness.scene.derived import DEFAULT_MAX_COST_S
    assert report(load("paper"))["worst_case_cpu_s"] < DEFAULT_MAX_COST_S
    out = tmp_path / "r"
    rc, err = _main(["run", "quick", "--set", "bed.grains=2000000", "--set", "bed.depth=0.9",
                     "--out", str(out)])
    assert rc == 2 and "--max-cost" in err and "CPU seconds" in err, err
    # issue 36: the refusal names the key that drives the cost (not the bed's depth)
    assert "the key that drives it: --set bed.grains=2000000" in err, err
    rc, err = _main(["run", "quick", "--max-cost", "10", "--out", str(out)])
    assert rc == 2 and "over --max-cost 10 s" in err, err
    assert "bed.grains = 600 x" in err and "coupling.max_time = 30 s" in err, err
    # a paper override that makes it cost more than --max-cost: refused before any work,
    # naming the key of its mode's cap (paper alternates: iterations; concurrent: time)
    rc, err = _main(["run", "paper", "--set", "coupling.max_iterations=6000", "--set",
                     "wind.u_star=0.5", "--out", str(out)])
    assert rc == 2 and "--set coupling.max_iterations=6000" in err and not out.exists(), err
    rc, err = _main(["run", "quick", "--set", "fluid.cells=100000", "--set",
                     "fluid.first_cell_height=1e-7", "--out", str(out)])
    assert rc == 2 and "--max-cost" in err, err       # the fluid's cost counts too
    monkeypatch.setattr(runner, "available_memory_bytes", lambda: 1.0e6)
    rc, err = _main(["run", "quick", "--out", str(out)])
    assert rc == 2 and "GB available" in err, err
    assert not out.exists()


def test_rerun_refuses_a_concurrent_run_and_says_why(tmp_path):
    """rerun repeats an alternating iteration: a concurrent run (quick's default) has none,
    so it is refused with exit 2 naming the mode, not a missing-bed error or a stage run."""
    from harness.scene import dumps, load
    (tmp_path / "scene.toml").write_text(dumps(load("quick")))
    err = io.StringIO()
    with redirect_stderr(err):
        rc = main(["rerun", str(tmp_path), "1", "--quiet"])
    assert rc == 2
    assert "coupling.mode = 'concurrent'" in err.getvalue() and "--resume" in err.getvalue()
