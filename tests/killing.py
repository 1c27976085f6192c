"""Start a sandflow command in a child process and signal it once a condition holds (the
fault tests of --resume): returns the child's exit code and stderr."""
from __future__ import annotations

import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

from harness.errors import NO_RESULT_EXIT

REPO = Path(__file__).resolve().parents[1]


def default_sigint() -> None:
    """A child's preexec_fn: SIGINT back to its default, so Python in the child installs
    its KeyboardInterrupt handler even when the tests run with SIGINT ignored (a suite
    started in the background, or under nohup, hands SIG_IGN down; a Ctrl-C test then saw
    its child run to the end, exit 4, as on 2026-12-22)."""
    import signal
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def run_until(args: list[str], ready, sig: int, timeout_s: float = 120.0,
              settle_s: float = 0.0, may_finish: bool = False) -> tuple[int, str]:
    """``python -m harness ARGS`` until ``ready()`` is true (polled), then ``sig`` after
    ``settle_s`` more seconds; the child must still be running then. With may_finish, a
    child that ends before it is ready with exit 0, or NO_RESULT_EXIT (it finished, without
    a result: a tiny run's transport may die out), is no failure: (code, stderr) comes back
    (a run timed against an earlier one may be faster when the machine is less loaded)."""
    proc = subprocess.Popen([sys.executable, "-m", "harness", *args], cwd=REPO,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            preexec_fn=default_sigint)
    try:
        deadline = time.monotonic() + timeout_s
        while not ready():
            if may_finish and proc.poll() in (0, NO_RESULT_EXIT):
                return proc.returncode, proc.stderr.read().decode()
            assert proc.poll() is None, proc.stderr.read().decode()
            assert time.monotonic() < deadline, f"not ready in {timeout_s} s"
            time.sleep(0.01)
        time.sleep(settle_s)
        assert proc.poll() is None, "the run ended before it could be signalled"
        proc.send_signal(sig)
        proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return proc.returncode, proc.stderr.read().decode()


def stop_midway(run_dir: Path, last_iteration: int) -> tuple[dict, dict]:
    """Make a finished run look like one killed during its last coupling iteration (no
    summary, that iteration's stage gone). Returns (its summary, the mtimes of iteration
    1's files: a resume must not touch them)."""
    whole = json.loads((run_dir / "summary.json").read_text())
    (run_dir / "summary.json").unlink()
    shutil.rmtree(run_dir / "stages" / f"iter_{last_iteration:02d}")
    kept = {p: p.stat().st_mtime_ns for p in (run_dir / "stages" / "iter_01").rglob("*")
            if p.is_file()}
    assert kept
    return whole, kept
